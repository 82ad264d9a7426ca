"""Weighted A-optimality: axis variances (rad²) weighted by a length scale² so they compare with m².

An axis error of δ radians moves a point at distance ``length_scale_m`` from the
joint by about ``length_scale_m · δ`` metres, so G = diag(L², …, 1, …).
"""

import numpy as np

from bodyschema.criteria import Criterion


class WeightedAOptimal(Criterion):
    def __init__(self, length_scale_m: float = 0.3):
        if not length_scale_m > 0:
            raise ValueError(f"criterion length_scale_m must be > 0, got {length_scale_m}")
        self.length_scale_m = length_scale_m

    def weight(self, chain, robot, rng):
        per_joint = [self.length_scale_m**2] * 3 + [1.0] * 3
        return np.diag(per_joint * chain.n_joints + [1.0] * 3)


CRITERION = WeightedAOptimal
