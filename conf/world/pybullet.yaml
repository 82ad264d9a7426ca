# @package _global_
# The true robot rendered in PyBullet (docs/images.md): the learner gets the joint encoders and the
# marker that OpenCV finds in each camera's image, nothing else. Needs sensor=pixel or sensor=stereo.
#   bodyschema-run world=pybullet sensor=pixel robot=baltazar selector=direct steps=300
world:
  name: pybullet
  path: null
  test_fraction: 0.2
  skip_bad_rows: false
  align: auto
  units: m
  compliance: {joint_deg: 0.0, lateral_deg: 0.0, spread: 0.5, tilt_deg: [0.0, 0.0]}
  pybullet:
    marker_dictionary: 4X4_50  # OpenCV's dictionary of the marker on the hand (APRILTAG_36H11, ...)
    marker_id: 0
    marker_side_m: 0.08        # its black square, metres (about 60 px across at baltazar's reach)
    stiffness_nm_per_rad: null # joints as springs against PyBullet's gravity torques (N m/rad); null: rigid
    gravity_m_s2: 9.81         # along the robot base's -z
    images_dir: null           # keep every observation's images and joints.csv here (bodyschema-detect reads them)
