"""Ground contact of the rolling arcs (roll without slip, slip at low mu, the arc's end, the body), rolling
energy, the tail stops, uneven ground and the touchdown geometry."""

from __future__ import annotations

import math
from dataclasses import fields, replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.model import load_robot
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS, SPRING_JOINTS
from kangaroo_pin.sim import contact_kernels
from kangaroo_pin.sim.contact import candidate_geometry, planar_coulomb_impulse, reference_contact_step
from kangaroo_pin.sim.contact_kernels import StepScalars
from kangaroo_pin.sim.initial import (
    drop_state,
    hip_angle_for_landing_angle,
    touchdown_state,
)
from kangaroo_pin.sim.plant import CANDIDATE_NAMES, Plant, PlantConfig
from kangaroo_pin.sim.stance import run_stance
from kangaroo_pin.sim.terrain import (
    FlatGround,
    HeightProfile,
    SumOfSinesGround,
    sinusoidal_ground,
    slope_ground,
)

V, ALPHA, BETA = 1.5, math.radians(44.0), math.radians(58.0)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def undamped(robot):
    return replace(robot, params=replace(robot.params, spring_damping_nms_per_rad=0.0))


def _stance_trace(robot, cfg, t_end=0.125, terrain=None):
    """Per contact step of the left arc: contact point x, arc world angle, impulses, post-step tangential speed."""
    plant = Plant(robot, cfg, terrain)
    q, v = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.005)
    plant.set_state(q, v)
    iq = [robot.q_index(j) for j in ("hip_left", "spring_left")]
    rows = []
    while plant.t < t_end:
        plant.step()
        lam = plant.contact_impulses[0].copy()
        if lam[0] > 0:
            ut = float(plant._rows[1][0] @ plant.v)  # material contact point's tangential speed after the step
            theta = float(plant.q[2] + plant.q[iq[0]] + plant.q[iq[1]])
            rows.append(
                (
                    plant.t,
                    float(plant.points[0, 0]),
                    theta,
                    lam[0],
                    lam[1],
                    ut,
                    float(plant.rim_psi[0]),
                    plant.energy_j(),
                    plant.stop_torque_nm,
                    float(plant.gaps[0]),
                )
            )
    return plant, np.array(rows)


def test_touchdown_geometry(robot):
    q, v = touchdown_state(robot, V, ALPHA, BETA)
    plant = Plant(robot)
    plant.set_state(q, v)
    plant._geometry_and_classify(plant.q, plant.v)
    assert plant.gaps[0] == pytest.approx(0.0, abs=1e-12)
    assert plant.points[0, 0] == pytest.approx(0.0, abs=1e-12)  # the contact is below the rim centre at x = 0
    centre = plant.frame_placement("arc_centre_left").translation
    hip = plant.frame_placement("rod_left").translation
    assert math.atan2(hip[2] - centre[2], -(hip[0] - centre[0])) == pytest.approx(BETA, abs=1e-12)
    assert hip[0] < centre[0]  # the hip is behind the rim centre
    assert hip_angle_for_landing_angle(BETA, 0.1) == pytest.approx(-(0.5 * math.pi - BETA) - 0.1)
    assert v[0] == pytest.approx(V * math.cos(ALPHA)) and v[1] == pytest.approx(-V * math.sin(ALPHA))


def test_rolls_without_slip(undamped):
    cfg = PlantConfig(motors_enabled=False, friction_coefficient=2.0)
    _, tr = _stance_trace(undamped, cfg)
    assert len(tr) > 100
    r = undamped.params.rim_radius_m
    rolling = tr[tr[:, 6] < 1.5 * math.pi - 1e-9]  # contact inside the arc's span (not at the tip)
    advance = rolling[-1, 1] - rolling[0, 1]
    rotation = rolling[-1, 2] - rolling[0, 2]
    assert advance > 0.02  # the contact point really travels forward
    assert advance == pytest.approx(r * rotation, rel=0.01)
    # per step as well, and the force stays strictly inside the friction cone
    d_adv = np.diff(rolling[1:, 1])  # (from the second contact step: the first one closes the touchdown gap)
    d_rot = np.diff(rolling[1:, 2])
    assert np.allclose(d_adv, r * d_rot, atol=2e-5)
    assert np.all(np.abs(rolling[:, 4]) < 2.0 * rolling[:, 3] * (1 - 1e-6))
    assert np.abs(rolling[:, 5]).max() < 1e-8  # the material contact point is at rest


def test_slips_when_mu_is_too_small(undamped):
    mu = 0.1
    cfg = PlantConfig(motors_enabled=False, friction_coefficient=mu)
    _, tr = _stance_trace(undamped, cfg, t_end=0.06)
    r = undamped.params.rim_radius_m
    sliding = np.abs(tr[:, 4]) >= mu * tr[:, 3] * (1 - 1e-9)
    assert sliding.mean() > 0.5  # friction saturated on the cone for most of the early stance
    sl = tr[sliding]
    # the contact slides, opposite to the friction impulse (maximum dissipation)
    assert np.all(sl[:, 4] * sl[:, 5] <= 1e-12)
    assert np.abs(sl[:, 5]).max() > 0.05
    advance = tr[-1, 1] - tr[0, 1]
    rotation = tr[-1, 2] - tr[0, 2]
    assert abs(advance - r * rotation) > 0.1 * abs(r * rotation)


def test_rolling_energy_is_conserved(undamped):
    """No damping, no drives, no slip: total energy while rolling, first order in dt (semi-implicit stepping)."""
    spreads = []
    for dt in (5e-4, 2.5e-4):
        cfg = PlantConfig(dt_s=dt, motors_enabled=False, friction_coefficient=2.0, reflect_rotor_inertia=False)
        _, tr = _stance_trace(undamped, cfg, t_end=0.125)
        window = tr[(tr[:, 0] > 0.01) & (tr[:, 6] < 1.5 * math.pi)]
        assert np.all(window[:, 8] == 0.0)  # no tail-stop impact inside the window
        spreads.append(np.ptp(window[:, 7]))
    kinetic = 0.5 * undamped.total_mass_kg * V * V
    assert spreads[0] < 0.01 * kinetic  # 6.1 J of kinetic energy at touchdown
    assert spreads[0] / spreads[1] > 1.6  # and it converges (first order)


def test_contact_runs_off_the_arc_end_with_the_real_arc(undamped):
    """At the paper's condition the rolling contact reaches the arc's free tip late in stance: the tip carries it."""
    cfg = PlantConfig(motors_enabled=False, friction_coefficient=2.0)
    _, tr = _stance_trace(undamped, cfg, t_end=0.2)
    at_tip = np.isclose(tr[:, 6], 1.5 * math.pi)
    assert at_tip.any() and not at_tip[0]
    assert tr[at_tip, 3].max() > 0.0  # the tip pushes
    # the full-circle rim keeps rolling past that angle instead
    cfg_c = replace(cfg, rim="full-circle")
    _, tc = _stance_trace(undamped, cfg_c, t_end=0.2)
    assert tc[:, 6].max() > 1.5 * math.pi + 0.02


def test_body_touches_when_the_legs_fold(robot):
    plant = Plant(robot, PlantConfig(motors_enabled=False))
    q, v = drop_state(robot, 0.2, pitch_rad=0.5)
    plant.set_state(q, v)
    seen = set()
    while plant.t < 0.8:
        plant.step()
        seen |= {CANDIDATE_NAMES[i] for i in np.flatnonzero(plant.contact_active)}
        assert plant.gaps.min() > -2e-3  # nothing sinks into the ground
    assert "body_front_bottom" in seen


def test_tail_stops_hold(robot):
    plant = Plant(robot, PlantConfig())
    q = robot.nominal_configuration(z=5.0)
    plant.set_state(q, np.zeros(robot.nv))
    lo, hi = robot.params.tail_lower_limit_rad, robot.params.tail_upper_limit_rad
    it = robot.q_index("tail")
    plant.set_voltages(np.array([0.0, 0.0, 24.0]))
    while plant.t < 0.3:
        plant.step()
        assert plant.q[it] <= hi + 2e-3
    assert plant.q[it] == pytest.approx(hi, abs=2e-3)
    _, tau = plant.drive_state()
    assert plant.stop_torque_nm == pytest.approx(-tau[2], rel=0.05)  # the stop balances the drive
    plant.set_voltages(np.array([0.0, 0.0, -24.0]))
    while plant.t < 0.6:
        plant.step()
        assert plant.q[it] >= lo - 2e-3
    assert plant.q[it] == pytest.approx(lo, abs=2e-3)
    assert plant.stop_torque_nm > 0.5


def test_flat_profile_equals_flat_ground(undamped):
    cfg = PlantConfig(motors_enabled=False)
    a, ta = _stance_trace(undamped, cfg, t_end=0.08)
    b, tb = _stance_trace(undamped, cfg, t_end=0.08, terrain=HeightProfile(lambda x: 0.0 * x, vectorised=True))
    assert np.allclose(a.q, b.q, atol=1e-12)
    c, _ = _stance_trace(undamped, cfg, t_end=0.08, terrain=slope_ground(0.0))
    assert np.allclose(a.q, c.q, atol=1e-12)


def test_uneven_ground(undamped):
    cfg = PlantConfig(motors_enabled=False, friction_coefficient=2.0)
    ground = sinusoidal_ground(0.01, 0.5, phase_rad=0.0)
    plant = Plant(undamped, cfg, ground)
    q, v = touchdown_state(undamped, V, ALPHA, BETA, time_before_s=0.02)
    q[1] += 0.0  # ground at x = 0 is at height 0: the same touchdown
    plant.set_state(q, v)
    n_contact = 0
    while plant.t < 0.15:
        plant.step()
        if plant.contact_active[0]:
            n_contact += 1
            x = plant._terrain[0, 0]  # the normal is the terrain's at the rim centre's abscissa
            s = 0.01 * 2 * math.pi / 0.5 * math.cos(2 * math.pi * x / 0.5)
            assert plant.normals[0] == pytest.approx(np.array([-s, 0.0, 1.0]) / math.hypot(1.0, s), abs=1e-9)
            assert abs(plant.points[0, 0] - x) < 0.02
            assert plant.gaps[0] > -2e-4
    assert n_contact > 50
    # a slope under a standing contact: gaps are measured along the local normal
    plant = Plant(undamped, cfg, slope_ground(math.radians(10.0)))
    plant.set_state(undamped.nominal_configuration(z=0.5), np.zeros(undamped.nv))
    plant._geometry_and_classify(plant.q, plant.v)
    assert plant.normals[0] == pytest.approx(np.array([-math.sin(0.1745329), 0, math.cos(0.1745329)]), abs=1e-6)
    assert isinstance(Plant(undamped).terrain, FlatGround)


@settings(max_examples=300, deadline=None)
@given(
    st.floats(0.05, 5.0),
    st.floats(0.05, 5.0),
    st.floats(-0.95, 0.95),
    st.floats(-3, 3),
    st.floats(-3, 3),
    st.floats(-1, 1),
    st.floats(0.0, 2.0),
)
def test_local_coulomb_solve_satisfies_the_contact_conditions(a, b, rho, bn, bt, target, mu):
    """Per-contact solve: lambda_n >= 0, u_n >= target with complementarity, |lambda_t| <= mu lambda_n, stick
    (u_t = 0) inside the cone and sliding against the friction impulse on it."""
    off = rho * math.sqrt(a * b)
    ln, lt = contact_kernels._local_2d(a, off, off, b, bn, bt, target, mu, target)
    un = bn + a * ln + off * lt
    ut = bt + off * ln + b * lt
    tol = 1e-9 * (1 + abs(bn) + abs(bt))
    assert ln >= -tol
    assert un >= target - tol
    assert ln * (un - target) <= tol * (1 + ln)
    assert abs(lt) <= mu * ln + tol
    if abs(lt) < mu * ln - 1e-9:
        assert abs(ut) <= tol
    elif ln > 1e-9 and mu > 0:
        assert lt * ut <= tol


def test_free_flyer_stance_matches_the_sagittal_one(robot):
    """The 3-D contact path (lateral friction rows, disc projection) on a symmetric stance: the sagittal answer."""
    ff = load_robot(root="free-flyer")
    q0, v0 = touchdown_state(robot, V, ALPHA, BETA, time_before_s=0.01)
    qf = ff.nominal_configuration(x=q0[0], z=q0[1], pitch=q0[2], hip=q0[3])
    qf[7:] = q0[3:]
    vf = np.zeros(ff.nv)
    vf[0:3] = (v0[0], 0.0, v0[1])  # pitch 0 at the start: body and world axes agree
    vf[6:] = v0[3:]
    cfg = PlantConfig(motors_enabled=False, friction_coefficient=2.0)
    ps = Plant(robot, cfg)
    ps.set_state(q0, v0)
    pf = Plant(ff, cfg)
    pf.set_state(qf, vf)
    rs = run_stance(ps, touchdown_time_s=0.01)
    rf = run_stance(pf, touchdown_time_s=0.01)
    assert rf.stance_time_s == pytest.approx(rs.stance_time_s, rel=0.01)
    assert rf.liftoff_angle_rad == pytest.approx(rs.liftoff_angle_rad, rel=0.01)
    assert abs(rf.liftoff_q[1]) < 1e-3  # no lateral drift


def test_tail_stops_hold_with_the_free_flyer_root():
    ff = load_robot(root="free-flyer")
    plant = Plant(ff, PlantConfig())
    plant.set_state(ff.nominal_configuration(z=5.0), np.zeros(ff.nv))
    plant.set_voltages(np.array([0.0, 0.0, 24.0]))
    it = ff.q_index("tail")
    while plant.t < 0.3:
        plant.step()
        assert plant.q[it] <= ff.params.tail_upper_limit_rad + 2e-3
    assert plant.q[it] == pytest.approx(ff.params.tail_upper_limit_rad, abs=2e-3)


def test_sum_of_sines_ground_heights_and_analytic_slopes():
    """The experiments' uneven ground: scalar and batch paths agree with the plain formula, the analytic slope with
    a central difference (also across the ramp), and the ground is level behind the ramp's start."""
    k = tuple(2 * np.pi / np.array([0.37, 0.61, 1.13]))
    ph = (0.3, 2.0, 4.4)
    g = SumOfSinesGround(0.005 / 3, k, ph)
    x = np.linspace(-1.0, 5.0, 2001)
    plain = 0.005 / 3 * np.sum(np.sin(np.multiply.outer(x, k) + ph) - np.sin(ph), axis=-1) * np.clip(x + 0.2, 0, 1)
    h, s = np.empty_like(x), np.empty_like(x)
    g.height_and_slope(x, h, s)
    assert np.allclose(h, plain, rtol=0, atol=1e-15)
    assert np.allclose([g.height_m(v) for v in x], plain, rtol=0, atol=1e-15)
    e = 1e-7
    fd = np.array([(g.height_m(v + e) - g.height_m(v - e)) / (2 * e) for v in x])
    inside = np.abs(np.abs(x + 0.2 - 0.5) - 0.5) > 1e-6  # away from the ramp's two kinks
    assert np.allclose(s[inside], fd[inside], atol=1e-6)
    assert np.allclose([g.slope(v) for v in x], s, rtol=0, atol=1e-12)
    assert g.height_m(-0.5) == 0.0 and g.slope(-0.5) == 0.0
    assert np.ptp(h) <= 2 * 0.005
    with pytest.raises(ParameterError):
        SumOfSinesGround(0.001, (1.0, 2.0), (0.0,))


# ---------------------------------------------------------------- the kernels against the plain reference
def test_step_scalars_pack_and_unpack_agree(robot):
    """Every StepScalars field sits at its named index of the packed array, and unpack inverts pack."""
    plant = Plant(robot)
    rec = plant.step_scalars
    P = rec.pack()
    assert P.shape == (contact_kernels.N_STEP_SCALARS,)
    assert StepScalars.unpack(P) == rec
    index = {
        "rim_radius_m": contact_kernels.RIM_RADIUS_M,
        "psi_lo_rad": contact_kernels.PSI_LO_RAD,
        "psi_hi_rad": contact_kernels.PSI_HI_RAD,
        "dt_s": contact_kernels.DT_S,
        "contact_margin_m": contact_kernels.CONTACT_MARGIN_M,
        "tail_lower_rad": contact_kernels.TAIL_LOWER_RAD,
        "tail_upper_rad": contact_kernels.TAIL_UPPER_RAD,
        "stop_margin_rad": contact_kernels.STOP_MARGIN_RAD,
        "tail_q_index": contact_kernels.TAIL_Q_INDEX,
        "tail_v_index": contact_kernels.TAIL_V_INDEX,
        "erp": contact_kernels.ERP,
        "penetration_slop_m": contact_kernels.PENETRATION_SLOP_M,
        "friction_coefficient": contact_kernels.FRICTION_COEFFICIENT,
        "max_solver_sweeps": contact_kernels.MAX_SOLVER_SWEEPS,
        "solver_tolerance": contact_kernels.SOLVER_TOLERANCE,
        "clearance_accel_bound_m_per_s2": contact_kernels.CLEARANCE_ACCEL_BOUND,
        "clearance_tail_accel_bound_rad_per_s2": contact_kernels.CLEARANCE_TAIL_ACCEL_BOUND,
        "ground_stiffness_n_per_m": contact_kernels.GROUND_STIFFNESS,
        "ground_damping_ns_per_m": contact_kernels.GROUND_DAMPING,
    }
    assert sorted(index.values()) == list(range(len(fields(StepScalars))))
    for f in fields(StepScalars):
        assert P[index[f.name]] == getattr(rec, f.name), f.name
    assert P[contact_kernels.DT_S] == plant.dt and P[contact_kernels.TAIL_V_INDEX] == robot.v_index("tail")


def _reference_torques(plant: Plant) -> np.ndarray:
    """Drive torques from MotorParams.torque_nm (the readable motor model) plus the springs' -K q - b qdot."""
    robot, cfg = plant.robot, plant.config
    tau = np.zeros(robot.nv)
    for joint, motor, u in zip(ACTUATED_JOINTS, (cfg.hip_motor, cfg.hip_motor, cfg.tail_motor), plant.volts):
        tau[robot.v_index(joint)] = motor.torque_nm(u, plant.v[robot.v_index(joint)])[0]
    p = robot.params
    for joint in SPRING_JOINTS:
        iq, iv = robot.q_index(joint), robot.v_index(joint)
        tau[iv] = -p.spring_stiffness_nm_per_rad * plant.q[iq] - p.spring_damping_nms_per_rad * plant.v[iv]
    return tau


def _compare_contact_steps(plant: Plant, n_steps: int) -> tuple[int, int]:
    """Step the plant and the plain reference side by side from the same states; returns how many steps had
    ground contact rows and how many stop rows."""
    model, data = plant.model.copy(), plant.model.createData()
    contacts = stops = 0
    for _ in range(n_steps):
        q, v = plant.q.copy(), plant.v.copy()
        ref = reference_contact_step(
            model, data, q, v, _reference_torques(plant), plant.candidates, plant.step_scalars, plant.terrain
        )
        plant.step()
        if not (plant.last_step_contact or plant.stop_torque_nm != 0.0):
            continue
        contacts += plant.last_step_contact
        stops += plant.stop_torque_nm != 0.0
        pin_geo = candidate_geometry(model, data, plant.candidates, plant.terrain)  # at q (reference_contact_step)
        assert np.allclose(plant.points, pin_geo.points_m, rtol=0, atol=1e-12)
        assert np.allclose(plant.gaps, pin_geo.gaps_m, rtol=0, atol=1e-12)
        assert np.allclose(plant._rows[0], pin_geo.Jn, rtol=0, atol=1e-12)
        assert np.allclose(plant._rows[1], pin_geo.Jt1, rtol=0, atol=1e-12)
        scale = 1.0 + np.abs(ref.impulses).max()
        assert np.allclose(plant.contact_impulses, ref.impulses, rtol=0, atol=1e-8 * scale)
        assert np.allclose(plant.v, ref.v_next, rtol=0, atol=1e-7 * (1.0 + np.abs(ref.v_next).max()))
        assert np.allclose(plant.q, ref.q_next, rtol=0, atol=1e-10)
    return contacts, stops


def test_contact_kernels_agree_with_the_plain_reference_in_stance(robot):
    """The compiled contact step (geometry, rows, PGS impulses, new state) equals the numpy/Pinocchio reference
    over a whole stance under drive voltages: rolling, then the arcs leaving the ground."""
    plant = Plant(robot)
    q, v = touchdown_state(robot, V, ALPHA, BETA)
    plant.set_state(q, v)
    plant.set_voltages(np.array([6.0, 6.0, -3.0]))
    contacts, _ = _compare_contact_steps(plant, 300)
    assert contacts > 100


def test_contact_kernels_agree_with_the_plain_reference_at_the_tail_stop_and_on_a_slope(robot):
    """The stop rows (the tail driven into its upper stop) and a sloped ground normal, kernel against reference."""
    plant = Plant(robot, terrain=slope_ground(math.radians(8.0)))
    plant.set_state(robot.nominal_configuration(z=0.3), np.zeros(robot.nv))
    plant.set_voltages(np.array([0.0, 0.0, 24.0]))
    contacts, stops = _compare_contact_steps(plant, 600)
    assert contacts > 50 and stops > 50


def test_plain_coulomb_solve_agrees_with_the_kernel():
    rng = np.random.default_rng(3)
    for _ in range(500):
        a, b = rng.uniform(0.05, 5.0, 2)
        off = rng.uniform(-0.95, 0.95) * math.sqrt(a * b)
        bn, bt, target = rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-1, 1)
        mu = rng.uniform(0.1, 2.0)
        ref = planar_coulomb_impulse(np.array([[a, off], [off, b]]), np.array([bn, bt]), target, mu)
        kernel = contact_kernels._local_2d(a, off, off, b, bn, bt, target, mu, target)
        assert kernel == pytest.approx(tuple(ref), abs=1e-9)
