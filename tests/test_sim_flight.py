"""Flight phase: the plant (RK4 on Pinocchio's ABA between contacts) against an independent integration
(scipy DOP853 on CRBA + RNEA), energy conservation, the COM parabola, and the free-flyer root."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from kangaroo_pin.model import load_robot
from kangaroo_pin.sim.initial import touchdown_state
from kangaroo_pin.sim.plant import Plant, PlantConfig

T_FLIGHT = 0.25


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _flight_state(robot, symmetric=False):
    q0 = robot.nominal_configuration(z=1.0, pitch=0.1, hip=-0.3)
    q0[robot.q_index("spring_left")] = 0.05
    v0 = np.zeros(robot.nv)
    v0[:3] = (1.2, 0.8, -0.5)
    v0[robot.v_index("hip_left")] = 4.0
    v0[robot.v_index("hip_right")] = 3.0
    v0[robot.v_index("tail")] = 1.5
    if symmetric:  # the same on both sides: no roll or yaw for a free-flyer root
        q0[robot.q_index("spring_right")] = q0[robot.q_index("spring_left")]
        v0[robot.v_index("hip_right")] = v0[robot.v_index("hip_left")]
    return q0, v0


def _reference(plant, q0, v0, T):
    """Independent: M from CRBA, bias from RNEA, linear solve, scipy's DOP853 at tight tolerances."""
    m = plant.model
    d = m.createData()
    p = plant.robot.params
    K, b = p.spring_stiffness_nm_per_rad, p.spring_damping_nms_per_rad
    springs = [plant.robot.v_index(j) for j in ("spring_left", "spring_right")]
    nq = m.nq

    def f(t, y):
        q, v = y[:nq], y[nq:]
        tau = np.zeros(m.nv)
        for i in springs:
            tau[i] = -K * q[i] - b * v[i]
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.rnea(m, d, q, v, np.zeros(m.nv))
        return np.concatenate([v, np.linalg.solve(M, tau - h)])

    return solve_ivp(f, (0.0, T), np.concatenate([q0, v0]), method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)


def _run(robot, dt, T=T_FLIGHT):
    plant = Plant(robot, PlantConfig(dt_s=dt, motors_enabled=False))
    q0, v0 = _flight_state(robot)
    plant.set_state(q0, v0)
    ref = _reference(plant, q0, v0, T)
    q_err = 0.0
    while plant.t < T - 1e-12:
        plant.step()
        q_err = max(q_err, float(np.abs(plant.q - ref.sol(plant.t)[: robot.nq]).max()))
    v_err = float(np.abs(plant.v - ref.sol(plant.t)[robot.nq :]).max())
    assert plant.smooth_steps == plant.steps  # no contact, no stop: a pure flight
    return q_err, v_err


def test_flight_matches_independent_integration(robot):
    q_err, v_err = _run(robot, 5e-4)
    assert q_err < 1e-6  # [m, rad]
    assert v_err < 2e-5  # [m/s, rad/s]; the spring rate swings +-9.5 rad/s at 190 rad/s


def test_flight_error_is_fourth_order(robot):
    e1, _ = _run(robot, 1e-3)
    e2, _ = _run(robot, 5e-4)
    assert e1 / e2 > 10.0  # RK4: 16x per halving


def test_passive_flight_conserves_energy(robot):
    undamped = replace(robot, params=replace(robot.params, spring_damping_nms_per_rad=0.0))
    plant = Plant(undamped, PlantConfig(motors_enabled=False))
    q0, v0 = _flight_state(undamped)
    plant.set_state(q0, v0)
    e0 = plant.energy_j()
    drift = 0.0
    while plant.t < T_FLIGHT:
        plant.step()
        drift = max(drift, abs(plant.energy_j() - e0))
    assert drift < 1e-6 * abs(e0)
    # the damped robot loses exactly what its spring damping dissipates
    plant = Plant(robot, PlantConfig(motors_enabled=False))
    plant.set_state(q0, v0)
    e0 = plant.energy_j()
    while plant.t < T_FLIGHT:
        plant.step()
    loss = plant.energy_j() - e0
    assert loss < -1e-3
    assert loss == pytest.approx(plant.work_damping_j, rel=0.02)


def test_com_follows_the_parabola(robot):
    plant = Plant(robot, PlantConfig(motors_enabled=False))
    q0, v0 = _flight_state(robot)
    plant.set_state(q0, v0)
    c0 = plant.com()
    h = pin.computeCentroidalMomentum(plant.model, plant.data, q0, v0)
    vc = np.array(h.linear) / robot.total_mass_kg
    g = robot.params.gravity_m_per_s2
    while plant.t < T_FLIGHT:
        plant.step()
    t = plant.t
    expect = c0 + vc * t + np.array([0.0, 0.0, -0.5 * g * t * t])
    assert np.abs(plant.com() - expect).max() < 1e-7


def test_free_flyer_root_flies_like_the_sagittal_root(robot):
    ff = load_robot(root="free-flyer")
    q0, v0 = _flight_state(robot, symmetric=True)
    pitch = q0[2]
    qf = ff.nominal_configuration(x=q0[0], z=q0[1], pitch=pitch, hip=q0[3])
    qf[7:] = q0[3:]
    vf = np.zeros(ff.nv)
    R = pin.utils.rpyToMatrix(0.0, pitch, 0.0)
    vf[0:3] = R.T @ np.array([v0[0], 0.0, v0[1]])  # free-flyer velocity is in the body frame
    vf[3:6] = np.array([0.0, v0[2], 0.0])
    vf[6:] = v0[3:]
    ps = Plant(robot, PlantConfig(motors_enabled=False))
    pf = Plant(ff, PlantConfig(motors_enabled=False))
    ps.set_state(q0, v0)
    pf.set_state(qf, vf)
    for _ in range(200):
        ps.step()
        pf.step()
    # both are RK4 to ~1e-7 of the exact flight (in different coordinates: R^2 x SO(2) vs SE(3))
    R = pin.Quaternion(pf.q[3:7]).toRotationMatrix()
    pitch_f = float(np.arctan2(R[0, 2], R[0, 0]))
    assert pf.q[0] == pytest.approx(ps.q[0], abs=1e-6)
    assert pf.q[2] == pytest.approx(ps.q[1], abs=1e-6)
    assert pitch_f == pytest.approx(ps.q[2], abs=1e-6)
    assert np.allclose(pf.q[7:], ps.q[3:], atol=1e-6)


def test_skipping_clear_contact_checks_changes_nothing(robot):
    """The clearance skip only omits evaluations that cannot find a contact: trajectories are bit-identical."""
    out = []
    for bound in (1000.0, 0.0):
        plant = Plant(robot, PlantConfig(clearance_accel_bound_m_per_s2=bound))
        q, v = touchdown_state(robot, 1.5, 0.77, 1.01, time_before_s=0.08)
        v[robot.v_index("tail")] = 3.0
        plant.set_state(q, v)
        plant.set_voltages(np.array([6.0, 6.0, -24.0]))
        traj = []
        while plant.t < 0.4:
            plant.step()
            traj.append(plant.q.copy())
        out.append(np.array(traj))
    assert np.array_equal(out[0], out[1])


def test_editing_the_velocity_in_place_cancels_the_skip(robot):
    """A push written straight into plant.v (as an experiment may do) must not let a contact go unseen."""
    plant = Plant(robot, PlantConfig())
    plant.set_state(robot.nominal_configuration(z=0.35), np.zeros(robot.nv))
    plant.step()
    assert plant._skip > 20  # 15 cm of clearance at rest: many steps certainly clear
    plant.v[1] = -30.0  # slam it down: 15 cm in 5 ms
    while plant.t < 0.02:
        plant.step()
        assert plant.gaps.min() > -2e-3
    assert plant.contact_active.any() or plant.steps > plant.smooth_steps
