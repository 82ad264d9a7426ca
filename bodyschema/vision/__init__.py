"""From images to observations: camera files, fiducial markers and camera calibration (OpenCV).

- :mod:`~bodyschema.vision.camera_files`: intrinsics and distortion from and to OpenCV FileStorage
  YAML and ROS ``camera_info`` YAML (``sensor.camera_file=``).
- :mod:`~bodyschema.vision.markers`: ArUco / AprilTag detection with sub-pixel corners, and
  ``bodyschema-detect``, which turns a folder of images and a joint table into a recorded data set.
- :mod:`~bodyschema.vision.calibrate`: ``bodyschema-calibrate-camera`` over ChArUco board images.
"""
