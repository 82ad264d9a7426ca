# Uniform hypercube initial error (paper Figs. 3-4; size unstated there).
name: sim
mode: uniform
angle_deg: 30.0
length_m: 0.15
