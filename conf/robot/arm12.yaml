# Built-in robot, SPEC §4.
name: arm12
path: null
