# The paper's real-robot initial error: 45 degrees per axis, 0.4 m per coordinate.
name: real
mode: exact
angle_deg: 45.0
length_m: 0.4
