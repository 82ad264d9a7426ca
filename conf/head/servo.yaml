# The head servos, as the paper's robot did (docs/body.md): before every observation it turns, within
# its limits, to centre the marker in its cameras on what they see; the head angles it reached are
# part of the observation. The selector chooses the other coordinates and predicts the head's on its
# estimate. Needs cameras carried by the body (sensor.mounts, e.g. sensor=head_stereo).
name: servo
iterations: 6      # Gauss-Newton steps on the pixels (the image Jacobian measured by moving the head): 6 reach
                   # 0.02 px at worst from home on baltazar_humanoid (4: 2 px at the 99th percentile)
marker: null       # the marker to centre (null: the model's first)
