"""The contact step's compiled (numba) kernels: candidate geometry, active set, PGS impulse solve, the step.

What they compute is described in :mod:`kangaroo_pin.sim.contact`, which also holds a plain numpy/Pinocchio
version of the same step (:func:`kangaroo_pin.sim.contact.reference_contact_step`); ``tests/test_sim_contact.py``
checks that the two agree. These kernels are the fast path the plant runs every physics step: they take few,
packed arrays because numba's per-call dispatch cost grows with the number of arguments (~0.2 us each).

Array layouts:
    cand_int (ncand, 2) int64: the candidate's body index into H, its kind (:data:`POINT` / :data:`ARC` /
        :data:`CIRCLE`);
    P (N_STEP_SCALARS,) float64: the step's scalars, :class:`StepScalars` packed by :meth:`StepScalars.pack`
        (the index constants below say which number is what);
    terrain (3, ncand): anchor abscissa [m], ground height [m], ground slope [-] at the anchor;
    geom (ncand, 8): point x, y, z [m], normal x, y, z, gap [m], rim angle psi [rad];
    rows (3, ncand, nv): the Jacobian rows J_n, J_t1, J_t2.
"""

from __future__ import annotations

import math
from dataclasses import astuple, dataclass, fields
from typing import Any

import numba
import numpy as np

from kangaroo_pin import compile_notice

POINT: int = 0
"""Candidate kind: a point fixed on its body (body corners, tail tip)."""
ARC: int = 1
"""Candidate kind: the rolling arc, its contact point limited to the arc's angular span."""
CIRCLE: int = 2
"""Candidate kind: the R-SLIP idealisation, any point of the rim's full circle may touch."""


# ---------------------------------------------------------------- the step's scalars (the P array)
@dataclass(frozen=True)
class StepScalars:
    """The scalars of one contact step, in the order of the packed array ``P`` the kernels read.

    The kernels index ``P`` with the constants below (``P[DT_S]`` is ``dt_s``); :meth:`pack` and :meth:`unpack`
    convert, and ``tests/test_sim_contact.py`` checks that every field sits at its constant. Integer fields are
    stored as float64 (exact for these sizes) and read back with ``int()``.

    Attributes:
        rim_radius_m: rim radius r of the arcs [m].
        psi_lo_rad, psi_hi_rad: the arc's angular span in its link frame (spring end, tip end) [rad].
        dt_s: physics step [s].
        contact_margin_m: candidates closer than this become contact rows [m].
        tail_lower_rad, tail_upper_rad: the tail's stops [rad].
        stop_margin_rad: the tail within this of a stop gets a stop row [rad].
        tail_q_index, tail_v_index: the tail joint's index in q and in v.
        erp: fraction of a penetration removed per step [-].
        penetration_slop_m: penetration left uncorrected [m].
        friction_coefficient: Coulomb mu [-].
        max_solver_sweeps: PGS sweep limit.
        solver_tolerance: PGS convergence tolerance [-].
        clearance_accel_bound_m_per_s2: candidate acceleration bound of the clearance skip, 0 = no skip [m/s^2].
        clearance_tail_accel_bound_rad_per_s2: the tail's acceleration bound of the clearance skip [rad/s^2].
        ground_stiffness_n_per_m: normal stiffness k of a compliant ground per contact [N/m]; 0 = rigid ground.
        ground_damping_ns_per_m: normal damping c of the compliant ground per contact [N s/m].
    """

    rim_radius_m: float
    psi_lo_rad: float
    psi_hi_rad: float
    dt_s: float
    contact_margin_m: float
    tail_lower_rad: float
    tail_upper_rad: float
    stop_margin_rad: float
    tail_q_index: int
    tail_v_index: int
    erp: float
    penetration_slop_m: float
    friction_coefficient: float
    max_solver_sweeps: int
    solver_tolerance: float
    clearance_accel_bound_m_per_s2: float
    clearance_tail_accel_bound_rad_per_s2: float
    ground_stiffness_n_per_m: float = 0.0
    ground_damping_ns_per_m: float = 0.0

    def pack(self) -> np.ndarray:
        """The (N_STEP_SCALARS,) float64 array the kernels read."""
        return np.array(astuple(self), dtype=np.float64)

    @classmethod
    def unpack(cls, P: np.ndarray) -> StepScalars:
        """The record of a packed array (integer fields converted back to int)."""
        values: list[Any] = [
            int(x) if f.type in ("int", int) else float(x) for f, x in zip(fields(cls), P, strict=True)
        ]
        return cls(*values)


# indices into P, in the field order of StepScalars (numba reads module-level ints as compile-time constants)
RIM_RADIUS_M = 0
PSI_LO_RAD = 1
PSI_HI_RAD = 2
DT_S = 3
CONTACT_MARGIN_M = 4
TAIL_LOWER_RAD = 5
TAIL_UPPER_RAD = 6
STOP_MARGIN_RAD = 7
TAIL_Q_INDEX = 8
TAIL_V_INDEX = 9
ERP = 10
PENETRATION_SLOP_M = 11
FRICTION_COEFFICIENT = 12
MAX_SOLVER_SWEEPS = 13
SOLVER_TOLERANCE = 14
CLEARANCE_ACCEL_BOUND = 15
CLEARANCE_TAIL_ACCEL_BOUND = 16
GROUND_STIFFNESS = 17
GROUND_DAMPING = 18
N_STEP_SCALARS = 19

compile_notice.install()


@numba.njit(cache=True)
def anchor_abscissae(H: np.ndarray, cand_body: np.ndarray, cand_local: np.ndarray, x_out: np.ndarray) -> None:
    """World x of each candidate's anchor (the rim centre for arcs, the point itself otherwise) [m]."""
    for i in range(cand_body.shape[0]):
        b = cand_body[i]
        x = H[b, 0, 3]
        for j in range(3):
            x += H[b, 0, j] * cand_local[i, j]
        x_out[i] = x


@numba.njit(cache=True)
def contact_geometry(
    H: np.ndarray,
    J: np.ndarray,
    cand_body: np.ndarray,
    cand_kind: np.ndarray,
    cand_local: np.ndarray,
    mask: np.ndarray,
    rim_radius: float,
    psi_lo: float,
    psi_hi: float,
    x_anchor: np.ndarray,
    h: np.ndarray,
    s: np.ndarray,
    points: np.ndarray,
    normals: np.ndarray,
    gaps: np.ndarray,
    psi_out: np.ndarray,
    Jn: np.ndarray,
    Jt1: np.ndarray,
    Jt2: np.ndarray,
) -> None:
    """Candidate points, normals, gaps and Jacobian rows (see the module docstring).

    Args:
        H: (nb, 4, 4) world placements of the candidate bodies' joint frames.
        J: (6, nv) Pinocchio WORLD joint Jacobians (data.J after computeJointJacobians).
        mask: (nb, nv) 1.0 where a velocity column supports the body.
        x_anchor, h, s: per candidate, the abscissa where the ground was evaluated, its height and slope.
        psi_out: link-frame rim angle of an arc candidate's point (nan for points).
    """
    nv = J.shape[1]
    psi_mid = 0.5 * (psi_lo + psi_hi)
    for i in range(cand_body.shape[0]):
        b = cand_body[i]
        inv = 1.0 / math.sqrt(1.0 + s[i] * s[i])
        nx = -s[i] * inv
        nz = inv
        # body point (the centre for an arc) in world
        px = H[b, 0, 3]
        py = H[b, 1, 3]
        pz = H[b, 2, 3]
        for j in range(3):
            px += H[b, 0, j] * cand_local[i, j]
            py += H[b, 1, j] * cand_local[i, j]
            pz += H[b, 2, j] * cand_local[i, j]
        if cand_kind[i] == POINT:
            psi_out[i] = math.nan
        else:
            # -n in the link frame: R^T (-n)
            dx = -(H[b, 0, 0] * nx + H[b, 2, 0] * nz)
            dz = -(H[b, 0, 2] * nx + H[b, 2, 2] * nz)
            psi = math.atan2(dz, dx)
            while psi < psi_mid - math.pi:
                psi += 2.0 * math.pi
            while psi >= psi_mid + math.pi:
                psi -= 2.0 * math.pi
            if cand_kind[i] == ARC:
                if psi < psi_lo:
                    psi = psi_lo
                elif psi > psi_hi:
                    psi = psi_hi
            psi_out[i] = psi
            ox = rim_radius * math.cos(psi)
            oz = rim_radius * math.sin(psi)
            px += H[b, 0, 0] * ox + H[b, 0, 2] * oz
            py += H[b, 1, 0] * ox + H[b, 1, 2] * oz
            pz += H[b, 2, 0] * ox + H[b, 2, 2] * oz
        points[i, 0] = px
        points[i, 1] = py
        points[i, 2] = pz
        normals[i, 0] = nx
        normals[i, 1] = 0.0
        normals[i, 2] = nz
        gaps[i] = nx * (px - x_anchor[i]) + nz * (pz - h[i])
        # tangent t1 = (nz, 0, -nx) (along the ground, forwards), t2 = y
        for k in range(nv):
            if mask[b, k] == 0.0:
                Jn[i, k] = 0.0
                Jt1[i, k] = 0.0
                Jt2[i, k] = 0.0
                continue
            wx = J[3, k]
            wy = J[4, k]
            wz = J[5, k]
            vx = J[0, k] + wy * pz - wz * py
            vy = J[1, k] + wz * px - wx * pz
            vz = J[2, k] + wx * py - wy * px
            Jn[i, k] = nx * vx + nz * vz
            Jt1[i, k] = nz * vx - nx * vz
            Jt2[i, k] = vy


@numba.njit(cache=True)
def _local_2d(
    wnn: float, wnt: float, wtn: float, wtt: float, bn: float, bt: float, target: float, mu: float, sep: float
) -> tuple[float, float]:
    """Exact (lambda_n, lambda_t) of one planar contact given the velocity (bn, bt) without its impulse.

    No impulse when bn >= sep (the rigid ground: sep = target; a compliant one: the point stays above the ground,
    see :func:`normal_targets`); wnn includes a compliant contact's compliance."""
    if bn >= sep:
        return 0.0, 0.0
    rhs_n = target - bn
    if wtt <= 1e-14 or mu <= 0.0:
        return rhs_n / wnn, 0.0
    det = wnn * wtt - wnt * wtn
    if det > 1e-14 * (wnn * wtt):
        ln = (rhs_n * wtt + wnt * bt) / det
        lt = (-bt * wnn - wtn * rhs_n) / det
        if ln >= 0.0 and abs(lt) <= mu * ln:
            return ln, lt
    for k in range(2):
        sgn = 1.0 if k == 0 else -1.0
        den = wnn + sgn * mu * wnt
        if den <= 0.0:
            continue
        ln = rhs_n / den
        if ln < 0.0:
            continue
        ut = bt + wtn * ln + wtt * sgn * mu * ln
        if sgn * ut <= 1e-12 * (1.0 + abs(bt)):
            return ln, sgn * mu * ln
    ln = max(0.0, rhs_n / wnn)
    lt = -(bt + wtn * ln) / wtt
    lim = mu * ln
    lt = min(max(lt, -lim), lim)
    return ln, lt


@numba.njit(cache=True)
def _stacked_rows(
    act: np.ndarray,
    Jn: np.ndarray,
    Jt1: np.ndarray,
    Jt2: np.ndarray,
    lim_col: np.ndarray,
    lim_sign: np.ndarray,
    nv: int,
) -> np.ndarray:
    """The solver's rows: (n, t1, t2) of each active candidate, then the joint-stop rows sign * e_col."""
    nc = act.shape[0]
    nl = lim_col.shape[0]
    Jall = np.zeros((3 * nc + nl, nv))
    for c in range(nc):
        i = act[c]
        for k in range(nv):
            Jall[3 * c, k] = Jn[i, k]
            Jall[3 * c + 1, k] = Jt1[i, k]
            Jall[3 * c + 2, k] = Jt2[i, k]
    for l in range(nl):
        Jall[3 * nc + l, lim_col[l]] = lim_sign[l]
    return Jall


@numba.njit(cache=True)
def _lateral_contact_impulse(
    W: np.ndarray,
    u: np.ndarray,
    lam: np.ndarray,
    a: int,
    bn: float,
    bt: float,
    target: float,
    mu: float,
    eps: float,
    sep: float,
) -> tuple[float, float, float]:
    """3-D contact (rows a, a + 1, a + 2 = n, t1, t2): the exact planar (n, t1) solve with t2's impulse held,
    alternated with t2's own row, the tangential pair projected onto the friction disc."""
    bs = u[a + 2] - W[a + 2, a] * lam[a] - W[a + 2, a + 1] * lam[a + 1] - W[a + 2, a + 2] * lam[a + 2]
    n0, n1, n2 = lam[a], lam[a + 1], lam[a + 2]
    for _ in range(6):
        n0, n1 = _local_2d(
            W[a, a] + eps,
            W[a, a + 1],
            W[a + 1, a],
            W[a + 1, a + 1],
            bn + W[a, a + 2] * n2,
            bt + W[a + 1, a + 2] * n2,
            target,
            mu,
            sep,
        )
        n2 = -(bs + W[a + 2, a] * n0 + W[a + 2, a + 1] * n1) / W[a + 2, a + 2]
        norm = math.sqrt(n1 * n1 + n2 * n2)
        if norm > mu * n0:
            f = mu * n0 / norm if norm > 0.0 else 0.0
            n1 *= f
            n2 *= f
    return n0, n1, n2


@numba.njit(cache=True)
def _stop_sweep(
    W: np.ndarray,
    u: np.ndarray,
    lam: np.ndarray,
    first: int,
    lim_target: np.ndarray,
    lim_lo: np.ndarray,
    lim_hi: np.ndarray,
    dmax: float,
    lmax: float,
) -> tuple[float, float]:
    """Gauss-Seidel over the joint-stop rows (from row ``first``), updating lam and u in place; returns the
    sweep's (largest impulse change, largest impulse) including the contacts' ``dmax``, ``lmax``."""
    m = u.shape[0]
    for l in range(lim_target.shape[0]):
        a = first + l
        new = lam[a] - (u[a] - lim_target[l]) / W[a, a]
        new = min(max(new, lim_lo[l]), lim_hi[l])
        d = new - lam[a]
        if d != 0.0:
            for r in range(m):
                u[r] += W[r, a] * d
        lam[a] = new
        dmax = max(dmax, abs(d))
        lmax = max(lmax, abs(new))
    return dmax, lmax


@numba.njit(cache=True)
def solve_impulses(
    Minv: np.ndarray,
    v_free: np.ndarray,
    act: np.ndarray,
    Jn: np.ndarray,
    Jt1: np.ndarray,
    Jt2: np.ndarray,
    target_n: np.ndarray,
    eps_n: np.ndarray,
    sep_n: np.ndarray,
    mu: float,
    lim_col: np.ndarray,
    lim_sign: np.ndarray,
    lim_target: np.ndarray,
    lim_lo: np.ndarray,
    lim_hi: np.ndarray,
    v_out: np.ndarray,
    lam_c: np.ndarray,
    lam_l: np.ndarray,
    max_iter: int,
    tol: float,
) -> int:
    """Contact and stop impulses by projected Gauss-Seidel on the Delassus matrix; v_out = v_free + M^-1 J^T lambda.

    Args:
        act: indices of the active candidates (rows of Jn/Jt1/Jt2, target_n, eps_n, sep_n).
        target_n, eps_n, sep_n: per candidate, the normal row's bound u_n + eps_n lambda_n >= target_n, its
            compliance eps_n [m/(N s^2)] (0: rigid) and the velocity at or above which it takes no impulse.
        lim_col, lim_sign, lim_target, lim_lo, lim_hi: joint-space rows sign * e_col with sign * v >= target
            (one-sided stop: lo = 0, hi = inf; a bilateral lock: lo = -inf, hi = inf).
        lam_c: (len(act), 3) impulses (n, t1, t2) [N s]; lam_l: stop impulses [N m s].
    Returns:
        the number of sweeps used (max_iter + 1 if not converged).
    """
    nv = v_free.shape[0]
    nc = act.shape[0]
    nl = lim_col.shape[0]
    Jall = _stacked_rows(act, Jn, Jt1, Jt2, lim_col, lim_sign, nv)
    MJt = Minv @ Jall.T
    W = Jall @ MJt
    u = Jall @ v_free
    m = u.shape[0]
    lam = np.zeros(m)
    sweeps = max_iter + 1
    u_start = np.empty(m)
    # (the per-contact work stays in this loop: a compiled helper taking the arrays would pay numba's reference
    # counting on every call, ~20 % of the step)
    for it in range(max_iter):
        dmax = 0.0
        lmax = 0.0
        for r in range(m):
            u_start[r] = u[r]
        for c in range(nc):
            a = 3 * c
            # this contact's velocity without its own impulse, then its new impulse with the others held
            bn = u[a] - W[a, a] * lam[a] - W[a, a + 1] * lam[a + 1] - W[a, a + 2] * lam[a + 2]
            bt = u[a + 1] - W[a + 1, a] * lam[a] - W[a + 1, a + 1] * lam[a + 1] - W[a + 1, a + 2] * lam[a + 2]
            old0, old1, old2 = lam[a], lam[a + 1], lam[a + 2]
            i = act[c]
            if W[a + 2, a + 2] <= 1e-12 * (W[a, a] + 1e-300):  # planar: no lateral row
                n0, n1 = _local_2d(
                    W[a, a] + eps_n[i], W[a, a + 1], W[a + 1, a], W[a + 1, a + 1], bn, bt, target_n[i], mu, sep_n[i]
                )
                n2 = 0.0
            else:
                n0, n1, n2 = _lateral_contact_impulse(W, u, lam, a, bn, bt, target_n[i], mu, eps_n[i], sep_n[i])
            d0, d1, d2 = n0 - old0, n1 - old1, n2 - old2
            if d0 != 0.0 or d1 != 0.0 or d2 != 0.0:
                for r in range(m):
                    u[r] += W[r, a] * d0 + W[r, a + 1] * d1 + W[r, a + 2] * d2
            lam[a], lam[a + 1], lam[a + 2] = n0, n1, n2
            dmax = max(dmax, abs(d0), abs(d1), abs(d2))
            lmax = max(lmax, abs(n0))
        if nl > 0:
            dmax, lmax = _stop_sweep(W, u, lam, 3 * nc, lim_target, lim_lo, lim_hi, dmax, lmax)
        # converged when the impulses stop changing, or the contact velocities do (redundant contacts, e.g. a
        # body lying on two corners and two arcs, leave an internal impulse the velocities do not see)
        du = 0.0
        umax = 0.0
        for r in range(m):
            du = max(du, abs(u[r] - u_start[r]))
            umax = max(umax, abs(u[r]))
        if dmax <= tol * (1.0 + lmax) or (it > 0 and du <= tol * (1.0 + umax)):
            sweeps = it + 1
            break
    dv = MJt @ lam
    for k in range(nv):
        v_out[k] = v_free[k] + dv[k]
    for c in range(nc):
        lam_c[c, 0] = lam[3 * c]
        lam_c[c, 1] = lam[3 * c + 1]
        lam_c[c, 2] = lam[3 * c + 2]
    for l in range(nl):
        lam_l[l] = lam[3 * nc + l]
    return sweeps


@numba.njit(cache=True)
def step_geometry(
    H: np.ndarray,
    J: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    cand_int: np.ndarray,
    cand_local: np.ndarray,
    mask: np.ndarray,
    P: np.ndarray,
    terrain: np.ndarray,
    geom: np.ndarray,
    rows: np.ndarray,
    act_out: np.ndarray,
    flags_out: np.ndarray,
) -> int:
    """Candidate geometry and rows, the active set and the tail-stop flags of one step; returns the active count.

    flags_out: [0], [1] the tail is near its lower / upper stop; [2] the number of following steps that certainly
    need no contact or stop row (the plant may skip this evaluation for them).
    """
    contact_geometry(
        H,
        J,
        cand_int[:, 0],
        cand_int[:, 1],
        cand_local,
        mask,
        P[RIM_RADIUS_M],
        P[PSI_LO_RAD],
        P[PSI_HI_RAD],
        terrain[0],
        terrain[1],
        terrain[2],
        geom[:, 0:3],
        geom[:, 3:6],
        geom[:, 6],
        geom[:, 7],
        rows[0],
        rows[1],
        rows[2],
    )
    dt = P[DT_S]
    n = select_active(geom[:, 6], rows[0], v, dt, P[CONTACT_MARGIN_M], act_out)
    iq = int(P[TAIL_Q_INDEX])
    iv = int(P[TAIL_V_INDEX])
    lo_gap = q[iq] - P[TAIL_LOWER_RAD]
    hi_gap = P[TAIL_UPPER_RAD] - q[iq]
    flags_out[0] = 1 if lo_gap + 2.0 * dt * min(v[iv], 0.0) < P[STOP_MARGIN_RAD] else 0
    flags_out[1] = 1 if hi_gap - 2.0 * dt * max(v[iv], 0.0) < P[STOP_MARGIN_RAD] else 0
    # how many further steps certainly stay clear of the ground and the stops (flags_out[2]; flat ground only):
    # every candidate closes its gap at most at |J_n v| + A t, the tail at |qdot| + B t (A, B: the clearance bounds)
    flags_out[2] = 0
    if n == 0 and flags_out[0] == 0 and flags_out[1] == 0 and P[CLEARANCE_ACCEL_BOUND] > 0.0:
        t_clear = 1e9
        accel = P[CLEARANCE_ACCEL_BOUND]
        tail_accel = P[CLEARANCE_TAIL_ACCEL_BOUND]
        for i in range(geom.shape[0]):
            vn = 0.0
            for k in range(v.shape[0]):
                vn += rows[0, i, k] * v[k]
            t_clear = min(t_clear, _time_to_close(geom[i, 6] - P[CONTACT_MARGIN_M], max(-vn, 0.0), accel))
        vt = v[iv]
        t_clear = min(t_clear, _time_to_close(lo_gap - P[STOP_MARGIN_RAD], max(-vt, 0.0), tail_accel))
        t_clear = min(t_clear, _time_to_close(hi_gap - P[STOP_MARGIN_RAD], max(vt, 0.0), tail_accel))
        k_clear = int(t_clear / dt) - 2
        flags_out[2] = max(0, min(k_clear, 1000))
    return n


@numba.njit(cache=True)
def _time_to_close(gap: float, speed: float, accel: float) -> float:
    """Smallest t >= 0 with speed t + accel t^2 / 2 = gap (0 if the gap is already closed)."""
    if gap <= 0.0:
        return 0.0
    return 2.0 * gap / (speed + math.sqrt(speed * speed + 2.0 * accel * gap))


@numba.njit(cache=True)
def normal_targets(
    gaps: np.ndarray, act: np.ndarray, P: np.ndarray, target: np.ndarray, eps: np.ndarray, sep: np.ndarray
) -> None:
    """Each active candidate's normal row: u_n + eps lambda_n >= target, no impulse while u_n >= sep.

    Rigid ground (P[GROUND_STIFFNESS] = 0): eps = 0, sep = target = -gap / dt for an open gap (speculative
    contact), erp * depth / dt beyond the slop to push out a penetration. Compliant ground (stiffness k, damping c
    per contact): the impulse is the spring-damper's lambda = dt (k (delta + delta+) / 2 + c delta_dot+), the
    spring at the step's middle (trapezoidal: no numerical damping of the bounce) and the damper at its end, with
    the penetrations delta = -gap and delta+ = delta - dt u_n; this gives eps = 1 / (dt (dt k / 2 + c)) and
    target = -k gap / (dt k / 2 + c) (implicit, stable at any k); for an open gap sep = min(-gap / dt, target)
    (a point that stays above the ground over the step takes no impulse), else sep = target.
    """
    dt = P[DT_S]
    inv_dt = 1.0 / dt
    k = P[GROUND_STIFFNESS]
    for c in range(act.shape[0]):
        i = act[c]
        g = gaps[i]
        if k > 0.0:
            den = 0.5 * dt * k + P[GROUND_DAMPING]
            target[i] = -k * g / den
            eps[i] = 1.0 / (dt * den)
            sep[i] = min(-g * inv_dt, target[i]) if g > 0.0 else target[i]
        else:
            if g >= 0.0:
                target[i] = -g * inv_dt
            else:
                target[i] = P[ERP] * max(-g - P[PENETRATION_SLOP_M], 0.0) * inv_dt
            eps[i] = 0.0
            sep[i] = target[i]


@numba.njit(cache=True)
def contact_step(
    Minv: np.ndarray,
    q: np.ndarray,
    v: np.ndarray,
    a: np.ndarray,
    geom: np.ndarray,
    rows: np.ndarray,
    act_all: np.ndarray,
    nact: int,
    flags: np.ndarray,
    P: np.ndarray,
    q_out: np.ndarray,
    v_out: np.ndarray,
    impulses_out: np.ndarray,
    info: np.ndarray,
) -> float:
    """Semi-implicit step with impulses: v_f = v + dt a; v+ = v_f + M^-1 J^T lambda; q+ = q + dt v+ (Euclidean q).

    impulses_out (ncand, 3): (n, t1, t2) impulses of every candidate [N s] (0 if not active).
    info: [0] mean tail-stop torque over the step [N m], [1] PGS sweeps.
    Returns |v+|^2 (nan if q+ or v+ is not finite), for the runaway check.
    """
    dt = P[DT_S]
    nv = v.shape[0]
    vf = np.empty(nv)
    for k in range(nv):
        vf[k] = v[k] + dt * a[k]
    ncand = geom.shape[0]
    for i in range(ncand):
        impulses_out[i, 0] = 0.0
        impulses_out[i, 1] = 0.0
        impulses_out[i, 2] = 0.0
    nl = flags[0] + flags[1]
    info[0] = 0.0
    info[1] = 0.0
    if nact > 0 or nl > 0:
        act = act_all[:nact]
        inv_dt = 1.0 / dt
        erp = P[ERP]
        target = np.zeros(ncand)
        eps = np.zeros(ncand)
        sep = np.zeros(ncand)
        normal_targets(geom[:, 6], act, P, target, eps, sep)
        lim_col = np.empty(nl, dtype=np.int64)
        lim_sign = np.empty(nl)
        lim_target = np.empty(nl)
        lim_lo = np.zeros(nl)
        lim_hi = np.full(nl, np.inf)
        iq = int(P[TAIL_Q_INDEX])
        k = 0
        for side in range(2):
            if flags[side] == 0:
                continue
            gap = q[iq] - P[TAIL_LOWER_RAD] if side == 0 else P[TAIL_UPPER_RAD] - q[iq]
            lim_col[k] = int(P[TAIL_V_INDEX])
            lim_sign[k] = 1.0 if side == 0 else -1.0
            lim_target[k] = -gap * inv_dt if gap >= 0.0 else erp * (-gap) * inv_dt
            k += 1
        lam_c = np.zeros((nact, 3))
        lam_l = np.zeros(nl)
        sweeps = solve_impulses(
            Minv,
            vf,
            act,
            rows[0],
            rows[1],
            rows[2],
            target,
            eps,
            sep,
            P[FRICTION_COEFFICIENT],
            lim_col,
            lim_sign,
            lim_target,
            lim_lo,
            lim_hi,
            v_out,
            lam_c,
            lam_l,
            int(P[MAX_SOLVER_SWEEPS]),
            P[SOLVER_TOLERANCE],
        )
        for c in range(nact):
            i = act[c]
            impulses_out[i, 0] = lam_c[c, 0]
            impulses_out[i, 1] = lam_c[c, 1]
            impulses_out[i, 2] = lam_c[c, 2]
        s = 0.0
        for l in range(nl):
            s += lam_l[l] * lim_sign[l]
        info[0] = s * inv_dt
        info[1] = sweeps
    else:
        for k in range(nv):
            v_out[k] = vf[k]
    s = 0.0
    for k in range(nv):
        q_out[k] = q[k] + dt * v_out[k]
        s += v_out[k] * v_out[k] + 0.0 * q_out[k]
    return s


@numba.njit(cache=True)
def select_active(
    gaps: np.ndarray, Jn: np.ndarray, v: np.ndarray, dt: float, margin: float, act_out: np.ndarray
) -> int:
    """Candidates whose gap is, or may become within two steps, smaller than ``margin``; returns their count."""
    n = 0
    for i in range(gaps.shape[0]):
        vn = 0.0
        for k in range(v.shape[0]):
            vn += Jn[i, k] * v[k]
        pred = gaps[i] + 2.0 * dt * min(vn, 0.0)
        if gaps[i] < margin or pred < margin:
            act_out[n] = i
            n += 1
    return n


@numba.njit(cache=True)
def pack_placements(
    R0: np.ndarray,
    t0: np.ndarray,
    R1: np.ndarray,
    t1: np.ndarray,
    R2: np.ndarray,
    t2: np.ndarray,
    R3: np.ndarray,
    t3: np.ndarray,
    H: np.ndarray,
) -> None:
    """Copy four (rotation, translation) pairs (views of Pinocchio's data.oMi) into H (4, 4, 4)."""
    for b in range(4):
        if b == 0:
            R, t = R0, t0
        elif b == 1:
            R, t = R1, t1
        elif b == 2:
            R, t = R2, t2
        else:
            R, t = R3, t3
        for i in range(3):
            for j in range(3):
                H[b, i, j] = R[i, j]
            H[b, i, 3] = t[i]


@numba.njit(cache=True)
def pack_placement_table(T: np.ndarray, bodies: np.ndarray, H: np.ndarray) -> None:
    """H[b] = the placement of joint bodies[b] from ``T`` (njoints, 12), a strided view of Pinocchio's data.oMi
    (each SE3 its column-major rotation, then its translation: :func:`placement_table`); the same copies as
    :func:`pack_placements`, from one array argument instead of eight."""
    for b in range(bodies.shape[0]):
        row = bodies[b]
        for i in range(3):
            for j in range(3):
                H[b, i, j] = T[row, 3 * j + i]
            H[b, i, 3] = T[row, 9 + i]


def placement_table(data: Any, njoints: int) -> np.ndarray | None:
    """A (njoints, 12) view of ``data.oMi``'s memory (Pinocchio keeps the SE3s in one std::vector: per joint the
    3 x 3 rotation column-major, then the translation, 96 bytes apart), or None when the views of the placements do
    not lie that way (another Pinocchio build): then the plant packs from the views (:func:`pack_placements`).
    The view lives as long as ``data`` and sees every update Pinocchio makes in place."""
    R0 = data.oMi[0].rotation
    item = R0.itemsize
    base = R0.__array_interface__["data"][0]
    for k in range(njoints):
        R, t = data.oMi[k].rotation, data.oMi[k].translation
        if (
            R.__array_interface__["data"][0] != base + k * 12 * item
            or R.strides != (item, 3 * item)
            or t.__array_interface__["data"][0] != base + (k * 12 + 9) * item
            or t.strides != (item,)
        ):
            return None
    return np.lib.stride_tricks.as_strided(R0, shape=(njoints, 12), strides=(12 * item, item), writeable=False)


__all__ = [
    "pack_placement_table",
    "placement_table",
    "POINT",
    "ARC",
    "CIRCLE",
    "StepScalars",
    "N_STEP_SCALARS",
    "anchor_abscissae",
    "contact_geometry",
    "solve_impulses",
    "normal_targets",
    "select_active",
    "step_geometry",
    "contact_step",
    "pack_placements",
]
