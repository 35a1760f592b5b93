"""The real-time run: the controller on a fixed 2 ms clock against a robot across the wire protocol.

``kangaroo run --backend udp://HOST:PORT`` runs :func:`run_realtime_experiment`. The board (the robot, or
``kangaroo robot-sim``) keeps its own clock; the runner's :class:`TickClock` ticks every ``period_s`` from
``phase_s`` after the reset's answer arrived (half a period after the board's packets, so a packet's jitter up to
that moves it within one tick). On each tick the runner takes the newest fresh sensor sample (:meth:`poll`):

* a fresh sample: the controller steps on it and its command is sent;
* none (lost, or late past the tick): the last command is sent again (hold; the controller is not stepped: a
  missed packet is not a missing sensor, and the board holds the command anyway), and once no fresh sample has come
  for ``hold_for_s`` the runner requests the controller's safe stop
  (:meth:`~kangaroo_pin.control.controller.Controller.request_stop`, reason ``sensor link lost ...``), which runs
  as soon as samples come again; after ``give_up_s`` without one the run ends as failed (``link lost``): the board's
  watchdog has put 0 V on the motors long before.

Judging needs the truth, which a robot cannot send: :class:`NetworkTruthBackend` takes it from the simulated
board's TRUTH packets (simulation only; docs/hardware.md). The run's ``realtime`` summary holds the clock's figures
(tick start lateness: the jitter; tick work time; deadline misses: ticks whose work ran past the next tick's start,
and ticks skipped because the runner was more than a period late) and the link's (sensor packets lost, late and
corrupt, ticks held, when the stop was requested).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
from tqdm import tqdm

from kangaroo_pin import interrupts
from kangaroo_pin.config_io import to_json
from kangaroo_pin.control.database import GaitDatabase, load_database
from kangaroo_pin.control.safe_stop import STOP_IDLE
from kangaroo_pin.errors import LinkError, ParameterError, check_range
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.judge import Judge
from kangaroo_pin.experiment.log import RunLogger
from kangaroo_pin.experiment.result import ExperimentResult
from kangaroo_pin.experiment.runner import (
    Outcome,
    calibrate_gyro_at_rest,
    controller_record,
    judged_result,
    log_safe_stop_stage,
    log_tick,
    new_judge,
    push_if_due,
    run_end,
    run_experiment,
    scripted_speed_if_due,
)
from kangaroo_pin.experiment.setup import BackendFactory, Experiment, build_experiment
from kangaroo_pin.robot import protocol
from kangaroo_pin.robot.homing_switches import EncoderOffsets
from kangaroo_pin.robot.network_backend import LinkStats, NetworkBackend, parse_udp_url
from kangaroo_pin.robot.protocol import Packet, TruthPacket
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.robot.stand_gyro import gyro_at_rest_on_stand
from kangaroo_pin.runlog import LOG_FILE_NAME
from kangaroo_pin.sim.plant import CANDIDATE_NAMES, CANDIDATE_NAMES_3D
from kangaroo_pin.sim.truth import TruthBackend, TruthDetail, TruthState

__all__ = [
    "RealtimeSettings",
    "RealtimeBackend",
    "NetworkTruthBackend",
    "TickClock",
    "LockstepClock",
    "network_backend_factory",
    "run_realtime",
    "run_realtime_experiment",
]


@dataclass(frozen=True)
class RealtimeSettings:
    """The real-time runner's clock and its behaviour on a lost link (module docstring). Times [s].

    Attributes:
        period_s: the control period (the board's).
        phase_s: the first tick after the reset's answer arrived, then every period.
        hold_for_s: the last command is held while no fresh sample has come for up to this; then the safe stop is
            requested.
        give_up_s: the run ends as failed after this long without a fresh sample.
        lockstep: step on each fresh sample as it comes instead of on the clock, against a board in lock-step
            (``kangaroo robot-sim --lockstep``; simulation only): the hold counts the board's ticks without a
            fresh sample (sequence numbers skipped), not the wall's; ``give_up_s`` stays wall time (a board gone).
    """

    period_s: float = 0.002
    phase_s: float = 0.001
    hold_for_s: float = 0.05
    give_up_s: float = 1.0
    lockstep: bool = False

    def __post_init__(self) -> None:
        check_range("period_s", self.period_s, 0.0, 1.0, "s", low_open=True)
        check_range("phase_s", self.phase_s, 0.0, self.period_s, "s")
        check_range("hold_for_s", self.hold_for_s, 0.0, 10.0, "s")
        check_range("give_up_s", self.give_up_s, self.hold_for_s, 60.0, "s")


class RealtimeBackend(TruthBackend, Protocol):
    """What the real-time runner needs of its backend: a TruthBackend that can also send without waiting and poll."""

    @property
    def stats(self) -> LinkStats: ...

    @property
    def truth_diverged(self) -> bool: ...

    def send(self, command: MotorCommand, *, enable: bool = True) -> None: ...

    def poll(self) -> SensorSample | None: ...

    def wait(self, timeout_s: float) -> SensorSample | None:
        """The newest fresh sample, waiting up to ``timeout_s`` [s] (lock-step only)."""
        ...


# ---------------------------------------------------------------- the simulated board's truth
class NetworkTruthBackend(NetworkBackend):
    """A NetworkBackend that is also a TruthBackend, from the simulated board's TRUTH packets (simulation only).

    The truth is the newest TRUTH packet received (the board sends it at each tick, before that tick's sensor
    packet, never delayed or lost); LinkError if none has come. ``contact_names``: the board's plant's contact
    candidates in the order of its truth's ``contact_active`` (CANDIDATE_NAMES for the sagittal plant,
    CANDIDATE_NAMES_3D for the 3-D one); a truth with another number of them is refused with a LinkError.
    """

    def __init__(
        self, host: str, port: int, *, contact_names: tuple[str, ...] = CANDIDATE_NAMES, **kwargs: Any
    ) -> None:
        super().__init__(host, port, **kwargs)
        self._truth: TruthPacket | None = None
        self._contact_names = tuple(contact_names)

    @property
    def contact_names(self) -> tuple[str, ...]:
        return self._contact_names

    @property
    def truth_diverged(self) -> bool:
        """The board's plant diverged (its last truth says so)."""
        return self._truth is not None and self._truth.diverged

    def reset(self, seed: int) -> SensorSample:
        self._truth = None
        sample = super().reset(seed)
        if self._truth is None:  # its truth is sent before it: only a reordering could keep it back
            self.wait(0.0)
        return sample

    def on_packet(self, packet: Packet) -> None:
        body = packet.body
        if packet.kind == protocol.TRUTH and isinstance(body, TruthPacket):
            if len(body.contact_active) != len(self._contact_names):
                raise LinkError(
                    f"the board's truth has {len(body.contact_active)} contact candidates and this run's model "
                    f"{len(self._contact_names)} ({', '.join(self._contact_names)}): the board simulates another "
                    "model (the sagittal plant has 7, the 3-D one 11)"
                )
            if self._truth is None or body.sensor_seq >= self._truth.sensor_seq:
                self._truth = body

    def _latest(self) -> TruthPacket:
        if self._truth is None:
            raise LinkError(
                "no truth from the board: the real-time runner judges runs against `kangaroo robot-sim` only, "
                "whose TRUTH packets carry the plant's state (a robot sends none)"
            )
        return self._truth

    def truth_state(self) -> TruthState:
        t = self._latest()
        return TruthState(t.t_s, t.x_m, t.z_m, t.pitch_rad, t.vx_m_per_s, t.q, t.v, t.contact_active)

    def truth_detail(self) -> TruthDetail:
        t = self._latest()
        return TruthDetail(com_m=t.com_m, contact_points_m=t.contact_points_m, energy_j=t.energy_j)

    def apply_impulse(self, impulse_world_ns: np.ndarray) -> None:
        self.push(impulse_world_ns)


def network_backend_factory(url: str, **kwargs: Any) -> BackendFactory:
    """A :data:`BackendFactory` for :func:`build_experiment` that connects to the board at ``udp://HOST:PORT``."""
    host, port = parse_udp_url(url)

    def factory(sim_config: Any, robot: Any = None, terrain: Any = None) -> NetworkTruthBackend:
        names = CANDIDATE_NAMES_3D if getattr(robot, "root", None) == "free-flyer" else CANDIDATE_NAMES
        return NetworkTruthBackend(
            host, port, control_period_s=sim_config.control_period_s, contact_names=names, **kwargs
        )

    return factory


# ---------------------------------------------------------------- the clock
@dataclass
class TickClock:
    """Ticks every ``period_s`` on ``time.perf_counter()`` from ``start_s``; figures of lateness and work time."""

    period_s: float
    start_s: float
    ticks: int = 0
    skipped: int = 0
    overruns: int = 0
    late_s: list[float] = field(default_factory=list)
    work_s: list[float] = field(default_factory=list)
    _due_s: float = math.nan

    def __post_init__(self) -> None:
        self._due_s = self.start_s

    def wait(self) -> None:
        """Sleep until the next tick is due; a tick more than a period late is skipped (a deadline miss)."""
        now = time.perf_counter()
        if now - self._due_s > self.period_s:
            missed = int((now - self._due_s) / self.period_s)
            self.skipped += missed
            self._due_s += missed * self.period_s
        if self._due_s > now:
            time.sleep(self._due_s - now)
            now = time.perf_counter()
        self.late_s.append(now - self._due_s)

    def done(self) -> None:
        """The tick's work is done: a deadline miss if it ran past the next tick's start."""
        work = time.perf_counter() - self._due_s
        self.work_s.append(work)
        if work > self.period_s:
            self.overruns += 1
        self.ticks += 1
        self._due_s += self.period_s

    def report(self) -> dict[str, Any]:
        late = np.array(self.late_s) * 1e6 if self.late_s else np.zeros(1)
        work = np.array(self.work_s) * 1e6 if self.work_s else np.zeros(1)
        return {
            "period_s": self.period_s,
            "ticks": self.ticks,
            "deadline_misses": self.overruns + self.skipped,
            "deadline_overruns": self.overruns,
            "deadline_skipped_ticks": self.skipped,
            "tick_start_late_mean_us": float(np.mean(late)),
            "tick_start_late_p99_us": float(np.percentile(late, 99)),
            "tick_start_late_max_us": float(np.max(late)),
            "tick_work_mean_us": float(np.mean(work)),
            "tick_work_p99_us": float(np.percentile(work, 99)),
            "tick_work_max_us": float(np.max(work)),
        }


class LockstepClock(TickClock):
    """The lock-step runner's clock: it does not sleep (the runner waits for samples instead); it counts ticks and
    measures each tick's work from its start (``tick_start_late`` is 0, no deadline is missed)."""

    def wait(self) -> None:
        self._due_s = time.perf_counter()
        self.late_s.append(0.0)

    def done(self) -> None:
        self.work_s.append(time.perf_counter() - self._due_s)
        self.ticks += 1


# ---------------------------------------------------------------- the run
@dataclass
class _Link:
    """The runner's view of the link on this run: the held command, the last fresh sample's tick, the stop."""

    command: MotorCommand = field(default_factory=MotorCommand)
    last_fresh_tick: int = 0
    held_ticks: int = 0
    longest_gap_ticks: int = 0
    stop_requested_s: float | None = None
    stop_stage: str = STOP_IDLE  # the safe stop's stage last logged
    last_fresh_seq: int = 0  # lock-step: the board's tick of the last fresh sample
    wall_gap: int = 0  # lock-step: waits of a period without a fresh sample, in a row


def run_realtime_experiment(
    config: ExperimentConfig | None,
    url: str,
    out_dir: str | Path | None = None,
    *,
    settings: RealtimeSettings | None = None,
    progress: bool = True,
    overwrite: bool = False,
    viewer: Any = None,
    urdf: str | Path | None = None,
    database: GaitDatabase | str | Path | None = None,
    encoder_offsets: EncoderOffsets | None = None,
    homing_report: dict[str, Any] | None = None,
    operator: OperatorTick | None = None,
) -> ExperimentResult:
    """:func:`~kangaroo_pin.experiment.runner.run_experiment` against the board at ``url`` (``udp://HOST:PORT``) on
    the real-time clock; the board's plant is built from the experiment the reset carries. ``encoder_offsets``:
    homing's, added to every encoder reading; ``homing_report``: the summary's ``homing`` group
    (:func:`~kangaroo_pin.experiment.homing_run.run_homed_experiment`); ``operator``: the operator link
    (:class:`~kangaroo_pin.experiment.operator_link.OperatorLink`): the run waits for its start, then it is ticked
    each tick. When the controller asks for a gyro calibration (the 3-D controller's
    ``controller.lateral.gyro_calibration_s``) a stand episode takes the gyro's readings first
    (:mod:`kangaroo_pin.robot.stand_gyro`)."""
    config = config or ExperimentConfig()
    db = load_database(database) if isinstance(database, (str, Path)) else database
    settings = settings or RealtimeSettings()
    warm_up_controller(config, db)
    exp = build_experiment(config, network_backend_factory(url), urdf=urdf, database=db)
    backend = exp.backend
    assert isinstance(backend, NetworkTruthBackend)
    backend.config_json = to_json(replace(exp.config, randomize=False), indent=None)  # the draw, not a new one
    backend.encoder_offsets, backend.homing_report = encoder_offsets, homing_report
    if exp.controller.gyro_calibration_s > 0.0:  # the 3-D controller's gyro bias, from a stand episode first
        backend.gyro_rest_readings = gyro_at_rest_on_stand(
            url,
            config.seed,
            exp.controller.gyro_calibration_s,
            config_json=backend.config_json,
            control_period_s=backend.control_period_s,
        )
    return run_realtime(
        exp, out_dir, settings=settings, progress=progress, overwrite=overwrite, viewer=viewer, operator=operator
    )


def warm_up_controller(config: ExperimentConfig, database: GaitDatabase | None = None) -> None:
    """One stride of ``config``'s controller against the in-process simulation, thrown away: it loads (on a fresh
    install, compiles) every kernel the controller's ticks call, which would otherwise happen in the board's episode
    and hold the stack silent for longer than the board's 2 s idle timeout."""
    warm = replace(
        config,
        strides=1,
        randomize=False,
        disturbances=replace(config.disturbances, pushes=False),
        controller=replace(config.controller, lateral=replace(config.controller.lateral, gyro_calibration_s=0.0)),
    )
    run_experiment(warm, None, progress=False, database=database)


class OperatorTick(Protocol):
    """What the runner needs of an operator link: bound to the controller, then one call per tick."""

    def bind(self, controller: Any) -> None: ...

    def wait_for_start(self, timeout_s: float | None = None) -> bool: ...

    def on_tick(self, t_s: float, telemetry: Any = None) -> None: ...


def telemetry(ctl: Any, clock: TickClock | None, link: _Link) -> dict[str, Any]:
    """The operator's telemetry now: time [s], pitch estimate [deg], phase, forward-speed estimate and set-point
    [m/s], landing trim [deg], the estimator's health, the deadline statistics."""
    rec, health = ctl.last, ctl.ekf.health
    return {
        "t_s": rec.t_s if rec is not None else 0.0,
        "pitch_deg": math.degrees(rec.pitch_est_rad) if rec is not None else 0.0,
        "phase": rec.phase if rec is not None else "",
        "forward_speed_m_per_s": ctl.last_forward_speed_estimate,
        "speed_setpoint_m_per_s": ctl.speed_setpoint_m_per_s,
        "landing_trim_deg": math.degrees(ctl.landing_trim_rad),
        "estimator_health": health.level,
        "estimator_reasons": list(health.reasons),
        "safe_stop": ctl.safe_stop.stage,
        "deadline_misses": (clock.overruns + clock.skipped) if clock is not None else 0,
        "ticks": clock.ticks if clock is not None else 0,
        "ticks_held": link.held_ticks,
    }


def run_realtime(
    exp: Experiment,
    out_dir: str | Path | None = None,
    *,
    settings: RealtimeSettings | None = None,
    clock: TickClock | None = None,
    progress: bool = True,
    overwrite: bool = False,
    viewer: Any = None,
    operator: OperatorTick | None = None,
) -> ExperimentResult:
    """Run a built experiment whose backend is a :class:`RealtimeBackend` on ``clock`` (default a TickClock of
    ``settings.period_s`` started ``settings.phase_s`` after the reset's answer; tests pass one that does not
    sleep)."""
    settings = settings or RealtimeSettings()
    if not all(hasattr(exp.backend, name) for name in ("send", "poll", "stats", "truth_diverged")):
        raise ParameterError(
            f"run_realtime needs a RealtimeBackend (send, poll, stats, truth_diverged): {type(exp.backend).__name__}"
        )
    backend = cast(RealtimeBackend, exp.backend)
    logger = RunLogger(Path(out_dir) / LOG_FILE_NAME, exp.config, overwrite=overwrite) if out_dir is not None else None
    ctl = exp.controller
    judge = new_judge(exp)
    bar = tqdm(total=exp.config.strides, desc="real-time strides", file=sys.stderr, leave=False) if progress else None
    link = _Link()
    t_wall = time.perf_counter()
    try:
        if operator is not None:  # the operator's start, before the board's episode starts
            operator.bind(ctl)
            operator.wait_for_start()
        outcome, clock = _loop(exp, judge, logger, viewer, bar, settings, clock, link, operator)
    except BaseException as exc:
        if logger:
            logger.abort(exc)
        raise
    finally:
        if bar:
            bar.close()
    wall = time.perf_counter() - t_wall
    result = judged_result(exp, judge, outcome, backend.truth_state().t_s if outcome.ticks else 0.0, wall, out_dir)
    result = replace(result, realtime=_report(clock, link, backend.stats, settings))
    if logger:
        logger.finish(result.summary(), result.rows, outcome.failure, outcome.failure_t)
    backend.close()
    return result


def _report(clock: TickClock, link: _Link, stats: LinkStats, settings: RealtimeSettings) -> dict[str, Any]:
    return clock.report() | {
        "packets_lost": stats.sensor_lost,
        "packets_late": stats.sensor_late,
        "packets_corrupt": stats.corrupt,
        "packets_received": stats.sensor_received,
        "commands_sent": stats.commands_sent,
        "ticks_held": link.held_ticks,
        "longest_gap_ticks": link.longest_gap_ticks,
        "hold_for_s": settings.hold_for_s,
        "link_stop_requested_s": link.stop_requested_s,
    }


def _loop(
    exp: Experiment,
    judge: Judge,
    logger: RunLogger | None,
    viewer: Any,
    bar: Any,
    settings: RealtimeSettings,
    clock: TickClock | None,
    link: _Link,
    operator: OperatorTick | None = None,
) -> tuple[Outcome, TickClock]:
    """Tick on the clock until the requested strides, a failure, a safe stop, a lost link, or the time limit."""
    ctl, backend = exp.controller, cast(RealtimeBackend, exp.backend)
    sample = backend.reset(exp.config.seed)
    ctl.reset(sample.t_s)
    calibrate_gyro_at_rest(ctl, backend)
    if clock is None:
        start = getattr(backend, "last_arrival_s", time.perf_counter()) + settings.phase_s
        clock = (LockstepClock if settings.lockstep else TickClock)(settings.period_s, start)
    link.command = ctl.step(sample)
    backend.send(link.command)
    state = backend.truth_state()
    t_judged = -math.inf
    hold_ticks = int(round(settings.hold_for_s / settings.period_s))
    give_up_ticks = int(round(settings.give_up_s / settings.period_s))
    stop_at = exp.config.stop_at_s
    tick = speeds_given = 0
    while _within_time(exp, settings, tick := tick + 1, state.t_s):
        interrupts.check()
        clock.wait()
        if stop_at is not None and state.t_s >= stop_at:
            ctl.request_stop(f"requested at {stop_at:g} s")
        speeds_given = scripted_speed_if_due(exp, state.t_s, speeds_given, logger)
        if exp.pushes is not None:
            push_if_due(exp, state.t_s, logger)
        if operator is not None:
            operator.on_tick(state.t_s, lambda: telemetry(ctl, clock, link))
        if settings.lockstep:
            fresh = backend.wait(settings.period_s)
            gap = _on_lockstep_tick(ctl, backend, fresh, link, hold_ticks, state.t_s, settings.period_s)
        else:
            fresh = backend.poll()
            gap = _on_tick(ctl, backend, fresh, link, tick, hold_ticks, state.t_s)
        if gap >= give_up_ticks:
            clock.done()
            return Outcome(tick, f"link lost: no sensor packet for {settings.give_up_s:g} s", state.t_s), clock
        state = backend.truth_state()
        if backend.truth_diverged:
            return Outcome(tick, "simulation diverged (on the board)", state.t_s), clock
        if state.t_s > t_judged:  # each new truth once (on a held tick, against the controller's last estimate)
            t_judged = state.t_s
            outcome = _judge_tick(exp, judge, logger, viewer, bar, state, tick % exp.config.log_every_ticks == 0, link)
            if outcome is not None:
                clock.done()
                return replace(outcome, ticks=tick), clock
        clock.done()
    return Outcome(tick, "time limit reached before the requested strides", state.t_s), clock


def _within_time(exp: Experiment, settings: RealtimeSettings, tick: int, t_s: float) -> bool:
    """The run may go on: on the clock, fewer than the run's ticks; in lock-step, the board's time (the truth's)
    within the run's time limit (a wait without a sample takes no robot time)."""
    return t_s < exp.max_time_s if settings.lockstep else tick < exp.n_ticks


def _on_tick(ctl: Any, backend: Any, fresh: SensorSample | None, link: _Link, tick: int, hold: int, t_s: float) -> int:
    """Step the controller on a fresh sample, or hold the last command (and request the stop once held ``hold``
    ticks); send the command; the ticks since the last fresh sample."""
    if fresh is not None:
        link.command = ctl.step(fresh)
        link.last_fresh_tick = tick
    else:
        link.held_ticks += 1
    gap = tick - link.last_fresh_tick
    link.longest_gap_ticks = max(link.longest_gap_ticks, gap)
    if gap >= hold and link.stop_requested_s is None and ctl.safe_stop.stage == STOP_IDLE:
        ctl.request_stop(f"sensor link lost: no sensor packet for {gap * backend.control_period_s * 1e3:.0f} ms")
        link.stop_requested_s = t_s
    backend.send(link.command)
    return gap


def _on_lockstep_tick(
    ctl: Any, backend: Any, fresh: SensorSample | None, link: _Link, hold: int, t_s: float, period_s: float
) -> int:
    """:func:`_on_tick` in lock-step: held ticks are the board's (sensor packets skipped), the stop is requested
    after ``hold`` of them in a row; a wait without a sample re-sends the last command. The give-up count: periods
    of wall time since the last fresh sample."""
    if fresh is not None:
        seq = backend.last_sensor_seq
        skipped = seq - link.last_fresh_seq - 1
        link.held_ticks += skipped
        link.longest_gap_ticks = max(link.longest_gap_ticks, skipped)
        link.last_fresh_seq, link.wall_gap = seq, 0
        if skipped >= hold and link.stop_requested_s is None and ctl.safe_stop.stage == STOP_IDLE:
            ctl.request_stop(f"sensor link lost: no sensor packet for {skipped * period_s * 1e3:.0f} ms")
            link.stop_requested_s = t_s
        link.command = ctl.step(fresh)
    else:
        link.wall_gap += 1
    backend.send(link.command)
    return link.wall_gap


def _judge_tick(
    exp: Experiment,
    judge: Judge,
    logger: RunLogger | None,
    viewer: Any,
    bar: Any,
    state: TruthState,
    channels: bool,
    link: _Link,
) -> Outcome | None:
    """Judge and log (its channels if ``channels``, the safe stop's stages as the in-process runner does) one new
    truth; the run's end if it came."""
    ctl, backend = exp.controller, exp.backend
    strides_before = judge.strides
    touchdown, liftoff = judge.observe(state, controller_record(ctl).pitch_est_rad)
    if bar and judge.strides > strides_before:
        bar.update(1)
    if logger:
        log_tick(logger, exp, judge, state, touchdown, liftoff, channels)
        link.stop_stage = log_safe_stop_stage(logger, ctl, state.t_s, link.stop_stage)
    if viewer is not None:  # with the readout the in-process runner gives it (time, pitch true and estimated, strides)
        viewer.show(
            state.q.copy(),
            backend.truth_detail().contact_points_m[state.contact_active],
            t_s=state.t_s,
            pitch_rad=state.pitch_rad,
            pitch_est_rad=controller_record(ctl).pitch_est_rad,
            strides=judge.strides,
        )
    return run_end(exp, judge, state, 0)
