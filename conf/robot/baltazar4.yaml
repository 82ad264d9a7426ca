# Built-in robot, docs/reference.md.
name: baltazar4
path: null
# robot time (docs/selection.md): rad/s and rad/s^2, one number or one per joint; max_velocity null: the URDF's, else 1
max_velocity: null
max_acceleration: 2.0
settle_time_s: 0.5        # after each move, before the measurement
measure_time_s: 0.0
