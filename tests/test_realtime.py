"""The real-time runner: a lost or late sensor packet holds the last command, a longer loss requests the safe stop,
a dead link ends the run; and the loopback acceptance: 20 strides against `kangaroo robot-sim` across a real UDP
socket with 1 ms latency and 1 % packet loss.

The unit tests drive the loop with a clock that does not sleep and an in-process link that drops chosen samples, so
they are deterministic and independent of the machine's speed. The loopback test runs at real time; it judges the
behaviour (strides, failure, the link's counts as the board reports them), never a timing figure.
"""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.errors import ParameterError
from kangaroo_pin.experiment import ExperimentConfig, build_experiment
from kangaroo_pin.experiment.realtime import RealtimeSettings, TickClock, run_realtime, run_realtime_experiment
from kangaroo_pin.experiment.robot_sim import LinkImpairment, _DelayLine
from kangaroo_pin.robot.network_backend import LinkStats
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.runlog import read_run_log
from kangaroo_pin.sim.backend_sim import SimBackend
from kangaroo_pin.sim.truth import TruthDetail, TruthState


class _NoSleepClock(TickClock):
    """A tick clock that neither sleeps nor measures (each tick: on time, no work)."""

    def wait(self) -> None:
        self.late_s.append(0.0)

    def done(self) -> None:
        self.work_s.append(0.0)
        self.ticks += 1


class _DroppingLink:
    """A RealtimeBackend over an in-process SimBackend: each poll is one board tick (the newest command applied);
    the sample of a tick for which ``drop(tick)`` is true never arrives (with ``silent``, nothing does: the truth
    stops too, as when the board or the wire is gone)."""

    drop: Callable[[int], bool] = staticmethod(lambda tick: False)
    silent = False

    def __init__(self, sim_config, robot=None, terrain=None) -> None:
        self.sim = SimBackend(sim_config, robot=robot, terrain=terrain)
        self.stats = LinkStats()
        self.truth_diverged = False
        self.sent: list[MotorCommand] = []
        self.tick = 0

    control_period_s = property(lambda self: self.sim.control_period_s)
    contact_names = property(lambda self: self.sim.contact_names)

    def reset(self, seed: int) -> SensorSample:
        return self.sim.reset(seed)

    def send(self, command: MotorCommand, *, enable: bool = True) -> None:
        self.sent.append(command)

    def poll(self) -> SensorSample | None:
        self.tick += 1
        if self.silent and self.drop(self.tick):
            return None
        sample = self.sim.step(self.sent[-1])
        if self.drop(self.tick):
            self.stats.sensor_lost += 1
            return None
        return sample

    def step(self, command: MotorCommand) -> SensorSample:
        raise AssertionError("the real-time runner sends and polls; it never steps")

    def truth_state(self) -> TruthState:
        return self.sim.truth_state()

    def truth_detail(self) -> TruthDetail:
        return self.sim.truth_detail()

    def apply_impulse(self, impulse_world_ns: np.ndarray) -> None:
        self.sim.apply_impulse(impulse_world_ns)

    def close(self) -> None:
        self.sim.close()


def _run(
    drop: Callable[[int], bool],
    strides: int = 4,
    settings: RealtimeSettings | None = None,
    *,
    silent: bool = False,
    out_dir: Path | None = None,
):
    link_cls = type("Link", (_DroppingLink,), {"drop": staticmethod(drop), "silent": silent})
    exp = build_experiment(ExperimentConfig(strides=strides, seed=3), link_cls)
    settings = settings or RealtimeSettings()
    clock = _NoSleepClock(settings.period_s, 0.0)
    result = run_realtime(exp, out_dir, settings=settings, clock=clock, progress=False)
    return result, exp.backend, exp.controller


def test_without_loss_the_loop_matches_its_strides():
    result, link, _ = _run(lambda tick: False)
    assert result.ok and result.strides_completed == 4
    rt = result.realtime
    assert rt["ticks_held"] == 0 and rt["deadline_misses"] == 0 and rt["link_stop_requested_s"] is None
    assert len(link.sent) == rt["ticks"] + 1  # one command per tick, and the reset's


def test_a_short_loss_holds_the_last_command_and_the_run_goes_on():
    lost = range(150, 160)  # 20 ms, shorter than hold_for_s
    result, link, ctl = _run(lambda tick: tick in lost)
    assert result.ok, result.failure_cause
    held = link.sent[150:160]  # sent on the ticks polled in 150..159 (sent[0] is the reset's command)
    assert all(c == link.sent[149] for c in held)  # the command before the loss, held
    assert link.sent[160] != link.sent[149]  # the controller runs again on the next sample
    assert result.realtime["ticks_held"] == 10 and result.realtime["longest_gap_ticks"] == 10
    assert result.realtime["link_stop_requested_s"] is None
    assert ctl.safe_stop.reason is None or "link" not in ctl.safe_stop.reason


def test_a_loss_beyond_the_hold_time_requests_the_safe_stop_which_runs_when_samples_return(tmp_path: Path):
    lost = range(250, 285)  # 70 ms: the stop is requested after hold_for_s (50 ms)
    result, link, ctl = _run(lambda tick: tick in lost, strides=20, out_dir=tmp_path)
    rt = result.realtime
    assert rt["link_stop_requested_s"] == pytest.approx(0.002 * (250 + 25), abs=0.005)
    assert "sensor link lost" in (ctl.safe_stop.reason or "")
    assert result.failure_cause is None, result.failure_cause
    assert result.stopped is not None and result.stopped.startswith("stopped safely: sensor link lost")
    assert result.strides_completed < 20
    log = read_run_log(tmp_path / "log.h5")
    stages = [detail for _, kind, detail in log.events() if kind == "safe_stop"]
    assert [d.split(":")[0] for d in stages] == ["requested", "flight", "sitting", "stopped"], stages
    assert log.summary is not None and log.summary["realtime"]["link_stop_requested_s"] == rt["link_stop_requested_s"]


def test_a_dead_link_ends_the_run_as_failed_after_give_up():
    settings = RealtimeSettings(hold_for_s=0.05, give_up_s=0.2)
    result, link, ctl = _run(lambda tick: tick >= 150, settings=settings, silent=True)
    assert result.failure_cause == "link lost: no sensor packet for 0.2 s"
    assert result.realtime["ticks_held"] == 100
    assert result.realtime["link_stop_requested_s"] is not None
    assert len(link.sent) == 250 and all(c == link.sent[149] for c in link.sent[149:])  # reset + 249 ticks


def test_run_realtime_refuses_a_backend_that_cannot_poll():
    exp = build_experiment(ExperimentConfig(strides=1))
    with pytest.raises(ParameterError, match="RealtimeBackend"):
        run_realtime(exp, progress=False)


def test_tick_clock_counts_an_overrun_and_the_ticks_it_skips():
    clock = TickClock(0.001, time.perf_counter())
    clock.wait()
    time.sleep(0.005)  # the tick's work takes at least five periods
    clock.done()
    clock.wait()
    clock.done()
    rep = clock.report()
    assert rep["deadline_overruns"] >= 1 and rep["deadline_skipped_ticks"] >= 3
    assert rep["deadline_misses"] == rep["deadline_overruns"] + rep["deadline_skipped_ticks"]
    assert rep["ticks"] == 2


def test_settings_refuse_a_give_up_shorter_than_the_hold():
    with pytest.raises(ParameterError, match="give_up_s"):
        RealtimeSettings(hold_for_s=0.5, give_up_s=0.1)


def test_run_backend_flag_refuses_a_malformed_url(capsys):
    assert main(["run", "--backend", "udp://localhost", "--strides", "1"]) == 2
    assert "udp://HOST:PORT" in capsys.readouterr().err


# ---------------------------------------------------------------- loopback acceptance
def _start_robot_sim(*extra: str):
    """`kangaroo robot-sim` in a subprocess on a free port, 1 ms latency, 1 % loss, one episode."""
    cmd = [sys.executable, "-m", "kangaroo_pin.cli", "robot-sim", "--port", "0", "--episodes", "1"]
    cmd += ["--latency-ms", "1", "--loss", "0.01", "--json", *extra]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=os.environ.copy())
    try:
        line = proc.stdout.readline()  # blocks until it listens (or exits)
        assert line.startswith("robot-sim: serving on udp://"), (line, proc.stderr.read() if proc.poll() else "")
        yield proc, line.split()[-1]
    finally:
        if proc.poll() is None:
            proc.terminate()
        proc.wait(timeout=30)


@pytest.fixture
def robot_sim():
    yield from _start_robot_sim()


@pytest.fixture
def robot_sim_lockstep():
    yield from _start_robot_sim("--lockstep")


def test_loopback_closed_loop_completes_20_strides_with_latency_and_loss(robot_sim):
    proc, url = robot_sim
    result = run_realtime_experiment(ExperimentConfig(strides=20), url, progress=False)  # no log: less work per tick
    s, rt = result.summary(), result.realtime
    out, _ = proc.communicate(timeout=60)  # the episode ended on the runner's bye: robot-sim reports and exits
    (episode,) = json.loads(out)["episodes"]
    assert episode["end"] == "bye"
    n = episode["ticks"]
    # the premise: the link loses about 1 % of the samples; a busy machine makes the stack miss many more (ticks
    # held) or the board slip its clock, and then the run tests the machine, not the stack
    kept_time = episode["schedule_slips"] <= 0.01 * n and rt["ticks_held"] <= 0.1 * rt["ticks"]
    if not s["completed"] and not kept_time:
        pytest.skip(
            f"this machine could not keep the 2 ms clocks (the board slipped {episode['schedule_slips']} times in {n} "
            f"ticks, the stack held {rt['ticks_held']} of {rt['ticks']} ticks without a fresh sample, "
            f"{rt['deadline_misses']} deadline misses): the test's premise, a 500 Hz board and stack, was not met"
        )
    assert s["failure_cause"] is None and s["stopped"] is None, rt
    assert s["strides_completed"] == 20 and s["completed"]
    assert {"deadline_misses", "deadline_overruns", "deadline_skipped_ticks"} <= set(rt)
    assert rt["ticks"] > 3000  # about 7 s of hopping at 500 Hz
    assert rt["packets_received"] > 0.9 * rt["ticks"]
    assert 0.003 * n < episode["sensor_dropped"] < 0.03 * n  # 1 % of the sensor packets lost on the way
    assert 0.003 * n < episode["commands_dropped"] < 0.03 * n
    assert rt["packets_lost"] >= 1


def test_loopback_lockstep_completes_20_strides_with_latency_and_loss_on_any_machine(robot_sim_lockstep):
    """The acceptance run in lock-step: the board steps once the stack has answered the sample two ticks back (the
    delay the 2 ms loop with 1 ms latency has), so a loaded machine costs wall time, not robot time; the link still
    loses 1 % of the packets each way. No skip: the run does not depend on how fast the machine is."""
    proc, url = robot_sim_lockstep
    settings = RealtimeSettings(lockstep=True)
    result = run_realtime_experiment(ExperimentConfig(strides=20), url, settings=settings, progress=False)
    s, rt = result.summary(), result.realtime
    out, _ = proc.communicate(timeout=60)
    (episode,) = json.loads(out)["episodes"]
    assert episode["end"] == "bye"
    n = episode["ticks"]
    assert s["failure_cause"] is None and s["stopped"] is None, (rt, episode)
    assert s["strides_completed"] == 20 and s["completed"]
    assert 0.003 * n < episode["sensor_dropped"] < 0.03 * n  # 1 % of the sensor packets lost on the way
    assert 0.003 * n < episode["commands_dropped"] < 0.03 * n
    assert rt["packets_lost"] >= 1 and rt["ticks_held"] >= 1  # the stack saw the losses as held board ticks
    assert rt["link_stop_requested_s"] is None
    assert episode["schedule_slips"] == 0


def test_link_impairment_validates_and_the_delay_line_keeps_due_order():
    with pytest.raises(ParameterError, match="loss"):
        LinkImpairment(loss=1.5)
    with pytest.raises(ParameterError, match="latency_s"):
        LinkImpairment(latency_s=-0.001)
    line = _DelayLine()
    for due, data in ((3.0, b"c"), (1.0, b"a"), (2.0, b"b"), (1.0, b"a2")):
        line.put(due, data)
    assert line.next_due() == 1.0
    assert line.pop_due(1.5) == [b"a", b"a2"]  # equal due times keep their order
    assert line.pop_due(10.0) == [b"b", b"c"] and line.next_due() == math.inf


def test_run_against_a_silent_port_fails_with_exit_1_and_says_what_to_start(tmp_path: Path, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))  # bound, so nothing else takes the port, and silent
        url = f"udp://127.0.0.1:{s.getsockname()[1]}"
        assert main(["run", "--backend", url, "--strides", "1", "--out", str(tmp_path), "--no-plots"]) == 1
    err = capsys.readouterr().err
    assert "no answer from the board" in err and "kangaroo robot-sim --port" in err


def test_the_truth_of_a_board_simulating_another_model_is_refused() -> None:
    """A 3-D board's truth (11 contact candidates) read by a run of the sagittal model (7) says so, instead of the
    judge reading the contacts by the wrong names (a top corner taken for the tail tip)."""
    from kangaroo_pin.errors import LinkError
    from kangaroo_pin.experiment.realtime import NetworkTruthBackend
    from kangaroo_pin.robot import protocol
    from kangaroo_pin.sim.plant import CANDIDATE_NAMES, CANDIDATE_NAMES_3D

    n = len(CANDIDATE_NAMES_3D)
    truth = protocol.TruthPacket(
        1,
        False,
        0.0,
        0.0,
        0.3,
        0.0,
        0.0,
        np.zeros(14),
        np.zeros(13),
        np.zeros(n, bool),
        np.zeros(3),
        np.zeros((n, 3)),
        0.0,
    )
    backend = NetworkTruthBackend("127.0.0.1", 9)
    try:
        assert backend.contact_names == CANDIDATE_NAMES
        with pytest.raises(LinkError, match="11 contact candidates and this run's model 7"):
            backend.on_packet(protocol.Packet(protocol.TRUTH, 1, truth))
    finally:
        backend.close()
    three_d = NetworkTruthBackend("127.0.0.1", 9, contact_names=CANDIDATE_NAMES_3D)
    try:
        three_d.on_packet(protocol.Packet(protocol.TRUTH, 1, truth))
        assert three_d.truth_state().contact_active.shape == (n,)
    finally:
        three_d.close()


@pytest.fixture
def robot_sim_lockstep_two_episodes():
    yield from _start_robot_sim("--lockstep", "--episodes", "2")


def test_loopback_lockstep_judges_a_3d_run_as_3d_after_its_gyro_calibration_on_the_stand(
    robot_sim_lockstep_two_episodes,
):
    """The 3-D model across the wire: first a stand episode gives the gyro's readings at rest (the controller's 1 s
    calibration), whose mean is the board's gyro bias within the noise's; then the run, which the judge judges
    with the 3-D plant's contacts and rules, and whose summary has the roll and the heading."""
    proc, url = robot_sim_lockstep_two_episodes
    config = ExperimentConfig(
        strides=5,
        model="3d",
        controller=replace(
            ExperimentConfig().controller, lateral=replace(ExperimentConfig().controller.lateral, enabled=True)
        ),
    )
    exp = build_experiment(config)  # the board's plant and sensors for this seed, in process
    exp.backend.reset(config.seed)
    bias = exp.backend.gyro_at_rest(1.0).mean(axis=0)  # the in-process stand: the bias and 500 readings' noise
    result = run_realtime_experiment(config, url, settings=RealtimeSettings(lockstep=True), progress=False)
    out, _ = proc.communicate(timeout=60)
    stand, run = json.loads(out)["episodes"]
    assert run["end"] == "bye" and stand["end"] in ("bye", "a new reset")  # the stand's bye may be the 1 % lost
    s = result.summary()
    assert s["completed"] and s["strides_completed"] == 5, s["failure_cause"]
    assert 0.0 <= s["roll_rms_deg"] < 3.0 and math.isfinite(s["heading_change_deg"])
    assert len(result.three_d["path_xy_m"]) == 7  # the start, the first touchdown and each stride's touchdown
    calibrated = result.config.controller.lateral.gyro_calibration_s
    assert calibrated == 1.0 and stand["ticks"] >= 500
    # each mean has the noise of 500 readings (0.8 deg/s each): the two differ by 0.05 deg/s 1 sigma per axis; the
    # bias itself is 3 deg/s 1 sigma
    assert np.abs(np.degrees(bias)).max() > 1.0  # the premise: a bias an uncalibrated run would carry
    assert np.abs(np.array(s["gyro_bias_calibrated_deg_per_s"]) - np.degrees(bias)).max() < 0.2
