"""Weighted A-optimality: angular variances (rad²) weighted by a length scale² so they compare with m².

An axis (or marker-orientation) error of δ radians moves a point at distance ``length_scale_m``
by about ``length_scale_m · δ`` metres, so G = diag(L², …, 1, …): L² on every twist's axis numbers
and on the marker orientation, 1 on lengths (axis points, the marker); a compliance coefficient's sag
at its joint's largest torque (:func:`~bodyschema.criteria.number_scales`) and gravity's tilt are
angles too.
"""

import numpy as np

from bodyschema.criteria import Criterion, number_scales


class WeightedAOptimal(Criterion):
    def __init__(self, length_scale_m: float = 0.3):
        if not length_scale_m > 0:
            raise ValueError(f"criterion length_scale_m must be > 0, got {length_scale_m}")
        self.length_scale_m = length_scale_m

    def weight(self, chain, robot, rng):
        angular = self.length_scale_m**2
        return np.diag(chain.layout.fill({"twist": (angular, 1.0), "marker": 1.0, "marker_rotation": angular,
                                          "mount": np.r_[np.full(3, angular), np.ones(3)],
                                          "joint_compliance": angular, "lateral_compliance": angular,
                                          "gravity": angular}) * number_scales(chain, robot))  # fmt: skip


CRITERION = WeightedAOptimal
