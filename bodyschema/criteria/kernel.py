"""The compiled gain kernels behind :class:`~bodyschema.criteria.Prepared` (docs/selection.md).

One configuration's gain from its reduced Jacobian ``jr = H U``: a chain's one marker seen as a 3-D
point (closed-form 3 × 3) or through pinhole cameras, and a tree's markers — any sensor, any number —
from the Jacobian the sensor's compiled measurement gives (:mod:`bodyschema.sensors.tree`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from bodyschema.body.kinematics import _fk_jac_one
from bodyschema.sensors.camera import PACK_MARGIN, PACK_WIDTH, _project_one
from bodyschema.sensors.tree import _measure

TRACE, LOGDET = 0, 1
_FASTMATH = {"contract", "reassoc", "nsz", "arcp"}  # not nnan/ninf: non-finite gains must stay visible


@numba.njit(cache=True, fastmath=_FASTMATH, inline="always")
def _products(jr, Q, R, kind, hq, S, T):
    """S = jr Qᵣ jrᵀ + R and (trace criteria) T = jr Q_G jrᵀ for a reduced 3-row Jacobian jr (3, r);
    hq (3, k) is scratch for jr Q."""
    p = Q.shape[0]
    k = Q.shape[1]
    for c in range(k):
        hq[0, c] = 0.0
        hq[1, c] = 0.0
        hq[2, c] = 0.0
    for j in range(p):
        h0, h1, h2 = jr[0, j], jr[1, j], jr[2, j]
        for c in range(k):  # one pass over row j of Q feeds all three rows of H Q
            q = Q[j, c]
            hq[0, c] += h0 * q
            hq[1, c] += h1 * q
            hq[2, c] += h2 * q
    for r in range(3):
        for s in range(3):
            acc_s = R[r, s]
            acc_t = 0.0
            for j in range(p):
                acc_s += hq[r, j] * jr[s, j]
            if kind == 0:
                for j in range(p):
                    acc_t += hq[r, p + j] * jr[s, j]
            S[r, s] = acc_s
            T[r, s] = acc_t


@numba.njit(cache=True, fastmath=_FASTMATH)
def _gain_one(axes, points, marker, theta, cols, marker_col, plan, basis, Q, R, logdet_R, kind, cam, y, jac, jr, hq):
    """Gain of one configuration.

    cols, marker_col : the layout's twist and marker offsets; plan : its reduction plan
    (:meth:`~bodyschema.body.layout.Layout.reduction_plan`); basis : (n, 3, 2) orthonormal basis of
    each axis's normal plane. The Jacobian is reduced to the r observable coordinates ``jr = H U``
    (exact: H has no component along ŵ_i in either the axis or the point block).
    Q : (r, k) reduced [Uᵀ P U | Uᵀ P G P U] (k = 2 r) or Uᵀ P U (k = r).
    cam packs [enabled, position(3), direction(3), cos half-angle, near, far].
    """
    _fk_jac_one(axes, points, marker, theta, cols, marker_col, y, jac, True)
    if not _cone_sees(cam, y):
        return 0.0
    _reduce(jac, plan, basis, jr)
    S = np.empty((3, 3))
    T = np.empty((3, 3))
    _products(jr, Q, R, kind, hq, S, T)
    det = (
        S[0, 0] * (S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1])
        - S[0, 1] * (S[1, 0] * S[2, 2] - S[1, 2] * S[2, 0])
        + S[0, 2] * (S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0])
    )
    if not det > 0.0:
        return np.nan
    if kind == 1:
        return np.log(det) - logdet_R
    # tr(S^-1 T) with S^-1 = adj(S) / det
    adj = np.empty((3, 3))
    adj[0, 0] = S[1, 1] * S[2, 2] - S[1, 2] * S[2, 1]
    adj[0, 1] = S[0, 2] * S[2, 1] - S[0, 1] * S[2, 2]
    adj[0, 2] = S[0, 1] * S[1, 2] - S[0, 2] * S[1, 1]
    adj[1, 0] = S[1, 2] * S[2, 0] - S[1, 0] * S[2, 2]
    adj[1, 1] = S[0, 0] * S[2, 2] - S[0, 2] * S[2, 0]
    adj[1, 2] = S[0, 2] * S[1, 0] - S[0, 0] * S[1, 2]
    adj[2, 0] = S[1, 0] * S[2, 1] - S[1, 1] * S[2, 0]
    adj[2, 1] = S[0, 1] * S[2, 0] - S[0, 0] * S[2, 1]
    adj[2, 2] = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
    acc = 0.0
    for r in range(3):
        for s in range(3):
            acc += adj[r, s] * T[s, r]
    return acc / det


@numba.njit(cache=True)
def _cone_sees(cam, y):
    """Whether the field-of-view cone ``cam`` (10,) sees the marker at ``y`` (3,) (cam[0] == 0: no cone)."""
    if cam[0] == 0.0:
        return True
    r0, r1, r2 = y[0] - cam[1], y[1] - cam[2], y[2] - cam[3]
    dist = np.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
    along = r0 * cam[4] + r1 * cam[5] + r2 * cam[6]
    return not (along < cam[7] * dist or dist < cam[8] or dist > cam[9])


@numba.njit(cache=True)
def _reduce(jac, plan, basis, jr):
    """jr = jac U (d, r) by the layout's reduction ``plan`` (k, 3): each twist's axis and point columns
    onto its normal plane, every other free column copied."""
    d = jac.shape[0]
    for k in range(plan.shape[0]):
        src, dst, i = plan[k, 0], plan[k, 1], plan[k, 2]
        if i < 0:
            for r in range(d):
                jr[r, dst] = jac[r, src]
            continue
        for r in range(d):
            for c in range(2):
                jr[r, dst + c] = (jac[r, src] * basis[i, 0, c] + jac[r, src + 1] * basis[i, 1, c]
                                  + jac[r, src + 2] * basis[i, 2, c])  # fmt: skip


@numba.njit(cache=True)
def _gain_pixels(axes, points, marker, theta, cols, marker_col, plan, basis, Q, R, logdet_R, kind, cam, cams, y, jac,
                 jr, hq, z, A, S, T, M3, T3, zero3):  # fmt: skip
    """Gain of one configuration seen by pinhole cameras ``cams`` (k, 26): d = 2 k pixel rows.

    H = A J (the projection's Jacobian A (d, 3) times the kinematic one); 0 if a camera cannot see
    the marker (behind it, or outside the image margin) or the cone ``cam`` rules it out.
    """
    _fk_jac_one(axes, points, marker, theta, cols, marker_col, y, jac, True)
    if not _cone_sees(cam, y):
        return 0.0
    d = 2 * cams.shape[0]
    for k in range(cams.shape[0]):
        if not _project_one(cams[k], y, z[2 * k : 2 * k + 2], A[2 * k : 2 * k + 2]):
            return 0.0
    # H = A J: the 3 × 3 products of the point's reduced Jacobian carry over, S = A M Aᵀ + R, T = A T₃ Aᵀ
    _reduce(jac, plan, basis, jr)
    _products(jr, Q, zero3, kind, hq, M3, T3)
    for r in range(d):
        for s in range(d):
            acc_s = R[r, s]
            acc_t = 0.0
            for a in range(3):
                for b in range(3):
                    acc_s += A[r, a] * M3[a, b] * A[s, b]
                    acc_t += A[r, a] * T3[a, b] * A[s, b]
            S[r, s] = acc_s
            T[r, s] = acc_t
    gain = _gain_from(S, T, logdet_R, kind)
    # Weighted by the chance that the marker lands in every image: per image axis the smallest over the
    # cameras of Φ((hi − z)/σ) − Φ((lo − z)/σ), σ² = (H P Hᵀ)ᵢᵢ, so that a configuration the estimate sees
    # only at the image border, where the truth may not be, is worth less (without it an active search
    # keeps proposing a corner the true marker falls outside of, and learns nothing).
    chance = 1.0
    for axis in range(2):
        worst = 1.0
        for k in range(cams.shape[0]):
            r = 2 * k + axis
            sd = np.sqrt(max(S[r, r] - R[r, r], 1e-300)) * math.sqrt(2.0)
            lo, hi = cams[k, PACK_MARGIN], cams[k, PACK_WIDTH + axis] - cams[k, PACK_MARGIN]
            worst = min(worst, 0.5 * (math.erf((hi - z[r]) / sd) - math.erf((lo - z[r]) / sd)))
        chance *= worst
    return gain * chance


@numba.njit(cache=True)
def _gain_from(S, T, logdet_R, kind):
    """tr(S⁻¹ T) (trace criteria) or log det S − log det R for any d × d S, by Cholesky; NaN if S is
    not positive definite."""
    d = S.shape[0]
    # S = L Lᵀ
    L = np.zeros((d, d))
    logdet = 0.0
    for r in range(d):
        for s in range(r + 1):
            acc = S[r, s]
            for j in range(s):
                acc -= L[r, j] * L[s, j]
            if r == s:
                if not acc > 0.0:
                    return np.nan
                L[r, r] = np.sqrt(acc)
                logdet += 2.0 * np.log(L[r, r])
            else:
                L[r, s] = acc / L[s, s]
    if kind == 1:
        return logdet - logdet_R
    # tr(S⁻¹ T) = tr(L⁻ᵀ L⁻¹ T): solve L W = T, then L⁻ᵀ W column by column, summing the diagonal
    W = np.empty((d, d))
    for c in range(d):
        for r in range(d):
            acc = T[r, c]
            for j in range(r):
                acc -= L[r, j] * W[j, c]
            W[r, c] = acc / L[r, r]
    total = 0.0
    X = np.empty(d)
    for c in range(d):
        for r in range(d - 1, -1, -1):
            acc = W[r, c]
            for j in range(r + 1, d):
                acc -= L[j, r] * X[j]
            X[r] = acc / L[r, r]
        total += X[c]
    return total


@numba.njit(cache=True)
def _gain_pixels_batch(axes, points, marker, thetas, cols, marker_col, plan, basis, Q, R, logdet_R, kind, cam, cams,
                       p, out):  # fmt: skip
    d = 2 * cams.shape[0]
    y = np.empty(3)
    jac = np.empty((3, p))
    jr = np.empty((3, Q.shape[0]))
    hq = np.empty((3, Q.shape[1]))
    z, A, S, T = np.empty(d), np.empty((d, 3)), np.empty((d, d)), np.empty((d, d))
    M3, T3, zero3 = np.empty((3, 3)), np.empty((3, 3)), np.zeros((3, 3))
    for m in range(thetas.shape[0]):
        out[m] = _gain_pixels(axes, points, marker, thetas[m], cols, marker_col, plan, basis, Q, R, logdet_R, kind, cam,
                              cams, y, jac, jr, hq, z, A, S, T, M3, T3, zero3)  # fmt: skip


# not cached: loaded from numba's cache, this caller of the fastmath _gain_one rounds differently from the
# same code compiled in the process (gains() then differed from gain() in the last bits, and a pool run's
# bytes depended on whether the cache was warm); compiled once per process instead (0.8 s here, as long as
# 15 pool selections of 10,000 candidates)
@numba.njit(cache=False)
def _gain_batch(axes, points, marker, thetas, cols, marker_col, plan, basis, Q, R, logdet_R, kind, cam, p, out):
    y = np.empty(3)
    jac = np.empty((3, p))
    jr = np.empty((3, Q.shape[0]))
    hq = np.empty((3, Q.shape[1]))
    for m in range(thetas.shape[0]):
        out[m] = _gain_one(axes, points, marker, thetas[m], cols, marker_col, plan, basis, Q, R, logdet_R, kind, cam,
                           y, jac, jr, hq)  # fmt: skip



@numba.njit(cache=True)
def _confidently_seen(z, H, U, Q, cams, view_sd, seen):
    """Unset ``seen[k]`` for a marker whose pixel u (v) in some camera lies within ``view_sd`` predicted
    standard deviations (sqrt(h P hᵀ), P = Q's first r columns) of the image band [margin, width − margin]
    ([margin, height − margin]): a chosen configuration should give a detection, not a near miss."""
    n_cams = cams.shape[0]
    r = U.shape[1]
    for k in range(seen.shape[0]):
        if not seen[k]:
            continue
        for c in range(n_cams):
            for a in range(2):
                row = 2 * n_cams * k + 2 * c + a
                h = H[row] @ U
                var = 0.0
                for i in range(r):
                    hq = 0.0
                    for j in range(r):
                        hq += Q[i, j] * h[j]
                    var += h[i] * hq
                sd = math.sqrt(max(var, 0.0))
                edge = cams[c][PACK_WIDTH + a] - cams[c][PACK_MARGIN]
                if z[row] - view_sd * sd < cams[c][PACK_MARGIN] or z[row] + view_sd * sd > edge:
                    seen[k] = False


@numba.njit(cache=True)
def _tree_gain(q, coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans, c_col,
               c_jl, cams, bend, marker_dim, U, plan, basis, Q, R, kind, view_sd):  # fmt: skip
    """The criterion's gain at one configuration (see :class:`~bodyschema.criteria.Prepared`): the rows of the
    markers seen, H U, S = jr Qᵣ jrᵀ + R and T = jr Q_G jrᵀ on them; 0 when no marker is seen. Under
    cameras a marker counts as seen only if its predicted pixels lie inside the image (by the margin) by
    ``view_sd`` of their predicted standard deviations too (:func:`_confidently_seen`).

    A bending body forms H U by the layout's reduction ``plan`` and ``basis`` (:func:`_reduce`, U's 1-3
    nonzeros per column); a rigid one by the dense product, which its committed results were made with
    (the two agree to rounding, not to the bit)."""
    d = m_joint.shape[0] * marker_dim
    z = np.empty(d)
    H = np.zeros((d, U.shape[0]))
    seen = np.empty(m_joint.shape[0], dtype=np.bool_)
    _measure(q, coupling, offset, axes, points, parents, cols, m_joint, m_pos, m_col, c_joint, c_rot, c_trans, c_col,
             c_jl, cams, bend, True, z, H, seen)  # fmt: skip
    if cams.shape[0] > 0 and view_sd > 0.0:
        _confidently_seen(z, H, U, Q, cams, view_sd, seen)
    n_seen = 0
    for k in range(seen.shape[0]):
        n_seen += seen[k]
    if n_seen == 0:
        return 0.0
    rows = np.empty(n_seen * marker_dim, dtype=np.int64)
    i = 0
    for k in range(seen.shape[0]):
        if seen[k]:
            for a in range(marker_dim):
                rows[i] = k * marker_dim + a
                i += 1
    if bend[11]:
        jr = np.empty((rows.shape[0], U.shape[1]))
        _reduce(np.ascontiguousarray(H[rows]), plan, basis, jr)
    else:
        jr = np.ascontiguousarray(H[rows]) @ U
    jrT = np.ascontiguousarray(jr.T)
    r = U.shape[1]
    hq = jr @ Q
    S = np.ascontiguousarray(hq[:, :r]) @ jrT
    for a in range(rows.shape[0]):
        for b in range(rows.shape[0]):
            S[a, b] += R[rows[a], rows[b]]
    T = np.ascontiguousarray(hq[:, r:]) @ jrT if kind == 0 else S
    Rs = np.empty((rows.shape[0], rows.shape[0]))
    for a in range(rows.shape[0]):
        for b in range(rows.shape[0]):
            Rs[a, b] = R[rows[a], rows[b]]
    logdet_R = 0.0
    if kind == 1:
        logdet_R = np.linalg.slogdet(Rs)[1]
    return _gain_from(S, T, logdet_R, kind)
