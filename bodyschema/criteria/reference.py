"""Plain, obviously correct gains from the definitions: the test oracle and benchmark reference.

Each candidate runs a full Joseph-form covariance update (p × p) and compares the
traces or log-determinants before and after, with no closed-form shortcut.
"""

from __future__ import annotations

import numpy as np

from bodyschema.camera import Camera
from bodyschema.estimators.rls import rls_update
from bodyschema.kinematics import Chain, forward_and_jacobian


def reference_gain(
    chain: Chain, P: np.ndarray, R: np.ndarray, G: np.ndarray | None, theta: np.ndarray, camera: Camera | None = None
) -> float:
    """tr(G P) − tr(G P⁺) (or log det P − log det P⁺ when G is None) for one configuration."""
    y, H = forward_and_jacobian(chain, theta)
    if camera is not None and not camera.visible(y):
        return 0.0
    x = chain.params()
    _, P_post, *_ = rls_update(x, P, y, y, H, R)  # observation at its most likely value
    if G is None:
        return float(np.linalg.slogdet(P)[1] - np.linalg.slogdet(P_post)[1])
    return float(np.trace(G @ P) - np.trace(G @ P_post))
