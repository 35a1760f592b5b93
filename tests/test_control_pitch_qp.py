"""The pitch QP: its model is the robot's dynamics, it respects the tail's limits, and it says when it failed."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from kangaroo_pin.control.pitch_qp import (
    PitchModel,
    PitchQp,
    PitchQpConfig,
    pitch_model,
)

from kangaroo_pin import load_robot

TAIL_LIMITS = (0.0, 0.5 * math.pi)


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _indices(robot):
    return robot.pitch_q_index, robot.v_index("tail"), (robot.v_index("hip_left"), robot.v_index("hip_right"))


def test_flight_model_conserves_centroidal_angular_momentum(robot):
    """In flight the model's accelerations keep dh_G/dt angular = 0 for any torques (gravity has no moment)."""
    m, d = robot.model, robot.create_data()
    ip, it, ih = _indices(robot)
    rng = np.random.default_rng(0)
    for _ in range(5):
        q = robot.nominal_configuration(z=0.4, pitch=rng.uniform(-0.3, 0.3), hip=rng.uniform(-0.6, 0.4),
                                        tail=rng.uniform(0.1, 1.4))
        v = rng.normal(size=robot.nv)
        tau = np.zeros(robot.nv)
        tau[[ih[0], ih[1], it]] = rng.uniform(-3, 3, 3)
        model = pitch_model(m, d, q, v, tau, ip=ip, it=it, ih=ih)
        qdd = pin.aba(m, d, q, v, tau)
        assert model.g0 == pytest.approx(qdd[ip], abs=1e-9) and model.a0 == pytest.approx(qdd[it], abs=1e-9)
        dh = pin.computeCentroidalMomentumTimeVariation(m, d, q, v, qdd)
        assert abs(dh.angular[1]) < 1e-9  # pitch axis: conserved
        # a torque correction changes the pitch acceleration as the model says
        dtau = np.zeros(robot.nv)
        dtau[it] = 0.7
        qdd2 = pin.aba(m, d, q, v, tau + dtau)
        assert qdd2[ip] - qdd[ip] == pytest.approx(0.7 * model.g_t, rel=1e-9, abs=1e-12)


def test_stance_model_keeps_the_contact_points_still(robot):
    m, d = robot.model, robot.create_data()
    ip, it, ih = _indices(robot)
    q = robot.nominal_configuration(z=0.18, hip=-0.3)
    v = np.zeros(robot.nv)
    pin.computeJointJacobians(m, d, q)
    pin.updateFramePlacements(m, d)
    rows = []
    for side in ("left", "right"):
        J = pin.getFrameJacobian(m, d, robot.frame_id(f"arc_centre_{side}"), pin.LOCAL_WORLD_ALIGNED)
        rows += [J[0] - 0.1 * J[4], J[2]]
    J = np.array(rows)
    tau = np.zeros(robot.nv)
    tau[it] = 1.0
    model = pitch_model(m, d, q, v, tau, ip=ip, it=it, ih=ih, contact_jacobian=J)
    from kangaroo_pin.control.pitch_qp import constrained_operator

    Minv = np.linalg.inv(pin.crba(m, d, q) + np.triu(pin.crba(m, d, q), 1).T * 0)
    Minv = np.linalg.inv(np.triu(pin.crba(m, d, q)) + np.triu(pin.crba(m, d, q), 1).T)
    K = constrained_operator(Minv, J)
    assert np.allclose(J @ K, 0.0, atol=1e-6)  # any torque: the contact points do not accelerate
    assert model.g_t != 0.0 and model.g_h != 0.0


states = st.fixed_dictionaries({
    "g0": st.floats(-50, 50), "g_t": st.floats(-40, 40), "g_h": st.floats(-40, 40), "a0": st.floats(-300, 300),
    "k_tt": st.floats(5, 200), "k_th": st.floats(-50, 50), "pitch": st.floats(-0.6, 0.6),
    "pitch_rate": st.floats(-5, 5), "tail": st.floats(0.0, 0.5 * math.pi), "tail_rate": st.floats(-20, 20),
    "tau_lo": st.floats(-6, 0), "tau_hi": st.floats(0, 6), "hip": st.floats(0, 4), "stance": st.booleans()})


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(states)
def test_qp_never_violates_the_tail_limits(s):
    qp = PitchQp(PitchQpConfig())
    c = qp.config
    model = PitchModel(s["g0"], s["g_t"], s["g_h"], s["a0"], s["k_tt"], s["k_th"])
    res = qp.solve(model, pitch_rad=s["pitch"], pitch_rate_rad_per_s=s["pitch_rate"], target_rad=0.0,
                   tail_rad=s["tail"], tail_rate_rad_per_s=s["tail_rate"], tail_limits_rad=TAIL_LIMITS,
                   tail_torque_bounds_nm=(s["tau_lo"], s["tau_hi"]), hip_torque_bounds_nm=(-s["hip"], s["hip"]),
                   control_period_s=0.002, stance=s["stance"])
    assert res.solved, res.status
    dt_t, dt_h = res.x
    tol = 1e-4
    assert s["tau_lo"] - tol <= dt_t <= s["tau_hi"] + tol  # the tail drive's torque limits
    assert -s["hip"] - tol <= dt_h <= s["hip"] + tol
    acc = s["a0"] + s["k_tt"] * dt_t + s["k_th"] * dt_h
    Th = c.stop_horizon_s
    pos = s["tail"] + s["tail_rate"] * Th + 0.5 * Th * Th * acc
    lo, hi = TAIL_LIMITS[0] + c.stop_margin_rad, TAIL_LIMITS[1] - c.stop_margin_rad
    # the tail accelerations any admissible correction could give
    ends = [s["a0"] + s["k_tt"] * t + s["k_th"] * hh for t in (s["tau_lo"], s["tau_hi"]) for hh in (-s["hip"], s["hip"])]
    y_lo, y_hi = min(ends), max(ends)
    reach = [s["tail"] + s["tail_rate"] * Th + 0.5 * Th * Th * a for a in (y_lo, y_hi)]
    if reach[1] >= lo and reach[0] <= hi:  # the stop margin can be kept: it is
        assert lo - 1e-6 <= pos <= hi + 1e-6
        assert res.stop_reachable
    else:  # it cannot: the QP brakes as hard as it may, away from the near stop
        assert not res.stop_reachable
        assert acc == pytest.approx(y_hi if reach[1] < lo else y_lo, abs=1e-9 * (1 + abs(acc)))
        assert res.status == "braking at the tail stop"
    v_next = s["tail_rate"] + 0.002 * acc
    vmax = c.tail_velocity_limit_rad_per_s
    s_lo, s_hi = (lo - s["tail"] - s["tail_rate"] * Th) / (0.5 * Th * Th), (hi - s["tail"] - s["tail_rate"] * Th) / (0.5 * Th * Th)
    s_lo, s_hi = max(s_lo, y_lo), min(s_hi, y_hi)
    v_lo, v_hi = (-vmax - s["tail_rate"]) / 0.002, (vmax - s["tail_rate"]) / 0.002
    if res.stop_reachable and v_lo <= s_hi and v_hi >= s_lo:  # compatible with the stop: the speed limit holds
        assert abs(v_next) <= vmax + 1e-6


def test_qp_tracks_the_pitch_target_when_nothing_binds():
    qp = PitchQp(PitchQpConfig(w_tail=1e-9))
    model = PitchModel(0.0, -10.0, 0.0, 0.0, 50.0, 0.0)
    res = qp.solve(model, pitch_rad=0.02, pitch_rate_rad_per_s=0.0, target_rad=0.0, tail_rad=0.8,
                   tail_rate_rad_per_s=0.0, tail_limits_rad=TAIL_LIMITS, tail_torque_bounds_nm=(-6, 6),
                   hip_torque_bounds_nm=(0, 0), control_period_s=0.002)
    assert res.solved and res.active == ("hip_torque",)
    assert res.pitch_acc_predicted_rad_per_s2 == pytest.approx(res.pitch_acc_target_rad_per_s2, rel=1e-3)
    assert res.pitch_acc_target_rad_per_s2 == pytest.approx(-150.0 * 0.02)


def test_qp_reports_bad_inputs_as_unsolved_and_counts_them():
    qp = PitchQp()
    model = PitchModel(float("nan"), -10.0, 0.0, 0.0, 50.0, 0.0)
    res = qp.solve(model, pitch_rad=0.0, pitch_rate_rad_per_s=0.0, target_rad=0.0, tail_rad=0.8,
                   tail_rate_rad_per_s=0.0, tail_limits_rad=TAIL_LIMITS, tail_torque_bounds_nm=(-6, 6),
                   hip_torque_bounds_nm=(0, 0), control_period_s=0.002)
    assert not res.solved and "non-finite" in res.status and np.all(np.isnan(res.x))
    res = qp.solve(PitchModel(0.0, -10.0, 0.0, 0.0, 50.0, 0.0), pitch_rad=0.0, pitch_rate_rad_per_s=0.0,
                   target_rad=0.0, tail_rad=0.8, tail_rate_rad_per_s=0.0, tail_limits_rad=TAIL_LIMITS,
                   tail_torque_bounds_nm=(2.0, -2.0), hip_torque_bounds_nm=(0, 0), control_period_s=0.002)
    assert not res.solved and "tail_torque" in res.status
    assert qp.failures == 2 and qp.solves == 2
