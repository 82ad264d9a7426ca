# Built-in robot, docs/reference.md.
name: arm12
path: null
