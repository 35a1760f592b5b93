"""Compiled stance integration: fixed-step 8th-order Runge-Kutta (Dormand-Prince) with exact event location.

Why this design: the stance lasts ~0.15 s and is smooth, so ~30 fixed steps of the 8th-order method (h = tau/8,
5.1 ms for Table I) give the stance time to ~1e-13 relative and conserve energy to ~1e-15, with no step-size
control overhead, and the whole loop runs in numba (no Python call per right-hand-side evaluation). A classical
RK4 needed ~290 steps (h = tau/80) for 2e-10 and was 2-3x slower. The lift-off event (phi returns to phi0) is
bracketed between two steps and then located by Newton iteration on the length of one step from the last
accepted state, so the event time is a smooth function of the initial condition (finite differences of the
return map are clean) and is solved to ~1e-15 s within the integrator's own solution. Every step is checked
against energy conservation (1e-11 relative per step); a step that breaks it is rejected and retried 4x shorter.
Ordinary strides never trigger this; it resolves the approach to the leg's dead point (det J -> 0, where the
leg force grows like 1/det J), so those strides end as LEG_SINGULAR, identically for h and h/20. The failure
checks run at the accepted step points.

Status codes (mapped onto ``FailureCause`` in ``stride.py``): 0 lifted off, 1 mass reached the ground,
2 motion reversed (xdot < 0), 3 no lift-off before t_max, 4 ground force turned negative (the rim would pull),
5 leg singular (det J -> 0), 6 next touchdown never reached (stride kernel), 7 integration inaccurate
(energy drift above ENERGY_TOL over the stance, the step budget MAX_STEPS spent, or the step refined below
H_MIN_FRACTION of the nominal one).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from kangaroo_pin.rslip import dop853_tableau as _tableau
from kangaroo_pin.rslip.dynamics import (
    accelerations,
    com_position,
    com_velocity,
    energy,
)

OK = 0
HIT_GROUND = 1
REVERSED = 2
NO_LIFTOFF = 3
PULLING = 4
SINGULAR = 5
INACCURATE = 7

SINGULAR_TOL = 1e-2
"""|det J| / (r l_bar) = |cos theta + sin phi| below which the leg counts as singular (forces ~ 1/det)."""

ENERGY_TOL = 1e-9
"""Relative energy drift over a whole stance above which it is reported as inaccurate (ordinary strides: ~1e-15)."""

ENERGY_TOL_STEP = 1e-11
"""Relative energy change of one step above which the step is rejected and retried shorter."""

H_MIN_FRACTION = 1e-7
"""Shortest step, as a fraction of the nominal one, before the stance is given up as inaccurate."""

MAX_STEPS = 200000
"""Step budget of one stance (accepted + rejected)."""


# indices of the stance kernel's output vector
(
    OUT_STATUS,
    OUT_T,
    OUT_THETA,
    OUT_PHI,
    OUT_THD,
    OUT_PHD,
    OUT_MIN_FZ,
    OUT_MAX_FZ,
    OUT_MIN_Z,
    OUT_NSTEPS,
    OUT_MIN_DET,
) = range(11)
N_OUT = 11


@njit(cache=True)
def _step(y: np.ndarray, h: float, p: np.ndarray, work: np.ndarray) -> np.ndarray:
    a, b, c, d = _rk8(y[0], y[1], y[2], y[3], h, p, work)
    out = np.empty(4)
    out[0] = a
    out[1] = b
    out[2] = c
    out[3] = d
    return out


# Dormand-Prince 8(5,3) tableau (the 12-stage 8th-order solution of DOP853), scipy's numbers to the last bit
# (dop853_tableau.py). Used as a fixed-step 8th-order Runge-Kutta method; the embedded error estimates are not needed.
N_STAGES = _tableau.N_STAGES
RK8_A = np.zeros((N_STAGES, N_STAGES))
for _i, _row in enumerate(_tableau.A_LOWER):
    RK8_A[_i, : len(_row)] = _row
RK8_B = np.array(_tableau.B, dtype=np.float64)


@njit(cache=True)
def _rk8(t0: float, f0: float, w0: float, g0: float, h: float, p: np.ndarray, work: np.ndarray) -> tuple:
    """One fixed step of the 8th-order Dormand-Prince method (12 stages), scalars in and out.

    work: a (4, 12) scratch array for the stage derivatives (allocated once per stance by the caller).
    """
    m, r, l_bar, k, g, phi0 = p[0], p[1], p[2], p[3], p[4], p[5]
    a = RK8_A
    b = RK8_B
    kt = work[0]  # stage derivatives: theta_dot, phi_dot, theta_ddot, phi_ddot
    kf = work[1]
    kw = work[2]
    kg = work[3]
    s0 = 0.0
    s1 = 0.0
    s2 = 0.0
    s3 = 0.0
    for i in range(12):
        y0 = t0
        y1 = f0
        y2 = w0
        y3 = g0
        for j in range(i):
            aij = h * a[i, j]
            if aij != 0.0:
                y0 += aij * kt[j]
                y1 += aij * kf[j]
                y2 += aij * kw[j]
                y3 += aij * kg[j]
        thdd, phdd = accelerations(y0, y1, y2, y3, m, r, l_bar, k, g, phi0)
        kt[i] = y2
        kf[i] = y3
        kw[i] = thdd
        kg[i] = phdd
        s0 += b[i] * y2
        s1 += b[i] * y3
        s2 += b[i] * thdd
        s3 += b[i] * phdd
    return t0 + h * s0, f0 + h * s1, w0 + h * s2, g0 + h * s3


@njit(cache=True)
def _locate(
    y: np.ndarray, h: float, p: np.ndarray, sgn: float, work: np.ndarray, phi_end: float, phid_end: float
) -> tuple:
    """Step length hs in (0, h] from state y at which sgn * (phi - phi0) = 0, and the state there.

    The root is that of the integrator's own solution (one step of length hs from y): a cubic Hermite guess from
    the step's end points, then Newton with phi_dot, safeguarded by the bracket; ~2-3 step evaluations.
    """
    phi0 = p[5]
    g0 = sgn * (y[1] - phi0)
    d0 = sgn * y[3] * h
    g1 = sgn * (phi_end - phi0)
    d1 = sgn * phid_end * h
    # Hermite cubic on u in [0, 1]; its root by a few bisection-safeguarded Newton steps (no integration)
    u_lo, u_hi = 0.0, 1.0
    u = g0 / (g0 - g1) if g0 != g1 else 0.5
    for _ in range(30):
        u2 = u * u
        u3 = u2 * u
        val = (2 * u3 - 3 * u2 + 1) * g0 + (u3 - 2 * u2 + u) * d0 + (-2 * u3 + 3 * u2) * g1 + (u3 - u2) * d1
        der = (6 * u2 - 6 * u) * g0 + (3 * u2 - 4 * u + 1) * d0 + (-6 * u2 + 6 * u) * g1 + (3 * u2 - 2 * u) * d1
        if val > 0.0:
            u_lo = u
        else:
            u_hi = u
        nu = u - val / der if der != 0.0 else 0.5 * (u_lo + u_hi)
        if not (u_lo < nu < u_hi):
            nu = 0.5 * (u_lo + u_hi)
        if abs(nu - u) < 1e-14:
            u = nu
            break
        u = nu
    lo = 0.0
    hi = h
    hs = min(max(u * h, 1e-3 * h), h)
    ys = _step(y, hs, p, work)
    for _ in range(60):
        gval = sgn * (ys[1] - phi0)
        if gval > 0.0:
            lo = hs
        else:
            hi = hs
        dg = sgn * ys[3]
        new = hs - gval / dg if dg < 0.0 else 0.5 * (lo + hi)
        if not (lo <= new <= hi):
            new = 0.5 * (lo + hi)
        if abs(new - hs) <= 1e-15 or hi - lo <= 1e-15:
            break  # ys is the state at hs, |g| ~ 1e-15
        hs = new
        ys = _step(y, hs, p, work)
    return hs, ys


@njit(cache=True)
def _leg_kinematics(theta: float, phi: float, r: float, l_bar: float) -> tuple:
    """(J00, J01, J10, J11, z): the Jacobian (theta_dot, phi_dot) -> COM velocity (x, z) and the COM height [m]."""
    s = math.sin(phi - theta)
    c = math.cos(phi - theta)
    st = math.sin(theta)
    j00 = -r - r * s - l_bar * st
    j01 = r + r * s
    j10 = -r * c + l_bar * math.cos(theta)
    j11 = r * c
    z = r + r * s + l_bar * st
    return j00, j01, j10, j11, z


@njit(cache=True)
def _accepted_step_status(
    stats: np.ndarray,
    z: float,
    det: float,
    det0: float,
    vx: float,
    j00: float,
    k: float,
    phi_rest_offset: float,
    r: float,
    l_bar: float,
    fz_tol: float,
) -> int:
    """The failure checks at an accepted step: a status code, or -1 to go on.

    stats (4,) is updated in place, in the order of the checks: min vertical ground force [N], max vertical
    ground force [N], min COM height [m], min |det J| [m^2].
    """
    if z < stats[2]:
        stats[2] = z
    if z <= 0.0:
        return HIT_GROUND
    if abs(det) < stats[3]:
        stats[3] = abs(det)
    if abs(det) < SINGULAR_TOL * r * l_bar or det * det0 <= 0.0:
        return SINGULAR
    if vx < 0.0:
        return REVERSED
    fz = j00 * k * phi_rest_offset / det  # vertical ground force [N] (phi_rest_offset = phi0 - phi [rad])
    if fz < stats[0]:
        stats[0] = fz
    if fz > stats[1]:
        stats[1] = fz
    if fz < fz_tol:
        return PULLING
    return -1


@njit(cache=True)
def _stance_output(
    status: int, t: float, y: tuple, stats: np.ndarray, n_steps: int, r: float, l_bar: float
) -> np.ndarray:
    """The stance kernel's output vector (see the OUT_* indices)."""
    out = np.zeros(N_OUT)
    out[OUT_STATUS] = status
    out[OUT_T] = t
    out[OUT_THETA] = y[0]
    out[OUT_PHI] = y[1]
    out[OUT_THD] = y[2]
    out[OUT_PHD] = y[3]
    out[OUT_MIN_FZ] = stats[0]
    out[OUT_MAX_FZ] = stats[1]
    out[OUT_MIN_Z] = stats[2]
    out[OUT_NSTEPS] = n_steps
    out[OUT_MIN_DET] = stats[3] / (r * l_bar)
    return out


@njit(cache=True)
def stance_kernel(y0: np.ndarray, p: np.ndarray, h: float, t_max: float) -> np.ndarray:
    """Integrate one stance from y0 = (theta, phi, theta_dot, phi_dot) until lift-off or failure.

    p = (m, r, l_bar, K, g, phi0, theta0); h is the nominal step [s]. A step whose energy change exceeds
    ENERGY_TOL_STEP (relative) is rejected and retried at a quarter of its length (this only happens as the leg
    approaches its dead point, where forces grow like 1/det J); after an accepted step the length doubles back
    towards h. Returns the output vector (see the OUT_* indices).
    """
    m, r, l_bar, k, g, phi0 = p[0], p[1], p[2], p[3], p[4], p[5]
    y0_, y1_, y2_, y3_ = y0[0], y0[1], y0[2], y0[3]
    t = 0.0
    # the spring leaves rest in the direction of its first motion; lift-off is the return through phi0
    sgn = 0.0
    fz_tol = -1e-9 * m * g
    det0 = -r * l_bar * (math.cos(y0[0]) + math.sin(y0[1]))
    stats = np.array([0.0, 0.0, 1e300, abs(det0)])  # min fz, max fz, min z, min |det|
    work = np.empty((4, N_STAGES))
    e_start = energy(y0[0], y0[1], y0[2], y0[3], m, r, l_bar, k, g, phi0)
    e_prev = e_start
    e_tol = ENERGY_TOL_STEP * abs(e_start)
    h_min = h * H_MIN_FRACTION
    hl = h
    n = 0
    status = NO_LIFTOFF
    while t < t_max:
        if n >= MAX_STEPS:
            status = INACCURATE
            break
        n0, n1, n2, n3 = _rk8(y0_, y1_, y2_, y3_, hl, p, work)
        n += 1
        j00, j01, j10, j11, z = _leg_kinematics(n0, n1, r, l_bar)
        vx = j00 * n2 + j01 * n3
        vz = j10 * n2 + j11 * n3
        e = 0.5 * m * (vx * vx + vz * vz) + 0.5 * k * (phi0 - n1) ** 2 + m * g * z
        if not abs(e - e_prev) <= e_tol:  # also catches NaN
            if hl * 0.25 < h_min:
                status = INACCURATE
                break
            hl *= 0.25
            continue
        dphi = n1 - phi0
        if sgn == 0.0:
            sgn = 1.0 if dphi > 0.0 else -1.0
        elif sgn * dphi <= 0.0:
            hs, ys = _locate(np.array([y0_, y1_, y2_, y3_]), hl, p, sgn, work, n1, n3)
            t += hs
            y0_, y1_, y2_, y3_ = ys[0], ys[1], ys[2], ys[3]
            status = OK
            break
        # accept the step
        y0_, y1_, y2_, y3_ = n0, n1, n2, n3
        t += hl
        e_prev = e
        hl = min(h, 2.0 * hl)
        det = j00 * j11 - j01 * j10
        status = _accepted_step_status(stats, z, det, det0, vx, j00, k, phi0 - y1_, r, l_bar, fz_tol)
        if status >= 0:
            break
        status = NO_LIFTOFF
    if status == OK:
        e1 = energy(y0_, y1_, y2_, y3_, m, r, l_bar, k, g, phi0)
        if not abs(e1 - e_start) <= ENERGY_TOL * abs(e_start):
            status = INACCURATE
    return _stance_output(status, t, (y0_, y1_, y2_, y3_), stats, n, r, l_bar)


@njit(cache=True)
def stance_history(y0: np.ndarray, p: np.ndarray, t_end: float, n: int) -> np.ndarray:
    """States at n + 1 uniformly spaced times over [0, t_end] (RK8 with step t_end / n): shape (n + 1, 4)."""
    hist = np.empty((n + 1, 4))
    y = y0.copy()
    hist[0] = y
    h = t_end / n
    work = np.empty((4, N_STAGES))
    for i in range(n):
        y = _step(y, h, p, work)
        hist[i + 1] = y
    return hist


@njit(cache=True)
def touchdown_rates(v: float, alpha: float, theta0: float, phi0: float, r: float, l_bar: float) -> tuple:
    """(theta_dot, phi_dot) that give the mass the velocity (v cos alpha, -v sin alpha) at touchdown."""
    vx = v * math.cos(alpha)
    vz = -v * math.sin(alpha)
    s = math.sin(phi0 - theta0)
    c = math.cos(phi0 - theta0)
    j00 = -r - r * s - l_bar * math.sin(theta0)
    j01 = r + r * s
    j10 = -r * c + l_bar * math.cos(theta0)
    j11 = r * c
    det = j00 * j11 - j01 * j10
    return (j11 * vx - j01 * vz) / det, (-j10 * vx + j00 * vz) / det


@njit(cache=True)
def next_touchdown_kernel(v: float, alpha: float, beta: float, p: np.ndarray, h: float, t_max: float) -> np.ndarray:
    """One whole stride from touchdown (v, alpha) at landing angle beta, without histories.

    Returns (status, alpha_next, v_next, t_stance, t_flight, x_lo, z_lo, vx_lo, vz_lo, min_fz, max_fz,
    theta_lo, phi_lo, theta_dot_lo, phi_dot_lo, min_z); status 6 = next touchdown never reached.
    """
    r, l_bar, g, phi0, theta0 = p[1], p[2], p[4], p[5], p[6]
    res = np.full(16, np.nan)
    thd, phd = touchdown_rates(v, alpha, theta0, phi0, r, l_bar)
    y0 = np.array([theta0, phi0, thd, phd])
    st = stance_kernel(y0, p, h, t_max)
    status = int(st[OUT_STATUS])
    res[0] = status
    res[3] = st[OUT_T]
    res[9] = st[OUT_MIN_FZ]
    res[10] = st[OUT_MAX_FZ]
    res[11] = st[OUT_THETA]
    res[12] = st[OUT_PHI]
    res[13] = st[OUT_THD]
    res[14] = st[OUT_PHD]
    res[15] = st[OUT_MIN_Z]
    if status != OK:
        return res
    x, z = com_position(st[OUT_THETA], st[OUT_PHI], r, l_bar, phi0, theta0)
    vx, vz = com_velocity(st[OUT_THETA], st[OUT_PHI], st[OUT_THD], st[OUT_PHD], r, l_bar)
    res[5] = x
    res[6] = z
    res[7] = vx
    res[8] = vz
    if vx <= 0.0:
        res[0] = REVERSED
        return res
    z_td = r * (1.0 + math.sin(beta))
    disc = vz * vz + 2.0 * g * (z - z_td)
    # the hip must come down through z_td: reachable iff the apex is at or above it
    if disc < 0.0 or (z < z_td and vz <= 0.0):
        res[0] = 6
        return res
    sq = math.sqrt(disc)
    t_f = (vz + sq) / g
    if t_f <= 0.0:
        res[0] = 6
        return res
    res[4] = t_f
    res[1] = math.atan2(sq, vx)
    res[2] = math.sqrt(vx * vx + sq * sq)
    return res


@njit(cache=True)
def alpha_scan(v: float, alphas: np.ndarray, beta: float, p: np.ndarray, h: float, t_max: float) -> np.ndarray:
    """alpha_next for each alpha (NaN where the stride fails)."""
    out = np.empty(alphas.size)
    for i in range(alphas.size):
        res = next_touchdown_kernel(v, alphas[i], beta, p, h, t_max)
        out[i] = res[1] if res[0] == 0 else np.nan
    return out
