# A robot described in a YAML robot file: robot=file robot.path=my_robot.yaml
name: file
path: ???
