"""The shipped robot model: Table I masses, COM offsets, centroidal momentum, passive flight."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from scipy.integrate import solve_ivp

from kangaroo_pin import load_robot
from kangaroo_pin.errors import FrameNotFound, ParameterError
from kangaroo_pin.momentum import centroidal_momentum_from_bodies
from kangaroo_pin.params import LegGeometry, RobotParams


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def robot_ff():
    return load_robot("free-flyer")


def test_total_and_per_link_masses_match_table_1(robot):
    assert robot.total_mass_kg == pytest.approx(5.400, abs=1e-9)
    masses = robot.link_masses_kg()
    assert masses["root"] == pytest.approx(4.606, abs=1e-9)  # body
    legs = masses["hip_left"] + masses["spring_left"] + masses["hip_right"] + masses["spring_right"]
    assert legs == pytest.approx(0.423, abs=1e-9)
    assert masses["tail"] == pytest.approx(0.371, abs=1e-9)
    assert masses["hip_left"] + masses["spring_left"] == pytest.approx(masses["hip_right"] + masses["spring_right"])


def _body_com_in_parent(robot, joint):
    """COM of the body of ``joint`` expressed in its parent joint's frame at q = 0 of that joint."""
    jid = robot.joint_id(joint)
    return robot.model.jointPlacements[jid].act(robot.model.inertias[jid].lever)


def test_com_offsets_match_table_1(robot):
    p = RobotParams()
    body = robot.model.inertias[1]
    assert np.allclose(body.lever, [p.r_b_m, 0, 0], atol=1e-12)  # r_b ahead of the hip
    # tail COM r_tv from the tail pivot, the pivot r_th behind the hip
    jt = robot.joint_id("tail")
    assert np.allclose(robot.model.jointPlacements[jt].translation, [-p.r_th_m, 0, 0])
    assert np.linalg.norm(robot.model.inertias[jt].lever) == pytest.approx(p.r_tv_m, abs=1e-12)
    # one leg's COM (rod + arc, spring at rest) is r_l from the hip axis
    for side in ("left", "right"):
        jr, js = robot.joint_id(f"hip_{side}"), robot.joint_id(f"spring_{side}")
        rod, arc = robot.model.inertias[jr], robot.model.inertias[js]
        arc_com_in_hip = robot.model.jointPlacements[js].act(arc.lever)
        com = (rod.mass * rod.lever + arc.mass * arc_com_in_hip) / (rod.mass + arc.mass)
        assert math.hypot(com[0], com[2]) == pytest.approx(p.r_l_m, abs=1e-6)
        assert com[0] < 0  # the half-circle bulges backwards


def test_leg_geometry_chord_and_arc_match_rslip(robot):
    p = RobotParams()
    geo = LegGeometry(p)
    js = robot.joint_id("spring_left")
    spring_in_hip = robot.model.jointPlacements[js].translation
    assert math.hypot(spring_in_hip[0], spring_in_hip[2]) == pytest.approx(0.118, abs=5e-4)  # l_bar, Table I
    assert math.hypot(spring_in_hip[0], spring_in_hip[2]) == pytest.approx(p.l_bar_m, abs=1e-12)
    q = robot.nominal_configuration(z=0.3, hip=0.0)
    c = robot.frame_placement(q, "arc_centre_left").translation
    hip = robot.frame_placement(q, "rod_left").translation
    tip = robot.frame_placement(q, "arc_tip_left").translation
    assert np.allclose(c - hip, [0, 0, -p.rim_radius_m], atol=1e-12)
    assert np.allclose(tip - hip, [0, 0, -2 * p.rim_radius_m], atol=1e-12)
    assert geo.psi_tip_rad - geo.psi_spring_rad == pytest.approx(math.radians(108))


def test_whole_robot_com_sits_near_the_hip_and_the_imu_is_at_it(robot):
    q = robot.nominal_configuration(z=0.2)
    com = robot.com(q)
    assert abs(com[0]) < 0.01  # the tail balances the body's forward COM offset (without it: +15 mm)
    assert np.allclose(robot.frame_placement(q, "imu").translation, com, atol=1e-9)


def test_ag_times_v_is_pinocchio_hg_and_matches_body_sum(robot_ff):
    rng = np.random.default_rng(3)
    d = robot_ff.create_data()
    for _ in range(5):
        q = pin.randomConfiguration(robot_ff.model, -np.ones(robot_ff.nq), np.ones(robot_ff.nq))
        v = rng.normal(size=robot_ff.nv)
        hg = robot_ff.centroidal_momentum(q, v)
        assert np.allclose(robot_ff.centroidal_map(q) @ v, hg, atol=1e-12)
        assert np.allclose(centroidal_momentum_from_bodies(robot_ff.model, d, q, v), hg, atol=1e-12)


def _flight(robot, q0, v0, T=0.5):
    model, data = robot.model, robot.create_data()
    nq = model.nq

    def rhs(t, y):
        q, v = y[:nq], y[nq:]
        a = pin.aba(model, data, q, v, np.zeros(model.nv))
        return np.concatenate([_qdot(model, q, v), a])

    sol = solve_ivp(rhs, [0, T], np.concatenate([q0, v0]), method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)
    return sol


def _qdot(model, q, v):
    """dq/dt for Pinocchio's configuration (exact for the sagittal root; quaternion rate for a free flyer)."""
    if model.joints[1].nq == 7:
        qd = np.empty(model.nq)
        R = pin.Quaternion(q[3:7]).matrix()
        qd[:3] = R @ v[:3]
        x, y, z, w = q[3:7]
        wx, wy, wz = v[3:6]
        qd[3:7] = 0.5 * np.array(
            [w * wx + y * wz - z * wy, w * wy + z * wx - x * wz, w * wz + x * wy - y * wx, -x * wx - y * wy - z * wz]
        )
        qd[7:] = v[6:]
        return qd
    return v.copy()


@pytest.mark.parametrize("root", ["sagittal", "free-flyer"])
def test_passive_flight_conserves_angular_momentum_and_com_follows_a_parabola(root):
    robot = load_robot(root)
    rng = np.random.default_rng(7)
    q0 = robot.nominal_configuration(z=1.0, hip=0.3, tail=0.6)
    v0 = rng.normal(scale=2.0, size=robot.nv)
    if root == "sagittal":
        v0[:3] = (1.5, 1.0, 0.5)
    else:
        v0[:6] = (1.5, 0.0, 1.0, 0.0, 0.5, 0.0)
    sol = _flight(robot, q0, v0)
    nq = robot.nq
    h0 = robot.centroidal_momentum(q0, v0)
    c0 = robot.com(q0)
    g = np.array([0.0, 0.0, -9.81])
    for t in np.linspace(0.05, 0.5, 10):
        y = sol.sol(t)
        q, v = y[:nq], y[nq:]
        if root == "free-flyer":
            q = q.copy()
            q[3:7] /= np.linalg.norm(q[3:7])
        h = robot.centroidal_momentum(q, v)
        # the sagittal root keeps y translation, roll and yaw fixed: only the pitch (y) component is free
        comps = [4] if root == "sagittal" else [3, 4, 5]
        scale = max(np.linalg.norm(h0[3:]), 1e-12)
        assert np.all(np.abs(h[comps] - h0[comps]) <= 1e-6 * scale)
        c_expected = c0 + h0[:3] / robot.total_mass_kg * t + 0.5 * g * t * t
        free = [0, 2] if root == "sagittal" else [0, 1, 2]
        assert np.allclose(robot.com(q)[free], c_expected[free], rtol=1e-6, atol=1e-6 * np.abs(c_expected).max())


def _momentum_along(robot, q, v, a, t, d):
    model = robot.model
    return robot.centroidal_momentum(pin.integrate(model, q, v * t + 0.5 * a * t * t), v + a * t, d)


@pytest.mark.parametrize("root", ["sagittal", "free-flyer"])
def test_finite_difference_of_hg_matches_ag_a_plus_dag_v(root):
    """dh_G/dt by central differences along q(t) = q + v t + a t^2/2 equals A_G a + dA_G v and the bias."""
    robot = load_robot(root)
    model = robot.model
    d = robot.create_data()
    rng = np.random.default_rng(11)
    for _ in range(3):
        q = pin.randomConfiguration(model, -np.ones(robot.nq), np.ones(robot.nq))
        v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        eps = 1e-6
        hdot_fd = (_momentum_along(robot, q, v, a, eps, d) - _momentum_along(robot, q, v, a, -eps, d)) / (2 * eps)
        dag = robot.centroidal_map_time_variation(q, v, d)
        scale = max(1.0, np.abs(hdot_fd).max())
        assert np.allclose(robot.centroidal_map(q, d) @ a + dag @ v, hdot_fd, atol=1e-6 * scale)
        assert np.allclose(robot.centroidal_momentum_bias(q, v, d), dag @ v, atol=1e-6 * scale)
        # and dA_G v is the derivative of A_G along v
        fd = (
            robot.centroidal_map(pin.integrate(model, q, v * eps), d)
            - robot.centroidal_map(pin.integrate(model, q, -v * eps), d)
        ) / (2 * eps)
        assert np.allclose(fd @ v, dag @ v, atol=1e-6 * scale)


def test_upstream_dag_problems():
    """Pinocchio 4.1's computeCentroidalMapTimeVariation is wrong on a composite (sagittal) root, and on a
    free-flyer root its result depends on what the Data held before.

    If this starts failing, Pinocchio has fixed it: kangaroo_pin.momentum.centroidal_map_time_variation may go
    back to it.
    """
    rng = np.random.default_rng(11)
    robot = load_robot("sagittal")
    model = robot.model
    q = pin.randomConfiguration(model, -np.ones(robot.nq), np.ones(robot.nq))
    v = rng.normal(size=robot.nv)
    d = model.createData()
    pin.computeCentroidalMapTimeVariation(model, d, q, v)
    assert not np.allclose(d.dAg @ v, robot.centroidal_momentum_bias(q, v), atol=1e-3)
    ff = load_robot("free-flyer")
    q = pin.randomConfiguration(ff.model, -np.ones(ff.nq), np.ones(ff.nq))
    v = rng.normal(size=ff.nv)
    fresh = ff.model.createData()
    pin.computeCentroidalMapTimeVariation(ff.model, fresh, q, v)
    used = ff.model.createData()
    pin.computeCentroidalMomentum(ff.model, used, pin.integrate(ff.model, q, 0.1 * v), v)
    pin.computeCentroidalMapTimeVariation(ff.model, used, q, v)
    assert not np.allclose(fresh.dAg, used.dAg, atol=1e-3)


def test_named_access_and_errors(robot):
    assert robot.q_index("tail") == 7 and robot.v_index("hip_left") == 3
    with pytest.raises(FrameNotFound, match="hip_left"):
        robot.joint_id("hip_middle")
    with pytest.raises(FrameNotFound, match="imu"):
        robot.frame_id("camera")
    with pytest.raises(ParameterError, match="sagittal"):
        load_robot("planar")
    q = robot.nominal_configuration()
    assert robot.frame_id("ir_front") != robot.frame_id("ir_rear")
    # IR beams (+x of the frame) point down at zero pitch
    for name in ("ir_front", "ir_rear"):
        R = robot.frame_placement(q, name).rotation
        assert np.allclose(R[:, 0], [0, 0, -1], atol=1e-12)
    front = robot.frame_placement(q, "ir_front").translation
    rear = robot.frame_placement(q, "ir_rear").translation
    assert front[0] - rear[0] == pytest.approx(RobotParams().ir_baseline_m)


def test_sagittal_pitch_is_rep103_nose_down_positive(robot):
    q = robot.nominal_configuration(z=0.5, pitch=0.1)
    front = robot.frame_placement(q, "ir_front").translation
    rear = robot.frame_placement(q, "ir_rear").translation
    assert front[2] < rear[2]  # positive pitch about +y lowers the nose
