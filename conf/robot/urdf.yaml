# A robot imported from URDF: the joints from base_link to tip_link; the marker in the tip link's frame.
#   bodyschema-run robot=urdf robot.path=panda.urdf robot.base_link=panda_link0 robot.tip_link=panda_hand \
#     'robot.marker=[0,0,0.1]'
name: urdf
path: ???
base_link: ???
tip_link: ???
marker: [0.0, 0.0, 0.0]   # metres, tip_link frame
