# Built-in tree, docs/body.md: baltazar's 6-joint arm and a 4-joint binocular head (neck pan and
# tilt, one vergence joint per eye) whose cameras left_eye and right_eye move with it; learn it from
# the eyes with sensor=head_stereo (and head=servo, as the paper's robot did).
name: baltazar_humanoid
path: null
known: null              # tree blocks that are known, not learned: fnmatch patterns, e.g. [neck_*, '*_eye', '*.mount']
# robot time (docs/selection.md): rad/s and rad/s^2, one number or one per joint; max_velocity null: the URDF's, else 1
max_velocity: null
max_acceleration: 2.0
settle_time_s: 0.5        # after each move, before the measurement
measure_time_s: 0.0
