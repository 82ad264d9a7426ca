# Built-in robot, docs/reference.md.
name: baltazar4
path: null
