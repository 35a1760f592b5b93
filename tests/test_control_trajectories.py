"""Trajectory primitives: quintic fit, leg flight profile and tail stance return are continuous and correct."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.control.trajectories import (
    FlightProfileSettings,
    LegFlightProfile,
    Quintic,
    TailStanceProfile,
    fit_quintic,
)
from kangaroo_pin.errors import ParameterError


def test_fit_quintic_recovers_a_quintic_exactly():
    c = (0.1, -2.0, 30.0, -100.0, 500.0, -900.0)
    t = np.linspace(0, 0.15, 80)
    y = np.polyval(c[::-1], t)
    q, res = fit_quintic(t, y)
    assert res < 1e-10
    assert np.allclose(q.coeffs, c, rtol=1e-6, atol=1e-6)
    pos, vel, acc = q.evaluate(t)
    assert np.allclose(vel, np.polyval((np.array(c[1:]) * np.arange(1, 6))[::-1], t))
    assert q.velocity(0.05) == pytest.approx(np.polyval((np.array(c[1:]) * np.arange(1, 6))[::-1], 0.05), rel=1e-6)


def test_clamped_fit_meets_its_ends_exactly_and_stays_close():
    t = np.linspace(0, 0.2, 120)
    y = np.sin(25 * t) + 0.3 * t
    ends = (0.0, 25.3, float(np.sin(5.0) + 0.06), float(25 * np.cos(5.0) + 0.3))
    q, res = fit_quintic(t, y, start=ends[:2], end=ends[2:])
    assert (q.position(0), q.velocity(0), q.position(0.2), q.velocity(0.2)) == pytest.approx(ends, abs=1e-9)
    half, half_res = fit_quintic(t, y, start=ends[:2])
    assert (half.position(0), half.velocity(0)) == pytest.approx(ends[:2], abs=1e-9)
    free, free_res = fit_quintic(t, y)
    assert free_res <= half_res <= res < 5 * free_res + 1e-3


def test_fit_quintic_rejects_bad_input():
    with pytest.raises(ParameterError):
        fit_quintic(np.linspace(0, 1, 4), np.zeros(4))
    with pytest.raises(ParameterError):
        Quintic((1.0, 2.0), 1.0)  # type: ignore[arg-type]


def _check_c1(state, boundaries, eps=1e-9):
    for tb in boundaries:
        a, b = state(tb - eps), state(tb + eps)
        assert a[0] == pytest.approx(b[0], abs=1e-6), f"position jumps at t = {tb}"
        assert a[1] == pytest.approx(b[1], abs=1e-5), f"velocity jumps at t = {tb}"


def _check_derivative(state, T):
    """Velocity is the derivative of position (central differences) throughout."""
    for t in np.linspace(0.01 * T, 0.99 * T, 37):
        h = 1e-7
        fd = (state(t + h)[0] - state(t - h)[0]) / (2 * h)
        assert fd == pytest.approx(state(t)[1], abs=1e-4 * max(1.0, abs(state(t)[1])))


def test_leg_flight_profile_is_c1_and_meets_its_ends():
    leg = LegFlightProfile(q_lo=0.19, qd_lo=-1.8, q_td=-0.5585, qd_td=13.33, flight_time_s=0.2)
    _check_c1(leg.state, leg.boundaries_s[:-1])
    _check_derivative(leg.state, leg.flight_time_s)
    assert leg.state(0.0)[:2] == pytest.approx((0.19, -1.8))
    assert leg.state(leg.flight_time_s)[:2] == pytest.approx((-0.5585, 13.33), abs=1e-9)
    # decelerated to rest, held, then swung beyond the touchdown angle (further forward) by the overshoot
    t1, t2, t3, _ = leg.boundaries_s
    assert leg.state(0.5 * (t1 + t2))[1] == 0.0
    assert leg.state(t3)[0] == pytest.approx(-0.5585 - leg.settings.overshoot_rad)
    q, _, _ = leg.evaluate(np.linspace(0, 0.2, 400))
    assert q.min() == pytest.approx(-0.5585 - leg.settings.overshoot_rad, abs=1e-6)


def test_leg_flight_profile_rejects_too_short_flights_and_wrong_touchdown_rates():
    with pytest.raises(ParameterError, match="too short"):
        LegFlightProfile(0.19, -1.8, -0.56, 1.0, 0.05)
    with pytest.raises(ParameterError, match="swinging backwards"):
        LegFlightProfile(0.19, -1.8, -0.56, -1.0, 0.2)
    with pytest.raises(ParameterError):
        FlightProfileSettings(decel_fraction=0.0)


def test_tail_stance_profile_is_c1_and_returns_to_flight_start():
    tail = TailStanceProfile(q_td=0.92, qd_td=-0.4, q_flight_start=math.radians(45), stance_time_s=0.144)
    _check_c1(tail.state, [tail.slow_time_s])
    _check_derivative(tail.state, tail.stance_time_s)
    assert tail.state(0.0)[:2] == pytest.approx((0.92, -0.4))
    assert tail.state(tail.stance_time_s)[:2] == pytest.approx((math.radians(45), 0.0), abs=1e-12)
