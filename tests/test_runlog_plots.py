"""The detail figures of an experiment's log: the estimator against the truth, the drives and QP, the strides."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.experiment.config import PlantSetup
from kangaroo_pin.experiment.setup import terrain
from kangaroo_pin.model import load_robot
from kangaroo_pin.plots import DETAIL_FIGURES, FIGURES, plot_run
from kangaroo_pin.plots_detail import drive_currents_a, imu_truth, robust_limit, touchdown_delays_s
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.terrain_io import terrain_definition, terrain_from_definition


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plots") / "run"
    run_experiment(ExperimentConfig(strides=2, seed=4, plant=PlantSetup(terrain_amplitude_m=0.01)), out, progress=False)
    return out


def test_an_experiment_log_gets_every_figure(run_dir: Path, tmp_path: Path) -> None:
    notes: list[str] = []
    paths = plot_run(run_dir, tmp_path, notes=notes)
    assert [p.name for p in paths] == list(FIGURES + DETAIL_FIGURES) and notes == []
    for p in paths:
        assert p.read_bytes()[:4] == b"\x89PNG" and p.stat().st_size > 20_000


def test_the_true_imu_height_is_what_the_ekf_estimates(run_dir: Path) -> None:
    run = read_run_log(run_dir)
    tr, est = run.channel("truth"), run.channel("estimate")
    height, vz = imu_truth(load_robot(), tr["q"], tr["v"], run)
    late = tr["t_s"] > 0.3  # after the filter's start (its first IR updates)
    # on 1 cm uneven ground (the logged terrain): the estimate follows the kinematics' IMU height within millimetres
    assert np.median(np.abs(height[late] - est["height_m"][late])) < 0.008
    assert np.median(np.abs(vz[late] - est["vertical_velocity_m_per_s"][late])) < 0.05
    assert 0.10 < height.min() < height.max() < 0.35


def test_terrain_definition_round_trip() -> None:
    cfg = ExperimentConfig(seed=9, plant=PlantSetup(terrain_amplitude_m=0.02))
    ground = terrain(cfg.plant, cfg.seed)
    again = terrain_from_definition(terrain_definition(ground))
    assert again == ground
    assert terrain_from_definition({"type": "FlatGround", "height": 0.0, "is_flat": True}) is not None
    assert terrain_from_definition({"type": "HeightProfile"}) is None and terrain_from_definition(None) is None


def test_touchdown_delays_and_robust_scale() -> None:
    events = [(0.10, "touchdown", "truth"), (0.108, "detected_touchdown", ""), (0.5, "touchdown", "truth")]
    delays = touchdown_delays_s(events)
    assert delays[0] == pytest.approx(0.008) and np.isnan(delays[1])
    values = np.r_[np.linspace(-0.5, 0.5, 999), -2.3]  # the first IR update's jump
    assert 0.5 < robust_limit(values, 0.1) < 1.0 and robust_limit(np.array([np.nan]), 0.2) == 0.2


def test_drive_currents_follow_the_drive_model() -> None:
    volts = np.array([[0.0, 12.0, -30.0], [24.0, 24.0, 24.0]])
    rates = np.array([[0.0, 0.0, 0.0], [0.0, 25.0, -5.0]])
    currents = drive_currents_a(volts, rates, (HIP_MOTOR, HIP_MOTOR, TAIL_MOTOR))
    assert currents[0, 0] == 0.0 and currents[0, 1] == pytest.approx(10.0)  # 12 V / 0.611 ohm: at the 10 A limit
    assert currents[0, 2] == pytest.approx(-10.0)  # -30 V clipped at the supply, then at the limit
    back_emf_v = HIP_MOTOR.torque_constant_nm_per_a * HIP_MOTOR.gear_ratio * 25.0  # 21.4 V at 25 rad/s: 4.3 A
    assert currents[1, 1] == pytest.approx((24.0 - back_emf_v) / HIP_MOTOR.terminal_resistance_ohm)


def test_the_biases_in_the_readings_are_the_simulated_sensors_biases(tmp_path: Path) -> None:
    from kangaroo_pin.experiment.runner import run
    from kangaroo_pin.experiment.setup import build_experiment
    from kangaroo_pin.plots_bias import reading_biases

    exp = build_experiment(ExperimentConfig(strides=1, seed=6))
    run(exp, tmp_path / "r", progress=False)
    suite = exp.backend._suite  # the simulated sensors' true biases now (the end of the run)
    log = read_run_log(tmp_path / "r")
    found = reading_biases(load_robot(), log)
    gyro, accel = suite.gyro_bias_rad_per_s[1], suite.accel_bias_m_per_s2[2]
    assert abs(gyro) > 0.05 and abs(accel) > 0.05  # this seed's turn-on biases are large enough to tell
    assert found["gyro_y"][1][-1] == pytest.approx(gyro, abs=0.01)  # [rad/s]
    assert found["accel_z"][1][-1] == pytest.approx(accel, abs=0.01)  # [m/s^2]
    est = log.channel("estimate")
    assert est["gyro_bias_std_rad_per_s"][-1] < est["gyro_bias_std_rad_per_s"][0]  # the filter learnt the bias
    assert log.unit("estimate", "accel_bias_z_std_m_per_s2") == "m/s^2"


def test_the_com_path_is_drawn_over_the_logged_ground(run_dir: Path) -> None:
    from kangaroo_pin.plots import ground_line

    run = read_run_log(run_dir, channels=False)
    x, z = ground_line(run.provenance, 0.0, 2.0)
    ground = terrain_from_definition(run.provenance["terrain"])
    assert ground is not None and len(x) == 400 and x[0] == 0.0 and x[-1] == 2.0
    np.testing.assert_allclose(z, [ground.height_m(float(xi)) for xi in x])
    assert np.ptp(z) > 0.005  # the 1 cm terrain of this run, not a flat line
    assert np.all(ground_line({}, 0.0, 2.0)[1] == 0.0)  # a log without a terrain: flat at z = 0
