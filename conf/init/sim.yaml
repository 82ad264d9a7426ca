# Uniform hypercube initial error (paper Figs. 3-4; size unstated there).
name: sim
mode: uniform
angle_deg: 30.0
length_m: 0.15
axis_sd: null      # override the prior standard deviation of each axis component
point_sd_m: null   # override the prior standard deviation of each point coordinate (m)
orientation_sd_deg: 10.0  # the marker orientation's initial error and prior sd (sensor=pose), degrees
