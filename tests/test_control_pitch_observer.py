"""The pitch disturbance observer: converges to what the model misses, per phase, bounded, and quiet on noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.control.pitch_observer import PitchDisturbanceObserver, PitchObserverConfig
from kangaroo_pin.errors import ParameterError

DT = 0.002


def _run(
    obs: PitchDisturbanceObserver,
    true_acc,
    model_acc,
    n: int,
    stance: bool = True,
    rate0: float = 0.0,
    noise: float = 0.0,
    seed: int = 0,
) -> tuple[float, list[float]]:
    """A body whose pitch acceleration is ``true_acc`` while the raw model predicts ``model_acc`` [rad/s^2]; the
    observer's correction goes into the prediction as the QP's model would take it. Returns (rate, d history)."""
    rng = np.random.default_rng(seed)
    rate, ds = rate0, []
    for _ in range(n):
        d = obs.update(stance, rate + noise * rng.standard_normal())
        ds.append(d)
        obs.record(model_acc)  # the raw model's prediction for the torques applied this tick
        rate += true_acc * DT
    return rate, ds


def test_it_converges_to_a_constant_mismatch_within_a_few_time_constants() -> None:
    cfg = PitchObserverConfig(stance=True, time_constant_s=0.02, settle_s=0.01)
    obs = PitchDisturbanceObserver(cfg, DT)
    _, ds = _run(obs, true_acc=12.0, model_acc=-3.0, n=60)  # the model misses 15 rad/s^2
    assert ds[0] == 0.0 and ds[4] == 0.0  # nothing before settle_s
    # first-order: after 0.1 s (5 T past the settle) within 1 %
    assert ds[-1] == pytest.approx(15.0, rel=0.01)
    assert all(b >= a - 1e-12 for a, b in zip(ds[6:], ds[7:]))  # monotone approach, no overshoot


def test_a_new_phase_starts_from_zero_and_flight_is_off_by_default() -> None:
    obs = PitchDisturbanceObserver(PitchObserverConfig(stance=True), DT)
    _run(obs, 10.0, 0.0, 50)
    assert obs.disturbance_rad_per_s2 > 5.0
    _, ds = _run(obs, 10.0, 0.0, 50, stance=False)  # lift-off: reset, and off in flight
    assert ds == [0.0] * 50 and obs.disturbance_rad_per_s2 == 0.0
    _, ds = _run(obs, 10.0, 0.0, 5, stance=True)  # touchdown: reset, waiting settle_s again
    assert ds == [0.0] * 5


def test_disabled_it_never_corrects() -> None:
    obs = PitchDisturbanceObserver(PitchObserverConfig(stance=False, flight=False), DT)
    _, ds = _run(obs, 50.0, 0.0, 40)
    assert set(ds) == {0.0}


def test_bounded_and_decays_without_a_measured_rate() -> None:
    cfg = PitchObserverConfig(stance=True, limit_rad_per_s2=20.0, time_constant_s=0.02)
    obs = PitchDisturbanceObserver(cfg, DT)
    _run(obs, 500.0, 0.0, 100)
    assert obs.disturbance_rad_per_s2 == 20.0
    for _ in range(50):  # 0.1 s without the IMU: decays by exp(-5) (discrete: (1 - 0.1)^50)
        obs.update(True, None)
        obs.record(0.0)
    assert obs.disturbance_rad_per_s2 == pytest.approx(20.0 * 0.9**50, rel=1e-9)
    obs.update(True, math.nan)  # a NaN rate is not measured either
    assert math.isfinite(obs.disturbance_rad_per_s2)


def test_gyro_noise_leaves_a_small_residual() -> None:
    # the IMU's rate noise per 500 Hz reading (0.044 deg/s/sqrt(Hz) x sqrt(250 Hz), about 0.7 deg/s)
    sigma = math.radians(0.044) * math.sqrt(250.0)
    obs = PitchDisturbanceObserver(PitchObserverConfig(stance=True), DT)
    _, ds = _run(obs, 0.0, 0.0, 2000, noise=sigma, seed=3)
    tail = np.asarray(ds[100:])
    # white noise differenced, over dt, through the low-pass d += g (r - d), g = dt / T: the impulse response is
    # g, then -g^2 (1 - g)^(k-1), whose squares sum to 2 g^2 / (2 - g)
    g = DT / 0.02
    expected = sigma / DT * g * math.sqrt(2.0 / (2.0 - g))
    assert abs(tail.mean()) < 0.3 and tail.std() == pytest.approx(expected, rel=0.25)
    assert tail.std() < 1.0  # rad/s^2, against the 10-20 rad/s^2 of stance mismatch it is there for


def test_bad_settings_are_refused_with_their_name() -> None:
    with pytest.raises(ParameterError, match="time_constant_s"):
        PitchObserverConfig(time_constant_s=0.0)
    with pytest.raises(ParameterError, match="limit_rad_per_s2"):
        PitchObserverConfig(limit_rad_per_s2=-1.0)


def test_in_the_closed_loop_it_is_built_only_when_on_and_corrects_the_stance() -> None:
    from kangaroo_pin.config_io import apply_overrides
    from kangaroo_pin.experiment import ExperimentConfig
    from kangaroo_pin.experiment.runner import run
    from kangaroo_pin.experiment.setup import build_experiment

    off = build_experiment(ExperimentConfig(seed=0, strides=2))
    assert off.controller.mode.observer is None  # off by default: the tick does none of its work
    exp = build_experiment(apply_overrides(ExperimentConfig(seed=0, strides=2), {"controller.observer.stance": True}))
    obs = exp.controller.mode.observer
    seen: list[float] = []
    update = obs.update
    obs.update = lambda stance, rate: seen.append(update(stance, rate)) or seen[-1]  # type: ignore[method-assign]
    result = run(exp, progress=False)
    assert result.strides_completed == 2
    assert any(abs(d) > 0.0 for d in seen)  # it estimated something in the stances
    assert max(abs(d) for d in seen) <= obs.config.limit_rad_per_s2
