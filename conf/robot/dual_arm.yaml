# Built-in tree, docs/body.md: a 3-joint torso carrying two 7-joint arms, a marker on each hand;
# every observation measures whichever hands are seen.
name: dual_arm
path: null
known: null              # tree blocks that are known, not learned: fnmatch patterns, e.g. [neck_*, '*_eye', '*.mount']
# robot time (docs/selection.md): rad/s and rad/s^2, one number or one per joint; max_velocity null: the URDF's, else 1
max_velocity: null
max_acceleration: 2.0
settle_time_s: 0.5        # after each move, before the measurement
measure_time_s: 0.0
