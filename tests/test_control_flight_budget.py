"""The coming flight's tail budget (control/flight_budget.py) and the lift-off momentum target it drives."""

from __future__ import annotations

import math

import numpy as np
import pytest

from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.control.belief import BeliefModel
from kangaroo_pin.control.config import ControllerConfig, StanceConfig
from kangaroo_pin.control.flight_budget import (
    FlightTailBudgetModel,
    SpringRate,
    liftoff_pitch_target_shift,
    tail_overflow_rad,
)
from kangaroo_pin.control.modes import make_mode
from kangaroo_pin.control.pitch_qp import PitchQp
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.model import load_robot
from kangaroo_pin.momentum import centroidal_momentum
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR


@pytest.fixture(scope="module")
def belief() -> BeliefModel:
    return BeliefModel(load_robot(), HIP_MOTOR, TAIL_MOTOR)


def _state(belief: BeliefModel, pitch: float, hip: float, tail: float) -> tuple[np.ndarray, np.ndarray]:
    r = belief.robot
    q = r.nominal_configuration(z=0.25)
    q[belief.pitch_index] = pitch
    q[r.q_index("hip_left")] = q[r.q_index("hip_right")] = hip
    q[r.q_index("tail")] = tail
    return q, np.zeros(r.nv)


def test_momentum_is_pinocchios_centroidal_angular_momentum(belief: BeliefModel) -> None:
    q, v = _state(belief, 0.05, 0.2, 0.8)
    v[belief.pitch_index], v[belief.hip_v_indices[0]], v[belief.hip_v_indices[1]] = 0.4, -3.0, -3.1
    v[belief.tail_v_index] = 2.0
    b = FlightTailBudgetModel(belief).budget(q, v, pitch_target_rad=0.05, landing_hip_rad=0.2, flight_time_s=0.2)
    k = centroidal_momentum(belief.model, belief.data, q, v)[4]
    assert b.momentum_nms == pytest.approx(float(k), rel=1e-12, abs=1e-12)
    # the documented inertias: the body's ~0.12 kg m^2 against the tail's ~0.021 (docs/control.md, Known limits)
    assert 0.10 < b.pitch_inertia_kg_m2 < 0.14
    assert 0.015 < b.tail_coefficient_kg_m2 < 0.025


def test_a_tail_moving_alone_keeps_moving_over_the_flight(belief: BeliefModel) -> None:
    """Nothing else to do (the body at its target, the legs at their landing angle): the tail's momentum carries
    it on at its rate for the flight's duration, since only the tail holds momentum."""
    q, v = _state(belief, 0.0, -0.5, math.radians(45.0))
    v[belief.tail_v_index] = 1.5
    b = FlightTailBudgetModel(belief).budget(q, v, pitch_target_rad=0.0, landing_hip_rad=-0.5, flight_time_s=0.2)
    assert b.tail_excursion_rad == pytest.approx(1.5 * 0.2, rel=1e-9)
    assert b.tail_end_rad == pytest.approx(math.radians(45.0) + 0.3, rel=1e-9)


def test_a_nose_down_lift_off_asks_more_tail_and_the_shift_asks_nose_up(belief: BeliefModel) -> None:
    """Positive pitch is nose-down (about +y); a nose-down pitch rate at lift-off is taken out by the tail swinging
    up (its angle growing), and a tail that would end above its band asks the stance for a nose-up target."""
    model = FlightTailBudgetModel(belief)
    q, v = _state(belief, 0.0, 0.2, math.radians(45.0))
    still = model.budget(q, v, pitch_target_rad=0.0, landing_hip_rad=0.2, flight_time_s=0.2)
    assert still.tail_excursion_rad == pytest.approx(0.0, abs=1e-12)
    v[belief.pitch_index] = 0.5  # nose-down at lift-off
    b = model.budget(q, v, pitch_target_rad=0.0, landing_hip_rad=0.2, flight_time_s=0.2)
    assert b.tail_excursion_rad > math.radians(20.0)
    band = (math.radians(20.0), math.radians(70.0))
    over = tail_overflow_rad(b.tail_end_rad, band)
    assert over == pytest.approx(b.tail_end_rad - band[1])
    shift = liftoff_pitch_target_shift(b, over, 0.2, 150.0, 25.0, 1.0)
    # the rate that removes the overflow: c_t overflow / (T I_p), as a pitch target (kd / kp) of it, nose-up
    expected = -(25.0 / 150.0) * b.tail_coefficient_kg_m2 * over / (0.2 * b.pitch_inertia_kg_m2)
    assert shift == pytest.approx(expected, rel=1e-12)
    assert shift < 0.0
    assert liftoff_pitch_target_shift(b, 0.0, 0.2, 150.0, 25.0, 1.0) == 0.0


def test_overflow_is_signed_distance_beyond_the_band() -> None:
    band = (0.3, 1.2)
    assert tail_overflow_rad(0.5, band) == 0.0
    assert tail_overflow_rad(1.5, band) == pytest.approx(0.3)
    assert tail_overflow_rad(0.1, band) == pytest.approx(-0.2)


def test_the_lift_off_momentum_target_is_on_by_default_and_validated() -> None:
    assert ControllerConfig().stance.liftoff_momentum_gain == 4.0
    with pytest.raises(ParameterError, match="flight_tail_band_rad"):
        StanceConfig(flight_tail_band_rad=(1.0, 0.5))
    with pytest.raises(ParameterError, match="liftoff_momentum_gain"):
        StanceConfig(liftoff_momentum_gain=-1.0)


def test_the_stance_tail_return_can_be_timed_on_the_measured_stance(belief: BeliefModel) -> None:
    """Off (the default): the database's stance time. On: the fraction of the last measured stance when that was
    shorter (the return then ends, the tail at rest, before an early lift-off), never longer than the database's."""
    default = make_mode(ControllerConfig(), belief, PitchQp(ControllerConfig().qp))
    assert default.stance_tail_duration(0.15, 0.12) == 0.15
    cfg = ControllerConfig(stance=StanceConfig(tail_return_measured_fraction=0.9))
    mode = make_mode(cfg, belief, PitchQp(cfg.qp))
    assert mode.stance_tail_duration(0.15, 0.12) == pytest.approx(0.108)
    assert mode.stance_tail_duration(0.15, 0.20) == pytest.approx(0.135)
    assert mode.stance_tail_duration(0.15, None) == 0.15


def test_the_spring_rate_is_the_solved_deflections_difference_and_restarts_each_stance() -> None:
    rate = SpringRate()
    assert rate.update(0.010, 0.10) == 0.0  # a stance's first tick: nothing to difference
    assert rate.update(0.012, 0.08) == pytest.approx(-10.0)
    assert rate.update(0.014, 0.07) == pytest.approx(-5.0)
    assert rate.update(0.002, 0.0) == 0.0  # the stance clock restarted (a cancelled lift-off resumes a stance)
    rate.reset()
    assert rate.rate_rad_per_s == 0.0
    assert rate.update(0.004, 0.05) == 0.0


@pytest.mark.slow
def test_softer_legs_hold_with_the_lift_off_momentum_target_and_fall_without() -> None:
    """Leg stiffness -20 % (seed 0, a tuning seed): without the target the tail's touchdown angle creeps up to its
    stop and the front strikes after ~33 strides (docs/control.md, "The lift-off momentum target"); with it the
    run holds."""

    def strides(gain: float) -> int:
        cfg = apply_overrides(
            ExperimentConfig(strides=45, seed=0),
            {"plant.leg_stiffness_scale": 0.8, "controller.stance.liftoff_momentum_gain": gain},
        )
        return int(run_experiment(cfg, None, progress=False).summary()["strides_completed"])

    assert strides(0.0) < 40
    assert strides(4.0) == 45
