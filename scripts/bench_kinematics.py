"""Benchmark: forward kinematics + parameter Jacobian of arm12, against a plain reference.

Prints time per configuration for the compiled batch path (10,000 configurations
in one call), for single calls (what an optimiser does), and for a plain
per-joint Python/numpy loop written from docs/model.md in this file, with the ratio.
Target (issue 2): batched <= 5 µs per configuration.
"""

from __future__ import annotations

import time

import bodyschema  # noqa: F401  first, before numpy: the numeric kernels every run pins (bodyschema.numerics)

# isort: split
import numpy as np

from bodyschema.body import kinematics, robots


def plain_forward_and_jacobian(chain: kinematics.Chain, theta: np.ndarray):
    """Reference: docs/model.md term by term, one joint at a time, numpy 3x3 products."""
    n = chain.n_joints
    unit = chain.axes / np.linalg.norm(chain.axes, axis=1, keepdims=True)
    rots = [kinematics.rotation_matrix(unit[i], theta[i]) for i in range(n)]
    inner = [None] * (n + 1)
    inner[n] = chain.marker
    for i in range(n - 1, -1, -1):
        inner[i] = rots[i] @ (inner[i + 1] - chain.points[i]) + chain.points[i]
    jac = np.zeros((3, 6 * n + 3))
    cum = np.eye(3)
    for i in range(n):
        w, u, s, c1 = unit[i], inner[i + 1] - chain.points[i], np.sin(theta[i]), 1 - np.cos(theta[i])
        ux = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        local = -s * ux + c1 * (np.outer(w, u) + (w @ u) * np.eye(3))
        proj = (np.eye(3) - np.outer(w, w)) / np.linalg.norm(chain.axes[i])
        jac[:, 6 * i : 6 * i + 3] = cum @ local @ proj
        jac[:, 6 * i + 3 : 6 * i + 6] = cum @ (np.eye(3) - rots[i])
        cum = cum @ rots[i]
    jac[:, 6 * n :] = cum
    return inner[0], jac


def best_of(fn, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    robot = robots.load("arm12")
    chain = robot.chain
    rng = np.random.default_rng(0)
    batch = robot.sample(rng, 10_000)
    kinematics.forward_and_jacobian(chain, batch[:2])  # compile / load the cache outside the timing

    y_ref, j_ref = plain_forward_and_jacobian(chain, batch[0])
    y, j = kinematics.forward_and_jacobian(chain, batch[0])
    assert np.allclose(y, y_ref, atol=1e-12) and np.allclose(j, j_ref, atol=1e-12), "reference disagrees"

    n_single = 2000
    t_batch = best_of(lambda: kinematics.forward_and_jacobian(chain, batch)) / len(batch)
    t_single = best_of(lambda: [kinematics.forward_and_jacobian(chain, batch[k]) for k in range(n_single)]) / n_single
    t_plain = best_of(lambda: [plain_forward_and_jacobian(chain, batch[k]) for k in range(500)], 3) / 500
    t_fwd = best_of(lambda: kinematics.forward(chain, batch)) / len(batch)

    print("arm12 (12 joints, 75 parameters): forward + parameter Jacobian per configuration")
    print(f"  {'path':38s} {'time/config':>12s} {'vs plain':>9s}")
    print(f"  {'plain per-joint numpy loop (reference)':38s} {t_plain * 1e6:10.2f} µs {1.0:8.1f}x")
    print(f"  {'single call (optimiser path)':38s} {t_single * 1e6:10.2f} µs {t_plain / t_single:8.1f}x")
    print(f"  {'batch of 10,000':38s} {t_batch * 1e6:10.2f} µs {t_plain / t_batch:8.1f}x")
    print(f"  {'batch of 10,000, forward only':38s} {t_fwd * 1e6:10.2f} µs {t_plain / t_fwd:8.1f}x")
    verdict = "meets" if t_batch <= 5e-6 else "MISSES"
    print(f"  target: batched <= 5 µs per configuration -> {verdict} ({t_batch * 1e6:.2f} µs)")


if __name__ == "__main__":
    main()
