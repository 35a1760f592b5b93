"""The pitch QP solved exactly: a compiled (numba) active-set enumeration, next to its readable reference.

The QP of :mod:`kangaroo_pin.control.pitch_qp` has two variables x = (dtau_t, dtau_h) [N m], a strictly convex
cost 1/2 x^T P x + q^T x (P's diagonal carries the positive correction weights, so P is positive definite) and
three two-sided rows l <= A x <= u with A = [[r0, r1], [1, 0], [0, 1]]: one general row (the tail acceleration)
and the two boxes. The feasible set is a polygon, and the minimiser is either the unconstrained one, the
minimiser on one bound's line, or a vertex where two bounds meet; so the exact solution is found by trying those
few candidates (at most 1 + 6 + 12) rather than by ADMM iterations to a tolerance.

* :func:`solve_exact_reference`, the readable reference: every active set of at most two bounds of distinct rows,
  each solved through its KKT system [[P, A_S^T], [A_S, 0]] [x; y] = [-q; b_S] (numpy; two bounds fix x by
  themselves), the first that is primal feasible and has multipliers of the right sign is the solution (strict
  convexity: it is the only one);
* :func:`solve_exact`, the kernel: the same candidates in closed form (2 x 2 algebra in floats), the feasible one
  of least cost, and the multipliers of its active set; one compiled call of scalars instead of OSQP's update
  and solve (docs/speed.md).

Both return the multipliers in OSQP's convention (y_i > 0 at an upper bound, < 0 at a lower one) and the
residuals OSQP reports (primal: the largest bound violation; dual: ||P x + q + A^T y||_inf), so the KKT conditions
of an answer can be checked (at a degenerate vertex, three bounds through one point, the multipliers are not
unique: the kernel's are those of the pair it met first, stationary but not always of the right signs).
``tests/test_qp_kernels.py`` holds the kernel to the reference within 1e-12 on problems recorded from closed-loop
runs and random ones, both to OSQP within OSQP's own tolerance, and the kernel to the KKT conditions.

:func:`build_and_solve` is the whole tick's QP in one call: :func:`~kangaroo_pin.control.pitch_qp.build_problem`'s
arithmetic (its readable reference), :func:`solve_exact` and the answer's active set, equal to
``PitchQp.solve_problem(build_problem(...))`` within 1e-12 (the same test module).

Bounds at or beyond :data:`INFINITY` (OSQP's infinity, which :func:`~kangaroo_pin.control.pitch_qp.build_problem`
clips to) are absent. The problem must be feasible (``build_problem`` guarantees it): when no candidate is, the
kernel reports status :data:`STATUS_INFEASIBLE` and NaN.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from numba import njit

from kangaroo_pin import compile_notice

compile_notice.install()

#: Bounds at or beyond this magnitude are absent (OSQP's infinity).
INFINITY: float = 1e30
#: A candidate is feasible when no bound is violated by more than this times (1 + |bound|).
FEASIBILITY_TOLERANCE: float = 1e-9
STATUS_SOLVED: int = 1
STATUS_INFEASIBLE: int = -3


def _rows(r0: float, r1: float) -> np.ndarray:
    return np.array([[r0, r1], [1.0, 0.0], [0.0, 1.0]])


def solve_exact_reference(
    P_upper: tuple[float, float, float],
    q: tuple[float, float],
    accel_row: tuple[float, float],
    lower: tuple[float, float, float],
    upper: tuple[float, float, float],
) -> tuple[int, np.ndarray, np.ndarray]:
    """The readable exact solve (module docstring): (status, x [N m], y) by KKT systems over the active sets."""
    P = np.array([[P_upper[0], P_upper[1]], [P_upper[1], P_upper[2]]])
    qv = np.array(q, dtype=float)
    A = _rows(*accel_row)
    lo, up = np.array(lower, dtype=float), np.array(upper, dtype=float)
    bounds = [(i, side) for i in range(3) for side in (-1, 1) if abs((lo if side < 0 else up)[i]) < INFINITY]
    tol, tol_up = FEASIBILITY_TOLERANCE * (1.0 + np.abs(lo)), FEASIBILITY_TOLERANCE * (1.0 + np.abs(up))
    for size in (0, 1, 2):
        for active in itertools.combinations(bounds, size):
            if len({i for i, _ in active}) < size:
                continue  # both bounds of one row: only when they coincide, and then one of them is the row
            rows = [i for i, _ in active]
            A_s = A[rows]
            if size == 2 and abs(np.linalg.det(A_s)) < 1e-12:
                continue  # parallel bounds meet nowhere (or everywhere: the single bound covers it)
            b_s = np.array([(lo if side < 0 else up)[i] for i, side in active])
            if size < 2:
                kkt = np.block([[P, A_s.T], [A_s, np.zeros((size, size))]])
                sol = np.linalg.solve(kkt, np.concatenate([-qv, b_s]))
                x, y_s = sol[:2], sol[2:]
            else:  # two bounds fix x; the multipliers balance the cost's gradient there
                x = np.linalg.solve(A_s, b_s)
                y_s = np.linalg.solve(A_s.T, -(P @ x + qv))
            ax = A @ x
            if np.any(ax < lo - tol) or np.any(ax > up + tol_up):
                continue
            # OSQP's sign convention: y >= 0 at an upper bound, <= 0 at a lower one (either at an equality)
            y_tol = 1e-9 * (1.0 + float(np.max(np.abs(qv))) + float(np.max(np.abs(P))) * float(np.max(np.abs(x))))
            signs_ok = all(
                lo[i] == up[i] or (y_s[k] >= -y_tol if side > 0 else y_s[k] <= y_tol)
                for k, (i, side) in enumerate(active)
            )
            if signs_ok:
                y = np.zeros(3)
                y[rows] = y_s  # P x + q + A_S^T y_S = 0, as OSQP's y
                return STATUS_SOLVED, x, y
    return STATUS_INFEASIBLE, np.full(2, np.nan), np.full(3, np.nan)


@njit(cache=True)
def _feasible(x0: float, x1: float, r0: float, r1: float, lo: tuple, up: tuple, tol: tuple, tol_up: tuple) -> bool:
    a = r0 * x0 + r1 * x1
    return (
        lo[0] - tol[0] <= a <= up[0] + tol_up[0]
        and lo[1] - tol[1] <= x0 <= up[1] + tol_up[1]
        and lo[2] - tol[2] <= x1 <= up[2] + tol_up[2]
    )


@njit(cache=True)
def _cost(p00: float, p01: float, p11: float, q0: float, q1: float, x0: float, x1: float) -> float:
    return 0.5 * (x0 * (p00 * x0 + p01 * x1) + x1 * (p01 * x0 + p11 * x1)) + q0 * x0 + q1 * x1


@njit(cache=True)
def _normal(i: int, r0: float, r1: float) -> tuple[float, float]:
    if i == 0:
        return r0, r1
    if i == 1:
        return 1.0, 0.0
    return 0.0, 1.0


@njit(cache=True)
def solve_exact(
    p00: float,
    p01: float,
    p11: float,
    q0: float,
    q1: float,
    r0: float,
    r1: float,
    l0: float,
    l1: float,
    l2: float,
    u0: float,
    u1: float,
    u2: float,
) -> tuple[int, float, float, float, float, float, float, float]:
    """The exact solve in one compiled call (module docstring). Arguments: P's upper triangle, q, A's first row,
    l, u. Returns (status, x0, x1, y0, y1, y2, primal residual, dual residual)."""
    lo = (float(l0), float(l1), float(l2))
    up = (float(u0), float(u1), float(u2))
    tol = (
        FEASIBILITY_TOLERANCE * (1.0 + abs(l0)),
        FEASIBILITY_TOLERANCE * (1.0 + abs(l1)),
        FEASIBILITY_TOLERANCE * (1.0 + abs(l2)),
    )
    tol_up = (
        FEASIBILITY_TOLERANCE * (1.0 + abs(u0)),
        FEASIBILITY_TOLERANCE * (1.0 + abs(u1)),
        FEASIBILITY_TOLERANCE * (1.0 + abs(u2)),
    )
    det = p00 * p11 - p01 * p01
    # P^-1 = [[m00, m01], [m01, m11]]
    m00, m01, m11 = p11 / det, -p01 / det, p00 / det
    xu0, xu1 = -(m00 * q0 + m01 * q1), -(m01 * q0 + m11 * q1)  # the unconstrained minimiser
    best = math.inf
    bx0 = bx1 = math.nan
    # the active set of the best candidate: up to two (row, bound value); row -1 = none
    ba, bb = -1, -1
    if _feasible(xu0, xu1, r0, r1, lo, up, tol, tol_up):
        best, bx0, bx1 = _cost(p00, p01, p11, q0, q1, xu0, xu1), xu0, xu1
    for i in range(3):
        ai0, ai1 = _normal(i, r0, r1)
        for side in range(2):
            bi = lo[i] if side == 0 else up[i]
            if abs(bi) >= INFINITY or (side == 1 and up[i] == lo[i]):
                continue
            # the minimiser on the line ai . x = bi: x = xu + P^-1 ai (bi - ai . xu) / (ai . P^-1 ai)
            w0, w1 = m00 * ai0 + m01 * ai1, m01 * ai0 + m11 * ai1
            s = (bi - (ai0 * xu0 + ai1 * xu1)) / (ai0 * w0 + ai1 * w1)
            x0, x1 = xu0 + s * w0, xu1 + s * w1
            if _feasible(x0, x1, r0, r1, lo, up, tol, tol_up):
                f = _cost(p00, p01, p11, q0, q1, x0, x1)
                if f < best:
                    best, bx0, bx1, ba, bb = f, x0, x1, i, -1
            for j in range(i + 1, 3):
                aj0, aj1 = _normal(j, r0, r1)
                d = ai0 * aj1 - ai1 * aj0
                if abs(d) < 1e-12:
                    continue
                for side_j in range(2):
                    bj = lo[j] if side_j == 0 else up[j]
                    if abs(bj) >= INFINITY or (side_j == 1 and up[j] == lo[j]):
                        continue
                    x0 = (bi * aj1 - ai1 * bj) / d
                    x1 = (ai0 * bj - bi * aj0) / d
                    if _feasible(x0, x1, r0, r1, lo, up, tol, tol_up):
                        f = _cost(p00, p01, p11, q0, q1, x0, x1)
                        if f < best:
                            best, bx0, bx1, ba, bb = f, x0, x1, i, j
    if not best < math.inf:
        return STATUS_INFEASIBLE, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan, math.nan
    # the multipliers of the active set (OSQP's convention): P x + q + A_S^T y_S = 0
    g0, g1 = p00 * bx0 + p01 * bx1 + q0, p01 * bx0 + p11 * bx1 + q1
    ya = yb = 0.0
    if ba >= 0 and bb < 0:
        a0_, a1_ = _normal(ba, r0, r1)
        ya = -(a0_ * g0 + a1_ * g1) / (a0_ * a0_ + a1_ * a1_)
    elif ba >= 0:
        a0_, a1_ = _normal(ba, r0, r1)
        c0_, c1_ = _normal(bb, r0, r1)
        d = a0_ * c1_ - c0_ * a1_  # solve [[a0_, c0_], [a1_, c1_]] (ya, yb) = -(g0, g1)
        ya = (-g0 * c1_ + c0_ * g1) / d
        yb = (-a0_ * g1 + a1_ * g0) / d
    y0 = ya if ba == 0 else 0.0
    y1 = ya if ba == 1 else (yb if bb == 1 else 0.0)
    y2 = ya if ba == 2 else (yb if bb == 2 else 0.0)
    ax = r0 * bx0 + r1 * bx1
    prim = max(0.0, l0 - ax, ax - u0, l1 - bx0, bx0 - u1, l2 - bx1, bx1 - u2)
    dual = max(abs(g0 + r0 * y0 + y1), abs(g1 + r1 * y0 + y2))
    return STATUS_SOLVED, bx0, bx1, y0, y1, y2, prim, dual


#: :func:`build_and_solve`'s outcomes.
BUILT_SOLVED: int = 1
BUILT_BRAKING: int = 2
BUILT_INVALID: int = -1
BUILT_INFEASIBLE: int = -3
#: :func:`build_and_solve`'s active-set bits: the acceleration row, the tail torque, the hip torque.
ACTIVE_ACCEL, ACTIVE_TAIL, ACTIVE_HIP = 1, 2, 4


@njit(cache=True)
def _near(a: float, b: float, u: float) -> bool:
    return abs(a - b) <= 1e-6 * max(1.0, abs(u))


@njit(cache=True)
def build_and_solve(
    cfg: np.ndarray,
    g0: float,
    g_t: float,
    g_h: float,
    a0: float,
    k_tt: float,
    k_th: float,
    pitch: float,
    pitch_rate: float,
    target_rad: float,
    tail: float,
    tail_rate: float,
    tail_lo: float,
    tail_hi: float,
    tl: float,
    th: float,
    hl: float,
    hh: float,
    period: float,
    stance: bool,
) -> tuple[int, float, float, float, float, int, bool, float, float]:
    """:func:`kangaroo_pin.control.pitch_qp.build_problem`, the exact solve (:func:`solve_exact`) and the answer's
    active set (``pitch_qp._active_constraints``) in one compiled call, the same arithmetic in the same order.

    Args:
        cfg: (kp [1/s^2], kd [1/s], w_pitch, w_tail, w_tail_stance, w_hip, stop horizon [s], stop margin [rad],
            tail velocity limit [rad/s]) of :class:`~kangaroo_pin.control.pitch_qp.PitchQpConfig`.
        g0 .. k_th: the pitch model; the rest: ``build_problem``'s arguments in its order.
    Returns (outcome, x0, x1 [N m, with the pinned corrections], predicted pitch acceleration [rad/s^2], its
    target [rad/s^2], active bits, the acceleration row stands for the velocity limit, primal and dual residuals).
    ``BUILT_INVALID``: the data are invalid (``build_problem`` says how); ``BUILT_BRAKING``: the braking corner.
    """
    kp, kd, wp, w_tail, w_tail_stance, w_hip, Th, margin, vmax = (
        cfg[0], cfg[1], cfg[2], cfg[3], cfg[4], cfg[5], cfg[6], cfg[7], cfg[8]
    )  # fmt: skip
    nan = math.nan
    target = -(kp * (pitch - target_rad) + kd * pitch_rate)
    if tl > th or hl > hh:
        return BUILT_INVALID, nan, nan, nan, target, 0, False, nan, nan
    pin_t, pin_h = (th - tl) <= 1e-12, (hh - hl) <= 1e-12
    ft = fh = 0.0
    if pin_t or pin_h:  # pitch_qp._pin_fixed
        ft, fh = (tl if pin_t else 0.0), (hl if pin_h else 0.0)
        g0, a0 = g0 + g_t * ft + g_h * fh, a0 + k_tt * ft + k_th * fh
        if pin_t:
            g_t, k_tt, tl, th = 0.0, 0.0, 0.0, 0.0
        if pin_h:
            g_h, k_th, hl, hh = 0.0, 0.0, 0.0, 0.0
    p00 = 2.0 * (wp * g_t * g_t + (w_tail_stance if stance else w_tail))
    p01 = 2.0 * wp * g_t * g_h
    p11 = 2.0 * (wp * g_h * g_h + w_hip)
    e0 = 2.0 * wp * (g0 - target)
    q0, q1 = e0 * g_t, e0 * g_h
    s = p00 + p01 + p11 + q0 + q1 + a0 + k_tt + k_th + tl + th + hl + hh + tail + tail_rate
    if not math.isfinite(s) or not (math.isfinite(p00) and math.isfinite(p01) and math.isfinite(p11)):
        return BUILT_INVALID, nan, nan, nan, target, 0, False, nan, nan
    h2 = 0.5 * Th * Th
    y_lo = a0 + (0 + min(k_tt * tl, k_tt * th) + min(k_th * hl, k_th * hh))
    y_hi = a0 + (0 + max(k_tt * tl, k_tt * th) + max(k_th * hl, k_th * hh))
    drift = tail + tail_rate * Th
    s_lo, s_hi = (tail_lo + margin - drift) / h2, (tail_hi - margin - drift) / h2
    if not (s_lo <= y_hi and s_hi >= y_lo):  # the braking corner
        up = s_lo > y_hi
        x0 = (th if k_tt >= 0 else tl) if up else (tl if k_tt >= 0 else th)
        x1 = (hh if k_th >= 0 else hl) if up else (hl if k_th >= 0 else hh)
        return BUILT_BRAKING, x0 + ft, x1 + fh, g0 + g_t * x0 + g_h * x1, target, ACTIVE_ACCEL, False, 0.0, 0.0
    s_lo, s_hi = max(s_lo, y_lo), min(s_hi, y_hi)
    v_lo, v_hi = (-vmax - tail_rate) / period, (vmax - tail_rate) / period
    velocity = False
    if v_lo <= s_hi and v_hi >= s_lo:
        velocity = not (s_lo > v_lo or s_hi < v_hi)
        v_lo, v_hi = max(v_lo, s_lo), min(v_hi, s_hi)
    else:
        v_lo, v_hi = s_lo, s_hi
    nk = math.hypot(k_tt, k_th)  # pitch_qp._constraint_rows
    if nk > 1e-9:
        r0, r1, r2, r3 = k_tt / nk, k_th / nk, (v_lo - a0) / nk, (v_hi - a0) / nk
    else:
        r0, r1, r2, r3 = 1.0, 0.0, -math.inf, math.inf
    l0, l1, l2 = min(max(r2, -INFINITY), INFINITY), min(max(tl, -INFINITY), INFINITY), min(max(hl, -INFINITY), INFINITY)
    u0, u1, u2 = min(max(r3, -INFINITY), INFINITY), min(max(th, -INFINITY), INFINITY), min(max(hh, -INFINITY), INFINITY)
    u0, u1, u2 = max(u0, l0), max(u1, l1), max(u2, l2)
    st, x0, x1, _, _, _, prim, dual = solve_exact(p00, p01, p11, q0, q1, r0, r1, l0, l1, l2, u0, u1, u2)
    if st != STATUS_SOLVED:
        return BUILT_INFEASIBLE, nan, nan, nan, target, 0, velocity, nan, nan
    if pin_t:
        x0 = 0.0
    if pin_h:
        x1 = 0.0
    ax = r0 * x0 + r1 * x1
    active = 0
    if _near(ax, l0, u0) or _near(ax, u0, u0):
        active |= ACTIVE_ACCEL
    if _near(x0, l1, u1) or _near(x0, u1, u1):
        active |= ACTIVE_TAIL
    if _near(x1, l2, u2) or _near(x1, u2, u2):
        active |= ACTIVE_HIP
    return BUILT_SOLVED, x0 + ft, x1 + fh, g0 + g_t * x0 + g_h * x1, target, active, velocity, prim, dual
