# The marker's full pose (motion capture, AprilTag/ArUco): position and orientation. The chain
# gains the marker frame's orientation at theta = 0 (prior sd init.orientation_sd_deg).
_target_: bodyschema.config.PoseSensorConfig
name: pose
kind: pose
position_sd_m: 0.01       # noise of each position coordinate, metres
orientation_sd_deg: 1.0   # noise of the orientation about each axis, degrees
