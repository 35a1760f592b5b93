"""The simulated I/O board: the simulation served over the wire protocol, paced to the wall clock.

``kangaroo robot-sim --port P`` runs a :class:`RobotSimServer`. It behaves as the robot's board does: a RESET starts
an episode (the plant built from the experiment config the reset carries, :func:`build_experiment`); from then on,
every control period of wall-clock time, it applies the newest command it has received (zero-order hold), steps the
plant and sends a sensor packet, whether or not the stack keeps up. A board's watchdog puts 0 V on the motors when
no command has come for ``command_timeout_s``, and the episode ends on a BYE, a new RESET, a diverged plant, or
``idle_timeout_s`` without a command.

The link's faults (:class:`LinkImpairment`) act on the sensor and command packets: each is lost with probability
``loss`` or delayed by ``latency_s`` plus a uniform draw in ``[0, jitter_s]`` (so packets may overtake each other).
The reset's answer is delayed but never lost. Simulation only: with each sensor packet the server sends, at once and
never lost, a TRUTH packet (the plant's true state at that tick, for judging the run) and it applies PUSH packets.

If the simulation falls behind the wall clock it steps back-to-back to catch up; more than ``max_lag_ticks`` behind
(a stalled machine) it drops the lag and counts a schedule slip: the board's time then runs slower than the wall's.

Lock-step (``lockstep_delay_ticks`` D, ``kangaroo robot-sim --lockstep``; simulation only, for tests on a loaded
machine): the board does not follow the wall clock. Before stepping from tick j it waits until a command answering
sensor packet j has come, or ``lockstep_timeout_s`` of wall time has passed (the sample or its answer was lost, or
the stack stalled), and it plays over the step the newest command that answers packet j - D or an earlier one: the
sample-to-command delay is D ticks whatever the machine's speed (D = 2: what a 2 ms loop with 1 ms latency each way
has). The link's latency, jitter and loss act as before; a slow or descheduled process costs wall time, not the
robot's time.
"""

from __future__ import annotations

import heapq
import math
import select
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TextIO

import numpy as np

from kangaroo_pin import interrupts
from kangaroo_pin.config_io import from_json
from kangaroo_pin.errors import LinkError, ProtocolError, SimulationError, check_range
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.homing_run import homing_sensors_factory, stand_backend
from kangaroo_pin.experiment.setup import build_experiment
from kangaroo_pin.robot import protocol
from kangaroo_pin.robot.network_backend import MAX_DATAGRAM_BYTES
from kangaroo_pin.robot.protocol import CommandPacket, ResetPacket, SensorPacket, TruthPacket
from kangaroo_pin.robot.samples import MotorCommand
from kangaroo_pin.sim.homing_sensors import HomingSensorsConfig
from kangaroo_pin.sim.truth import TruthBackend

__all__ = ["LinkImpairment", "RobotSimServer", "EpisodeReport"]

Address = tuple[str, int]


@dataclass(frozen=True)
class LinkImpairment:
    """What the link does to the sensor and command packets (both directions alike).

    Attributes:
        latency_s: one-way delay of every packet [s] (0-1).
        jitter_s: a further delay drawn uniformly in [0, jitter_s] per packet [s] (0-1).
        loss: probability that a packet is lost (0-1).
        seed: seed of the draws.
    """

    latency_s: float = 0.0
    jitter_s: float = 0.0
    loss: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_range("latency_s", self.latency_s, 0.0, 1.0, "s")
        check_range("jitter_s", self.jitter_s, 0.0, 1.0, "s")
        check_range("loss", self.loss, 0.0, 1.0)


class _DelayLine:
    """Datagrams waiting for their due time (perf_counter seconds)."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, bytes]] = []
        self._n = 0

    def put(self, due_s: float, datagram: bytes) -> None:
        self._n += 1
        heapq.heappush(self._heap, (due_s, self._n, datagram))

    def next_due(self) -> float:
        return self._heap[0][0] if self._heap else math.inf

    def pop_due(self, now_s: float) -> list[bytes]:
        out = []
        while self._heap and self._heap[0][0] <= now_s:
            out.append(heapq.heappop(self._heap)[2])
        return out


@dataclass
class EpisodeReport:
    """What one episode did (ticks, and the link as the board saw it)."""

    seed: int
    ticks: int = 0
    end: str = ""
    sensor_dropped: int = 0
    commands_received: int = 0
    commands_dropped: int = 0
    commands_applied: int = 0
    commands_stale: int = 0
    watchdog_ticks: int = 0
    corrupt: int = 0
    schedule_slips: int = 0
    catch_up_ticks: int = 0
    pushes: int = 0
    lockstep_timeouts: int = 0
    wall_s: float = 0.0
    notes: list[str] = field(default_factory=list)


class _Episode:
    """One episode's state: the backend, the newest command, the sequence numbers, the delay lines."""

    def __init__(self, backend: TruthBackend, peer: Address, reset_seq: int, seed: int) -> None:
        self.backend = backend
        self.peer = peer
        self.reset_seq = reset_seq
        self.command = MotorCommand()
        self.command_seq = reset_seq
        self.tick = 0
        self.report = EpisodeReport(seed)
        self.outbound = _DelayLine()
        self.inbound = _DelayLine()
        self.last_command_s = time.perf_counter()
        self.answered_seq = -1  # the newest sensor packet an applied command answers
        self.last_command_tick = 0  # the tick at which the last command was applied
        self.delayed: deque[tuple[int, MotorCommand]] = deque()  # lock-step: (sensor_seq, command) to be played


class RobotSimServer:
    """Serves the simulation over the wire protocol on ``host:port`` (module docstring).

    Args:
        port: UDP port (0: any free one; :attr:`port` says which).
        host: the address to bind (default loopback only).
        impairment: the link's latency, jitter and loss.
        control_period_s: the board's tick [s].
        command_timeout_s: the watchdog: 0 V on the motors after this long without a command [s].
        idle_timeout_s: the episode ends after this long without a command [s].
        max_lag_ticks: the simulation catches up at most this many ticks behind the wall clock.
        urdf, database: as for :func:`build_experiment` (None: the shipped ones).
        log: where to report episodes (None: nowhere).
        lockstep_delay_ticks: None (default): the board runs on the wall clock; D >= 0: lock-step (module
            docstring), each step waits for the answer to the latest sensor packet and plays the one D ticks back.
        lockstep_timeout_s: in lock-step, the longest wait for that answer [s].
        homing_sensors: the board's homing switches and its encoders' power-up offsets, the same for every episode
            (None: encoders read the true angles, no switches are reported). A reset with the stand flag starts an
            episode on the homing stand, its joints at the power-up angles.
    """

    def __init__(
        self,
        port: int = 0,
        host: str = "127.0.0.1",
        *,
        impairment: LinkImpairment | None = None,
        control_period_s: float = 0.002,
        command_timeout_s: float = 0.1,
        idle_timeout_s: float = 2.0,
        max_lag_ticks: int = 2,
        urdf: str | Path | None = None,
        log: TextIO | None = None,
        homing_sensors: HomingSensorsConfig | None = None,
        lockstep_delay_ticks: int | None = None,
        lockstep_timeout_s: float = 0.02,
    ) -> None:
        self.impairment = impairment or LinkImpairment()
        self._rng = np.random.default_rng(self.impairment.seed)
        self.period_s = control_period_s
        self.command_timeout_s = command_timeout_s
        self.idle_timeout_s = idle_timeout_s
        self.max_lag_ticks = max_lag_ticks
        self.urdf = urdf
        self.log = log
        self.homing_sensors = homing_sensors
        if lockstep_delay_ticks is not None:
            check_range("lockstep_delay_ticks", lockstep_delay_ticks, 0, 100)
        check_range("lockstep_timeout_s", lockstep_timeout_s, 0.0, 10.0, "s", low_open=True)
        self.lockstep_delay_ticks = lockstep_delay_ticks
        self.lockstep_timeout_s = lockstep_timeout_s
        self.reports: list[EpisodeReport] = []
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.bind((host, port))
        except OSError as exc:
            raise LinkError(f"robot-sim cannot listen on udp://{host}:{port}: {exc}") from None
        self._sock.setblocking(False)
        self.host, self.port = self._sock.getsockname()[:2]
        self._pending_reset: tuple[Address, int, ResetPacket] | None = None
        self._tx_seq = 0

    def warm_up(self) -> None:
        """Load (on a fresh install: compile) the sagittal and the 3-D plants' kernels now, before serving: an
        episode builds its plant after the reset arrives, and a first compile there takes longer than the stack
        waits for the reset's answer (``NetworkBackend.reply_timeout_s``, 2 s)."""
        for model in ("sagittal", "3d"):
            backend = build_experiment(ExperimentConfig(model=model), urdf=self.urdf).backend
            backend.reset(0)
            backend.step(MotorCommand())
            backend.close()

    # ------------------------------------------------------------------ serving
    def serve(self, episodes: int | None = None) -> list[EpisodeReport]:
        """Serve episodes until ``episodes`` have ended (None: until interrupted); their reports."""
        done = 0
        while episodes is None or done < episodes:
            interrupts.check()
            if self._pending_reset is None:
                self._receive_idle(0.2)
                continue
            peer, seq, reset = self._pending_reset
            self._pending_reset = None
            report = self._run_episode(peer, seq, reset)
            self.reports.append(report)
            done += 1
            if self.log is not None:
                print(f"robot-sim: episode {report}", file=self.log, flush=True)
        return self.reports

    def close(self) -> None:
        self._sock.close()

    def _receive_idle(self, timeout_s: float) -> None:
        """Between episodes: wait for a RESET (anything else is ignored)."""
        for data, peer in self._receive(timeout_s):
            try:
                pkt = protocol.decode(data)
            except ProtocolError:
                continue
            if pkt.kind == protocol.RESET and isinstance(pkt.body, ResetPacket):
                self._pending_reset = (peer, pkt.seq, pkt.body)

    def _run_episode(self, peer: Address, reset_seq: int, reset: ResetPacket) -> EpisodeReport:
        t0 = time.perf_counter()
        config = from_json(ExperimentConfig, reset.config_json) if reset.config_json.strip() else ExperimentConfig()
        if reset.stand:
            backend: TruthBackend = stand_backend(config, self.homing_sensors, self.urdf)
        else:
            factory = homing_sensors_factory(self.homing_sensors)
            backend = build_experiment(replace(config, randomize=False), factory, urdf=self.urdf).backend
        backend.reset(reset.seed)
        backend.step(MotorCommand())  # the plant's compiled kernels load on their first call (a few 100 ms)
        ep = _Episode(backend, peer, reset_seq, reset.seed)
        sample = backend.reset(reset.seed)
        self._send_tick(ep, SensorPacket(sample, reset_seq), lossy=False)
        try:
            self._tick_loop(ep)
        finally:
            backend.close()
            ep.report.ticks = ep.tick
            ep.report.wall_s = time.perf_counter() - t0
        return ep.report

    def _tick_loop(self, ep: _Episode) -> None:
        """Tick on the wall clock (or in lock-step) until the episode ends (its reason in ``ep.report.end``)."""
        if self.lockstep_delay_ticks is not None:
            self._lockstep_loop(ep, self.lockstep_delay_ticks)
            return
        period = self.period_s
        next_tick = time.perf_counter() + period
        while True:
            interrupts.check()
            self._serve_until(ep, next_tick)
            if ep.report.end:
                return
            now = time.perf_counter()
            if now - ep.last_command_s > self.idle_timeout_s:
                ep.report.end = f"no command for {self.idle_timeout_s:g} s"
                return
            if not self._step(ep, now):
                return
            next_tick += period
            lag = time.perf_counter() - next_tick
            if lag > self.max_lag_ticks * period:
                ep.report.schedule_slips += 1
                next_tick = time.perf_counter() + period
            elif lag > 0:
                ep.report.catch_up_ticks += 1

    def _lockstep_loop(self, ep: _Episode, delay_ticks: int) -> None:
        """Step from tick j once the answer to sensor packet j has come (or after the timeout), playing the newest
        command that answers packet j - ``delay_ticks`` or an earlier one."""
        while True:
            interrupts.check()
            give_up = time.perf_counter() + self.lockstep_timeout_s
            while ep.answered_seq < ep.tick and not ep.report.end:
                now = time.perf_counter()
                if now >= give_up:
                    ep.report.lockstep_timeouts += 1
                    break
                self._serve_until(ep, min(give_up, now + 0.0005))
            self._serve_until(ep, time.perf_counter())  # deliver what is due now
            if ep.report.end:
                return
            while ep.delayed and ep.delayed[0][0] <= ep.tick - delay_ticks:
                ep.command = ep.delayed.popleft()[1]
            now = time.perf_counter()
            if now - ep.last_command_s > self.idle_timeout_s:
                ep.report.end = f"no command for {self.idle_timeout_s:g} s"
                return
            if not self._step(ep, now):
                return

    def _step(self, ep: _Episode, now_s: float) -> bool:
        """One tick: the newest command (0 V once the watchdog has fired), the plant's step, the packets out."""
        command = ep.command
        if self.lockstep_delay_ticks is not None:  # the watchdog on the board's time: it is not the wall's
            silent = (ep.tick - ep.last_command_tick) * self.period_s > self.command_timeout_s
        else:
            silent = now_s - ep.last_command_s > self.command_timeout_s
        if silent:
            command = MotorCommand()
            ep.report.watchdog_ticks += 1
        try:
            sample = ep.backend.step(command)
        except SimulationError as exc:
            ep.report.end = f"simulation diverged: {exc}"
            self._send_truth(ep, diverged=True)
            return False
        ep.tick += 1
        self._send_tick(ep, SensorPacket(sample, ep.command_seq), lossy=True)
        return True

    # ------------------------------------------------------------------ packets
    def _serve_until(self, ep: _Episode, deadline_s: float) -> None:
        """Receive and deliver packets until ``deadline_s`` (perf_counter seconds) or the episode's end."""
        while not ep.report.end:
            now = time.perf_counter()
            for datagram in ep.outbound.pop_due(now):
                self._sendto(datagram, ep.peer)
            for datagram in ep.inbound.pop_due(now):
                self._apply_command(ep, datagram, now)
            if now >= deadline_s:
                return
            wait = min(deadline_s, ep.outbound.next_due(), ep.inbound.next_due()) - now
            for data, peer in self._receive(wait):
                self._on_datagram(ep, data, peer)

    def _on_datagram(self, ep: _Episode, data: bytes, peer: Address) -> None:
        try:
            pkt = protocol.decode(data)
        except ProtocolError:
            ep.report.corrupt += 1
            return
        if pkt.kind == protocol.RESET and isinstance(pkt.body, ResetPacket):
            if (peer, pkt.seq) != (ep.peer, ep.reset_seq):  # a repeat of this episode's reset is ignored
                self._pending_reset = (peer, pkt.seq, pkt.body)
                ep.report.end = "a new reset"
            return
        if peer != ep.peer:
            if len(ep.report.notes) < 10:  # the first few are news; a flood of them is not
                ep.report.notes.append(f"a packet from {peer} ignored (the episode is {ep.peer}'s)")
            return
        if pkt.kind == protocol.BYE:
            ep.report.end = "bye"
        elif pkt.kind == protocol.COMMAND:
            ep.report.commands_received += 1
            if self._rng.random() < self.impairment.loss:
                ep.report.commands_dropped += 1
            else:
                ep.inbound.put(time.perf_counter() + self._delay_s(), data)
        elif pkt.kind == protocol.PUSH and isinstance(pkt.body, np.ndarray):
            ep.backend.apply_impulse(pkt.body)
            ep.report.pushes += 1

    def _apply_command(self, ep: _Episode, datagram: bytes, now_s: float) -> None:
        pkt = protocol.decode(datagram)  # decoded once already: it is sound
        body = pkt.body
        assert isinstance(body, CommandPacket)
        if pkt.seq <= ep.command_seq:  # overtaken by a newer command
            ep.report.commands_stale += 1
            return
        command = body.command if body.enable else MotorCommand()
        if self.lockstep_delay_ticks is None:
            ep.command = command
        else:  # held back until the tick that plays it (``_lockstep_loop``)
            ep.delayed.append((body.sensor_seq, command))
        ep.command_seq = pkt.seq
        ep.answered_seq = max(ep.answered_seq, body.sensor_seq)
        ep.last_command_tick = ep.tick
        ep.last_command_s = now_s
        ep.report.commands_applied += 1

    def _send_tick(self, ep: _Episode, packet: SensorPacket, *, lossy: bool) -> None:
        """The tick's truth at once, its sensor packet through the impaired link."""
        self._send_truth(ep, diverged=False)
        if lossy and self._rng.random() < self.impairment.loss:
            ep.report.sensor_dropped += 1
            return
        ep.outbound.put(time.perf_counter() + self._delay_s(), protocol.encode_sensor(ep.tick, packet))

    def _send_truth(self, ep: _Episode, *, diverged: bool) -> None:
        b = ep.backend
        s, d = b.truth_state(), b.truth_detail()
        truth = TruthPacket(
            ep.tick, diverged, s.t_s, s.x_m, s.z_m, s.pitch_rad, s.vx_m_per_s, s.q, s.v, s.contact_active,
            d.com_m, d.contact_points_m, d.energy_j,
        )  # fmt: skip
        self._sendto(protocol.encode(protocol.TRUTH, ep.tick, truth), ep.peer)

    def _delay_s(self) -> float:
        imp = self.impairment
        return imp.latency_s + (self._rng.uniform(0.0, imp.jitter_s) if imp.jitter_s > 0 else 0.0)

    def _receive(self, timeout_s: float) -> list[tuple[bytes, Address]]:
        out = []
        ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        while ready:
            try:
                data, peer = self._sock.recvfrom(MAX_DATAGRAM_BYTES)
            except (BlockingIOError, ConnectionRefusedError):
                break
            out.append((data, peer))
        return out

    def _sendto(self, datagram: bytes, peer: Address) -> None:
        try:
            self._sock.sendto(datagram, peer)
        except OSError as exc:  # the stack went away: UDP loses it, as a wire would
            print(f"robot-sim: cannot send to {peer}: {exc}", file=sys.stderr)
