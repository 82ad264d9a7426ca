# The paper's real-robot initial error: 45 degrees per axis, 0.4 m per coordinate.
name: real
mode: exact
angle_deg: 45.0
length_m: 0.4
axis_sd: null      # override the prior standard deviation of each axis component
point_sd_m: null   # override the prior standard deviation of each point coordinate (m)
orientation_sd_deg: 10.0  # the marker orientation's initial error and prior sd (sensor=pose), degrees
