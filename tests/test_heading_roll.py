"""The 3-D robot's commanded heading, and the heading and roll the controller believes (control/heading.py,
control/roll_estimate.py), against rotations built by Pinocchio; the gyro's calibration at rest."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.control.heading import HeadingIntegrator, HeadingReference, gyro_bias_from_rest
from kangaroo_pin.control.roll_estimate import RollEstimator, roll_from_mean_specific_force
from kangaroo_pin.errors import ParameterError, SimulationError
from kangaroo_pin.robot.samples import MotorCommand
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig


def test_a_circle_holds_the_rate_and_a_figure_eight_reverses_it_after_each_full_turn() -> None:
    w = math.radians(20.0)
    circle = HeadingReference(w)
    assert circle.heading_rad(9.0) == pytest.approx(w * 9.0) and circle.rate_rad_per_s(100.0) == w
    eight = HeadingReference(w, "figure-eight")
    loop = eight.loop_time_s
    assert loop == pytest.approx(18.0)
    assert eight.heading_rad(0.5 * loop) == pytest.approx(math.pi)
    assert eight.heading_rad(loop) == pytest.approx(2.0 * math.pi)
    assert eight.rate_rad_per_s(1.2 * loop) == -w and eight.heading_rad(1.5 * loop) == pytest.approx(math.pi)
    assert eight.heading_rad(2.0 * loop) == pytest.approx(0.0, abs=1e-9)  # back at the start: the loops meet
    assert HeadingReference(-w, "figure-eight").heading_rad(0.5 * loop) == pytest.approx(-math.pi)
    assert HeadingReference(0.0, "figure-eight").heading_rad(5.0) == 0.0
    with pytest.raises(ParameterError, match="circle"):
        HeadingReference(w, "square")


def _attitude(t: float) -> tuple[float, float, float]:
    """A hopping-like attitude: a steady turn, a pitch oscillating at the stride rate, a lean [rad]."""
    return 0.05 + 0.02 * math.sin(3.0 * t), 0.1 * math.sin(2.0 * math.pi * 2.7 * t), 0.7 * t


def _rotation(t: float) -> np.ndarray:
    roll, pitch, yaw = _attitude(t)
    return pin.utils.rpyToMatrix(roll, pitch, yaw)  # Rz(yaw) Ry(pitch) Rx(roll)


def _body_rate(t: float, h: float = 1e-6) -> np.ndarray:
    """omega in body axes from the rotation's central difference: R(t)^T R(t + h) = Exp(omega h)."""
    return pin.log3(_rotation(t - h).T @ _rotation(t + h)) / (2.0 * h)


def test_the_heading_integrates_the_world_yaw_rate_of_pitched_and_rolled_body_rates() -> None:
    heading = HeadingIntegrator()
    dt = 0.002
    for k in range(2501):  # 5 s
        t = k * dt
        roll, pitch, _ = _attitude(t)
        heading.update(t, _body_rate(t), roll, pitch)
    assert heading.heading_rad == pytest.approx(_attitude(5.0)[2], abs=1e-4)
    naive = sum(_body_rate(k * dt)[2] * dt for k in range(2500))  # the body z rate alone is not the yaw rate
    assert abs(naive - _attitude(5.0)[2]) > 1e-2


def test_the_roll_follows_the_gyro_between_strides() -> None:
    est = RollEstimator(stride_gain=0.0)
    est.roll_rad = _attitude(0.0)[0]
    dt = 0.002
    for k in range(1001):
        t = k * dt
        _, pitch, _ = _attitude(t)
        est.update(t, _body_rate(t), np.array([0.0, 0.0, 9.81]), pitch)
    assert est.roll_rad == pytest.approx(_attitude(2.0)[0], abs=2e-4)


def test_the_stride_mean_specific_force_gives_the_roll_with_the_centripetal_term_taken_out() -> None:
    g, a_y = 9.81, 0.73  # 1.05 m/s at 40 deg/s
    for roll, pitch in ((0.05, 0.1), (-0.03, -0.2), (0.0, 0.0)):
        R = pin.utils.rpyToMatrix(roll, pitch, 0.0)
        f = R.T @ np.array([0.0, a_y, g])
        assert roll_from_mean_specific_force(f, a_y, pitch, g) == pytest.approx(roll, abs=1e-12)
    # an estimate 2 deg off is pulled by stride_gain of the difference at each stride
    est = RollEstimator(stride_gain=0.5)
    est.roll_rad = math.radians(2.0)
    R = pin.utils.rpyToMatrix(0.0, 0.05, 0.0)
    for k in range(10):
        est.update(0.002 * k, np.zeros(3), R.T @ np.array([0.0, a_y, g]), 0.05)
    assert est.on_stride(1.05, a_y / 1.05) == pytest.approx(-math.radians(1.0), abs=1e-9)
    assert est.roll_rad == pytest.approx(math.radians(1.0), abs=1e-9)
    assert est.on_stride(math.nan, 0.0) == 0.0  # no readings since, no speed: nothing moves


def test_the_gyro_at_rest_reads_its_turn_on_bias() -> None:
    backend = SimBackend(SimConfig())
    with pytest.raises(SimulationError, match="reset"):
        backend.gyro_at_rest(1.0)
    backend.reset(3)
    suite_bias = backend._suite.gyro_bias_rad_per_s.copy()  # the truth about the sensor (not the controller's)
    readings = backend.gyro_at_rest(1.0)
    assert readings.shape == (500, 3)
    sigma = backend._sensor_config.imu.gyro_sigma_rad_per_s
    assert gyro_bias_from_rest(readings) == pytest.approx(suite_bias, abs=4.0 * sigma / math.sqrt(500) + 1e-4)
    with pytest.raises(ParameterError, match="positive"):
        backend.gyro_at_rest(0.0)
    backend.step(MotorCommand(0.0, 0.0, 0.0))
    with pytest.raises(SimulationError, match="before any step"):
        backend.gyro_at_rest(1.0)
