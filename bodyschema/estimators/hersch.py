"""The stochastic-gradient body-schema learner of Hersch, Sauser & Billard (2008), docs/estimators.md.

Its own parameterisation: joint k (0-based) rotates about the unit axis ``a_k``
(in the frame left by the joints before it), then the chain translates by the link
vector ``l_(k+1)``; ``l_0`` places joint 0 and ``l_n`` is the marker offset::

    ŷ = l_0 + R_0 (l_1 + R_1 (… + R_(n−1) l_n))

At θ = 0 every frame is the base frame, so the map to the twist chain is exact:
``w_k = a_k``, ``v_k = l_0 + … + l_k``, ``marker = l_0 + … + l_n``.

Per sample (as in the authors' iCub code): e = y − ŷ; skip if ‖e‖ exceeds the
outlier gate; δl_k = R_<kᵀ e, δa_k = (R_<k ∂(R(a_k, θ_k) x_(k+1))/∂a_k)ᵀ e;
scale the stacked steps to fixed lengths η_l and η_a over the whole chain;
l_k += δl_k, a_k ← normalise(a_k + δa_k); apply each sample ``repeats`` times.
The gradients come from the twist Jacobian by the chain rule (∂ŷ/∂l_j = Σ_(k≥j)
∂ŷ/∂v_k + ∂ŷ/∂marker = R_<j), so the kinematics are not written twice.
"""

from __future__ import annotations

import numpy as np

from bodyschema.body.kinematics import Chain, forward_and_jacobian
from bodyschema.config import check_positive_int
from bodyschema.estimators import Estimator
from bodyschema.observations import NoiseModel

__all__ = ["Hersch", "links_from_chain", "chain_from_links"]


def links_from_chain(chain: Chain) -> tuple[np.ndarray, np.ndarray]:
    """(axes (n, 3) unit, links (n + 1, 3)) of a twist chain: the Hersch parameterisation."""
    axes = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    centres = np.vstack([chain.points, chain.marker])
    links = np.diff(centres, axis=0, prepend=np.zeros((1, 3)))
    return axes, links


def chain_from_links(axes: np.ndarray, links: np.ndarray) -> Chain:
    """Twist chain of the Hersch parameters: w_k = a_k, v_k = l_0 + … + l_k, marker = Σ l."""
    centres = np.cumsum(links, axis=0)
    return Chain(axes, centres[:-1], centres[-1])


class Hersch(Estimator):
    """Parameters
    ----------
    step_length_m : float — length η_l of the stacked link-vector step per update (m)
    step_angle_rad : float — length η_a of the stacked axis step per update (rad)
    outlier_m : float — samples with ‖y − ŷ‖ above this are skipped (m)
    repeats : int — updates per sample
    """

    has_covariance = False
    any_sensor = False  # its steps are defined on 3-D position errors (metres)

    def __init__(self, step_length_m: float = 9e-5, step_angle_rad: float = 0.005, outlier_m: float = 0.5,
                 repeats: int = 4):  # fmt: skip
        for key, value in (("step_length_m", step_length_m), ("step_angle_rad", step_angle_rad),
                           ("outlier_m", outlier_m)):  # fmt: skip
            if not value > 0:
                raise ValueError(f"estimator.{key} must be > 0, got {value}")
        self.step_length_m = step_length_m
        self.step_angle_rad = step_angle_rad
        self.outlier_m = outlier_m
        self.repeats = check_positive_int(repeats, "estimator.repeats")

    def start(self, prior: Chain, prior_var: np.ndarray, noise: NoiseModel, sensor=None,
              rank_configurations=None) -> Hersch:
        self.check_sensor(sensor, prior)
        self.noise_ = noise
        self.axes_, self.links_ = links_from_chain(prior)
        self._layout = prior.layout
        self.n_skipped_ = 0
        return self

    def update(self, theta: np.ndarray, y: np.ndarray) -> Hersch:
        if not self._finite_observation(y):
            return self
        for _ in range(self.repeats):
            y_pred, H = forward_and_jacobian(chain_from_links(self.axes_, self.links_), theta)
            e = y - y_pred
            if np.linalg.norm(e) > self.outlier_m:
                self.n_skipped_ += 1
                return self
            layout = self._layout
            blocks = np.stack([H[:, b.slice] for b in layout.of_kind("twist")], axis=1)  # (3, n, 6)
            grad_w = np.einsum("rkc,r->kc", blocks[:, :, :3], e)  # (n, 3)
            grad_v = np.einsum("rkc,r->kc", blocks[:, :, 3:], e)
            grad_marker = H[:, layout.block("marker").slice].T @ e
            # ∂ŷ/∂l_j = Σ_(k≥j) ∂ŷ/∂v_k + ∂ŷ/∂marker: a reversed cumulative sum
            grad_l = np.vstack([np.cumsum(grad_v[::-1], axis=0)[::-1], np.zeros((1, 3))]) + grad_marker
            norm_l, norm_a = np.linalg.norm(grad_l), np.linalg.norm(grad_w)
            if norm_l > 0:
                self.links_ = self.links_ + self.step_length_m * grad_l / norm_l
            if norm_a > 0:
                axes = self.axes_ + self.step_angle_rad * grad_w / norm_a
                self.axes_ = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        self._check_estimate(np.r_[self.axes_.ravel(), self.links_.ravel()])
        return self

    @property
    def chain(self) -> Chain:
        return chain_from_links(self.axes_, self.links_)
