"""V-/I-optimality: G = mean of H_refᵀ H_ref over a reference set of configurations.

The gain is then the expected reduction of the prediction variance
tr(H_ref P H_refᵀ) of every marker's position, averaged over the workspace. The reference set is drawn once
(first call) from the joint box; G is recomputed at every estimate.
"""


from bodyschema.config import check_positive_int
from bodyschema.criteria import Criterion


class VOptimal(Criterion):
    def __init__(self, n_reference: int = 100):
        self.n_reference = check_positive_int(n_reference, "criterion n_reference")

    def weight(self, chain, robot, rng):
        if getattr(self, "reference_", None) is None or self.reference_.shape[1] != robot.n_joints:
            self.reference_ = robot.sample(rng, self.n_reference)
        # every marker's position Jacobian (a chain's one marker; a tree's all): the prediction variance
        H = chain.marker_points(self.reference_, want_jac=True)[1].reshape(-1, chain.n_params)
        return H.T @ H / self.n_reference


CRITERION = VOptimal
