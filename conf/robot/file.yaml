# A robot described in a YAML robot file: robot=file robot.path=my_robot.yaml
name: file
path: ???
known: null              # tree blocks that are known, not learned: fnmatch patterns, e.g. [neck_*, '*_eye', '*.mount']
