# A nominal model (CAD, datasheet) a few centimetres and degrees off: the prior for recorded data.
name: nominal
mode: uniform
angle_deg: 5.0
length_m: 0.03
