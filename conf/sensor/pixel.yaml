# One pinhole camera: the marker's pixel (u, v). The chain is learned in the camera's frame
# (x right, y down, z forward). One camera cannot see the global scale (docs/sensors.md):
# give sensor.known_distance_m with sensor.known_theta_a / known_theta_b to fix it.
_target_: bodyschema.config.CameraSensorConfig
name: pixel
kind: pixel
fx_px: 500.0              # focal lengths, pixels
fy_px: 500.0
cx_px: 320.0              # principal point, pixels
cy_px: 240.0
width_px: 640             # image size
height_px: 480
distortion: [0.0, 0.0, 0.0, 0.0, 0.0]   # OpenCV k1, k2, p1, p2, k3
camera_file: null         # OpenCV or ROS camera_info YAML (bodyschema-calibrate-camera writes one): replaces fx_px ... distortion
pixel_sd_px: 1.0          # noise of each pixel coordinate
margin_px: 10.0           # a marker closer than this to the border is not seen
min_depth_m: 0.05         # nor one nearer than this in front of the camera
position_m: [0.05, 0.0, 0.35]     # camera 1's optical centre in the robot base frame (simulation; prior on data)
look_at_m: [0.35, 0.0, -0.25]     # the point it looks at, image up towards +z
known_distance_m: null    # a length in metres between the marker at known_theta_a and known_theta_b, or true (sim)
known_theta_a: null
known_theta_b: null
known_distance_sd_m: 0.001
