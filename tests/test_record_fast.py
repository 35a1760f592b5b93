"""frozen_record (estimation/kernels.py) builds the tick's frozen records without their generated __init__: the
same fields and values as the class's own constructor, still frozen; the EKF's estimates and the QP's results it
builds carry every field."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kangaroo_pin.control.controller import Controller, ControllerConfig, TickRecord
from kangaroo_pin.control.pitch_qp import PitchModel, PitchQp, QpResult
from kangaroo_pin.estimation.ekf import PitchEstimate
from kangaroo_pin.estimation.health import Health
from kangaroo_pin.estimation.kernels import frozen_record
from kangaroo_pin.robot.samples import MotorCommand
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig

RECORDS = {
    PitchEstimate: {
        "t_s": 1.5,
        "pitch_rad": 0.1,
        "pitch_rate_rad_per_s": -0.2,
        "gyro_bias_rad_per_s": 0.01,
        "height_m": 0.3,
        "vertical_velocity_m_per_s": 0.4,
        "accel_bias_z_m_per_s2": -0.05,
        "covariance": np.eye(5),
        "phase": "flight",
        "used": ("ir_front",),
        "rejections": (),
        "flags": frozenset({"quasi_static"}),
        "health": Health(),
    },
    QpResult: {
        "solved": True,
        "status": "solved",
        "x": np.array([0.5, -0.25]),
        "solve_time_s": 1e-6,
        "primal_residual": 0.0,
        "dual_residual": 1e-15,
        "active": ("tail_torque",),
        "pitch_acc_target_rad_per_s2": -3.0,
        "pitch_acc_predicted_rad_per_s2": -2.5,
        "stop_reachable": True,
        "iterations": 0,
    },
    TickRecord: {
        "t_s": 1.5,
        "phase": "stance",
        "hip_ref_rad": 0.2,
        "tail_ref_rad": 1.1,
        "hip_torque_nm": -3.0,
        "tail_torque_nm": 0.5,
        "volts": np.array([1.0, 2.0, -3.0]),
        "pitch_est_rad": 0.01,
        "pitch_rate_est_rad_per_s": -0.3,
        "qp": None,
    },
    MotorCommand: {"hip_left_v": 1.0, "hip_right_v": -2.0, "tail_v": 0.25},
}


@pytest.mark.parametrize("cls", list(RECORDS))
def test_frozen_record_equals_the_constructor(cls) -> None:
    values = RECORDS[cls]
    assert {f.name for f in dataclasses.fields(cls)} == set(values)  # every field named
    assert not hasattr(cls, "__post_init__") and not hasattr(cls, "__slots__")  # what frozen_record relies on
    fast, ref = frozen_record(cls, values), cls(**values)
    assert type(fast) is cls
    for f in dataclasses.fields(cls):
        assert getattr(fast, f.name) is getattr(ref, f.name)
    with pytest.raises(dataclasses.FrozenInstanceError):
        fast.t_s = 0.0  # type: ignore[misc]
    assert repr(fast) == repr(ref)
    if cls is MotorCommand:
        assert fast == ref and hash(fast) == hash(ref)


def _all_fields(obj) -> bool:
    return set(vars(obj)) == {f.name for f in dataclasses.fields(type(obj))}


def test_the_estimates_and_qp_results_of_a_closed_loop_run_carry_every_field() -> None:
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    s = backend.reset(0)
    qps = 0
    for _ in range(300):
        cmd = ctl.step(s)
        assert _all_fields(cmd) and cmd == MotorCommand(*ctl.last.volts.tolist())  # type: ignore[union-attr]
        s = backend.step(cmd)
        assert _all_fields(ctl.ekf._last_estimate)
        assert ctl.last is None or _all_fields(ctl.last)
        if ctl.last is not None and ctl.last.qp is not None:
            qps += 1
            assert _all_fields(ctl.last.qp)
    assert qps > 100
    r = PitchQp().solve(
        PitchModel(3.0, -12.0, 4.0, 20.0, 60.0, -8.0),
        pitch_rad=0.1,
        pitch_rate_rad_per_s=0.0,
        target_rad=0.0,
        tail_rad=0.7,
        tail_rate_rad_per_s=0.0,
        tail_limits_rad=(0.0, 0.5 * math.pi),
        tail_torque_bounds_nm=(-3.0, 3.0),
        hip_torque_bounds_nm=(-1.0, 1.0),
        control_period_s=0.002,
    )
    assert r.solved and _all_fields(r)
