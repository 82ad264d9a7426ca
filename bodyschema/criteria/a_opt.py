"""A-optimality (the paper's criterion): G = I, the expected reduction of tr(P)."""

import numpy as np

from bodyschema.criteria import Criterion


class AOptimal(Criterion):
    def weight(self, chain, robot, rng):
        return np.eye(chain.n_params)


CRITERION = AOptimal
