# Baltazar's head as a stereo pair (docs/sensors.md, "The Baltazar head"): two VGA cameras 7 cm
# apart above the shoulder, looking at the hand's home position 0.67 m away. f = 500 px gives a
# 65 x 51 degree field of view; at 0.67 m one pixel is 1.3 mm across and the disparity is 52 px.
defaults:
  - stereo
  - _self_
name: baltazar_stereo
pixel_sd_px: 1.0
position_m: [0.05, 0.0, 0.35]
look_at_m: [0.35, 0.0, -0.25]
baseline_m: 0.07
