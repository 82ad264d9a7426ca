# The paper's doubled initial error: 90 degrees per axis, 0.8 m per coordinate.
name: doubled
mode: exact
angle_deg: 90.0
length_m: 0.8
axis_sd: null      # override the prior standard deviation of each axis component
point_sd_m: null   # override the prior standard deviation of each point coordinate (m)
orientation_sd_deg: 10.0  # the marker orientation's initial error and prior sd (sensor=pose), degrees
