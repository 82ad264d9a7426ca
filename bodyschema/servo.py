"""Head servoing: the head turns, within its limits, to centre a marker in its cameras (docs/body.md).

The paper's robot kept its hand in view by servoing its head on what its cameras saw. Here a few
damped Gauss–Newton steps drive the head coordinates so that the marker's pixel in every camera
moves to the image centre; the image Jacobian is measured by finite differences of the pixels
themselves, as a robot would estimate it by moving its head. In simulation the pixels are the true
projection (image feedback, not the model); the learner predicts the same loop on its estimate to
know where its head will be. Pure functions of a pixel function; no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Servo"]


@dataclass(frozen=True, eq=False)
class Servo:
    """Centre a marker's pixels at ``target_px`` by moving the head coordinates ``joints``.

    Parameters
    ----------
    joints : (h,) int — the head's entries of a configuration
    lower, upper : (h,) radians — their limits (every step is clipped to them)
    target_px : (2k,) — the pixel to reach in each of the k cameras, (u1, v1, u2, v2, …)
    iterations : int — Gauss–Newton steps
    fd_step_rad : float — the head motion that measures the image Jacobian
    damping : float — Levenberg–Marquardt damping of each step, relative to the largest of JᵀJ's diagonal
    """

    joints: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    target_px: np.ndarray
    iterations: int = 6
    fd_step_rad: float = 1e-5
    damping: float = 1e-9

    def __post_init__(self) -> None:
        for key in ("joints", "lower", "upper", "target_px"):
            object.__setattr__(self, key, np.asarray(getattr(self, key)))
        if not (self.joints.shape == self.lower.shape == self.upper.shape) or self.joints.size == 0:
            raise ValueError("head servo: joints, lower and upper must name the same (non-empty) head coordinates")
        if self.iterations < 1:
            raise ValueError(f"head.iterations must be >= 1, got {self.iterations}")

    def run(self, tree, q: np.ndarray, marker: int = 0) -> np.ndarray:
        """``q`` (n,) or (m, n) with the head coordinates moved to centre marker ``marker``'s pixels as the
        compiled ``tree`` (:class:`~bodyschema.sensors.tree.CompiledTree`) projects them; the other
        coordinates never move. Each step: the pixels at q and at q + ``fd_step_rad`` on each head
        coordinate (the image Jacobian J), δ = −(JᵀJ + λI)⁻¹ Jᵀ (z − target), clipped to the limits."""
        return tree.servo(self, q, marker)
