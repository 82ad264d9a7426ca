# Baltazar's head camera (paper, Setup): above the shoulder, looking at the hand's home position.
# A 17.5 degree half-angle cone sees about half of baltazar4's +-40 degree joint box.
name: baltazar_head
enabled: true
position: [0.05, 0.0, 0.35]   # metres, measurement frame
direction: [0.30, 0.0, -0.60] # towards the marker at home (0.35, 0, -0.25)
half_angle_deg: 17.5
near_m: 0.1
far_m: 2.0
