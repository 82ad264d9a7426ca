# A robot imported from URDF: the joints from base_link to tip_link; the marker in the tip link's frame.
#   bodyschema-run robot=urdf robot.path=panda.urdf robot.base_link=panda_link0 robot.tip_link=panda_hand \
#     'robot.marker=[0,0,0.1]'
name: urdf
path: ???
base_link: ???
tip_link: ???
marker: [0.0, 0.0, 0.0]   # metres, tip_link frame
# robot time (docs/selection.md): rad/s and rad/s^2, one number or one per joint; max_velocity null: the URDF's, else 1
max_velocity: null
max_acceleration: 2.0
settle_time_s: 0.5        # after each move, before the measurement
measure_time_s: 0.0
