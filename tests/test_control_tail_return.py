"""The stance tail return's limit (``stance.tail_return_limit_rad``, 25 deg by default; 0.15 rad measured as an option),
with the running mean off (the touchdown-offset return): docs/control.md, "The stance tail return"."""

from __future__ import annotations

import statistics

import pytest

from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.control.config import ControllerConfig, StanceConfig
from kangaroo_pin.control.controller import Controller
from kangaroo_pin.experiment import ExperimentConfig, run_experiment


def test_a_smaller_limit_caps_the_stance_return() -> None:
    """The option measured (0.15 rad): a far-off tail returns at most that much a stance; a near one all the way."""
    assert StanceConfig().tail_return_limit_rad == pytest.approx(0.4363, abs=1e-4)  # the default: 25 deg
    stance = StanceConfig(tail_return_limit_rad=0.15, tail_return_mean_gain=0.0)  # the touchdown-offset return
    policy = Controller(ControllerConfig(stance=stance)).mode
    start = 0.785  # the flight-start angle [rad]
    assert policy.stance_tail_target(start + 0.5, start) == pytest.approx(start + 0.5 - 0.15)
    assert policy.stance_tail_target(start - 0.5, start) == pytest.approx(start - 0.5 + 0.15)
    assert policy.stance_tail_target(start + 0.1, start) == pytest.approx(start)


@pytest.mark.slow
def test_a_lighter_body_holds_with_a_small_return_and_falls_with_the_old_one() -> None:
    """Body mass -15 % (seed 0, a tuning seed): with 25 deg of return a stance, the return's reaction (held by the
    hips, which push along the ground) makes the forward speed alternate stride by stride until the front strikes
    (20 strides); with 0.15 rad the run holds and the forward speed settles near the target's 1.08 m/s."""

    def run(limit_rad: float):
        cfg = apply_overrides(
            ExperimentConfig(strides=40, seed=0),
            {
                "plant.body_mass_scale": 0.85,
                "controller.stance.tail_return_limit_rad": limit_rad,
                "controller.stance.tail_return_mean_gain": 0.0,  # the touchdown-offset return
            },
        )
        return run_experiment(cfg, None, progress=False)

    old = run(0.4363)
    assert old.strides_completed < 30
    new = run(0.15)
    assert new.strides_completed == 40 and new.pitch_rms_deg < 1.5
    settled = [r.forward_speed_m_per_s for r in new.rows[20:]]
    assert statistics.median(settled) == pytest.approx(1.08, abs=0.1)
    assert max(settled) - min(settled) < 0.3  # no stride-to-stride alternation
