"""The 3-D plant on the free-flyer root: converging PGS with a unique lateral split, straight running against the
sagittal plant, energy and centroidal momentum in flight, rolling without slip, the contact Jacobians against
finite differences, a rolled drop, and the height field h(x, y)."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.samples import MotorCommand
from kangaroo_pin.sim import contact3d_kernels as c3
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig
from kangaroo_pin.sim.contact_kernels import ARC, POINT, normal_targets
from kangaroo_pin.sim.initial import DropCondition, touchdown_state
from kangaroo_pin.sim.plant import CANDIDATE_NAMES_3D, Plant, PlantConfig
from kangaroo_pin.sim.stance import run_stance
from kangaroo_pin.sim.terrain import PlaneGround, SumOfSinesGround, SumOfSinesGround2D

V, ALPHA, BETA = 1.5, math.radians(44.0), math.radians(58.0)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def ff():
    return load_robot(root="free-flyer")


def free_flyer_state(ff, q_sag, v_sag, *, yaw=0.0, roll=0.0, y=0.0, v_lateral=0.0):
    """The free-flyer state of a sagittal (q, v), turned by ``yaw`` about z through the origin and rolled by
    ``roll`` about the body's x, at lateral offset ``y`` with a lateral velocity [m/s] (world)."""
    x, z, pitch = (float(a) for a in q_sag[:3])
    R = pin.utils.rpyToMatrix(roll, pitch, yaw)
    Rz = pin.utils.rpyToMatrix(0.0, 0.0, yaw)
    q = ff.nominal_configuration()
    q[:3] = Rz @ np.array([x, y, z])
    q[3:7] = pin.Quaternion(R).coeffs()
    q[7:] = q_sag[3:]
    v = np.zeros(ff.nv)
    v_world = Rz @ np.array([v_sag[0], v_lateral, v_sag[1]])
    w_world = Rz @ np.array([0.0, v_sag[2], 0.0])
    v[0:3], v[3:6] = R.T @ v_world, R.T @ w_world  # the free flyer's velocity is in the body frame
    v[6:] = v_sag[3:]
    return q, v


def rpy(q):
    return pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())


def com_velocity(plant):
    """World COM velocity [m/s] from Pinocchio's centroidal momentum."""
    h = pin.computeCentroidalMomentum(plant.model, plant.data, plant.q, plant.v)
    return np.array(h.linear) / pin.computeTotalMass(plant.model)


# ---------------------------------------------------------------- the solver: convergence and a unique split
def _slope_stance(robot, ff, cfg, tilt=0.1):
    """A stance across a slope h = tilt y, the body rolled to stand square to it: the legs carry the slope's
    lateral pull by friction."""
    q0, v0 = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.01)
    plant = Plant(ff, cfg, terrain=PlaneGround(slope_y=tilt))
    plant.set_state(*free_flyer_state(ff, q0, v0, roll=math.atan(tilt)))
    return plant


def _solve_at(plant, order):
    """The contact impulses of the plant's next step, the active contacts taken in ``order`` (a permutation);
    also the step's Delassus matrix W, impulse-free row velocities and normal targets (rows n, t1, t2 per
    contact in ``order``)."""
    m, d, dt = plant.model, plant.data, plant.dt
    nact = plant._geometry_and_classify(plant.q, plant.v)
    act = plant._act[:nact][order].copy()
    a = pin.aba(m, d, plant.q, plant.v, plant._torques(plant.q, plant.v))
    Minv = pin.computeMinverse(m, d, plant.q).copy()
    nc = len(plant.candidate_names)
    target, eps, sep = np.zeros(nc), np.zeros(nc), np.zeros(nc)
    normal_targets(plant.gaps, act, plant._P, target, eps, sep)
    lam = np.zeros((nact, 3))
    v_free = plant.v + dt * a
    sweeps = c3.solve_impulses_3d(
        Minv,
        v_free,
        act,
        plant._rows,
        target,
        eps,
        sep,
        plant.config.friction_coefficient,
        plant.config.lateral_compliance_ratio,
        np.zeros(0, dtype=np.int64),
        np.zeros(0),
        np.zeros(0),
        np.zeros(m.nv),
        lam,
        np.zeros(0),
        plant.config.max_solver_sweeps,
        plant.config.solver_tolerance,
    )
    J = np.array([plant._rows[r, i] for i in act for r in range(3)])
    return lam, sweeps, J @ Minv @ J.T, J @ v_free, target[act]


def test_pgs_converges_in_stance_with_a_unique_lateral_split(robot, ff):
    """Two legs on a sideways slope carry its pull by lateral friction: PGS stops well below its sweep limit in
    every step, and the impulses are the unique solution of the soft rows: the same whichever order the
    contacts are swept in, and with both sticking the solution of (W + E) lambda = (target_n, 0, 0) - u_free,
    E = diag(0, 0, rho W_t2t2) per contact (the rigid rows' W alone is near singular there)."""
    cfg = PlantConfig()
    rho = cfg.lateral_compliance_ratio
    plant = _slope_stance(robot, ff, cfg)
    sweeps, checked = [], 0
    while plant.t < 0.2:
        if plant.t > 0.02 and np.sum(plant.gaps[:2] < 1e-4) == 2 and checked < 5:
            lam, _, W, u_free, target = _solve_at(plant, [0, 1])
            lam_ba, *_ = _solve_at(plant, [1, 0])
            assert np.allclose(lam, lam_ba[::-1], rtol=0, atol=1e-7 * lam[:, 0].max())
            inside = np.hypot(lam[:, 1], lam[:, 2]) < 0.99 * cfg.friction_coefficient * lam[:, 0]
            if np.all(lam[:, 0] > 0.0) and np.all(inside):
                E = np.diag([0.0, 0.0, rho * W[2, 2], 0.0, 0.0, rho * W[5, 5]])
                rhs = np.array([target[0], 0.0, 0.0, target[1], 0.0, 0.0]) - u_free
                assert np.allclose(lam.ravel(), np.linalg.solve(W + E, rhs), rtol=1e-6, atol=1e-12)
                assert np.linalg.cond(W[np.ix_([2, 5], [2, 5])]) > 100.0  # the legs' lateral rows: near parallel
                assert abs(lam[0, 2] + lam[1, 2]) > 1e-3  # [N s]: they carry the slope's pull
                checked += 1
        plant.step()
        if plant.last_step_contact:
            sweeps.append(plant.solver_sweeps)
    assert checked == 5
    assert len(sweeps) > 100 and max(sweeps) <= 60 < cfg.max_solver_sweeps


def test_the_per_contact_disc_solve_satisfies_the_contact_conditions():
    """local_3d on 400 random contacts (positive definite blocks, velocities, targets, mu): lambda_n >= 0,
    u_n >= target with complementarity, |lambda_t| <= mu lambda_n, stick (u_t = 0) inside the disc and on its rim
    the tangential velocity opposite to the friction impulse (maximum dissipation). Blocks whose normal-tangential
    coupling could make a slipping contact's normal row lose its push (mu |W_nt| >= W_nn, Painleve's case, where
    no such solution need exist and the solve falls back to the normal row with the friction clipped) are drawn
    again."""
    rng = np.random.default_rng(11)
    out = np.zeros(3)
    slips = 0
    for _ in range(400):
        while True:
            L = rng.normal(size=(3, 3))
            A = L @ L.T + 0.05 * np.eye(3)
            mu = float(rng.uniform(0.1, 1.5))
            if mu * np.linalg.norm(A[0, 1:]) < A[0, 0]:
                break
        b = rng.normal(size=3)
        target = float(rng.uniform(-0.5, 0.5))
        c3.local_3d(A, b, target, mu, target, out)
        u = b + A @ out
        tol = 1e-9 * (1.0 + np.abs(b).max())
        assert out[0] >= 0.0 and u[0] >= target - tol and out[0] * (u[0] - target) <= tol * (1.0 + out[0])
        lt, ut = out[1:], u[1:]
        assert np.linalg.norm(lt) <= mu * out[0] * (1.0 + 1e-12) + 1e-15
        if np.linalg.norm(lt) < mu * out[0] * (1.0 - 1e-9):
            assert np.abs(ut).max() <= tol
        elif out[0] > 1e-9:
            slips += 1
            assert abs(lt[0] * ut[1] - lt[1] * ut[0]) <= 1e-7 * np.linalg.norm(lt) * (1.0 + np.linalg.norm(ut))
            assert lt @ ut <= tol * np.linalg.norm(lt)
    assert slips > 50


# ---------------------------------------------------------------- straight running against the sagittal plant
@dataclass
class StanceFigures:
    """One stance: first and last arc push [s], lift-off angle (rim centre -> hip) [rad], COM speed along x."""

    touchdown_s: float
    liftoff_s: float
    liftoff_angle_rad: float
    liftoff_speed_m_per_s: float


def _hop(plant, hip_frame, arc_frame, T=0.6, clear_steps=40):
    """Run ``plant`` for T [s] under the same commands on both legs (3 V on the hips while an arc pushes; in flight
    a PD law on the left hip angle back to -0.77 rad; the tail at 0 V), to the first body or tail contact.
    Returns the stances (first arc push to the last one before ``clear_steps`` steps clear) with their figures at
    lift-off."""
    ih, vh = plant.robot.q_index("hip_left"), plant.robot.v_index("hip_left")
    m, d = plant.model, plant.data
    out, td, last, clear = [], None, None, 0
    while plant.t < T and not np.any(plant.contact_impulses[2:, 0] > 0.0):
        if td is not None:
            u = 3.0
        else:
            u = float(np.clip(20.0 * (-0.77 - plant.q[ih]) - plant.v[vh], -24.0, 24.0))
        plant.set_voltages(np.array([u, u, 0.0]))
        plant.step()
        if np.any(plant.contact_impulses[:2, 0] > 0.0):
            td = plant.t if td is None else td
            clear = 0
            pin.forwardKinematics(m, d, plant.q)
            hip = pin.updateFramePlacement(m, d, hip_frame).translation
            c = pin.updateFramePlacement(m, d, arc_frame).translation
            last = (plant.t, math.atan2(hip[2] - c[2], hip[0] - c[0]), float(com_velocity(plant)[0]))
        elif td is not None:
            clear += 1
            if clear == clear_steps:
                out.append(StanceFigures(td, *last))
                td = None
    return out


def test_straight_running_matches_the_sagittal_plant(robot, ff):
    """The same hip and tail commands on both legs of both plants over two strides: stance time, lift-off angle
    and forward speed within 1 % of the sagittal plant's, the 3-D robot's roll, yaw and lateral drift ~0."""
    q0, v0 = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.01)
    ps, pf = Plant(robot), Plant(ff)
    ps.set_state(q0, v0)
    pf.set_state(*free_flyer_state(ff, q0, v0))
    sag = _hop(ps, robot.frame_id("rod_left"), robot.frame_id("arc_centre_left"))
    f3d = _hop(pf, ff.frame_id("rod_left"), ff.frame_id("arc_centre_left"))
    assert len(sag) >= 2 and len(f3d) == len(sag)
    for s, f in zip(sag, f3d):
        assert f.liftoff_s - f.touchdown_s == pytest.approx(s.liftoff_s - s.touchdown_s, rel=0.01)
        assert f.liftoff_angle_rad == pytest.approx(s.liftoff_angle_rad, rel=0.01)
        assert f.liftoff_speed_m_per_s == pytest.approx(s.liftoff_speed_m_per_s, rel=0.01)
    assert abs(float(pf.q[1])) < 1e-6  # lateral drift [m]
    assert np.abs(rpy(pf.q)[[0, 2]]).max() < 1e-6  # roll and yaw [rad]
    assert pf.q[0] == pytest.approx(ps.q[0], rel=0.01)


def test_a_turned_stance_is_the_same_stance(robot, ff):
    """On flat ground the 3-D plant does not care where the robot heads: a stance turned by 30 deg about z
    gives the unturned stance's time, lift-off angle and speed (to 1e-6), the path turned with it."""
    q0, v0 = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.01)
    res = []
    for yaw in (0.0, math.radians(30.0)):
        plant = Plant(ff, PlantConfig(motors_enabled=False))
        plant.set_state(*free_flyer_state(ff, q0, v0, yaw=yaw))
        res.append(run_stance(plant, touchdown_time_s=0.01))
    a, b = res
    assert b.stance_time_s == pytest.approx(a.stance_time_s, rel=1e-6)
    Rz = pin.utils.rpyToMatrix(0.0, 0.0, math.radians(30.0))
    assert np.allclose(b.liftoff_q[:3], Rz @ a.liftoff_q[:3], atol=1e-6)
    assert np.allclose(b.liftoff_v, a.liftoff_v, atol=1e-5)  # body-frame velocities


# ---------------------------------------------------------------- flight: energy and momentum
def _tumbling_flight_state(ff):
    """A flight with the legs, springs and tail moving differently and the body rolling, pitching and yawing."""
    q = ff.nominal_configuration(z=2.0, pitch=0.1, hip=-0.3)
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.2, 0.1, -0.4)).coeffs()
    q[ff.q_index("spring_left")] = 0.05
    q[ff.q_index("spring_right")] = -0.03
    v = np.zeros(ff.nv)
    v[0:6] = (1.2, -0.3, 0.8, 0.7, -0.5, 1.1)
    v[ff.v_index("hip_left")] = 4.0
    v[ff.v_index("hip_right")] = -2.0
    v[ff.v_index("tail")] = 1.5
    return q, v


def test_passive_flight_conserves_energy_in_3d(ff):
    undamped = replace(ff, params=replace(ff.params, spring_damping_nms_per_rad=0.0))
    plant = Plant(undamped, PlantConfig(motors_enabled=False))
    plant.set_state(*_tumbling_flight_state(undamped))
    e0 = plant.energy_j()
    drift = 0.0
    while plant.t < 0.25:
        plant.step()
        drift = max(drift, abs(plant.energy_j() - e0))
    assert plant.smooth_steps == plant.steps  # a pure flight
    assert drift < 1e-6 * abs(e0)


def test_centroidal_momentum_is_conserved_in_3d_flight(ff):
    """pin.computeCentroidalMomentum: the linear momentum changes by m g t, the angular momentum about the COM
    stays (drives open, rotor inertia not reflected: the links' momentum is the whole momentum)."""
    plant = Plant(ff, PlantConfig(motors_enabled=False, reflect_rotor_inertia=False))
    q, v = _tumbling_flight_state(ff)
    plant.set_state(q, v)
    m, d = plant.model, plant.data
    h0 = pin.computeCentroidalMomentum(m, d, q, v).vector.copy()
    mass = pin.computeTotalMass(m)
    g = np.array(m.gravity.linear)
    err_lin, err_ang = 0.0, 0.0
    while plant.t < 0.25:
        plant.step()
        h = pin.computeCentroidalMomentum(m, d, plant.q, plant.v).vector
        err_lin = max(err_lin, float(np.abs(h[:3] - h0[:3] - mass * g * plant.t).max()))
        err_ang = max(err_ang, float(np.abs(h[3:] - h0[3:]).max()))
    assert np.abs(h0[3:]).max() > 0.01  # it really tumbles [N m s]
    assert err_lin < 1e-8 * mass * 9.81
    assert err_ang < 1e-7


# ---------------------------------------------------------------- rolling without slip in 3-D
def test_a_leg_rolls_without_slip_on_a_sideways_slope(robot, ff):
    """A stance across a slope (h = 0.1 y), the body rolled to stand square to it, so the legs carry lateral
    friction: each arc's material contact point is at rest along t1 while it sticks; laterally it obeys the soft
    row, u_t2 = -rho W_t2t2 lambda_t2 (a few mm/s: the feet slide sideways by < 1 mm over the stance); and the
    contact point advances along the ground by r times the rim angle it rolls."""
    plant = _slope_stance(robot, ff, PlantConfig(motors_enabled=False, friction_coefficient=2.0))
    r, mu, rho = ff.params.rim_radius_m, plant.config.friction_coefficient, plant.config.lateral_compliance_ratio
    m, d = plant.model, plant.data
    stick_t1, creep, soft_law, lateral, worst_step = 0.0, 0.0, 0.0, 0.0, 0.0
    advance, rolled, steps = np.zeros(2), np.zeros(2), np.zeros(2, dtype=int)
    prev: list[tuple[np.ndarray, float] | None] = [None, None]
    while plant.t < 0.25:
        q_before = plant.q.copy()
        plant.step()
        lam = plant.contact_impulses
        Minv = None
        for i in (0, 1):
            sticking = lam[i, 0] > 0.0 and math.hypot(lam[i, 1], lam[i, 2]) < 0.99 * mu * lam[i, 0]
            if not sticking:
                prev[i] = None
                continue
            steps[i] += 1
            jt2 = plant._rows[2, i]
            if Minv is None:
                Minv = pin.computeMinverse(m, d, q_before).copy()
            u2 = float(jt2 @ plant.v)
            soft_law = max(soft_law, abs(u2 + rho * float(jt2 @ Minv @ jt2) * lam[i, 2]))
            stick_t1 = max(stick_t1, abs(float(plant._rows[1, i] @ plant.v)))
            creep += abs(u2) * plant.dt
            lateral += abs(float(lam[i, 2]))
            here = (plant.points[i].copy(), float(plant.rim_psi[i]))
            before = prev[i]
            if before is not None:
                step_advance = float((here[0] - before[0]) @ plant.tangents[0][i])
                advance[i] += step_advance
                rolled[i] += r * (here[1] - before[1])
                worst_step = max(worst_step, abs(step_advance - r * (here[1] - before[1])))
            prev[i] = here
    assert lateral > 0.05  # [N s]: the slope's pull, carried by lateral friction
    assert stick_t1 < 1e-8 and soft_law < 1e-8 and creep < 2e-3  # [m/s, m/s, m (both feet)]
    assert np.all(rolled > 0.02)  # [m]: net forward roll (the point first rolls back a little)
    assert np.allclose(advance, rolled, rtol=0.01)
    assert worst_step < 2e-6  # [m] per step


# ---------------------------------------------------------------- the contact Jacobians
def _material_points(plant, q):
    """World positions at q of the material points where the candidates were at the last geometry evaluation."""
    c = plant.candidates
    m, d = plant.model, plant.data
    pin.forwardKinematics(m, d, q)
    out = []
    for i, (jid, kind) in enumerate(zip(c.joint_ids, c.kinds)):
        local = np.array(c.local_points_m[i], dtype=float)
        if kind != POINT:
            psi = float(plant.rim_psi[i])
            local = local + c.rim_radius_m * np.array([math.cos(psi), 0.0, math.sin(psi)])
        out.append(d.oMi[jid].act(local))
    return np.array(out)


def test_contact_jacobians_match_finite_differences(ff):
    """Every candidate (arcs, the 8 body corners, the tail tip) on a 2-D uneven ground at a tumbled configuration:
    J_n v, J_t1 v, J_t2 v equal the material point's velocity (central differences along pin.integrate) on the
    normal and the tangents; the frame is orthonormal, n the height field's, t2 the body's y axis in the ground
    plane; an arc's point is its rim's lowest along -n (within the arc's span)."""
    ground = SumOfSinesGround2D(0.03, (4.0, 9.0), (0.3, 1.0), (6.0,), (0.5,), ramp_start_m=-5.0)
    plant = Plant(ff, terrain=ground)
    rng = np.random.default_rng(7)
    q = ff.nominal_configuration(x=0.3, z=0.3, hip=0.5)
    q[1] = 0.2
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.3, -0.2, 0.7)).coeffs()
    q[7:] += rng.uniform(-0.4, 0.4, size=len(q) - 7)
    v = rng.normal(size=ff.nv)
    plant._geometry_and_classify(q, v)
    geom, rows = plant._geom.copy(), plant._rows.copy()
    h = 1e-6
    fd = (
        _material_points(plant, pin.integrate(plant.model, q, h * v))
        - _material_points(plant, pin.integrate(plant.model, q, -h * v))
    ) / (2 * h)
    assert geom.shape[0] == len(CANDIDATE_NAMES_3D) == 11
    for i in range(geom.shape[0]):
        n, t1, t2 = geom[i, 3:6], geom[i, 8:11], geom[i, 11:14]
        assert np.allclose(np.array([n, t1, t2]) @ np.array([n, t1, t2]).T, np.eye(3), atol=1e-12)
        gx, gy = ground.gradient_xy(*_anchor_xy(plant, q, i))
        assert np.allclose(n, np.array([-gx, -gy, 1.0]) / math.sqrt(1 + gx * gx + gy * gy), atol=1e-12)
        body_y = plant.data.oMi[plant.candidates.joint_ids[i]].rotation[:, 1]
        assert float(np.cross(t2, body_y - (body_y @ n) * n) @ n) == pytest.approx(0.0, abs=1e-12)
        for row, axis in zip(rows[:, i], (n, t1, t2)):
            assert float(row @ v) == pytest.approx(float(axis @ fd[i]), abs=1e-6 * (1.0 + np.abs(fd[i]).max()))
    for i in (0, 1):  # the arcs: the lowest rim point along -n over the span
        c = plant.candidates
        R = plant.data.oMi[c.joint_ids[i]].rotation
        centre = plant.data.oMi[c.joint_ids[i]].act(np.asarray(c.local_points_m[i]))
        psis = np.linspace(c.psi_lo_rad, c.psi_hi_rad, 20001)
        rim = centre + (R @ np.stack([np.cos(psis), 0 * psis, np.sin(psis)]) * c.rim_radius_m).T
        assert float(geom[i, 3:6] @ geom[i, 0:3]) == pytest.approx(float(np.min(rim @ geom[i, 3:6])), abs=1e-8)
        assert c.kinds[i] == ARC


def _anchor_xy(plant, q, i):
    c = plant.candidates
    pin.forwardKinematics(plant.model, plant.data, q)
    p = plant.data.oMi[c.joint_ids[i]].act(np.asarray(c.local_points_m[i]))
    return float(p[0]), float(p[1])


# ---------------------------------------------------------------- a rolled drop
def test_a_rolled_drop_lands_on_one_leg_first_with_consistent_impulses(ff):
    """Dropped rolled 0.15 rad (left side up): the right arc touches first, alone; in each contact step the
    centroidal momentum (Pinocchio) changes by gravity's impulse plus the contacts' impulses and their moments
    about the COM, A_G (v+ - v) = dt ([m g; 0] - dA_G v) + sum [lambda; (p - c) x lambda]."""
    plant = Plant(ff, PlantConfig(motors_enabled=False, reflect_rotor_inertia=False))
    q = ff.nominal_configuration(z=2.0 * ff.params.rim_radius_m + 0.05)
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(0.15, 0.0, 0.0)).coeffs()
    plant.set_state(q, np.zeros(ff.nv))
    m, d, dt = plant.model, plant.data, plant.dt
    mass, g = pin.computeTotalMass(m), np.array(m.gravity.linear)
    first, checked, left_at = None, 0, None
    while plant.t < 0.3:
        q0, v0 = plant.q.copy(), plant.v.copy()
        plant.step()
        pushing = plant.contact_impulses[:, 0] > 0.0
        if not pushing.any():
            continue
        if first is None:
            first = np.flatnonzero(pushing).tolist()
        if pushing[0] and left_at is None:
            left_at = plant.t
        Ag = pin.computeCentroidalMap(m, d, q0).copy()
        dAg = pin.computeCentroidalMapTimeVariation(m, d, q0, v0)
        c = pin.centerOfMass(m, d, q0)
        f = plant.contact_forces_world() * dt
        wrench = np.concatenate([f.sum(axis=0), np.cross(plant.points - c, f).sum(axis=0)])
        expect = dt * (np.concatenate([mass * g, np.zeros(3)]) - dAg @ v0) + wrench
        assert np.allclose(Ag @ (plant.v - v0), expect, rtol=0, atol=1e-9 * (1.0 + np.abs(wrench).max()))
        checked += 1
    assert first == [1]  # arc_right, alone
    assert left_at is not None and checked > 50


# ---------------------------------------------------------------- the height field h(x, y)
def test_the_height_field_heights_gradients_and_rays():
    """SumOfSinesGround2D: scalar and batch paths agree with the formula, the analytic gradient with central
    differences, it is flat behind the ramp; without y sines it is SumOfSinesGround in every section y; an IR ray
    ends on the field."""
    kx, px, ky, py = (2 * np.pi / 0.37, 2 * np.pi / 0.61), (0.3, 2.0), (2 * np.pi / 0.5,), (1.1,)
    g = SumOfSinesGround2D(0.004, kx, px, ky, py)
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-1.0, 4.0, 500), rng.uniform(-1.0, 1.0, 500)
    wave = np.sum(np.sin(np.multiply.outer(x, kx) + px) - np.sin(px), axis=-1)
    wave += np.sum(np.sin(np.multiply.outer(y, ky) + py) - np.sin(py), axis=-1)
    plain = 0.004 * wave * np.clip(x + 0.2, 0, 1)
    h, gx, gy = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    g.height_and_gradient(x, y, h, gx, gy)
    assert np.allclose(h, plain, rtol=0, atol=1e-15)
    assert np.allclose([g.height_xy_m(a, b) for a, b in zip(x, y)], plain, rtol=0, atol=1e-15)
    e = 1e-7
    fdx = np.array([(g.height_xy_m(a + e, b) - g.height_xy_m(a - e, b)) / (2 * e) for a, b in zip(x, y)])
    fdy = np.array([(g.height_xy_m(a, b + e) - g.height_xy_m(a, b - e)) / (2 * e) for a, b in zip(x, y)])
    inside = np.abs(np.abs(x + 0.2 - 0.5) - 0.5) > 1e-6
    assert np.allclose(gx[inside], fdx[inside], atol=1e-7) and np.allclose(gy, fdy, atol=1e-7)
    assert np.allclose([g.gradient_xy(a, b) for a, b in zip(x, y)], np.stack([gx, gy], axis=1), atol=1e-13)
    assert g.height_xy_m(-0.5, 0.3) == 0.0 and g.gradient_xy(-0.5, 0.3) == (0.0, 0.0)
    only_x = SumOfSinesGround2D(0.004, kx, px)
    profile = SumOfSinesGround(0.004, kx, px)
    assert all(only_x.height_xy_m(a, b) == pytest.approx(profile.height_m(a), abs=1e-15) for a, b in zip(x, y))
    assert only_x.slope(1.3) == pytest.approx(profile.slope(1.3), abs=1e-15)
    origin, direction = np.array([1.0, 0.2, 0.3]), np.array([0.3, -0.2, -1.0])
    direction /= np.linalg.norm(direction)
    t = g.ray_distance_m(origin, direction, 2.0)
    p = origin + t * direction
    assert p[2] == pytest.approx(g.height_xy_m(p[0], p[1]), abs=1e-9)


def test_a_stance_on_ground_uneven_in_x_only_matches_the_sagittal_plant(robot, ff):
    """The 3-D plant on SumOfSinesGround2D without y sines and the sagittal plant on SumOfSinesGround with the
    same sines: one stance alike (1 %)."""
    kx, px = (2 * np.pi / 0.37, 2 * np.pi / 0.61, 2 * np.pi / 1.13), (0.3, 2.0, 4.4)
    q0, v0 = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.01)
    cfg = PlantConfig(motors_enabled=False)
    ps = Plant(robot, cfg, terrain=SumOfSinesGround(0.005, kx, px, ramp_start_m=-0.6))
    pf = Plant(ff, cfg, terrain=SumOfSinesGround2D(0.005, kx, px, ramp_start_m=-0.6))
    ps.set_state(q0, v0)
    pf.set_state(*free_flyer_state(ff, q0, v0))
    a, b = run_stance(ps), run_stance(pf)
    assert b.stance_time_s == pytest.approx(a.stance_time_s, rel=0.01)
    assert b.liftoff_angle_rad == pytest.approx(a.liftoff_angle_rad, rel=0.01)
    assert abs(b.liftoff_q[1]) < 1e-6


def test_the_contact_normal_is_the_height_fields_and_nothing_sinks_in(robot, ff):
    """A stance across ground uneven in x and y (1 cm): the arcs' normals are the field's at their rim centres,
    no point goes more than 0.2 mm below it."""
    ground = SumOfSinesGround2D(0.005, (2 * np.pi / 0.6,), (0.4,), (2 * np.pi / 0.5,), (1.0,), ramp_start_m=-0.6)
    q0, v0 = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.01)
    plant = Plant(ff, PlantConfig(motors_enabled=False), terrain=ground)
    plant.set_state(*free_flyer_state(ff, q0, v0))
    deepest, touched = 0.0, 0
    while plant.t < 0.2:
        q_before = plant.q.copy()
        plant.step()
        for i in (0, 1):
            if plant.contact_impulses[i, 0] > 0.0:
                gx, gy = ground.gradient_xy(*_anchor_xy(plant, q_before, i))
                assert np.allclose(plant.normals[i], np.array([-gx, -gy, 1.0]) / math.hypot(1.0, gx, gy), atol=1e-12)
                touched += 1
        deepest = min(deepest, float(plant.gaps.min()))
    assert touched > 100 and deepest > -2e-4


def test_the_sim_backend_runs_the_3d_plant_on_a_height_field(ff):
    """SimBackend with the free-flyer robot and ground uneven in x and y: sensors and truth, the 11 candidates
    named in the order of the contact flags."""
    ground = SumOfSinesGround2D(0.005, (10.0,), (0.3,), (12.0,), (0.1,), ramp_start_m=-1.0)
    backend = SimBackend(SimConfig(initial=DropCondition(0.05)), robot=ff, terrain=ground)
    backend.reset(seed=1)
    for _ in range(100):
        sample = backend.step(MotorCommand(hip_left_v=0.0, hip_right_v=0.0, tail_v=0.0))
    state = backend.truth_state()
    assert backend.contact_names == CANDIDATE_NAMES_3D
    assert state.contact_active.shape == (11,) and state.contact_active[:2].any()
    assert np.all(np.isfinite(sample.imu.gyro_rad_per_s))
