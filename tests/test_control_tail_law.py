"""The tail law from Pinocchio's A_G: conserves momentum, holds the pitch, agrees with a planar derivation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin import load_robot
from kangaroo_pin.control.database import hip_angle_from_rod_angle
from kangaroo_pin.control.tail_law import (
    PitchPlan,
    tail_flight_trajectory,
    tail_flight_trajectory_planar,
)
from kangaroo_pin.control.trajectories import LegFlightProfile, fit_quintic
from kangaroo_pin.params import RobotParams
from kangaroo_pin.rslip import stride


@pytest.fixture(scope="module")
def default_leg():
    p = RobotParams()
    res = stride(1.5, math.radians(44), math.radians(58), p.rslip(), history=True)
    q, _ = fit_quintic(res.t_s, hip_angle_from_rod_angle(res.theta_rad, p.zeta_rad))
    return LegFlightProfile(
        q.position(q.duration_s), q.velocity(q.duration_s), q.position(0), q.velocity(0), res.flight_time_s
    )


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_pinocchio_and_planar_tail_laws_agree_within_1_percent(robot, default_leg):
    """The issue's cross-check on the default condition (1.5 m/s, 44 deg, 58 deg)."""
    a = tail_flight_trajectory(robot, default_leg, tail_start_rad=math.radians(45))
    b = tail_flight_trajectory_planar(RobotParams(), default_leg, tail_start_rad=math.radians(45))
    swing = a.tail_rad.max() - a.tail_rad.min()
    assert swing > math.radians(5)  # there is something to compare
    assert np.max(np.abs(a.tail_rad - b.tail_rad)) <= 0.01 * swing
    assert a.momentum_y_nms == pytest.approx(b.momentum_y_nms, rel=1e-2)
    # in fact they agree to integration round-off
    assert np.max(np.abs(a.tail_rad - b.tail_rad)) < 1e-8


def test_the_tail_trajectory_conserves_centroidal_angular_momentum(robot, default_leg):
    sol = tail_flight_trajectory(
        robot, default_leg, tail_start_rad=math.radians(45), pitch_lo_rad=0.05, pitch_rate_lo_rad_per_s=-0.3
    )
    q = robot.nominal_configuration(z=1.0)
    ks = []
    for i, t in enumerate(sol.t_s):
        qh, qdh, _ = default_leg.state(float(t))
        p, pd = PitchPlan(0.05, -0.3, 0.0, default_leg.flight_time_s).state(float(t))
        q[2], q[3], q[5], q[7] = p, qh, qh, sol.tail_rad[i]
        v = np.zeros(robot.nv)
        v[2], v[3], v[5], v[7] = pd, qdh, qdh, sol.tail_rate_rad_per_s[i]
        ks.append(robot.centroidal_momentum(q, v)[4])
    assert np.ptp(ks) < 1e-9 * max(1.0, abs(np.mean(ks))) + 1e-9
    assert sol.pitch_rad[0] == pytest.approx(0.05) and sol.pitch_rad[-1] == pytest.approx(0.0, abs=1e-12)


def test_tail_moves_against_the_leg_swing(robot, default_leg):
    """Swinging the legs forward (negative hip rate) must raise the tail (positive tail rate)."""
    sol = tail_flight_trajectory(robot, default_leg, tail_start_rad=math.radians(45))
    t1, t2, t3, _ = default_leg.boundaries_s
    mid = (sol.t_s > t2 + 0.2 * (t3 - t2)) & (sol.t_s < t3 - 0.2 * (t3 - t2))
    assert np.all(sol.tail_rate_rad_per_s[mid] > 0)


def test_the_flight_quintic_fits_the_tail_law(robot, default_leg):
    sol = tail_flight_trajectory(robot, default_leg, tail_start_rad=math.radians(45))
    pos, _, _ = sol.quintic.evaluate(sol.t_s)
    assert np.max(np.abs(pos - sol.tail_rad)) == pytest.approx(sol.fit_residual_rad)
    assert sol.fit_residual_rad < math.radians(1.0)
