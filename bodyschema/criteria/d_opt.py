"""D-optimality: the information gain log det P − log det P⁺ = log det(I + R⁻¹ H P Hᵀ)."""

from bodyschema.criteria import Criterion


class DOptimal(Criterion):
    def weight(self, chain, robot, rng):
        return None


CRITERION = DOptimal
