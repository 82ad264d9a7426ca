# A rigid body: geometry only (the paper's model).
name: none
joints: null
lateral: null
masses: auto                # auto: the URDF's link masses when the robot has them, else unit; unit; urdf
gravity: fixed
prior_deflection_deg: 1.0
gravity_prior_deg: 5.0
known: false
