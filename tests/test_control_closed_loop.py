"""Closed-loop pieces against the physics: the forward-speed estimator, the stance pitch model, the speed loop,
and a closed-loop run that has to meet the headline's nominal figures over 30 strides."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.control.controller import Controller
from kangaroo_pin.control.forward_speed import StanceForwardSpeed
from kangaroo_pin.control.gait import (
    ForwardSpeedLoop,
    GaitStabilizer,
    GaitStabilizerConfig,
)
from kangaroo_pin.control.pitch_qp import pitch_model
from kangaroo_pin.params import RSlipParams
from kangaroo_pin.robot.conventions import HIP_JOINTS, TAIL_JOINT


def _estimator(dt: float = 0.002) -> StanceForwardSpeed:
    return StanceForwardSpeed(0.1, (-0.095, -0.069), (0.19, 0.038), (-0.006, 0.003), dt)


def test_forward_speed_estimator_recovers_a_rolling_motion_exactly():
    """Synthetic stance: pitch, hip and spring move smoothly, the IMU moves as the rolling kinematics say, the
    accelerometer reads the mean acceleration over each tick. The fit must give the IMU velocity at the end,
    also for samples past the part where the kinematics are trusted (the spring unloads)."""
    dt = 0.002
    est = _estimator(dt)
    est.start(0.0)
    t = np.arange(0, 0.15, dt)
    pitch = 0.03 * np.sin(20 * t)
    hip = -0.5 + 6.0 * t
    spring = -0.6 * np.sin(np.pi * t / 0.15)
    x = np.array([est.kinematic_x(p, h, s) for p, h, s in zip(pitch, hip, spring)])
    v = np.gradient(x, dt, edge_order=2)
    for k, tk in enumerate(t):
        a = (v[k] - v[k - 1]) / dt if k else 0.0  # mean horizontal acceleration over the tick before t_k
        p = pitch[k]
        fz = 25.0  # any vertical specific force; the horizontal part comes from a
        fx = (a - math.sin(p) * fz) / math.cos(p)  # so that cos(p) f_x + sin(p) f_z = a
        est.add(tk, p, hip[k], spring[k], True, fx, fz)
    got = est.estimate()
    assert got == pytest.approx(v[-1], abs=2e-3)
    # too few loaded samples: no estimate rather than a guess
    est.start(0.0)
    for k in range(5):
        est.add(k * dt, 0.0, 0.0, -0.5, True, 0.0, 9.81)
    assert est.estimate() is None


def _run(ctl: Controller, seed: int, t_end: float, on_tick=None):
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

    b = SimBackend(SimConfig(keep_truth_log=False))
    s = b.reset(seed)
    for _ in range(int(t_end / 0.002)):
        q0, v0 = b.plant.q.copy(), b.plant.v.copy()
        s = b.step(ctl.step(s))
        if on_tick is not None:
            on_tick(b, q0, v0)
    return b


def test_lift_off_forward_speed_estimate_matches_the_plant():
    """At each detected lift-off the estimate (sensors only) against the plant's COM velocity in that flight."""
    ctl = Controller()
    errors = []
    pending = {}

    def tick(b, q0, v0):
        m, d = b.plant.model, b.plant.data
        if ctl.liftoffs > pending.get("n", 0):
            pending.update(n=ctl.liftoffs, est=ctl.last_forward_speed_estimate, t=b.plant.t + 0.04)
        if "t" in pending and b.plant.t >= pending["t"]:
            pin.centerOfMass(m, d, b.plant.q, b.plant.v)
            if pending["est"] is not None and ctl.liftoffs > 2:
                errors.append(pending["est"] - float(d.vcom[0][0]))
            del pending["t"]

    _run(ctl, 0, 4.0, tick)
    errors = np.abs(errors)
    assert len(errors) >= 8
    assert errors.max() < 0.06 and errors.mean() < 0.03, errors


def test_controller_model_carries_the_rotor_inertia():
    ctl = Controller()
    arm = ctl.belief.model.armature
    for j, motor in ((HIP_JOINTS[0], ctl.config.hip_motor), (TAIL_JOINT, ctl.config.tail_motor)):
        assert arm[ctl.robot.v_index(j)] == pytest.approx(motor.reflected_inertia_kg_m2)


def test_stance_pitch_model_agrees_with_the_plant():
    """The QP's stance model (Pinocchio, contact-constrained, with the springs' torques, J-dot v and the rotor
    inertia) against the plant's own velocity-level contact simulation, on the plant's true state and applied
    torques, mid-stance (after the touchdown's sliding transient). Without the rotor inertia (the URDF alone) the
    model is off by several times more."""
    ctl = Controller()
    belief = ctl.belief
    K = ctl.robot.params.spring_stiffness_nm_per_rad
    bare = pin.Model(ctl.robot.model)  # no armature
    errs, errs_bare, truth = [], [], []

    def tick(b, q0, v0):
        if not all(b.plant.contact_active[:2]) or ctl.phase.phase != "stance":
            return
        touchdowns = [e.t_s for e in ctl.events if e.kind == "touchdown"]
        if not touchdowns or b.plant.t - touchdowns[-1] < 0.016:
            return
        acc = (b.plant.v[2] - v0[2]) / 0.002
        _, tau_act = b.plant.drive_state()
        tau = np.zeros(belief.model.nv)
        tau[list(belief.hip_v_indices) + [belief.tail_v_index]] = tau_act
        for i in belief.spring_v_indices:
            tau[i] = -K * q0[i]
        J, drift = belief.stance_contact_model(q0, v0.copy())
        args = dict(
            ip=belief.pitch_index,
            it=belief.tail_v_index,
            ih=belief.hip_v_indices,
            contact_jacobian=J,
            contact_drift=drift,
        )
        errs.append(pitch_model(belief.model, belief.model.createData(), q0, v0, tau, **args).g0 - acc)
        errs_bare.append(pitch_model(bare, bare.createData(), q0, v0, tau, **args).g0 - acc)
        truth.append(acc)

    _run(ctl, 0, 1.5, tick)
    errs, errs_bare, truth = map(np.abs, (errs, errs_bare, truth))
    assert len(errs) > 100
    assert np.median(errs) < 5.0, np.median(errs)  # rad/s^2
    assert np.median(errs) < 0.5 * np.median(truth)
    assert np.median(errs_bare) > 2.0 * np.median(errs)


def test_forward_speed_loop_sign_and_limit():
    st = GaitStabilizer.from_rslip(1.5, math.radians(44), math.radians(58), RSlipParams(), GaitStabilizerConfig())
    loop = ForwardSpeedLoop(st)
    target = st.target_forward_speed_m_per_s
    assert target == pytest.approx(1.5 * math.cos(math.radians(44)))
    assert loop.update(target - 0.2) > 0  # too slow: a steeper leg
    loop.reset()
    assert loop.update(target + 0.2) < 0
    assert loop.update(None) == 0.0
    for _ in range(1000):
        loop.update(target - 1.0)
    assert loop.integral_rad == pytest.approx(st.config.speed_integral_limit_rad)


def test_closed_loop_meets_the_nominal_headline_figures_over_30_strides():
    """30 strides on the defaults: completed, pitch RMS within the 3 deg target (it is ~0.5 deg) and the forward
    speed within 10 % of the R-SLIP's for the commanded condition."""
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    res = run_experiment(ExperimentConfig(strides=30, seed=3), progress=False)
    s = res.summary()
    assert res.ok, s
    assert s["pitch_rms_deg"] < 2.0, s
    assert abs(s["forward_speed_error_percent"]) < 10.0, s
    assert s["qp_failures"] == 0


def test_belief_pitch_model_is_pitch_model_with_the_springs_and_the_contact():
    """BeliefModel.pitch_model_reference = pitch_model on the armature model with the springs' torques -K s and the
    rolling contact rows (velocity made consistent with them) in stance, and neither in flight (its compiled
    BeliefModel.pitch_model equals it to rounding: tests/test_belief_kernels.py)."""
    belief = Controller().belief
    m = belief.model
    q = belief.robot.nominal_configuration(z=0.17, pitch=0.05, hip=-0.3, tail=0.8)
    v = np.zeros(m.nv)
    v[belief.pitch_index], v[belief.hip_v_indices[0]], v[belief.hip_v_indices[1]] = -0.4, 5.0, 5.0
    torques, s = (1.0, 1.2, -0.5), -0.3
    args = dict(ip=belief.pitch_index, it=belief.tail_v_index, ih=belief.hip_v_indices)
    tau = np.zeros(m.nv)
    tau[[belief.hip_v_indices[0], belief.hip_v_indices[1], belief.tail_v_index]] = torques
    flight = belief.pitch_model_reference(q, v.copy(), torques, False, s)
    assert flight == pitch_model(m, m.createData(), q, v, tau, **args)
    v_st = v.copy()
    J, drift = belief.stance_contact_model(q, v_st, solve_velocity=True)
    assert np.allclose(J @ v_st, 0.0, atol=1e-9)  # the solved forward speed and spring rate roll the arcs
    tau[list(belief.spring_v_indices)] = -belief.spring_stiffness_nm_per_rad * s
    stance = belief.pitch_model_reference(q, v.copy(), torques, True, s)
    assert stance == pitch_model(m, m.createData(), q, v_st, tau, contact_jacobian=J, contact_drift=drift, **args)
    assert stance != flight
