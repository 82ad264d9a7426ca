# A nominal model (CAD, datasheet) a few centimetres and degrees off: the prior for recorded data.
name: nominal
mode: uniform
angle_deg: 5.0
length_m: 0.03
axis_sd: null      # override the prior standard deviation of each axis component
point_sd_m: null   # override the prior standard deviation of each point coordinate (m)
orientation_sd_deg: 10.0  # the marker orientation's initial error and prior sd (sensor=pose), degrees
