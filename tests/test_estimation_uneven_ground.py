"""The IR pair on uneven ground: the pair measures pitch against the ground between its two spots, so a filter
that takes each reading for the flat-ground model's (``ir_ground_std_m`` 0) follows the ground's shape, marks
sensors inconsistent and gates readings; with the ground's unevenness in the readings' variance it leans on the
gyro between readings and keeps both sensors. The same logged samples are re-estimated with each config (an
open-loop comparison: the run's commands did not depend on the new estimates)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import pytest

from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.estimation import PitchEkfConfig
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.experiment.rebuild import logged_config
from kangaroo_pin.experiment.reestimate import Reestimate, reestimate
from kangaroo_pin.robot.ir_sensor import ir_range_sigma_m
from kangaroo_pin.runlog import read_run_log

GROUND_AMPLITUDE_M = 0.01  # issue 14's uneven ground: three sines, 2 cm peak to peak


def _logged_run(tmp_path: Path, name: str, amplitude_m: float) -> Path:
    cfg = apply_overrides(ExperimentConfig(strides=8, seed=0), {"plant.terrain_amplitude_m": amplitude_m})
    run_experiment(cfg, tmp_path / name, progress=False)
    return tmp_path / name / "log.h5"


def _reestimated(log: Path, ground_std_m: float) -> Reestimate:
    run = read_run_log(log)
    ekf = dataclasses.replace(logged_config(run).controller.ekf, ir_ground_std_m=ground_std_m)
    return reestimate(run, ekf)


def test_ir_variance_is_the_sensors_plus_the_grounds() -> None:
    flat = PitchEkfConfig(ir_ground_std_m=0.0)
    rough = PitchEkfConfig(ir_ground_std_m=0.008)
    for range_m in (0.06, 0.12, 0.2):
        sensor = max(ir_range_sigma_m(range_m, flat.sensors.ir, flat.sensors.adc), flat.ir_sigma_floor_m)
        assert flat.ir_variance_m2(range_m) == pytest.approx(sensor**2, rel=1e-12)
        assert rough.ir_variance_m2(range_m) == pytest.approx(sensor**2 + 0.008**2, rel=1e-12)
    assert flat.ir_variance_m2(-1.0) == pytest.approx(flat.ir_variance_m2(1e-3))  # a predicted range below 1 mm
    with pytest.raises(Exception, match="ir_ground_std_m"):
        PitchEkfConfig(ir_ground_std_m=-0.001)


def test_the_grounds_unevenness_in_the_ir_variance_keeps_the_pitch_on_uneven_ground(tmp_path: Path) -> None:
    log = _logged_run(tmp_path, "uneven", GROUND_AMPLITUDE_M)
    flat_model = _reestimated(log, 0.0)
    with_ground = _reestimated(log, 0.008)
    # the flat-ground model follows the ground (1.2 deg RMS on this run) and drops readings; with the ground's
    # 8 mm in the variance the error is under half of it (0.47 deg) and no reading is refused for disagreeing
    assert with_ground.estimate_rms_error_deg < 0.6 * flat_model.estimate_rms_error_deg
    assert with_ground.estimate_rms_error_deg < 0.7
    assert (
        flat_model.n_refusals_by_reason.get("ir_gated", 0) + flat_model.n_refusals_by_reason.get("ir_inconsistent", 0)
        >= 5
    )
    assert with_ground.n_refusals_by_reason.get("ir_gated", 0) == 0
    assert with_ground.n_refusals_by_reason.get("ir_inconsistent", 0) == 0
    assert not any(k.endswith("_inconsistent") for k in with_ground.n_ticks_by_health)


def test_the_ground_term_costs_little_on_flat_ground(tmp_path: Path) -> None:
    log = _logged_run(tmp_path, "flat", 0.0)
    flat_model = _reestimated(log, 0.0)
    with_ground = _reestimated(log, 0.008)
    # on a flat floor the term only down-weights good readings: 0.15 -> 0.14 deg on this run, 0.12 -> 0.13 deg
    # over 100 strides of seed 1
    assert math.isfinite(with_ground.estimate_rms_error_deg)
    assert with_ground.estimate_rms_error_deg < 1.25 * flat_model.estimate_rms_error_deg + 0.02
    assert with_ground.estimate_rms_error_deg < 0.3
