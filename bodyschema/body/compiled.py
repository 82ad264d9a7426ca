"""Compiled kinematics kernels of a kinematic tree, one configuration at a time (numba).

:class:`~bodyschema.body.tree.Body` computes in numpy, vectorised over configurations — clear, and the
reference the tests hold these kernels to. A selector evaluates one configuration at a time thousands
of times per step, where numpy's per-call overhead dominates: these kernels compute every joint's
frame (parents first), a point fixed to a link with its Jacobian in the layout's parameters, and a
frame's orientation Jacobian, by the same formulas as the chain kernel
(:func:`bodyschema.body.kinematics._fk_jac_one`). :mod:`bodyschema.sensors.tree` builds a sensor's
measurement on them.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bodyschema.body.kinematics import _unit_rotation

__all__: list[str] = []


@numba.njit(cache=True)
def _frames(axes, points, parents, theta, unit, norms, rots, cum, shift):
    """Each joint's unit axis, rotation and the map after it, p -> cum[j] p + shift[j] (parents first)."""
    n = axes.shape[0]
    for j in range(n):
        _unit_rotation(axes[j], theta[j], unit[j], norms, j, rots[j])
        par = parents[j]
        for r in range(3):
            # v − R v, then the parent's map
            d = points[j, r] - (rots[j, r, 0] * points[j, 0] + rots[j, r, 1] * points[j, 1] + rots[j, r, 2] * points[j, 2])
            for c in range(3):
                acc = 0.0
                for k in range(3):
                    acc += (cum[par, r, k] if par >= 0 else (1.0 if r == k else 0.0)) * rots[j, k, c]
                cum[j, r, c] = acc
            shift[j, r] = d
        if par >= 0:
            tmp0 = cum[par, 0, 0] * shift[j, 0] + cum[par, 0, 1] * shift[j, 1] + cum[par, 0, 2] * shift[j, 2]
            tmp1 = cum[par, 1, 0] * shift[j, 0] + cum[par, 1, 1] * shift[j, 1] + cum[par, 1, 2] * shift[j, 2]
            tmp2 = cum[par, 2, 0] * shift[j, 0] + cum[par, 2, 1] * shift[j, 1] + cum[par, 2, 2] * shift[j, 2]
            shift[j, 0] = tmp0 + shift[par, 0]
            shift[j, 1] = tmp1 + shift[par, 1]
            shift[j, 2] = tmp2 + shift[par, 2]


@numba.njit(cache=True)
def _map(j, cum, shift, p, out):
    """out = the map after joint j applied to p (j −1: p itself)."""
    for r in range(3):
        if j < 0:
            out[r] = p[r]
        else:
            out[r] = cum[j, r, 0] * p[0] + cum[j, r, 1] * p[1] + cum[j, r, 2] * p[2] + shift[j, r]


@numba.njit(cache=True)
def _point_jacobian(j, y, col, parents, points, unit, norms, rots, theta, cum, shift, cols, J):
    """Columns of J (3, p) of the point y (3,) fixed to joint j's link (its block at ``col``, −1: none):
    every joint on the path, walking up from j (the same formulas as the chain kernel)."""
    local = np.empty((3, 3))
    blk = np.empty((3, 3))
    x = np.empty(3)
    u = np.empty(3)
    if col >= 0:
        for r in range(3):
            for c in range(3):
                J[r, col + c] = cum[j, r, c] if j >= 0 else (1.0 if r == c else 0.0)
    i = j
    while i >= 0:
        par = parents[i]
        # x: y in the frame before joint i acts on it (the inverse of the parent's map), then u = R_iᵀ (x − v_i)
        for r in range(3):
            if par >= 0:
                x[r] = (cum[par, 0, r] * (y[0] - shift[par, 0]) + cum[par, 1, r] * (y[1] - shift[par, 1])
                        + cum[par, 2, r] * (y[2] - shift[par, 2]))  # fmt: skip
            else:
                x[r] = y[r]
        d0, d1, d2 = x[0] - points[i, 0], x[1] - points[i, 1], x[2] - points[i, 2]
        for r in range(3):
            u[r] = rots[i, 0, r] * d0 + rots[i, 1, r] * d1 + rots[i, 2, r] * d2
        s = math.sin(theta[i])
        c1 = 1.0 - math.cos(theta[i])
        w = unit[i]
        wu = w[0] * u[0] + w[1] * u[1] + w[2] * u[2]
        local[0, 0] = c1 * (w[0] * u[0] + wu)
        local[0, 1] = s * u[2] + c1 * w[0] * u[1]
        local[0, 2] = -s * u[1] + c1 * w[0] * u[2]
        local[1, 0] = -s * u[2] + c1 * w[1] * u[0]
        local[1, 1] = c1 * (w[1] * u[1] + wu)
        local[1, 2] = s * u[0] + c1 * w[1] * u[2]
        local[2, 0] = s * u[1] + c1 * w[2] * u[0]
        local[2, 1] = -s * u[0] + c1 * w[2] * u[1]
        local[2, 2] = c1 * (w[2] * u[2] + wu)
        inv = 1.0 / norms[i]
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for k in range(3):
                    acc += local[r, k] * (((1.0 if k == c else 0.0) - w[k] * w[c]) * inv)
                blk[r, c] = acc
        ci = cols[i]
        for r in range(3):
            for c in range(3):
                if par >= 0:
                    J[r, ci + c] = cum[par, r, 0] * blk[0, c] + cum[par, r, 1] * blk[1, c] + cum[par, r, 2] * blk[2, c]
                    J[r, ci + 3 + c] = cum[par, r, c] - cum[i, r, c]
                else:
                    J[r, ci + c] = blk[r, c]
                    J[r, ci + 3 + c] = (1.0 if r == c else 0.0) - cum[i, r, c]
        i = par


@numba.njit(cache=True)
def _rotation_jacobian(j, parents, unit, norms, theta, cum, cols, rot_col, jl_mount, Jw):
    """Columns of Jw (3, p): the spatial rotation vector of a frame on joint j's link (its mount rotation
    at ``rot_col`` with left Jacobian ``jl_mount``, −1: fixed) in every parameter."""
    if rot_col >= 0:
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for k in range(3):
                    acc += (cum[j, r, k] if j >= 0 else (1.0 if r == k else 0.0)) * jl_mount[k, c]
                Jw[r, rot_col + c] = acc
    M = np.empty((3, 3))
    i = j
    while i >= 0:
        par = parents[i]
        w = unit[i]
        t = theta[i]
        a, b = 1.0 - math.cos(t), t - math.sin(t)
        # θ J_l(ŵθ) = θ I + (1 − cos θ)[ŵ]× + (θ − sin θ)[ŵ]×², then the projection (I − ŵŵᵀ)/‖w‖
        K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
        KK = K @ K
        for r in range(3):
            for c in range(3):
                M[r, c] = (t if r == c else 0.0) + a * K[r, c] + b * KK[r, c]
        inv = 1.0 / norms[i]
        ci = cols[i]
        for r in range(3):
            for c in range(3):
                acc = 0.0
                for k in range(3):
                    row = cum[par, r, 0] * M[0, k] + cum[par, r, 1] * M[1, k] + cum[par, r, 2] * M[2, k] \
                        if par >= 0 else M[r, k]
                    acc += row * (((1.0 if k == c else 0.0) - w[k] * w[c]) * inv)
                Jw[r, ci + c] = acc
        i = par
