"""The stance tail return as a running mean of the touchdown offsets (``stance.tail_return_mean_gain``;
:mod:`kangaroo_pin.control.tail_return`): docs/control.md, "The stance tail return as a running mean"."""

from __future__ import annotations

import math

import pytest

from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.control.config import ControllerConfig, StanceConfig
from kangaroo_pin.control.controller import Controller
from kangaroo_pin.control.tail_return import StanceTailReturn
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.experiment import ExperimentConfig, run_experiment

START_RAD = 0.785  # a flight-start angle [rad]
LIMIT_RAD = math.radians(25.0)


def returns_in_loop(law: StanceTailReturn, excursions_rad: list[float]) -> tuple[list[float], list[float]]:
    """The stride loop the law closes: the tail touches down at offset x, the stance returns r, the next flight
    moves it by e: x' = x - r + e. Returns (the returns, the touchdown offsets) [rad]."""
    x = 0.0
    returns, offsets = [], []
    for e in excursions_rad:
        r = law.commanded_return_rad(START_RAD + x, START_RAD)
        returns.append(r)
        offsets.append(x)
        x = x - r + e
    return returns, offsets


def test_gain_zero_is_the_touchdown_offset_within_the_limit() -> None:
    """The default (gain 0) and gain 1 return the touchdown's own offset, clipped at the limit, as before; the
    deviation allowance (0.15 rad) applies only with a gain."""
    assert StanceConfig().tail_return_mean_gain == 0.0
    assert StanceConfig().tail_return_deviation_limit_rad == 0.15
    for gain in (0.0, 1.0):
        law = StanceTailReturn(LIMIT_RAD, gain)
        assert law.target_rad(START_RAD + 0.1, START_RAD) == pytest.approx(START_RAD)
        assert law.target_rad(START_RAD + 0.9, START_RAD) == pytest.approx(START_RAD + 0.9 - LIMIT_RAD)
        assert law.target_rad(START_RAD - 0.9, START_RAD) == pytest.approx(START_RAD - 0.9 + LIMIT_RAD)


def test_alternating_flight_excursions_get_the_same_return_every_stance() -> None:
    """Flights moving the tail by a +- b by turns (5 +- 20 deg): returning the touchdown offset alternates the
    return by the whole +-20 deg; the running mean (gain 0.3) returns 5 deg every stance to within
    +- b g / (4 - 3 g) = +-1.94 deg, the alternation left in the tail (touchdown offsets 5 +- 11 deg)."""
    a, b, g = math.radians(5.0), math.radians(20.0), 0.3
    excursions = [a + b * (-1) ** k for k in range(80)]
    old, _ = returns_in_loop(StanceTailReturn(LIMIT_RAD, 0.0), excursions)
    assert max(old[-10:]) - min(old[-10:]) == pytest.approx(2 * b, abs=1e-9)
    new, offsets = returns_in_loop(StanceTailReturn(LIMIT_RAD, g), excursions)
    settled = new[-10:]
    assert sum(settled) / len(settled) == pytest.approx(a, abs=1e-6)
    assert max(settled) - min(settled) == pytest.approx(2 * b * g / (4 - 3 * g), abs=1e-6)
    assert math.degrees(max(settled) - min(settled)) < 4.0
    assert math.degrees(max(offsets[-10:]) - min(offsets[-10:])) == pytest.approx(2 * 10.97, abs=0.05)


def test_a_steady_drift_is_returned_in_full() -> None:
    """Every flight moving the tail up by 12 deg: the return settles at 12 deg a stance (the tail touching down
    12 deg above its start and lifting off at it); the poles' magnitude sqrt(1 - g) sets how fast."""
    a = math.radians(12.0)
    returns, offsets = returns_in_loop(StanceTailReturn(LIMIT_RAD, 0.3), [a] * 80)
    assert returns[-1] == pytest.approx(a, abs=1e-6)
    assert offsets[-1] == pytest.approx(a, abs=1e-6)
    assert abs(returns[20] - a) < 0.84**20 * a * 2.0  # decays at about sqrt(0.7) = 0.84 a stride


def test_the_limit_and_the_deviation_bound_the_return() -> None:
    """The return is the mean plus at most the deviation limit of the touchdown's departure, within the limit."""
    law = StanceTailReturn(LIMIT_RAD, 0.5, deviation_limit_rad=0.05)
    r = law.commanded_return_rad(START_RAD + 0.4, START_RAD)  # mean 0.2, departure 0.2 -> 0.05
    assert r == pytest.approx(0.25)
    r = law.commanded_return_rad(START_RAD + 2.0, START_RAD)  # mean 1.1: the limit
    assert r == pytest.approx(LIMIT_RAD)
    law.reset()
    assert law.mean_offset_rad == 0.0
    assert StanceTailReturn(LIMIT_RAD, 0.5).commanded_return_rad(START_RAD - 0.2, START_RAD) == pytest.approx(-0.1)


def test_a_touchdown_near_the_mean_is_returned_in_full() -> None:
    """With 0.15 rad allowed beyond the mean, a touchdown within it is returned whole (the touchdown-offset law);
    the alternation's larger departures are returned at most 0.15 rad beyond the mean."""
    law = StanceTailReturn(LIMIT_RAD, 0.3, deviation_limit_rad=0.15)
    assert law.commanded_return_rad(START_RAD + 0.1, START_RAD) == pytest.approx(0.1)  # mean 0.03
    assert law.mean_offset_rad == pytest.approx(0.03)
    assert law.commanded_return_rad(START_RAD + 0.5, START_RAD) == pytest.approx(0.171 + 0.15)  # mean 0.171


@pytest.mark.parametrize(
    ("field", "value"),
    [("tail_return_mean_gain", -0.1), ("tail_return_mean_gain", 1.5), ("tail_return_deviation_limit_rad", -0.01)],
)
def test_out_of_range_settings_are_refused(field: str, value: float) -> None:
    with pytest.raises(ParameterError, match=field):
        StanceConfig(**{field: value})


def test_the_closed_loop_policy_uses_the_mean_and_resets_it() -> None:
    """The closed loop's stance tail target follows the running mean from its config; a new run starts afresh."""
    stance = StanceConfig(tail_return_mean_gain=0.5, tail_return_deviation_limit_rad=0.0)  # the mean alone
    policy = Controller(ControllerConfig(stance=stance)).mode
    assert policy.stance_tail_target(START_RAD + 0.2, START_RAD) == pytest.approx(START_RAD + 0.1)
    assert policy.stance_tail_target(START_RAD + 0.2, START_RAD) == pytest.approx(START_RAD + 0.05)
    policy.reset()
    assert policy.stance_tail_target(START_RAD + 0.2, START_RAD) == pytest.approx(START_RAD + 0.1)


@pytest.mark.slow
def test_a_lighter_body_holds_with_the_mean_return() -> None:
    """Body mass -15 % (seed 0, a tuning seed), where the touchdown-offset return falls after about 20 strides:
    with the running mean (gain 0.3, 0.15 rad beyond it) the run completes 60 strides at a pitch RMS under 1.5 deg."""

    def run(gain: float):
        cfg = apply_overrides(
            ExperimentConfig(strides=60, seed=0),
            {
                "plant.body_mass_scale": 0.85,
                "controller.stance.tail_return_mean_gain": gain,
                "controller.stance.tail_return_deviation_limit_rad": 0.15,
            },
        )
        return run_experiment(cfg, None, progress=False)

    assert run(0.0).strides_completed < 40
    new = run(0.3)
    assert new.strides_completed == 60 and new.pitch_rms_deg < 1.5
