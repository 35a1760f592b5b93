"""The uneven ground's incline (SumOfSinesGround.slope_rad): heights, analytic slopes, the smooth ramp-in."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.errors import ParameterError
from kangaroo_pin.sim.terrain import SumOfSinesGround

K = (2 * math.pi / 0.37, 2 * math.pi / 0.61, 2 * math.pi / 1.13)
PH = (0.3, 1.9, 4.0)


@pytest.mark.parametrize("amplitude", [0.0, 0.003])
def test_incline_adds_a_ramped_slope(amplitude):
    theta = math.radians(3.0)
    flat = SumOfSinesGround(amplitude, K, PH)
    ground = SumOfSinesGround(amplitude, K, PH, slope_rad=theta)
    x = np.linspace(-1.0, 6.0, 2001)
    h, s = np.zeros_like(x), np.zeros_like(x)
    ground.height_and_slope(x, h, s)
    h0, s0 = np.zeros_like(x), np.zeros_like(x)
    flat.height_and_slope(x, h0, s0)
    # scalar and vectorised forms agree, the slope is the height's derivative
    assert h == pytest.approx([ground.height_m(float(xi)) for xi in x], abs=1e-12)
    assert s == pytest.approx([ground.slope(float(xi)) for xi in x], abs=1e-12)
    e = 1e-6
    assert s == pytest.approx([(ground.height_m(xi + e) - ground.height_m(xi - e)) / (2 * e) for xi in x], abs=1e-6)
    # level and at zero behind the ramp, the full incline beyond it: tan(3 deg) per metre on top of the sines
    behind, beyond = x < -0.2, x > 0.8
    assert np.all(h[behind] == 0.0) and np.all(s[behind] == 0.0)
    assert s[beyond] - s0[beyond] == pytest.approx(math.tan(theta), abs=1e-12)
    assert h[beyond] - h0[beyond] == pytest.approx(math.tan(theta) * (x[beyond] + 0.2 - 0.5), abs=1e-12)
    assert np.max(np.abs(np.diff(s - s0))) < 1e-3  # no kink: the slope ramps in over the ramp's 1 m
    # at the robot's start (x = 0) the incline has raised the ground by tan(theta) 0.2^2 / 2 only
    assert ground.height_m(0.0) - flat.height_m(0.0) == pytest.approx(math.tan(theta) * 0.02, abs=1e-12)


def test_zero_incline_is_the_plain_sum_of_sines():
    a, b = SumOfSinesGround(0.004, K, PH), SumOfSinesGround(0.004, K, PH, slope_rad=0.0)
    x = np.linspace(-1, 3, 101)
    assert [a.height_m(xi) for xi in x] == [b.height_m(xi) for xi in x]


def test_incline_beyond_30_deg_is_refused():
    with pytest.raises(ParameterError, match="slope_rad"):
        SumOfSinesGround(0.0, K, PH, slope_rad=math.radians(31.0))
