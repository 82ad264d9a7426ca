# Built-in tree, docs/body.md: baltazar's 6-joint arm and a 4-joint binocular head (neck pan and
# tilt, one vergence joint per eye) whose cameras left_eye and right_eye move with it; learn it from
# the eyes with sensor=head_stereo (and head=servo, as the paper's robot did).
name: baltazar_humanoid
path: null
known: null              # tree blocks that are known, not learned: fnmatch patterns, e.g. [neck_*, '*_eye', '*.mount']
