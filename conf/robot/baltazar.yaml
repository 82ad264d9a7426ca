# Built-in robot, docs/reference.md.
name: baltazar
path: null
