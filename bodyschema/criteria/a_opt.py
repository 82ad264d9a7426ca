"""A-optimality (the paper's criterion): G = I, the expected reduction of tr(P) (a compliance coefficient
scaled to rad of sag at its joint's largest torque: :func:`~bodyschema.criteria.number_scales`)."""

import numpy as np

from bodyschema.criteria import Criterion, number_scales


class AOptimal(Criterion):
    def weight(self, chain, robot, rng):
        return np.diag(number_scales(chain, robot))


CRITERION = AOptimal
