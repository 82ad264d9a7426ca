# Built-in robot, SPEC §4.
name: baltazar
path: null
