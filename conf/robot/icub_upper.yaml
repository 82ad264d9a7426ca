# Built-in tree, docs/body.md: iCub's upper body from its URDF — torso 3, neck 3, two 7-joint arms, a
# stereo pair (left_eye, right_eye) on the head and a marker on each hand; learn it from the eyes with
# sensor=head_stereo. The torso carries the head and both arms, so the head cameras cannot see it.
name: icub_upper
path: null
known: ['*.mount']   # the eyes' calibration (iCub's stereo calibration); null learns it too, and the scale is then free
# robot time (docs/selection.md): rad/s and rad/s^2, one number or one per joint; max_velocity null: the URDF's, else 1
max_velocity: null
max_acceleration: 2.0
settle_time_s: 0.5        # after each move, before the measurement
measure_time_s: 0.0
