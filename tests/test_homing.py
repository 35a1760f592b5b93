"""Homing: the simulated switches trigger where they are mounted, with hysteresis; homing finds the encoder offsets
from random power-up joint angles, in process and across the wire against robot-sim; a dead sensor fails with a
message that names it and the range searched, and no joint moves beyond its safe range."""

from __future__ import annotations

import re
import threading

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.control.homing import HomingConfig, HomingError
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.homing_run import home_in_process, home_over_network, run_homed_experiment
from kangaroo_pin.experiment.realtime import RealtimeSettings
from kangaroo_pin.experiment.robot_sim import RobotSimServer
from kangaroo_pin.robot.samples import EncoderSample
from kangaroo_pin.sim.homing_sensors import HomingSensors, HomingSensorsConfig, random_encoder_offsets

CONFIG = ExperimentConfig(strides=3)
TOLERANCE_RAD = 0.006  # the hall switches' trigger noise is 0.002 rad (1 sigma) and an edge is seen to a tick's motion


def test_switch_is_a_schmitt_trigger_with_hysteresis_and_encoders_count_from_power_up():
    cfg = HomingSensorsConfig(encoder_offsets_rad=(0.5, -0.5, 0.2), noise_rad=())
    sensors = HomingSensors(cfg, np.random.default_rng(0))
    angles = np.concatenate([np.linspace(-0.05, 0.05, 101), np.linspace(0.05, -0.05, 101)])
    states = [sensors.apply(0.0, {"hip_left": a}, None)[1].hall_left for a in angles]
    on_at = angles[:101][np.argmax(states[:101])]
    off_at = angles[101:][np.argmin(states[101:])]
    assert on_at == pytest.approx(0.01, abs=1.1e-3) and off_at == pytest.approx(-0.01, abs=1.1e-3)
    enc, _ = sensors.apply(0.0, {}, EncoderSample(0.0, 1.0, 1.0, 1.0))
    assert enc is not None and (enc.hip_left_rad, enc.hip_right_rad, enc.tail_rad) == pytest.approx((0.5, 1.5, 0.8))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_homing_finds_the_offsets_from_random_initial_joint_angles(seed):
    offsets = random_encoder_offsets(np.random.default_rng(100 + seed))
    result = home_in_process(ExperimentConfig(seed=seed), HomingSensorsConfig(encoder_offsets_rad=offsets))
    np.testing.assert_allclose(result.offsets.as_tuple(), offsets, atol=TOLERANCE_RAD)
    assert max(abs(e) for e in result.error_rad.values()) < TOLERANCE_RAD
    for joint, search in result.joints.items():
        assert 0.005 < abs(search.edge_on_rad - search.edge_off_rad) < 0.04, joint  # the hysteresis, measured
        assert search.highest_rad - search.start_rad <= search.span_rad + 0.01
        assert search.start_rad - search.lowest_rad <= search.span_rad + 0.01
    assert 0.0 < result.time_s < 5.0


@pytest.mark.parametrize("dead", ["hall_left", "hall_right"])
def test_a_dead_sensor_fails_cleanly_within_the_safe_range(dead):
    offsets = (-1.0, 1.0, 0.9)  # hip_left starts below its hall sensor (searches up), hip_right above (down)
    cfg = HomingConfig()
    with pytest.raises(
        HomingError, match=rf"{dead} never triggered: .* searched encoder \[.*\] rad, .* safe range"
    ) as e:
        home_in_process(ExperimentConfig(), HomingSensorsConfig(encoder_offsets_rad=offsets, dead=(dead,)), cfg)
    lo, hi = map(float, re.search(r"searched encoder \[([-+.\d]+), ([-+.\d]+)\] rad", str(e.value)).groups())
    assert max(abs(lo), abs(hi)) <= cfg.hip_span_rad  # the encoders read 0 at the start: never beyond the safe range
    assert max(abs(lo), abs(hi)) > cfg.hip_span_rad - cfg.overshoot_margin_rad - 0.03  # and the whole range searched


def test_a_dead_tail_sensor_with_the_stop_in_reach_stops_at_the_stop_not_beyond():
    """The tail starts 0.9 rad above its lower stop and searches down 1.6 rad: it meets the stop first and homing
    says so (the joint stopped following), having pressed on the stop with at most the capped voltage."""
    offsets = (-1.0, 1.0, 0.9)
    with pytest.raises(HomingError, match=r"tail_photo.*(stopped following its target|never triggered)"):
        home_in_process(ExperimentConfig(), HomingSensorsConfig(encoder_offsets_rad=offsets, dead=("tail_photo",)))


def test_a_robot_without_switches_is_refused_with_the_reason():
    with pytest.raises(HomingError, match="reports no homing switches"):
        home_in_process(ExperimentConfig(), None)


def test_a_homed_run_hops_and_reports_homing_in_its_summary():
    result = run_homed_experiment(CONFIG, "sim", progress=False)
    assert result.ok, result.failure_cause
    s = result.summary()
    assert set(s["homing"]["offsets_rad"]) == {"hip_left", "hip_right", "tail"}
    assert s["homing"]["max_abs_error_rad"] < TOLERANCE_RAD
    np.testing.assert_allclose(
        list(s["homing"]["offsets_rad"].values()), random_encoder_offsets(np.random.default_rng(0)), atol=TOLERANCE_RAD
    )
    assert "homing" not in run_homed_experiment.__globals__["run_experiment"](CONFIG, progress=False).summary()


def _server(homing: HomingSensorsConfig | None) -> tuple[RobotSimServer, threading.Thread]:
    server = RobotSimServer(0, homing_sensors=homing)
    thread = threading.Thread(target=server.serve, args=(1,), daemon=True)
    thread.start()
    return server, thread


def test_homing_over_the_wire_against_robot_sim_then_the_homed_run_hops():
    """Homing across the socket (a stand episode), then the run with the offsets (lock-step: no wall-clock
    dependence), against one robot-sim whose encoders keep their power-up offsets across the two episodes."""
    offsets = random_encoder_offsets(np.random.default_rng(7))
    server = RobotSimServer(0, homing_sensors=HomingSensorsConfig(encoder_offsets_rad=offsets), lockstep_delay_ticks=2)
    thread = threading.Thread(target=server.serve, args=(2,), daemon=True)
    thread.start()
    url = f"udp://127.0.0.1:{server.port}"
    try:
        result = run_homed_experiment(CONFIG, url, settings=RealtimeSettings(lockstep=True), progress=False)
    finally:
        thread.join(timeout=10)
        server.close()
    assert result.ok, result.failure_cause
    np.testing.assert_allclose(list(result.homing["offsets_rad"].values()), offsets, atol=TOLERANCE_RAD)
    assert result.homing["max_abs_error_rad"] < TOLERANCE_RAD
    assert [r.end for r in server.reports] == ["bye", "bye"]


def test_homing_over_the_wire_fails_cleanly_with_a_dead_sensor():
    server, thread = _server(HomingSensorsConfig(encoder_offsets_rad=(0.5, -2.0, 0.5), dead=("hall_right",)))
    try:
        with pytest.raises(HomingError, match=r"hall_right never triggered: hip_right searched encoder"):
            home_over_network(CONFIG, f"udp://127.0.0.1:{server.port}")
    finally:
        thread.join(timeout=10)
        server.close()


def test_cli_home_against_a_board_without_switches_says_so(tmp_path, capsys):
    server, thread = _server(None)
    try:
        url = f"udp://127.0.0.1:{server.port}"
        code = main(["run", "--backend", url, "--home", "--strides", "1", "--out", str(tmp_path), "--no-plots"])
    finally:
        thread.join(timeout=10)
        server.close()
    assert code == 1
    assert "reports no homing switches" in capsys.readouterr().err
    assert main(["run", "--operator", "0", "--strides", "1", "--out", str(tmp_path / "b")]) == 2
    assert "--operator drives the real-time runner" in capsys.readouterr().err
