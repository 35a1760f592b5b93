"""Contact geometry and the velocity-level contact solver, written plainly (the reference of the compiled kernels).

Candidates. Every part that can touch the ground is a *candidate* point on one body:

* each leg's rolling arc (kind ``ARC``): the point of the rim circle (centre C fixed on the arc link, radius r)
  lowest along the ground normal n, i.e. C - r n projected into the rim's plane, while that point lies within the
  arc's angular span [pi/2 + zeta, 3 pi/2] (link-frame angle about C); outside the span the nearest end (the
  spring-joint end P_s or the free tip T) is the candidate. Kind ``CIRCLE`` is the R-SLIP idealisation: any
  point of the full circle may touch.
* fixed points (kind ``POINT``): the body box's four corners in the sagittal plane and the tail tip.

Rows. For an active candidate the solver gets three rows J_n = n^T J_p, J_t1 = t1^T J_p, J_t2 = t2^T J_p, with
J_p the world Jacobian of the material point of its body currently at p (from Pinocchio's WORLD joint Jacobians,
``data.J``: J_p = J_lin + J_ang x p over the body's supporting joints). Joint stops are one-sided joint-space rows.

Solver. Semi-implicit (Moreau-type) time stepping: the free velocity v_f = v + dt ABA(q, v, tau) is corrected by
impulses, v+ = v_f + M^-1 J^T lambda, with the Delassus matrix W = J M^-1 J^T. Per contact the normal
velocity must satisfy u_n >= target (speculative contact: -gap/dt for a gap that is still open, so the point
may close the gap within the step but not pass it; +erp * depth / dt to push out drift), lambda_n >= 0 and
complementarity; friction is Coulomb's cone |lambda_t| <= mu lambda_n with maximum dissipation (stick: u_t = 0;
slip: lambda_t on the cone, opposite to u_t). Projected Gauss-Seidel over contacts; in the sagittal plane the
per-contact 2x2 problem (n, t1) is solved exactly (separate / stick / slip forwards / slip backwards); in 3-D that
solve alternates with the lateral row t2, the tangential pair projected onto the friction disc. Restitution is
zero (plastic impacts).

Compliant ground (``StepScalars.ground_stiffness_n_per_m`` k > 0, damping c, per contact): the normal impulse is
the spring-damper's, lambda_n = dt (k (delta + delta+) / 2 + c delta_dot+), clipped at lambda_n >= 0, with the
penetrations delta = -gap now and delta+ = delta - dt u_n after the step: the spring at the step's middle
(trapezoidal, so the bounce is not damped numerically) and the damper at its end. Solved for u_n this is a soft
row of the same solver, u_n + eps lambda_n >= target with eps = 1 / (dt (dt k / 2 + c)) and
target = -k gap / (dt k / 2 + c) (the compliance adds eps to the row's Delassus diagonal; implicit, so stable at
any stiffness), complementary as before; a point with an open gap that stays above the ground over the step
(u_n >= -gap / dt) takes no impulse. Friction keeps its Coulomb cone on the soft normal impulse; there is no
Baumgarte correction (the spring is the restoring law).

Code. The plant runs the compiled kernels of :mod:`kangaroo_pin.sim.contact_kernels` every physics step. This
module is the same step written plainly with numpy and Pinocchio for one configuration:
:func:`candidate_geometry` (points, normals, gaps, rows from ``pin.getJointJacobian``), :func:`planar_coulomb_impulse`
(the exact per-contact solve), :func:`solve_contact_impulses` (PGS on W = J M^-1 J^T) and
:func:`reference_contact_step` (the whole step). ``tests/test_sim_contact.py`` checks that the kernels and this
reference agree; read this module to see what the kernels do. The reference covers the sagittal model (no lateral
row t2), which is the plant's default. The 3-D plant on the free-flyer root (ground h(x, y), the box's eight
corners, friction discs with a soft lateral row) runs :mod:`kangaroo_pin.sim.contact3d_kernels`, checked by
``tests/test_sim_3d.py`` against finite differences, Pinocchio's centroidal momentum and the sagittal plant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.sim.contact_kernels import ARC, CIRCLE, POINT, StepScalars
from kangaroo_pin.sim.terrain import Terrain


@dataclass(frozen=True)
class ContactCandidates:
    """The points that can touch the ground (CANDIDATE_NAMES order of the plant).

    Attributes:
        names: candidate names.
        joint_ids: the Pinocchio joint whose body carries each candidate.
        kinds: POINT, ARC or CIRCLE per candidate.
        local_points_m: (ncand, 3) each candidate's point in its joint frame (the rim centre for ARC / CIRCLE) [m].
        rim_radius_m: the rims' radius r [m].
        psi_lo_rad, psi_hi_rad: the arc's span in its link frame (angle about the rim centre) [rad].
    """

    names: tuple[str, ...]
    joint_ids: tuple[int, ...]
    kinds: tuple[int, ...]
    local_points_m: np.ndarray
    rim_radius_m: float
    psi_lo_rad: float
    psi_hi_rad: float


@dataclass(frozen=True)
class CandidateGeometry:
    """Where each candidate is and how it moves, at one configuration (world frame, SI units).

    Attributes:
        points_m: (ncand, 3) contact points [m]; normals: (ncand, 3) ground normals at them.
        gaps_m: (ncand,) signed distances to the ground [m] (negative: penetration).
        rim_psi_rad: (ncand,) link-frame rim angle of the arc points [rad] (nan for fixed points).
        Jn, Jt1, Jt2: (ncand, nv) rows mapping v to the point's velocity along n, t1 = (n_z, 0, -n_x), t2 = y.
    """

    points_m: np.ndarray
    normals: np.ndarray
    gaps_m: np.ndarray
    rim_psi_rad: np.ndarray
    Jn: np.ndarray
    Jt1: np.ndarray
    Jt2: np.ndarray


@dataclass(frozen=True)
class ContactStepResult:
    """One contact step: the new state, each candidate's impulse (n, t1, t2) [N s], and which were rows."""

    q_next: np.ndarray
    v_next: np.ndarray
    impulses: np.ndarray
    active: np.ndarray


def _ground_at(terrain: Terrain, x_m: float) -> tuple[float, float]:
    """(height [m], slope [-]) of the ground under abscissa x; flat ground is evaluated at x = 0."""
    if terrain.is_flat:
        return terrain.flat_height_m, 0.0
    return terrain.height_m(x_m), terrain.slope(x_m)


def _rim_angle(R: np.ndarray, n: np.ndarray, kind: int, psi_lo: float, psi_hi: float) -> float:
    """Link-frame angle of the rim point lowest along -n, wrapped about the span's middle (clipped for ARC) [rad]."""
    down = R.T @ -n
    mid = 0.5 * (psi_lo + psi_hi)
    psi = math.atan2(down[2], down[0])
    psi = mid + (psi - mid + math.pi) % (2.0 * math.pi) - math.pi
    return min(max(psi, psi_lo), psi_hi) if kind == ARC else psi


def candidate_geometry(
    model: pin.Model, data: pin.Data, candidates: ContactCandidates, terrain: Terrain
) -> CandidateGeometry:
    """Points, normals, gaps and rows of every candidate; ``pin.computeJointJacobians(model, data, q)`` first."""
    n_c = len(candidates.names)
    points, normals = np.zeros((n_c, 3)), np.zeros((n_c, 3))
    gaps, psis = np.zeros(n_c), np.full(n_c, math.nan)
    Jn, Jt1, Jt2 = (np.zeros((n_c, model.nv)) for _ in range(3))
    for i, (jid, kind) in enumerate(zip(candidates.joint_ids, candidates.kinds)):
        R, t = data.oMi[jid].rotation, data.oMi[jid].translation
        anchor = t + R @ candidates.local_points_m[i]
        x_ground = 0.0 if terrain.is_flat else float(anchor[0])
        height, slope = _ground_at(terrain, x_ground)
        n = np.array([-slope, 0.0, 1.0]) / math.sqrt(1.0 + slope * slope)
        p = anchor
        if kind in (ARC, CIRCLE):
            psis[i] = _rim_angle(R, n, kind, candidates.psi_lo_rad, candidates.psi_hi_rad)
            p = anchor + R @ (candidates.rim_radius_m * np.array([math.cos(psis[i]), 0.0, math.sin(psis[i])]))
        J = pin.getJointJacobian(model, data, jid, pin.WORLD)  # spatial velocity at the world origin
        Jp = J[:3] - pin.skew(p) @ J[3:]  # velocity of the body's material point at p: v_o + omega x p
        points[i], normals[i] = p, n
        gaps[i] = n @ (p - np.array([x_ground, 0.0, height]))
        Jn[i], Jt1[i], Jt2[i] = n @ Jp, np.array([n[2], 0.0, -n[0]]) @ Jp, Jp[1]
    return CandidateGeometry(points, normals, gaps, psis, Jn, Jt1, Jt2)


def planar_coulomb_impulse(
    W2: np.ndarray, b: np.ndarray, target_n: float, mu: float, separation_n: float | None = None
) -> np.ndarray:
    """(lambda_n, lambda_t) [N s] of one planar contact with Delassus block W2 (2x2) and impulse-free velocity b.

    The contact must end with u_n >= target_n, lambda_n >= 0 (complementary) and Coulomb friction with maximum
    dissipation: stick (u_t = 0, |lambda_t| <= mu lambda_n), else slip on the cone opposite to u_t. A compliant
    contact passes W2 with its compliance added to W2[0, 0] and ``separation_n``, the normal velocity from which
    it takes no impulse (None: target_n, the rigid contact).
    """
    if b[0] >= (target_n if separation_n is None else separation_n):
        return np.zeros(2)  # separating: no impulse
    stick = np.linalg.solve(W2, np.array([target_n - b[0], -b[1]]))
    if stick[0] >= 0.0 and abs(stick[1]) <= mu * stick[0]:
        return stick
    for sign in (1.0, -1.0):
        ln = (target_n - b[0]) / (W2[0, 0] + sign * mu * W2[0, 1])
        ut = b[1] + W2[1, 0] * ln + W2[1, 1] * sign * mu * ln
        if ln >= 0.0 and sign * ut <= 1e-12 * (1.0 + abs(b[1])):
            return np.array([ln, sign * mu * ln])
    raise ParameterError("no Coulomb solution of a planar contact: the Delassus block is not positive definite")


def solve_contact_impulses(
    W: np.ndarray,
    u_free: np.ndarray,
    n_contacts: int,
    target_n: np.ndarray,
    target_stop: np.ndarray,
    mu: float,
    max_sweeps: int,
    tol: float,
    compliance_n: np.ndarray | None = None,
    separation_n: np.ndarray | None = None,
) -> np.ndarray:
    """Impulses lambda (2 per contact (n, t), then 1 per one-sided stop) by projected Gauss-Seidel.

    Args:
        W: Delassus matrix J M^-1 J^T of the rows (n, t) per contact, then the stops' rows.
        u_free: the rows' velocities J v_free.
        target_n, target_stop: lower bounds on the contacts' normal and the stops' row velocities.
        compliance_n, separation_n: per contact, a compliant ground's eps [m/(N s^2)] and no-impulse velocity
            [m/s] (None: rigid contacts).
    """
    lam = np.zeros(len(u_free))
    for _ in range(max_sweeps):
        lam_before = lam.copy()
        for c in range(n_contacts):
            rows = slice(2 * c, 2 * c + 2)
            b = u_free[rows] + W[rows] @ lam - W[rows, rows] @ lam[rows]  # this contact's velocity, own impulse out
            W2 = W[rows, rows].copy()
            sep = None
            if compliance_n is not None and separation_n is not None:
                W2[0, 0] += compliance_n[c]
                sep = float(separation_n[c])
            lam[rows] = planar_coulomb_impulse(W2, b, target_n[c], mu, sep)
        for s in range(len(target_stop)):
            r = 2 * n_contacts + s
            u = u_free[r] + W[r] @ lam
            lam[r] = max(lam[r] - (u - target_stop[s]) / W[r, r], 0.0)
        if np.max(np.abs(lam - lam_before)) <= tol * (1.0 + np.max(np.abs(lam))):
            break
    return lam


def _normal_targets(
    gaps_m: np.ndarray, scalars: StepScalars
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """(target, compliance, separation) of the active contacts' normal rows; (target, None, None) on rigid ground."""
    dt = scalars.dt_s
    k, c = scalars.ground_stiffness_n_per_m, scalars.ground_damping_ns_per_m
    if k <= 0.0:
        depth = np.maximum(-gaps_m - scalars.penetration_slop_m, 0.0)
        return np.where(gaps_m >= 0.0, -gaps_m / dt, scalars.erp * depth / dt), None, None
    den = 0.5 * dt * k + c
    target = -k * gaps_m / den
    separation = np.where(gaps_m > 0.0, np.minimum(-gaps_m / dt, target), target)
    return target, np.full(len(gaps_m), 1.0 / (dt * den)), separation


def reference_contact_step(
    model: pin.Model,
    data: pin.Data,
    q: np.ndarray,
    v: np.ndarray,
    tau: np.ndarray,
    candidates: ContactCandidates,
    scalars: StepScalars,
    terrain: Terrain,
) -> ContactStepResult:
    """One semi-implicit contact step from (q, v) under generalised torques tau [N m], written plainly.

    v_free = v + dt ABA(q, v, tau); rows for the candidates within the margin (now or, at their current normal
    speed, within two steps) and for the tail stops within their margin; v+ = v_free + M^-1 J^T lambda;
    q+ = q + dt v+ (the sagittal model's q is Euclidean).
    """
    if model.nq != model.nv:
        raise ParameterError("reference_contact_step covers the sagittal model (Euclidean q); got nq != nv")
    dt, it = scalars.dt_s, scalars.tail_q_index
    v_free = v + dt * pin.aba(model, data, q, v, tau)
    pin.computeJointJacobians(model, data, q)
    geo = candidate_geometry(model, data, candidates, terrain)
    closing = geo.gaps_m + 2.0 * dt * np.minimum(geo.Jn @ v, 0.0)
    active = (geo.gaps_m < scalars.contact_margin_m) | (closing < scalars.contact_margin_m)
    gaps = geo.gaps_m[active]
    target_n, compliance, separation = _normal_targets(gaps, scalars)
    rows = [r for i in np.flatnonzero(active) for r in (geo.Jn[i], geo.Jt1[i])]
    target_stop = []
    tail_rate = np.zeros(model.nv)
    tail_rate[scalars.tail_v_index] = 1.0
    for sign, gap in ((1.0, q[it] - scalars.tail_lower_rad), (-1.0, scalars.tail_upper_rad - q[it])):
        if gap - 2.0 * dt * max(-sign * v[scalars.tail_v_index], 0.0) < scalars.stop_margin_rad:
            rows.append(sign * tail_rate)
            target_stop.append(-gap / dt if gap >= 0.0 else scalars.erp * -gap / dt)
    impulses = np.zeros((len(candidates.names), 3))
    if not rows:
        return ContactStepResult(q + dt * v_free, v_free, impulses, active)
    J = np.array(rows)
    Minv = pin.computeMinverse(model, data, q)
    lam = solve_contact_impulses(
        J @ Minv @ J.T,
        J @ v_free,
        int(active.sum()),
        target_n,
        np.array(target_stop),
        scalars.friction_coefficient,
        scalars.max_solver_sweeps,
        scalars.solver_tolerance,
        compliance,
        separation,
    )
    v_next = v_free + Minv @ J.T @ lam
    impulses[active, :2] = lam[: 2 * int(active.sum())].reshape(-1, 2)
    return ContactStepResult(q + dt * v_next, v_next, impulses, active)


__all__ = [
    "POINT",
    "ARC",
    "CIRCLE",
    "ContactCandidates",
    "CandidateGeometry",
    "ContactStepResult",
    "candidate_geometry",
    "planar_coulomb_impulse",
    "solve_contact_impulses",
    "reference_contact_step",
]
