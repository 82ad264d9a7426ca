# Joint compliance (docs/compliance.md): each joint sags by c_i × its gravity torque, unit masses at the
# joint centres and markers; c_i learned with the geometry, prior sd 1° of sag at the joint's largest torque.
name: joint
joints: null                # fnmatch patterns of the compliant joints; null: every joint
lateral: null
masses: auto                # auto: the URDF's link masses when the robot has them, else unit; unit; urdf
gravity: fixed              # fixed: −z of the model's frame; learned: its tilt too (a non-level base frame)
prior_deflection_deg: 1.0   # prior sd of a coefficient: this sag at the joint's largest torque in the box
gravity_prior_deg: 5.0      # prior sd of each tilt angle (gravity=learned)
known: false                # simulation: the truth's compliance, fixed (the reference)
