# No visibility constraint: every configuration's marker is observed.
name: none
enabled: false
