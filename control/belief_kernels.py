"""Compiled (numba) kernels of the belief model's per-tick pitch model, next to their readable references.

The references are :meth:`kangaroo_pin.control.belief.BeliefModel.stance_contact_model` (the rolling velocity by
``np.linalg.lstsq``) and :func:`kangaroo_pin.control.pitch_model.pitch_model` (the whole constrained operator K =
M^-1 - M^-1 J^T (J M^-1 J^T + eps I)^-1 J M^-1 as numpy products). The QP reads two rows of K and two entries of
the acceleration; these kernels compute only those, in one call each instead of a dozen small numpy calls (each
~1 us of call overhead for a few dozen flops on the 8-dof model; docs/speed.md).

The arithmetic differs from the references' (normal equations instead of an SVD for the two rolling unknowns, a
4 x 4 elimination instead of LAPACK's, rows instead of whole products), so the results agree to rounding, not bit
for bit: ``tests/test_belief_kernels.py`` bounds the difference on states from closed-loop runs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from kangaroo_pin import compile_notice

compile_notice.install()


@njit(cache=True)
def rolling_velocity(J: np.ndarray, v: np.ndarray, i_s0: int, i_s1: int) -> bool:
    """Replace, in place, ``v[0]`` (forward velocity [m/s]) and both spring rates ``v[i_s0]``, ``v[i_s1]`` (alike
    [rad/s]) by the least-squares solution of the contact rows ``J v = 0`` (J: (k, nv) [1, m]) over them.

    Solved by the 2 x 2 normal equations. Returns False (``v`` unchanged) when those are near singular
    (the rows do not determine the two unknowns): the caller then uses the reference (``np.linalg.lstsq``).
    """
    k, n = J.shape
    a11 = a12 = a22 = b1 = b2 = 0.0
    for i in range(k):
        c0 = J[i, 0]
        c1 = J[i, i_s0] + J[i, i_s1]
        rhs = 0.0
        for j in range(n):
            if j != 0 and j != i_s0 and j != i_s1:
                rhs -= J[i, j] * v[j]
        a11 += c0 * c0
        a12 += c0 * c1
        a22 += c1 * c1
        b1 += c0 * rhs
        b2 += c1 * rhs
    det = a11 * a22 - a12 * a12
    if not det > 1e-10 * a11 * a22:
        return False
    v[0] = (a22 * b1 - a12 * b2) / det
    ds = (a11 * b2 - a12 * b1) / det
    v[i_s0] = ds
    v[i_s1] = ds
    return True


@njit(cache=True)
def _solve_in_place(G: np.ndarray, B: np.ndarray) -> None:
    """B <- G^-1 B for a small square G (destroyed) and B (k, m): Gaussian elimination with partial pivoting."""
    k = G.shape[0]
    m = B.shape[1]
    for c in range(k):
        p = c
        for r in range(c + 1, k):
            if abs(G[r, c]) > abs(G[p, c]):
                p = r
        if p != c:
            for j in range(k):
                G[c, j], G[p, j] = G[p, j], G[c, j]
            for j in range(m):
                B[c, j], B[p, j] = B[p, j], B[c, j]
        piv = G[c, c]
        for r in range(c + 1, k):
            f = G[r, c] / piv
            if f != 0.0:
                for j in range(c, k):
                    G[r, j] -= f * G[c, j]
                for j in range(m):
                    B[r, j] -= f * B[c, j]
    for c in range(k - 1, -1, -1):
        for j in range(m):
            acc = B[c, j]
            for r in range(c + 1, k):
                acc -= G[c, r] * B[r, j]
            B[c, j] = acc / G[c, c]


@njit(cache=True)
def pitch_model_rows(
    Minv_upper: np.ndarray,
    b: np.ndarray,
    tau: np.ndarray,
    J: np.ndarray,
    drift: np.ndarray,
    ip: int,
    it: int,
    ih0: int,
    ih1: int,
    eps: float,
) -> tuple[float, float, float, float, float, float]:
    """(g0, g_t, g_h, a0, k_tt, k_th) of :class:`kangaroo_pin.control.pitch_model.PitchModel` [rad/s^2, per N m].

    Args:
        Minv_upper: (nv, nv) M^-1 with its upper triangle filled (Pinocchio's ``computeMinverse``; the lower one
            is not read). b: (nv,) nonlinear effects [N m]; tau: (nv,) nominal torques [N m].
        J: (k, nv) contact rows, k = 0 in flight; drift: (k,) their J-dot v [m/s^2].
        ip, it, ih0, ih1: velocity indices of the pitch, the tail and the hips; eps: the constraint's
            regularisation (J M^-1 J^T + eps I).
    With K the (constrained) operator and a = K (tau - b) - M^-1 J^T (J M^-1 J^T + eps I)^-1 drift:
    g0 = a[ip], g_t = K[ip, it], g_h = K[ip, ih0] + K[ip, ih1], a0 = a[it], k_tt = K[it, it],
    k_th = K[it, ih0] + K[it, ih1].
    """
    n = b.shape[0]
    M = np.empty((n, n))
    for i in range(n):
        for j in range(i, n):
            M[i, j] = Minv_upper[i, j]
            M[j, i] = Minv_upper[i, j]
    f = np.empty(n)
    for j in range(n):
        f[j] = tau[j] - b[j]
    Kp = M[ip].copy()
    Kt = M[it].copy()
    k = J.shape[0]
    ap_drift = 0.0
    at_drift = 0.0
    if k > 0:
        MJ = np.zeros((n, k))  # M^-1 J^T
        for i in range(n):
            for c in range(k):
                acc = 0.0
                for j in range(n):
                    acc += M[i, j] * J[c, j]
                MJ[i, c] = acc
        G = np.empty((k, k))
        for r in range(k):
            for c in range(k):
                acc = 0.0
                for j in range(n):
                    acc += J[r, j] * MJ[j, c]
                G[r, c] = acc + (eps if r == c else 0.0)
        U = np.empty((k, 3))  # G^-1 (MJ[ip], MJ[it], drift): G is symmetric, so these give the rows of K
        for r in range(k):
            U[r, 0] = MJ[ip, r]
            U[r, 1] = MJ[it, r]
            U[r, 2] = drift[r]
        _solve_in_place(G, U)
        for j in range(n):
            sp = 0.0
            st = 0.0
            for c in range(k):
                sp += MJ[j, c] * U[c, 0]
                st += MJ[j, c] * U[c, 1]
            Kp[j] -= sp
            Kt[j] -= st
        for c in range(k):
            ap_drift += MJ[ip, c] * U[c, 2]
            at_drift += MJ[it, c] * U[c, 2]
    ap = 0.0
    at = 0.0
    for j in range(n):
        ap += Kp[j] * f[j]
        at += Kt[j] * f[j]
    return ap - ap_drift, Kp[it], Kp[ih0] + Kp[ih1], at - at_drift, Kt[it], Kt[ih0] + Kt[ih1]
