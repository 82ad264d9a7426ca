# The paper's doubled initial error: 90 degrees per axis, 0.8 m per coordinate.
name: doubled
mode: exact
angle_deg: 90.0
length_m: 0.8
