"""The 3-D contact step's compiled (numba) kernels, for the plant on the free-flyer root.

The sagittal plant runs :mod:`kangaroo_pin.sim.contact_kernels` (unchanged); the free-flyer root runs these.
What differs from the sagittal step (see docs/sim.md, "The 3-D plant"):

* **Ground**: a height field h(x, y) with its gradient; the normal n = (-h_x, -h_y, 1) / sqrt(1 + h_x^2 + h_y^2)
  at each candidate's anchor (x, y).
* **Tangents**: t2 is the candidate body's lateral axis (its y axis: the rims' axle, the body's left) projected
  onto the ground plane, t1 = t2 x n (forwards along the ground). On flat ground with the robot level and
  heading along x: t1 = x, t2 = y, the sagittal rows.
* **Rims**: the lowest point of the rim circle along -n, projected into the rim's own (link x-z) plane, so a
  rolled leg touches on its tilted rim; the rims sit at the hips' true lateral offsets (Pinocchio placements).
* **Friction**: Coulomb's disc |lambda_t| <= mu lambda_n with maximum dissipation, solved per contact exactly
  (stick by a 3x3 solve, else the slip direction by a bracketed root search on the disc's rim).
* **Lateral compliance**: the t2 row is soft, u_t2 + eps_t lambda_t2 = 0 while sticking, with
  eps_t = rho W_t2t2 (the row's own Delassus diagonal times ``lateral_compliance_ratio`` rho). It makes the
  two legs' lateral split unique (their t2 rows are identical: the hips turn about y, so no leg joint moves a
  rim sideways relative to the body) and PGS converge on it; physically it is the legs' sideways compliance
  (a cantilever from the hip) that a rigid model lacks.

Array layouts (ncand candidates, nv velocities):
    terrain3 (5, ncand): anchor x, anchor y [m], ground height [m], dh/dx, dh/dy [-] at the anchor;
    geom3 (ncand, 14): point x, y, z [m], normal x, y, z, gap [m], rim angle psi [rad], t1 x, y, z, t2 x, y, z;
    rows (3, ncand, nv): the Jacobian rows J_n, J_t1, J_t2.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from kangaroo_pin import compile_notice
from kangaroo_pin.sim.contact_kernels import (
    ARC,
    CONTACT_MARGIN_M,
    DT_S,
    ERP,
    FRICTION_COEFFICIENT,
    MAX_SOLVER_SWEEPS,
    POINT,
    PSI_HI_RAD,
    PSI_LO_RAD,
    RIM_RADIUS_M,
    SOLVER_TOLERANCE,
    STOP_MARGIN_RAD,
    TAIL_LOWER_RAD,
    TAIL_Q_INDEX,
    TAIL_UPPER_RAD,
    TAIL_V_INDEX,
    normal_targets,
    select_active,
)

GEOM3_COLUMNS: int = 14
"""Columns of the 3-D geometry array (point, normal, gap, psi, t1, t2)."""

SLIP_SCAN_ANGLES: int = 48
"""Slip directions sampled around the friction disc to bracket the maximum-dissipation direction."""

compile_notice.install()


@numba.njit(cache=True)
def anchor_xy(H: np.ndarray, cand_body: np.ndarray, cand_local: np.ndarray, x_out: np.ndarray, y_out: np.ndarray):
    """World x and y of each candidate's anchor (the rim centre for arcs, the point itself otherwise) [m]."""
    for i in range(cand_body.shape[0]):
        b = cand_body[i]
        x = H[b, 0, 3]
        y = H[b, 1, 3]
        for j in range(3):
            x += H[b, 0, j] * cand_local[i, j]
            y += H[b, 1, j] * cand_local[i, j]
        x_out[i] = x
        y_out[i] = y


@numba.njit(cache=True)
def _tangents(
    H: np.ndarray, b: int, n0: float, n1: float, n2: float
) -> tuple[float, float, float, float, float, float]:
    """(t1, t2): t2 the body's y axis projected onto the plane normal to n, t1 = t2 x n (unit vectors)."""
    a0, a1, a2 = H[b, 0, 1], H[b, 1, 1], H[b, 2, 1]
    an = a0 * n0 + a1 * n1 + a2 * n2
    s0, s1, s2 = a0 - an * n0, a1 - an * n1, a2 - an * n2
    norm = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    if norm < 1e-9:  # the body's y axis along the normal (lying on its side): t2 = n x world x
        s0, s1, s2 = 0.0, n2, -n1
        norm = math.sqrt(s1 * s1 + s2 * s2)
    s0, s1, s2 = s0 / norm, s1 / norm, s2 / norm
    return s1 * n2 - s2 * n1, s2 * n0 - s0 * n2, s0 * n1 - s1 * n0, s0, s1, s2


@numba.njit(cache=True)
def contact_geometry_3d(
    H: np.ndarray,
    J: np.ndarray,
    cand_body: np.ndarray,
    cand_kind: np.ndarray,
    cand_local: np.ndarray,
    mask: np.ndarray,
    rim_radius: float,
    psi_lo: float,
    psi_hi: float,
    terrain3: np.ndarray,
    geom3: np.ndarray,
    Jn: np.ndarray,
    Jt1: np.ndarray,
    Jt2: np.ndarray,
) -> None:
    """Candidate points, normals, tangents, gaps and Jacobian rows in 3-D (layouts: the module docstring).

    Args:
        H: (nb, 4, 4) world placements of the candidate bodies' joint frames.
        J: (6, nv) Pinocchio WORLD joint Jacobians (data.J after computeJointJacobians).
        mask: (nb, nv) 1.0 where a velocity column supports the body.
    """
    nv = J.shape[1]
    psi_mid = 0.5 * (psi_lo + psi_hi)
    for i in range(cand_body.shape[0]):
        b = cand_body[i]
        gx, gy = terrain3[3, i], terrain3[4, i]
        inv = 1.0 / math.sqrt(1.0 + gx * gx + gy * gy)
        n0, n1, n2 = -gx * inv, -gy * inv, inv
        px, py, pz = H[b, 0, 3], H[b, 1, 3], H[b, 2, 3]
        for j in range(3):
            px += H[b, 0, j] * cand_local[i, j]
            py += H[b, 1, j] * cand_local[i, j]
            pz += H[b, 2, j] * cand_local[i, j]
        if cand_kind[i] == POINT:
            geom3[i, 7] = math.nan
        else:
            # -n in the link frame, R^T (-n); its direction in the rim's (x, z) plane is the lowest rim point
            dx = -(H[b, 0, 0] * n0 + H[b, 1, 0] * n1 + H[b, 2, 0] * n2)
            dz = -(H[b, 0, 2] * n0 + H[b, 1, 2] * n1 + H[b, 2, 2] * n2)
            psi = math.atan2(dz, dx)
            while psi < psi_mid - math.pi:
                psi += 2.0 * math.pi
            while psi >= psi_mid + math.pi:
                psi -= 2.0 * math.pi
            if cand_kind[i] == ARC:
                psi = min(max(psi, psi_lo), psi_hi)
            geom3[i, 7] = psi
            ox, oz = rim_radius * math.cos(psi), rim_radius * math.sin(psi)
            px += H[b, 0, 0] * ox + H[b, 0, 2] * oz
            py += H[b, 1, 0] * ox + H[b, 1, 2] * oz
            pz += H[b, 2, 0] * ox + H[b, 2, 2] * oz
        t10, t11, t12, t20, t21, t22 = _tangents(H, b, n0, n1, n2)
        geom3[i, 0], geom3[i, 1], geom3[i, 2] = px, py, pz
        geom3[i, 3], geom3[i, 4], geom3[i, 5] = n0, n1, n2
        geom3[i, 6] = n0 * (px - terrain3[0, i]) + n1 * (py - terrain3[1, i]) + n2 * (pz - terrain3[2, i])
        geom3[i, 8], geom3[i, 9], geom3[i, 10] = t10, t11, t12
        geom3[i, 11], geom3[i, 12], geom3[i, 13] = t20, t21, t22
        for k in range(nv):
            if mask[b, k] == 0.0:
                Jn[i, k] = 0.0
                Jt1[i, k] = 0.0
                Jt2[i, k] = 0.0
                continue
            wx, wy, wz = J[3, k], J[4, k], J[5, k]
            vx = J[0, k] + wy * pz - wz * py
            vy = J[1, k] + wz * px - wx * pz
            vz = J[2, k] + wx * py - wy * px
            Jn[i, k] = n0 * vx + n1 * vy + n2 * vz
            Jt1[i, k] = t10 * vx + t11 * vy + t12 * vz
            Jt2[i, k] = t20 * vx + t21 * vy + t22 * vz


@numba.njit(cache=True)
def step_geometry_3d(
    H: np.ndarray,
    J: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    cand_int: np.ndarray,
    cand_local: np.ndarray,
    mask: np.ndarray,
    P: np.ndarray,
    terrain3: np.ndarray,
    geom3: np.ndarray,
    rows: np.ndarray,
    act_out: np.ndarray,
    flags_out: np.ndarray,
) -> int:
    """Candidate geometry and rows, the active set and the tail-stop flags of one step; returns the active count.

    flags_out: [0], [1] the tail is near its lower / upper stop; [2] 0 (the 3-D plant does not skip checks).
    """
    contact_geometry_3d(
        H,
        J,
        cand_int[:, 0],
        cand_int[:, 1],
        cand_local,
        mask,
        P[RIM_RADIUS_M],
        P[PSI_LO_RAD],
        P[PSI_HI_RAD],
        terrain3,
        geom3,
        rows[0],
        rows[1],
        rows[2],
    )
    dt = P[DT_S]
    n = select_active(geom3[:, 6], rows[0], v, dt, P[CONTACT_MARGIN_M], act_out)
    iq = int(P[TAIL_Q_INDEX])
    iv = int(P[TAIL_V_INDEX])
    flags_out[0] = 1 if q[iq] - P[TAIL_LOWER_RAD] + 2.0 * dt * min(v[iv], 0.0) < P[STOP_MARGIN_RAD] else 0
    flags_out[1] = 1 if P[TAIL_UPPER_RAD] - q[iq] - 2.0 * dt * max(v[iv], 0.0) < P[STOP_MARGIN_RAD] else 0
    flags_out[2] = 0
    return n


@numba.njit(cache=True)
def _slip_state(A: np.ndarray, b: np.ndarray, rhs_n: float, mu: float, theta: float) -> tuple[float, float, float]:
    """Slipping with the friction impulse mu lambda_n (cos theta, sin theta): (lambda_n, g, h) with g the tangential
    velocity across that direction and h along it (lambda_n < 0 where the normal row has no solution)."""
    c, s = math.cos(theta), math.sin(theta)
    den = A[0, 0] + mu * (A[0, 1] * c + A[0, 2] * s)
    if den <= 0.0:
        return -1.0, 0.0, 0.0
    ln = rhs_n / den
    u1 = b[1] + ln * (A[1, 0] + mu * (A[1, 1] * c + A[1, 2] * s))
    u2 = b[2] + ln * (A[2, 0] + mu * (A[2, 1] * c + A[2, 2] * s))
    return ln, -s * u1 + c * u2, c * u1 + s * u2


@numba.njit(cache=True)
def local_3d(A: np.ndarray, b: np.ndarray, target: float, mu: float, sep: float, out: np.ndarray) -> None:
    """Exact (lambda_n, lambda_t1, lambda_t2) [N s] of one 3-D contact with (regularised) Delassus block A (3x3)
    and impulse-free velocity b (3,), into ``out``.

    No impulse when b_n >= sep. Stick (u = 0 on the tangential rows, u_n = target) if that lies in the disc;
    otherwise slip: lambda_t = mu lambda_n d with the tangential velocity opposite to d (maximum dissipation),
    d found by bracketing the velocity's component across d over the disc's rim and bisecting.
    """
    out[0], out[1], out[2] = 0.0, 0.0, 0.0
    if b[0] >= sep:
        return
    rhs_n = target - b[0]
    if mu <= 0.0:
        out[0] = max(rhs_n / A[0, 0], 0.0)
        return
    # stick: A lambda = (rhs_n, -b1, -b2) by the adjugate
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    if det > 1e-14 * A[0, 0] * (abs(c00) + 1e-300):
        r0, r1, r2 = rhs_n, -b[1], -b[2]
        l0 = (
            c00 * r0 + (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) * r1 + (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) * r2
        ) / det
        l1 = (
            c01 * r0 + (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) * r1 + (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) * r2
        ) / det
        l2 = (
            c02 * r0 + (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) * r1 + (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) * r2
        ) / det
        if l0 >= 0.0 and math.sqrt(l1 * l1 + l2 * l2) <= mu * l0:
            out[0], out[1], out[2] = l0, l1, l2
            return
    # slip: a direction theta with g(theta) = 0 (velocity along -d) and h < 0, lambda_n >= 0
    best, best_h = math.nan, 0.0
    m = SLIP_SCAN_ANGLES
    ln_a, g_a, h_a = _slip_state(A, b, rhs_n, mu, 0.0)
    for k in range(1, m + 1):
        th_a = 2.0 * math.pi * (k - 1) / m
        th_b = 2.0 * math.pi * k / m
        ln_b, g_b, h_b = _slip_state(A, b, rhs_n, mu, th_b)
        if ln_a >= 0.0 and ln_b >= 0.0 and g_a * g_b <= 0.0 and (h_a < 0.0 or h_b < 0.0):
            lo, hi, g_lo = th_a, th_b, g_a
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                _, g_m, _ = _slip_state(A, b, rhs_n, mu, mid)
                if g_m * g_lo > 0.0:
                    lo, g_lo = mid, g_m
                else:
                    hi = mid
            th = 0.5 * (lo + hi)
            ln, _, h = _slip_state(A, b, rhs_n, mu, th)
            if ln >= 0.0 and h < 0.0 and (math.isnan(best) or h < best_h):
                best, best_h = th, h
        ln_a, g_a, h_a = ln_b, g_b, h_b
    if not math.isnan(best):
        ln = rhs_n / (A[0, 0] + mu * (A[0, 1] * math.cos(best) + A[0, 2] * math.sin(best)))
        out[0], out[1], out[2] = ln, mu * ln * math.cos(best), mu * ln * math.sin(best)
        return
    # no slip solution found (an ill-conditioned block): the normal alone, friction clipped to the disc
    ln = max(0.0, rhs_n / A[0, 0])
    l1, l2 = -(b[1] + A[1, 0] * ln) / A[1, 1], -(b[2] + A[2, 0] * ln) / A[2, 2]
    norm = math.sqrt(l1 * l1 + l2 * l2)
    f = mu * ln / norm if norm > mu * ln else 1.0
    out[0], out[1], out[2] = ln, f * l1, f * l2


@numba.njit(cache=True)
def solve_impulses_3d(
    Minv: np.ndarray,
    v_free: np.ndarray,
    act: np.ndarray,
    rows: np.ndarray,
    target_n: np.ndarray,
    eps_n: np.ndarray,
    sep_n: np.ndarray,
    mu: float,
    lateral_ratio: float,
    lim_col: np.ndarray,
    lim_target: np.ndarray,
    lim_sign: np.ndarray,
    v_out: np.ndarray,
    lam_c: np.ndarray,
    lam_l: np.ndarray,
    max_iter: int,
    tol: float,
) -> int:
    """Contact and stop impulses by projected Gauss-Seidel on W = J M^-1 J^T; v_out = v_free + M^-1 J^T lambda.

    Per contact the exact 3-D solve (:func:`local_3d`) on its block with the normal compliance eps_n and the
    lateral compliance eps_t = lateral_ratio W_t2t2 on the diagonal; one-sided stop rows sign * e_col.
    Converged when the impulses stop changing (relative ``tol``), or the row velocities do (redundant normal
    rows, e.g. the body on its corners, leave an internal impulse the velocities do not see); a lateral row's
    velocity is taken with its compliance, u_t2 + eps_t lambda_t2, which sees the two legs' split.

    Returns:
        the number of sweeps used (max_iter + 1 if not converged).
    """
    nv = v_free.shape[0]
    nc = act.shape[0]
    nl = lim_col.shape[0]
    Jall = np.zeros((3 * nc + nl, nv))
    for c in range(nc):
        for r in range(3):
            for k in range(nv):
                Jall[3 * c + r, k] = rows[r, act[c], k]
    for l in range(nl):
        Jall[3 * nc + l, lim_col[l]] = lim_sign[l]
    MJt = Minv @ Jall.T
    W = Jall @ MJt
    u = Jall @ v_free
    m = u.shape[0]
    lam = np.zeros(m)
    A = np.empty((3, 3))
    b = np.empty(3)
    new = np.empty(3)
    u_start = np.empty(m)
    eps_t = np.empty(nc)
    for c in range(nc):
        eps_t[c] = lateral_ratio * W[3 * c + 2, 3 * c + 2]
    sweeps = max_iter + 1
    for it in range(max_iter):
        dmax, lmax = 0.0, 0.0
        for r in range(m):
            u_start[r] = u[r]
        for c in range(nc):
            u_start[3 * c + 2] += eps_t[c] * lam[3 * c + 2]
        for c in range(nc):
            a, i = 3 * c, act[c]
            for r in range(3):
                b[r] = u[a + r]
                for s in range(3):
                    A[r, s] = W[a + r, a + s]
                    b[r] -= W[a + r, a + s] * lam[a + s]
            A[0, 0] += eps_n[i]
            A[2, 2] += eps_t[c]
            local_3d(A, b, target_n[i], mu, sep_n[i], new)
            for s in range(3):
                d = new[s] - lam[a + s]
                if d != 0.0:
                    for r in range(m):
                        u[r] += W[r, a + s] * d
                    lam[a + s] = new[s]
                dmax = max(dmax, abs(d))
            lmax = max(lmax, abs(new[0]))
        for l in range(nl):
            a = 3 * nc + l
            val = max(lam[a] - (u[a] - lim_target[l]) / W[a, a], 0.0)
            d = val - lam[a]
            if d != 0.0:
                for r in range(m):
                    u[r] += W[r, a] * d
            lam[a] = val
            dmax = max(dmax, abs(d))
            lmax = max(lmax, abs(val))
        du, umax = 0.0, 0.0
        for r in range(m):
            ur = u[r]
            if r < 3 * nc and r % 3 == 2:
                ur += eps_t[r // 3] * lam[r]
            du = max(du, abs(ur - u_start[r]))
            umax = max(umax, abs(ur))
        if dmax <= tol * (1.0 + lmax) or (it > 0 and du <= tol * (1.0 + umax)):
            sweeps = it + 1
            break
    dv = MJt @ lam
    for k in range(nv):
        v_out[k] = v_free[k] + dv[k]
    for c in range(nc):
        for r in range(3):
            lam_c[c, r] = lam[3 * c + r]
    for l in range(nl):
        lam_l[l] = lam[3 * nc + l]
    return sweeps


@numba.njit(cache=True)
def contact_step_3d(
    Minv: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    geom3: np.ndarray,
    rows: np.ndarray,
    act_all: np.ndarray,
    nact: int,
    flags: np.ndarray,
    P: np.ndarray,
    lateral_ratio: float,
    v_out: np.ndarray,
    impulses_out: np.ndarray,
    info: np.ndarray,
) -> float:
    """Semi-implicit step's velocity: v_f = v + dt a; v+ = v_f + M^-1 J^T lambda (q+ is the caller's
    pin.integrate(q, dt v+)).

    impulses_out (ncand, 3): (n, t1, t2) impulses of every candidate [N s] (0 if not active).
    info: [0] mean tail-stop torque over the step [N m], [1] PGS sweeps.
    Returns |v+|^2 (nan if v+ is not finite), for the runaway check.
    """
    dt = P[DT_S]
    inv_dt = 1.0 / dt
    nv = v.shape[0]
    vf = np.empty(nv)
    for k in range(nv):
        vf[k] = v[k] + dt * a[k]
    ncand = geom3.shape[0]
    impulses_out[:, :] = 0.0
    info[0], info[1] = 0.0, 0.0
    nl = flags[0] + flags[1]
    if nact > 0 or nl > 0:
        act = act_all[:nact]
        target, eps, sep = np.zeros(ncand), np.zeros(ncand), np.zeros(ncand)
        normal_targets(geom3[:, 6], act, P, target, eps, sep)
        lim_col = np.empty(nl, dtype=np.int64)
        lim_sign = np.empty(nl)
        lim_target = np.empty(nl)
        iq = int(P[TAIL_Q_INDEX])
        k = 0
        for side in range(2):
            if flags[side] == 0:
                continue
            gap = q[iq] - P[TAIL_LOWER_RAD] if side == 0 else P[TAIL_UPPER_RAD] - q[iq]
            lim_col[k] = int(P[TAIL_V_INDEX])
            lim_sign[k] = 1.0 if side == 0 else -1.0
            lim_target[k] = -gap * inv_dt if gap >= 0.0 else P[ERP] * (-gap) * inv_dt
            k += 1
        lam_c = np.zeros((nact, 3))
        lam_l = np.zeros(nl)
        sweeps = solve_impulses_3d(
            Minv,
            vf,
            act,
            rows,
            target,
            eps,
            sep,
            P[FRICTION_COEFFICIENT],
            lateral_ratio,
            lim_col,
            lim_target,
            lim_sign,
            v_out,
            lam_c,
            lam_l,
            int(P[MAX_SOLVER_SWEEPS]),
            P[SOLVER_TOLERANCE],
        )
        for c in range(nact):
            for r in range(3):
                impulses_out[act[c], r] = lam_c[c, r]
        s = 0.0
        for l in range(nl):
            s += lam_l[l] * lim_sign[l]
        info[0] = s * inv_dt
        info[1] = sweeps
    else:
        v_out[:] = vf
    s = 0.0
    for k in range(nv):
        s += v_out[k] * v_out[k]
    return s


__all__ = [
    "GEOM3_COLUMNS",
    "SLIP_SCAN_ANGLES",
    "anchor_xy",
    "contact_geometry_3d",
    "step_geometry_3d",
    "local_3d",
    "solve_impulses_3d",
    "contact_step_3d",
]
