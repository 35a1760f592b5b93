"""Baselines: conventions of the ahrs Madgwick wrapper and of the complementary filter on synthetic signals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.estimation import (
    ComplementaryConfig,
    ComplementaryFilter,
    MadgwickConfig,
    MadgwickFilter,
)
from kangaroo_pin.robot.samples import ImuSample, SensorSample

G = 9.81  # the project's world (the baselines' and the synthetic data's default)
TICK = 0.002


def static(theta, t, gyro_y=0.0):
    f = np.array([-math.sin(theta) * G, 0.0, math.cos(theta) * G])
    return SensorSample(
        t_s=t, imu=ImuSample(t, np.array([0.0, gyro_y, 0.0]), f), ir_front=None, ir_rear=None, encoders=None
    )


@pytest.mark.parametrize("make", [lambda: ComplementaryFilter(), lambda: MadgwickFilter()])
@pytest.mark.parametrize("theta_deg", [-8.0, 5.0])
def test_static_tilt_sign_follows_rep103(make, theta_deg):
    """Positive pitch is nose-down: the accelerometer then reads -g sin(theta) on x."""
    est = make()
    th = math.radians(theta_deg)
    for k in range(200):
        e = est.update(static(th, k * TICK, gyro_y=1e-6))
    assert e.pitch_rad == pytest.approx(th, abs=math.radians(0.2))


def test_madgwick_quaternion_convention():
    th = 0.3
    q = np.array([math.cos(th / 2), 0.0, math.sin(th / 2), 0.0])
    assert MadgwickFilter.pitch_from_quaternion(q) == pytest.approx(th)


@pytest.mark.parametrize(
    "make",
    [
        lambda: ComplementaryFilter(ComplementaryConfig(calibration_s=0.0)),
        lambda: MadgwickFilter(MadgwickConfig(calibration_s=0.0)),
    ],
)
def test_gyro_integration_follows_a_rotation(make):
    """Pitching at 0.5 rad/s for 0.2 s: both follow the gyro (the accelerometer only corrects slowly)."""
    est = make()
    th = 0.0
    for k in range(100):
        th = 0.5 * k * TICK
        e = est.update(static(th, k * TICK, gyro_y=0.5))
    assert e.pitch_rad == pytest.approx(th, abs=math.radians(0.5))


def test_calibration_removes_the_gyro_bias():
    est = ComplementaryFilter(ComplementaryConfig(calibration_s=0.5, time_constant_s=1e3))
    for k in range(1000):
        e = est.update(static(0.0, k * TICK, gyro_y=0.01))
    assert e.gyro_bias_rad_per_s == pytest.approx(0.01)
    assert abs(e.pitch_rad) < 0.002
