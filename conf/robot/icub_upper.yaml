# Built-in tree, docs/body.md: iCub's upper body from its URDF — torso 3, neck 3, two 7-joint arms, a
# stereo pair (left_eye, right_eye) on the head and a marker on each hand; learn it from the eyes with
# sensor=head_stereo. The torso carries the head and both arms, so the head cameras cannot see it.
name: icub_upper
path: null
known: ['*.mount']   # the eyes' calibration (iCub's stereo calibration); null learns it too, and the scale is then free
