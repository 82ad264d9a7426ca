# The humanoid's own eyes: a stereo pair carried by the head (robot=baltazar_humanoid's camera frames
# left_eye and right_eye; docs/body.md). The cameras' mounts are learned with the body unless the
# robot file lists them as known. f = 500 px on 640 x 480 images, 1 px noise.
defaults:
  - stereo
  - _self_
name: head_stereo
mounts: [left_eye, right_eye]
pixel_sd_px: 1.0
