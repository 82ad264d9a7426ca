# Built-in robot, SPEC §4.
name: baltazar4
path: null
