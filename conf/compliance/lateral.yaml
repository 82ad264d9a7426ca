# Joint and lateral compliance (docs/compliance.md): each joint also turns about the two axes
# perpendicular to it, by κ × the gravity moment about them.
name: lateral
joints: null                # joints with joint compliance; null: every joint
lateral: null               # joints with lateral compliance; null: the same joints
masses: auto                # auto: the URDF's link masses when the robot has them, else unit; unit; urdf
gravity: fixed
prior_deflection_deg: 1.0
gravity_prior_deg: 5.0
known: false
