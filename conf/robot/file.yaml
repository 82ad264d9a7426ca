# A robot described in a YAML robot file: robot=file robot.path=my_robot.yaml
name: file
path: ???
known: null              # tree blocks that are known, not learned: fnmatch patterns, e.g. [neck_*, '*_eye', '*.mount']
# robot time (docs/selection.md): rad/s and rad/s^2, one number or one per joint; max_velocity null: the URDF's, else 1
max_velocity: null
max_acceleration: 2.0
settle_time_s: 0.5        # after each move, before the measurement
measure_time_s: 0.0
