"""The experiment on the 3-D plant (``ExperimentConfig.model = "3d"``, ``kangaroo run --model 3d``): it runs the
shipped closed loop on the free-flyer robot, is judged in 3-D (roll limit, the body's corners) and reports roll,
heading and the path in the plane; the sagittal default is unchanged.

Without the lateral layer (docs/control.md, "Running in 3-D (issue 20)") the sagittal controller starts exactly
symmetric on flat ground, the sensors' noise breaks the symmetry and the roll grows stride over stride; with it
(control/lateral.py: the stance's hip torques split by the gyro's roll rate, the legs' flight references offset
for a turn) the roll stays within a fraction of a degree and the heading follows the commanded yaw rate.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.control.controller import Controller
from kangaroo_pin.control.lateral import LateralConfig, LateralLayer
from kangaroo_pin.errors import ConfigError, ParameterError
from kangaroo_pin.experiment import ExperimentConfig, run_experiment
from kangaroo_pin.experiment.judge import ROLL_LIMIT_RAD, Judge
from kangaroo_pin.experiment.plant3d import FreeFlyerTouchdown, roll_pitch_yaw
from kangaroo_pin.model import load_robot
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.sim.initial import TouchdownCondition
from kangaroo_pin.sim.plant import CANDIDATE_NAMES_3D
from kangaroo_pin.sim.truth import TruthState

THREE_D_KEYS = ("model", "roll_rms_deg", "roll_max_deg", "heading_change_deg", "lateral_offset_m", "path_xy_m")


def _summary(
    strides: int,
    seed: int,
    model: str,
    lateral: bool = False,
    turn_rate_deg_per_s: float = 0.0,
    ir_ground_std_m: float | None = None,
) -> dict:
    cfg = ExperimentConfig(strides=strides, seed=seed, model=model)  # type: ignore[arg-type]
    if ir_ground_std_m is not None:
        cfg = apply_overrides(cfg, {"controller.ekf.ir_ground_std_m": ir_ground_std_m})
    if lateral:
        cfg = apply_overrides(
            cfg,
            {
                "controller.lateral.enabled": True,
                "controller.lateral.turn_rate_rad_per_s": math.radians(turn_rate_deg_per_s),
            },
        )
    return run_experiment(cfg, None, progress=False).summary()


def test_the_3d_experiment_runs_and_reports_its_figures() -> None:
    """Three strides on the 3-D plant: completed, the figures present; while the noise has not yet broken the
    symmetry the run is the sagittal one (strides, speed, pitch) with no roll, heading change or lateral drift.
    Both filters model the flat floor here (``ir_ground_std_m`` 0; the default is 8 mm): with the ground term each
    leans more on its own gyro and bias model, the two estimates differ by 0.1-0.16 deg RMS
    (test_estimation_attitude) and three strides' mean speed by 4 %: the estimators' difference, not the plants'."""
    s3 = _summary(3, 0, "3d", ir_ground_std_m=0.0)
    s2 = _summary(3, 0, "sagittal", ir_ground_std_m=0.0)
    assert s3["completed"] and s3["strides_completed"] == 3
    assert s3["model"] == "3d"
    assert s3["roll_rms_deg"] < 0.01 and s3["roll_max_deg"] < 0.05
    assert abs(s3["heading_change_deg"]) < 0.05 and abs(s3["lateral_offset_m"]) < 1e-3
    path = np.array(s3["path_xy_m"])
    assert path.shape == (5, 2)  # the start and the four touchdowns that bound three strides
    assert np.all(np.diff(path[:, 0]) > 0.0)  # forwards along x
    assert s3["forward_speed_m_per_s"] == pytest.approx(s2["forward_speed_m_per_s"], rel=0.02)
    assert s3["pitch_rms_deg"] == pytest.approx(s2["pitch_rms_deg"], abs=0.3)
    for key in THREE_D_KEYS:
        assert key not in s2  # the sagittal summary keeps its keys


@pytest.mark.parametrize("seed", [0, 1])
def test_straight_running_holds_roll_with_the_lateral_layer(seed: int) -> None:
    """Straight running with the lateral layer, tuning seeds 0 and 1, 20 strides: completed, roll within 0.5 deg
    (measured 0.11 and 0.15 deg at most over 100 strides), pitch as on the sagittal plant, heading within 5 deg
    (measured -0.75 and -0.05 deg over 100 strides)."""
    s = _summary(20, seed, "3d", lateral=True)
    assert s["completed"], s["failure_cause"]
    assert s["roll_max_deg"] < 0.5 and s["roll_rms_deg"] < 0.2
    assert s["pitch_rms_deg"] < 1.0
    assert abs(s["heading_change_deg"]) < 5.0 and s["heading_change_commanded_deg"] == 0.0


def test_turning_left_at_20_deg_per_s_follows_the_command() -> None:
    """20 deg/s commanded, tuning seed 0, 30 strides: completed, the heading change within 10 % of the commanded
    (the feed-forward's reference point; on seeds 10000-10009, 100 strides: +4.3 to +6.3 %), the path curving
    left (y grows), roll within 6 deg (the turn leans it: 4.3 deg at most on those seeds), the lean outwards (the
    left side up: 1.7 deg of mean roll against 2.35 RMS; docs/control.md, "Running in 3-D")."""
    s = _summary(30, 0, "3d", lateral=True, turn_rate_deg_per_s=20.0)
    assert s["completed"], s["failure_cause"]
    assert s["turn_rate_commanded_deg_per_s"] == pytest.approx(20.0)
    assert s["heading_change_deg"] == pytest.approx(s["heading_change_commanded_deg"], rel=0.10)
    assert s["lateral_offset_m"] > 2.0 and s["roll_max_deg"] < 6.0
    assert 0.5 * s["roll_rms_deg"] < s["roll_mean_deg"] <= s["roll_rms_deg"], (s["roll_mean_deg"], s["roll_rms_deg"])


@pytest.mark.parametrize("seed", [0, 1])
def test_without_the_lateral_layer_ten_strides_hold(seed: int) -> None:
    """The sagittal controller alone, tuning seeds 0 and 1: ten strides without a fall, the roll within 10 deg
    (measured 7.7 and 2.0 deg at most) but already growing (the slow test below: a corner hits later)."""
    s = _summary(10, seed, "3d")
    assert s["completed"], s["failure_cause"]
    assert s["roll_max_deg"] < 10.0 and s["roll_rms_deg"] < 3.0


@pytest.mark.slow
def test_without_roll_control_a_corner_hits_within_sixty_strides() -> None:
    """The known limit (docs/control.md): the sagittal controller does not hold roll on the 3-D plant; on tuning
    seeds 0-2 the roll oscillates from stance to stance with a growing amplitude and a lower front corner of the
    body hits the ground within 60 strides (measured 17, 22 and 39 strides). A roll layer must turn this over."""
    for seed in (0, 1, 2):
        s = _summary(60, seed, "3d")
        assert not s["completed"] and 10 <= s["strides_completed"] < 60
        assert "hit the ground" in s["failure_cause"] and s["roll_max_deg"] > 10.0


def _state(q: np.ndarray, contacts: tuple[str, ...] = ("arc_left", "arc_right")) -> TruthState:
    active = np.array([n in contacts for n in CANDIDATE_NAMES_3D])
    return TruthState(0.1, float(q[0]), float(q[2]), 0.0, 1.0, q, np.zeros(11), active)


def _rolled(roll_rad: float, yaw_rad: float = 0.0) -> np.ndarray:
    q = load_robot(root="free-flyer").nominal_configuration(z=0.3)
    q[3:7] = pin.Quaternion(pin.utils.rpyToMatrix(roll_rad, 0.0, yaw_rad)).coeffs()
    return q


def test_the_3d_judge_fails_a_roll_beyond_its_limit_and_a_body_corner() -> None:
    judge = Judge(CANDIDATE_NAMES_3D, 0.37, 0.2, free_flyer=True)
    judge.observe(_state(_rolled(ROLL_LIMIT_RAD - 0.01)), 0.0)
    assert judge.failure(_state(_rolled(ROLL_LIMIT_RAD - 0.01))) is None
    judge.observe(_state(_rolled(-(ROLL_LIMIT_RAD + 0.01))), 0.0)
    assert "roll beyond 30 deg" in (judge.failure(_state(_rolled(0.0))) or "")
    corner = Judge(CANDIDATE_NAMES_3D, 0.37, 0.2, free_flyer=True)
    st = _state(_rolled(0.0), ("arc_left", "body_front_bottom_left"))
    corner.observe(st, 0.0)
    assert corner.failure(st) == "body_front_bottom_left hit the ground"


def test_the_3d_judge_unwraps_the_heading() -> None:
    """Yaw across +-180 deg: the heading keeps counting (a circle is 360 deg, not 0)."""
    judge = Judge(CANDIDATE_NAMES_3D, 0.37, 0.2, free_flyer=True)
    for yaw_deg in np.arange(0.0, 400.0, 10.0):
        judge.observe(_state(_rolled(0.0, math.radians(yaw_deg))), 0.0)
    assert math.degrees(judge.headings_rad[-1]) == pytest.approx(390.0)


def test_roll_pitch_yaw_is_pinocchios() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform([-1.0, -1.4, -3.0], [1.0, 1.4, 3.0])
        quat = pin.Quaternion(pin.utils.rpyToMatrix(*rpy)).coeffs()
        assert roll_pitch_yaw(quat) == pytest.approx(tuple(rpy), abs=1e-9)


def test_the_free_flyer_start_is_the_sagittal_one() -> None:
    """The 3-D start: the sagittal touchdown state's position, pitch and velocities, level and heading along x."""
    td = TouchdownCondition(pitch_rad=0.05)
    q2, v2 = td.state(load_robot())
    ff = load_robot(root="free-flyer")
    q3, v3 = FreeFlyerTouchdown(td).state(ff)
    assert q3[[0, 2]] == pytest.approx(q2[[0, 1]]) and q3[1] == 0.0
    roll, pitch, yaw = roll_pitch_yaw(q3[3:7])
    assert (roll, yaw) == (pytest.approx(0.0), pytest.approx(0.0)) and pitch == pytest.approx(0.05)
    R = pin.Quaternion(q3[3:7]).toRotationMatrix()
    assert R @ v3[:3] == pytest.approx([v2[0], 0.0, v2[1]])
    assert v3[6:] == pytest.approx(v2[3:]) and q3[7:] == pytest.approx(q2[3:])


def test_the_lateral_layer_splits_the_stance_torque_and_offsets_the_flight() -> None:
    layer = LateralLayer(LateralConfig(enabled=True, turn_rate_rad_per_s=math.radians(20.0)), 0.002)
    assert layer.flight_hip_offsets() == (pytest.approx(0.0346), pytest.approx(-0.0346))  # the reference point
    half = LateralLayer(LateralConfig(enabled=True, turn_rate_rad_per_s=-math.radians(10.0)), 0.002)
    assert half.flight_hip_offsets()[0] == pytest.approx(-0.0346 * 0.5**0.81)
    bounds = ((-6.0, 6.0), (-6.0, 6.0))
    assert layer.stance_torques(1.0, 1.0, 0.5, bounds) == (pytest.approx(1.5), pytest.approx(0.5))
    assert layer.stance_torques(5.5, -5.5, 2.0, bounds) == (6.0, -6.0)  # within the drives' limits
    biased = LateralLayer(LateralConfig(enabled=True, roll_rate_bias_time_s=0.1), 0.002)
    for k in range(1000):  # 2 s of a gyro x reading its bias of 0.05 rad/s
        biased.observe(0.002 * k, np.array([0.05, 0.0, 0.0]), np.array([0.0, 0.0, 9.81]), 0.0)
    assert biased.roll_rate_bias_rad_per_s == pytest.approx(0.05)
    assert biased.stance_torques(1.0, 1.0, 0.05, bounds) == (pytest.approx(1.0), pytest.approx(1.0))


def test_the_lean_feed_forward_splits_by_the_paths_rate_and_adds_nothing_straight() -> None:
    """``turn_roll_split_nms_per_rad`` c adds c w / 2 to the left hip and takes it from the right in stance, w the
    path's yaw rate at the last lift-off (not the heading loop's command), with the sign of the turn; running
    straight it adds exactly nothing."""
    bounds = ((-6.0, 6.0), (-6.0, 6.0))
    w = math.radians(40.0)
    for rate, sign in ((w, 1.0), (-w, -1.0)):
        layer = LateralLayer(
            LateralConfig(enabled=True, turn_rate_rad_per_s=rate, turn_roll_split_nms_per_rad=0.4), 0.002
        )
        layer.on_liftoff(1.0, 1.0)  # the heading (0) lags the path's: the command is larger than the path's rate
        assert abs(layer.yaw_rate_command_rad_per_s) > w
        t_l, t_r = layer.stance_torques(1.0, 1.0, 0.0, bounds)
        assert (t_l, t_r) == (pytest.approx(1.0 + sign * 0.2 * w), pytest.approx(1.0 - sign * 0.2 * w))
    straight = LateralLayer(LateralConfig(enabled=True, turn_roll_split_nms_per_rad=0.4), 0.002)
    plain = LateralLayer(LateralConfig(enabled=True), 0.002)
    for layer in (straight, plain):
        for t in (0.0, 0.1):
            layer.observe(t, np.array([0.0, 0.0, 0.3]), np.array([0.0, 0.0, 9.81]), 0.0)
        layer.on_liftoff(0.5, 1.0)  # a heading error: the command is not zero, the path's rate is
    assert straight.yaw_rate_command_rad_per_s != 0.0
    assert straight.stance_torques(1.3, 0.7, 0.1, bounds) == plain.stance_torques(1.3, 0.7, 0.1, bounds)
    with pytest.raises(ParameterError, match="turn_roll_split_nms_per_rad"):
        LateralConfig(turn_roll_split_nms_per_rad=-0.1)


def test_the_heading_loop_asks_the_path_rate_plus_the_heading_error() -> None:
    """Running straight with the gyro reading a left turn of 0.1 rad/s for 0.5 s (its bias calibrated away), the
    next stride asks k_heading times the heading error to the right; the calibrated bias itself turns nothing."""
    cfg = LateralConfig(enabled=True, heading_gain_per_s=1.0)
    layer = LateralLayer(cfg, 0.002)
    bias = np.array([0.01, -0.02, 0.05])
    rest = bias + np.random.default_rng(0).normal(0.0, 1e-4, (500, 3))
    assert layer.calibrate(rest) == pytest.approx(bias, abs=2e-5)
    g = np.array([0.0, 0.0, 9.81])
    for k in range(251):
        layer.observe(0.002 * k, bias + np.array([0.0, 0.0, 0.1]), g, 0.0)
    assert layer.heading.heading_rad == pytest.approx(0.05, rel=1e-6)
    layer.on_liftoff(0.5, 1.0)
    assert layer.yaw_rate_command_rad_per_s == pytest.approx(-0.05, rel=1e-5)
    assert layer.turn_offset_rad == pytest.approx(
        -cfg.turn_offset_at_ref_rad * (0.05 / cfg.turn_rate_ref_rad_per_s) ** 0.81
    )
    with pytest.raises(ParameterError, match="at least 2 finite"):
        layer.calibrate(np.full((5, 3), np.nan))
    with pytest.raises(ConfigError, match="figure-eight"):
        LateralConfig(turn_path="spiral")


def test_the_model_field_is_checked_and_sagittal_by_default() -> None:
    assert ExperimentConfig().model == "sagittal"
    assert not ExperimentConfig().controller.lateral.enabled
    assert Controller().lateral is None
    with pytest.raises(ConfigError, match="sagittal"):
        ExperimentConfig(model="planar")  # type: ignore[arg-type]


def test_kangaroo_run_model_3d_logs_and_reports(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["run", "--model", "3d", "--strides", "1", "--out", str(out), "--no-plots", "--json"]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["model"] == "3d" and s["strides_completed"] == 1 and len(s["path_xy_m"]) == 3
    assert read_run_log(out).config["controller"]["lateral"]["enabled"]  # --model 3d turns the layer on
    assert read_run_log(out).config["model"] == "3d"
    assert main(["run", "--model", "3d", "--turn-path", "figure-eight", "--out", str(tmp_path / "f")]) == 2
    assert "needs a --turn-rate" in capsys.readouterr().err
    assert main(["run", "--turn-rate", "10", "--strides", "1", "--out", str(tmp_path / "t"), "--no-plots"]) == 2
    assert "--turn-rate needs --model 3d" in capsys.readouterr().err


def test_the_3d_ground_is_uneven_across_too_within_the_same_peak_to_peak() -> None:
    """terrain(..., model="3d"): sines along x and y, the peak-to-peak within twice the amplitude; the sagittal ground
    and an inclined 3-D one are the sagittal sines; the log's definition rebuilds it."""
    from kangaroo_pin.experiment.config import PlantSetup
    from kangaroo_pin.experiment.setup import terrain
    from kangaroo_pin.sim.terrain import SumOfSinesGround, SumOfSinesGround2D
    from kangaroo_pin.terrain_io import terrain_definition, terrain_from_definition

    plant = PlantSetup(terrain_amplitude_m=0.01)
    ground = terrain(plant, 3, "3d")
    assert isinstance(ground, SumOfSinesGround2D) and isinstance(terrain(plant, 3), SumOfSinesGround)
    x, y = np.meshgrid(np.linspace(1.0, 40.0, 400), np.linspace(-5.0, 5.0, 101))
    h = np.array([[ground.height_xy_m(float(a), float(b)) for a, b in zip(xr, yr)] for xr, yr in zip(x, y)])
    assert np.ptp(h) <= 2 * 0.01 and np.ptp(h) > 0.01  # within twice the amplitude, and most of it used
    across = np.ptp(h[:, 200])  # at one x, along y: the ground varies across
    assert across > 0.004
    assert ground.height_xy_m(-0.5, 2.0) == 0.0  # level behind the ramp, where the robot lands
    assert isinstance(terrain(PlantSetup(terrain_amplitude_m=0.01, terrain_slope_rad=0.02), 3, "3d"), SumOfSinesGround)
    rebuilt = terrain_from_definition(json.loads(json.dumps(terrain_definition(ground))))
    assert rebuilt == ground


def test_pushes_on_the_3d_model_come_from_every_direction_and_the_sagittal_ones_are_unchanged() -> None:
    from kangaroo_pin.experiment.setup import PushSchedule

    sag, spatial = PushSchedule(1.0, 4000.0, 5), PushSchedule(1.0, 4000.0, 5, three_d=True)
    assert sag.times_s == spatial.times_s  # the same times
    rng = np.random.default_rng(5 + 7)
    rng.uniform(0.5, 4000.0, size=2000)  # the times' draw: the sagittal directions follow as before
    p_sag = np.array([sag.due(t)[0] for t in list(sag.times_s)])
    angles = rng.uniform(0, 2 * np.pi, len(p_sag))
    assert np.array_equal(p_sag, np.stack([np.cos(angles), np.zeros_like(angles), np.sin(angles)], axis=1))
    p = np.array([spatial.due(t)[0] for t in list(spatial.times_s)])
    assert np.allclose(np.linalg.norm(p, axis=1), 1.0)
    # uniform on the sphere: each axis's mean 0 and mean square 1/3 (2000 pushes: 1 sigma 0.013 and 0.007)
    assert np.abs(p.mean(axis=0)).max() < 0.06 and np.abs((p**2).mean(axis=0) - 1 / 3).max() < 0.03


def test_a_3d_run_on_ground_uneven_across_with_pushes_from_every_side_keeps_running() -> None:
    s = run_experiment(
        apply_overrides(
            ExperimentConfig(),
            {
                "model": "3d",
                "controller.lateral.enabled": True,
                "plant.terrain_amplitude_m": 0.003,
                "disturbances.pushes": True,
                "disturbances.push_impulse_ns": 0.3,
                "strides": 12,
                "seed": 1,
            },
        ),
        progress=False,
    ).summary()
    assert s["completed"], s["failure_cause"]
    assert s["roll_rms_deg"] < 3.0
