"""Homing: find the joints' encoder zeros from the hall sensors and the tail's photo interrupter, before running.

The robot is on its stand (:mod:`kangaroo_pin.sim.stand` in simulation). :func:`home` drives all three joints at
once through any :class:`~kangaroo_pin.robot.backend.Backend`, each with a PD servo tracking a target that moves
slowly from where the joint started:

1. towards the switch's other state (a switch that is off moves the joint towards its on side, one that is on
   towards its off side: each switch tells on which side of it the joint is), the target at most
   ``span - overshoot_margin`` from the start, so that the joint stays within ``span`` (the safe range: the joint's
   absolute angle is not known yet, so the range is counted from the start);
2. once the switch changes state (the first edge, at encoder reading e1), back the other way until it changes
   back (the second edge, e2), at most ``edge_span`` past e1;
3. the zero: with the switch's trigger (the middle of its hysteresis) at joint angle T,
   ``offset = T - (e_on + e_off) / 2`` (joint angle = encoder + offset); the two edges are crossed in opposite
   directions, so the detection's lag of up to a tick's motion cancels in their mean.

A switch that never changes state within the range, a joint that stops following its target (a stop or an
obstacle: the tracking error beyond ``stall_rad``), or a robot that reports no switches at all ends homing with
:class:`HomingError`, naming the switch and the range searched (in encoder readings and as distance from the start).
The drive voltage is capped at ``max_voltage_v`` so that a joint pressed against its stop is pressed gently.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kangaroo_pin.control.servo import ServoGains, voltage_for_torque
from kangaroo_pin.errors import ControlError, check_range
from kangaroo_pin.robot.backend import Backend
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams
from kangaroo_pin.robot.homing_switches import HOMING_SWITCHES, EncoderOffsets, SwitchSpec, switch_for_joint
from kangaroo_pin.robot.samples import MotorCommand, SensorSample

__all__ = ["HomingConfig", "HomingError", "JointHoming", "HomingResult", "home"]

_ARRIVED_RAD = 0.02
"""A joint this close to (or past) the end of its search has arrived there [rad]."""


class HomingError(ControlError):
    """Homing could not find a joint's zero (the message names the switch and the range searched); the CLI exits 1:
    the input was valid, the robot could not be homed."""

    exit_code = 1


@dataclass(frozen=True)
class HomingConfig:
    """How homing moves the joints (SI units).

    Attributes:
        hip_span_rad, tail_span_rad: the safe range: how far from its start a joint may move [rad] (hips: a full
            half turn either way covers any start; tail: its whole travel between the stops, 1.57 rad).
        edge_span_rad: how far past the first edge the search for the second may go [rad] (the hysteresis is
            0.01-0.02 rad).
        hip_speed_rad_per_s, tail_speed_rad_per_s: the targets' speed [rad/s].
        hip_gains, tail_gains: the servos' PD gains.
        max_voltage_v: the drive voltage cap during homing [V].
        stall_rad: a tracking error beyond this is a blocked joint [rad].
        settle_s: the joints are held where they are for this long first [s] (and at the end).
        overshoot_margin_rad: the target stops this short of the safe range's end, room for the servo's overshoot
            when it stops (measured at most 0.07 rad across the wire with 2-3 ticks of delay) [rad].
        switches: the robot's homing switches (where each triggers, on which side).
    """

    hip_span_rad: float = 3.2
    tail_span_rad: float = 1.6
    edge_span_rad: float = 0.1
    hip_speed_rad_per_s: float = 1.5
    tail_speed_rad_per_s: float = 0.75
    hip_gains: ServoGains = ServoGains(8.0, 0.3)
    tail_gains: ServoGains = ServoGains(8.0, 0.3)
    max_voltage_v: float = 6.0
    stall_rad: float = 0.15
    settle_s: float = 0.05
    overshoot_margin_rad: float = 0.1
    switches: tuple[SwitchSpec, ...] = HOMING_SWITCHES

    def __post_init__(self) -> None:
        check_range("hip_span_rad", self.hip_span_rad, 0.0, 2 * math.pi, "rad", low_open=True)
        check_range("tail_span_rad", self.tail_span_rad, 0.0, 2 * math.pi, "rad", low_open=True)
        check_range("edge_span_rad", self.edge_span_rad, 0.0, 1.0, "rad", low_open=True)
        check_range("hip_speed_rad_per_s", self.hip_speed_rad_per_s, 0.0, 10.0, "rad/s", low_open=True)
        check_range("tail_speed_rad_per_s", self.tail_speed_rad_per_s, 0.0, 10.0, "rad/s", low_open=True)
        check_range("max_voltage_v", self.max_voltage_v, 0.0, 24.0, "V", low_open=True)
        check_range("stall_rad", self.stall_rad, 0.0, 1.0, "rad", low_open=True)
        check_range("settle_s", self.settle_s, 0.0, 5.0, "s")
        check_range("overshoot_margin_rad", self.overshoot_margin_rad, 0.0, min(self.hip_span_rad, self.tail_span_rad))


@dataclass
class JointHoming:
    """One joint's search (encoder readings [rad]; ``offset_rad`` once both edges are found)."""

    joint: str
    switch: SwitchSpec
    start_rad: float
    direction: int  # +1 / -1: the first search's direction
    span_rad: float
    speed_rad_per_s: float
    phase: str = "first"  # "first", "second", "done"
    state: bool = False
    target_rad: float = 0.0
    first_edge_rad: float = math.nan
    edge_on_rad: float = math.nan
    edge_off_rad: float = math.nan
    offset_rad: float = math.nan
    done_s: float = math.nan
    lowest_rad: float = math.inf
    highest_rad: float = -math.inf

    def as_dict(self) -> dict[str, Any]:
        return {
            "switch": self.switch.name,
            "start_encoder_rad": self.start_rad,
            "edge_on_encoder_rad": self.edge_on_rad,
            "edge_off_encoder_rad": self.edge_off_rad,
            "hysteresis_rad": abs(self.edge_on_rad - self.edge_off_rad),
            "offset_rad": self.offset_rad,
            "searched_encoder_rad": [self.lowest_rad, self.highest_rad],
            "time_s": self.done_s,
        }


@dataclass
class HomingResult:
    """What homing found: the offsets, per joint its edges, and the time it took [s, the robot's clock]."""

    offsets: EncoderOffsets
    joints: dict[str, JointHoming]
    time_s: float
    ticks: int
    last_sample: SensorSample
    error_rad: dict[str, float] = field(default_factory=dict)  # against the simulation's truth, where known

    def as_dict(self) -> dict[str, Any]:
        """The summary's ``homing`` group (JSON-ready)."""
        out: dict[str, Any] = {
            "offsets_rad": dict(zip(ACTUATED_JOINTS, self.offsets.as_tuple())),
            "time_s": self.time_s,
            "ticks": self.ticks,
            "joints": {j: h.as_dict() for j, h in self.joints.items()},
        }
        if self.error_rad:
            out["error_rad"] = dict(self.error_rad)
            out["max_abs_error_rad"] = max(abs(e) for e in self.error_rad.values())
        return out


def home(backend: Backend, seed: int = 0, config: HomingConfig | None = None) -> HomingResult:
    """Home every joint on ``backend`` (reset with ``seed``: the episode on the stand); HomingError on failure."""
    cfg = config or HomingConfig()
    sample = backend.reset(seed)
    sample = _require_switches(sample, backend, cfg)
    assert sample.encoders is not None and sample.switches is not None
    t0 = sample.t_s
    enc = _angles(sample)
    searches = [_start(j, enc[i], sample, cfg) for i, j in enumerate(ACTUATED_JOINTS)]
    prev, prev_t = enc, sample.t_s
    budget = max(s.span_rad / s.speed_rad_per_s for s in searches) + 2 * cfg.edge_span_rad / cfg.tail_speed_rad_per_s
    n_ticks = int(math.ceil((budget + cfg.settle_s + 1.0) / backend.control_period_s))
    for tick in range(n_ticks):
        command = _command(searches, sample, enc, prev, prev_t, cfg, backend.control_period_s)
        prev, prev_t = enc, sample.t_s
        sample = backend.step(command)
        if sample.encoders is None or sample.switches is None:
            continue  # no reading this tick: the targets wait for the next
        enc = _angles(sample)
        elapsed = sample.t_s - t0
        for i, s in enumerate(searches):
            if elapsed >= cfg.settle_s:
                _advance(s, enc[i], sample.switches.state(s.switch.name), elapsed, cfg, backend.control_period_s)
        if all(s.phase == "done" for s in searches):
            sample = _hold(backend, searches, sample, cfg)  # still at the end: a reading to check against
            offsets = EncoderOffsets(*(s.offset_rad for s in searches))
            return HomingResult(offsets, {s.joint: s for s in searches}, elapsed, tick + 1, sample)
    late = [s for s in searches if s.phase != "done"]
    raise HomingError(f"homing did not finish within {n_ticks} ticks: {', '.join(_where(s) for s in late)}")


def _hold(backend: Backend, searches: list[JointHoming], sample: SensorSample, cfg: HomingConfig) -> SensorSample:
    """Hold the joints at their last edges for ``settle_s``; the last sample with encoders."""
    enc = prev = _angles(sample)
    prev_t = sample.t_s
    for _ in range(max(1, int(round(cfg.settle_s / backend.control_period_s)))):
        command = _command(searches, sample, enc, prev, prev_t, cfg, backend.control_period_s)
        new = backend.step(command)
        if new.encoders is not None:
            prev, prev_t, sample, enc = enc, sample.t_s, new, _angles(new)
    return sample


def _require_switches(sample: SensorSample, backend: Backend, cfg: HomingConfig) -> SensorSample:
    """The first sample with encoders and switches (a few ticks at most); HomingError if the robot has none."""
    for _ in range(50):
        if sample.encoders is not None and sample.switches is not None:
            return sample
        sample = backend.step(MotorCommand())
    raise HomingError(
        "the robot reports no homing switches (hall sensors, tail photo interrupter) or no encoders: a board "
        "without them, or one speaking protocol version 1; homing needs them (kangaroo robot-sim --homing-sensors)"
    )


def _angles(sample: SensorSample) -> np.ndarray:
    e = sample.encoders
    assert e is not None
    return np.array([e.hip_left_rad, e.hip_right_rad, e.tail_rad], dtype=float)


def _start(joint: str, enc_rad: float, sample: SensorSample, cfg: HomingConfig) -> JointHoming:
    spec = switch_for_joint(joint, cfg.switches)
    assert sample.switches is not None
    on = sample.switches.state(spec.name)
    towards_on = 1 if spec.on_above else -1
    tail = joint == ACTUATED_JOINTS[2]
    return JointHoming(
        joint=joint,
        switch=spec,
        start_rad=enc_rad,
        direction=-towards_on if on else towards_on,
        span_rad=cfg.tail_span_rad if tail else cfg.hip_span_rad,
        speed_rad_per_s=cfg.tail_speed_rad_per_s if tail else cfg.hip_speed_rad_per_s,
        state=on,
        target_rad=enc_rad,
        lowest_rad=enc_rad,
        highest_rad=enc_rad,
    )


def _advance(s: JointHoming, enc_rad: float, on: bool, elapsed_s: float, cfg: HomingConfig, dt_s: float) -> None:
    """One tick of a joint's search: note an edge, move the target, fail if out of range or blocked."""
    s.lowest_rad, s.highest_rad = min(s.lowest_rad, enc_rad), max(s.highest_rad, enc_rad)
    if s.phase == "done":
        return
    if on != s.state:  # an edge at this reading
        s.state = on
        if on:
            s.edge_on_rad = enc_rad
        else:
            s.edge_off_rad = enc_rad
        if s.phase == "first":
            s.phase, s.first_edge_rad, s.target_rad = "second", enc_rad, enc_rad
        else:
            s.phase, s.target_rad, s.done_s = "done", enc_rad, elapsed_s
            s.offset_rad = s.switch.trigger_rad - 0.5 * (s.edge_on_rad + s.edge_off_rad)
        return
    if abs(s.target_rad - enc_rad) > cfg.stall_rad:
        raise HomingError(
            f"{s.switch.name}: {s.joint} stopped following its target at encoder {enc_rad:+.3f} rad "
            f"({enc_rad - s.start_rad:+.3f} rad from its start), before the switch changed state: a stop or an "
            f"obstacle in the way; searched encoder [{s.lowest_rad:+.3f}, {s.highest_rad:+.3f}] rad"
        )
    step = s.speed_rad_per_s * dt_s
    if s.phase == "first":
        limit = s.start_rad + s.direction * (s.span_rad - cfg.overshoot_margin_rad)
        s.target_rad = _toward(s.target_rad, limit, step)
        if s.target_rad == limit and s.direction * (enc_rad - limit) > -_ARRIVED_RAD:
            raise HomingError(
                f"{s.switch.name} never triggered: {s.joint} searched encoder [{s.lowest_rad:+.3f}, "
                f"{s.highest_rad:+.3f}] rad, {s.span_rad:.3f} rad {'up' if s.direction > 0 else 'down'} from its "
                f"start (the safe range), with the switch {'on' if s.state else 'off'} throughout"
            )
    else:
        limit = s.first_edge_rad - s.direction * cfg.edge_span_rad
        s.target_rad = _toward(s.target_rad, limit, step)
        if s.target_rad == limit and -s.direction * (enc_rad - limit) > -_ARRIVED_RAD:
            raise HomingError(
                f"{s.switch.name} changed state at encoder {s.first_edge_rad:+.3f} rad but did not change back "
                f"within {cfg.edge_span_rad:g} rad the other way (encoder [{s.lowest_rad:+.3f}, "
                f"{s.highest_rad:+.3f}] rad searched): a hysteresis wider than that, or a flickering switch"
            )


def _toward(x: float, goal: float, step: float) -> float:
    return goal if abs(goal - x) <= step else x + math.copysign(step, goal - x)


def _command(
    searches: list[JointHoming],
    sample: SensorSample,
    enc: np.ndarray,
    prev: np.ndarray,
    prev_t: float,
    cfg: HomingConfig,
    dt_s: float,
) -> MotorCommand:
    """The PD servos' voltages towards the targets (capped at ``max_voltage_v``)."""
    dt = sample.t_s - prev_t if sample.t_s > prev_t else dt_s
    rate = (enc - prev) / dt
    volts = []
    for i, s in enumerate(searches):
        tail = s.joint == ACTUATED_JOINTS[2]
        gains, motor = (cfg.tail_gains, TAIL_MOTOR) if tail else (cfg.hip_gains, HIP_MOTOR)
        sense = {"first": 1, "second": -1}.get(s.phase, 0)  # the target's motion: away, back, or held when done
        v_ref = s.direction * s.speed_rad_per_s * sense
        torque = gains.kp_nm_per_rad * (s.target_rad - enc[i]) + gains.kd_nms_per_rad * (v_ref - rate[i])
        volts.append(_capped(motor, torque, float(rate[i]), cfg.max_voltage_v))
    return MotorCommand(*volts)


def _capped(motor: MotorParams, torque_nm: float, rate_rad_per_s: float, cap_v: float) -> float:
    v = voltage_for_torque(motor, torque_nm, rate_rad_per_s)
    return min(max(v, -cap_v), cap_v)


def _where(s: JointHoming) -> str:
    return f"{s.switch.name} ({s.joint}: {s.phase} search, encoder [{s.lowest_rad:+.3f}, {s.highest_rad:+.3f}] rad)"
