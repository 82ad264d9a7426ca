"""Plain, obviously correct gains from the definitions: the test oracle and benchmark reference.

Each candidate runs a full Joseph-form covariance update (p × p) and compares the
traces or log-determinants before and after, with no closed-form shortcut.
"""

from __future__ import annotations

import numpy as np
from scipy.stats import norm

from bodyschema.body.kinematics import Chain, forward
from bodyschema.camera import Camera
from bodyschema.estimators.rls import rls_update
from bodyschema.sensors import POINT, CameraSensor, Sensor


def reference_gain(chain: Chain, P: np.ndarray, R: np.ndarray, G: np.ndarray | None, theta: np.ndarray,
                   camera: Camera | None = None, sensor: Sensor = POINT) -> float:  # fmt: skip
    """tr(G P) − tr(G P⁺) (or log det P − log det P⁺ when G is None) for one configuration; for a camera
    sensor's pixels times the chance the marker is inside every image (per image axis, the smallest over
    the cameras of the normal probability of the predicted pixel within the margins)."""
    if camera is not None and not camera.visible(forward(chain, theta)):
        return 0.0
    if not sensor.sees(chain, theta):
        return 0.0
    z, H = sensor.measure(chain, theta)
    x = chain.params()
    _, P_post, *_ = rls_update(x, P, z, z, H, R)  # observation at its most likely value
    if G is None:
        gain = float(np.linalg.slogdet(P)[1] - np.linalg.slogdet(P_post)[1])
    else:
        gain = float(np.trace(G @ P) - np.trace(G @ P_post))
    if isinstance(sensor, CameraSensor) and not sensor.triangulate:
        sd = np.sqrt(np.diag(H @ P @ H.T))
        inside = []
        for k, cam in enumerate(sensor.cameras):
            for axis, size in enumerate((cam.width_px, cam.height_px)):
                r = 2 * k + axis
                inside.append((axis, norm.cdf((size - cam.margin_px - z[r]) / sd[r]) - norm.cdf((cam.margin_px - z[r]) / sd[r])))
        gain *= np.prod([min(p for a, p in inside if a == axis) for axis in (0, 1)])
    return gain
