"""The robot's I/O board over UDP: a :class:`~kangaroo_pin.robot.backend.Backend` that speaks the wire protocol.

>>> backend = NetworkBackend("127.0.0.1", 9750)   # a board (or `kangaroo robot-sim --port 9750`) listening there
>>> sample = backend.reset(seed=1)                 # RESET, answered by the board's sensor packet of sequence 0
>>> sample = backend.step(MotorCommand(2.0, 2.0, 0.0))

The board runs its own clock: it applies the newest command it has at each of its ticks (zero-order hold) and sends
a sensor packet per tick. :meth:`NetworkBackend.step` sends the command and blocks until the next fresh sensor
packet (at most ``step_timeout_s``: LinkError); a real-time runner instead calls :meth:`NetworkBackend.send` and
:meth:`NetworkBackend.poll` on its own clock (:mod:`kangaroo_pin.experiment.realtime`).

Fresh: a sensor packet newer (by sequence) than every one taken before. :class:`LinkStats` counts per episode the
sensor packets lost (sequence numbers skipped), late (arrived after a newer one had been received: superseded within
one poll, or out of order) and corrupt (refused by :func:`~kangaroo_pin.robot.protocol.decode`).
"""

from __future__ import annotations

import math
import select
import socket
import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from kangaroo_pin.errors import LinkError, ParameterError, ProtocolError
from kangaroo_pin.robot import protocol
from kangaroo_pin.robot.homing_switches import EncoderOffsets
from kangaroo_pin.robot.protocol import CommandPacket, Packet, ResetPacket, SensorPacket
from kangaroo_pin.robot.samples import MotorCommand, SensorSample

__all__ = ["NetworkBackend", "LinkStats", "parse_udp_url", "MAX_DATAGRAM_BYTES"]

MAX_DATAGRAM_BYTES = 65507
"""The largest UDP payload over IPv4 [bytes]."""


def parse_udp_url(url: str) -> tuple[str, int]:
    """(host, port) of ``udp://HOST:PORT``; ParameterError saying what is valid otherwise."""
    parts = urlsplit(url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "udp" or not parts.hostname or port is None or parts.path not in ("", "/"):
        raise ParameterError(
            f"backend {url!r}: expected udp://HOST:PORT with a port 1..65535, e.g. udp://127.0.0.1:9750"
        )
    if port == 0:
        raise ParameterError(f"backend {url!r}: port 0 is not a board's port; give the port it listens on")
    return parts.hostname, port


@dataclass
class LinkStats:
    """Counts of one episode's link, as the stack saw it (packets)."""

    sensor_received: int = 0
    sensor_lost: int = 0
    sensor_late: int = 0
    corrupt: int = 0
    commands_sent: int = 0
    corrupt_reasons: dict[str, int] = field(default_factory=dict)  # per ProtocolError.reason

    def as_dict(self) -> dict[str, object]:
        return {
            "sensor_received": self.sensor_received,
            "sensor_lost": self.sensor_lost,
            "sensor_late": self.sensor_late,
            "corrupt": self.corrupt,
            "commands_sent": self.commands_sent,
            "corrupt_reasons": dict(self.corrupt_reasons),
        }


BYE_COPIES: int = 3
"""How many times :meth:`NetworkBackend.close` sends its bye (with 1 % loss each way, one copy is lost once in a
hundred episodes, three once in a million)."""


class NetworkBackend:
    """A robot I/O board at ``host:port`` over UDP, as a Backend.

    Args:
        host, port: where the board listens.
        control_period_s: the board's tick [s] (0.002: 500 Hz).
        reply_timeout_s: how long :meth:`reset` waits for the board's first packet [s] (the reset is re-sent every
            0.1 s meanwhile).
        step_timeout_s: how long :meth:`step` waits for a fresh sensor packet [s].
        config_json: the experiment, sent with each reset (the simulated board builds its plant from it; a real
            board ignores it).
        stand: the resets ask for an episode on the homing stand (the simulated board holds the body).
        encoder_offsets: added to every encoder reading returned (what homing found: joint angle = encoder +
            offset); None: the readings as the board sends them.
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        control_period_s: float = 0.002,
        reply_timeout_s: float = 2.0,
        step_timeout_s: float = 0.1,
        config_json: str = "",
        stand: bool = False,
        encoder_offsets: EncoderOffsets | None = None,
    ) -> None:
        if not 0.0 < control_period_s <= 1.0:
            raise ParameterError(f"control_period_s = {control_period_s!r} s must be in (0, 1] s")
        self._period = control_period_s
        self.reply_timeout_s = reply_timeout_s
        self.step_timeout_s = step_timeout_s
        self.config_json = config_json
        self.stand = stand
        self.encoder_offsets = encoder_offsets
        self.homing_report: dict[str, Any] | None = None  # what homing found, for the run's summary (set by the runner)
        #: the gyro's readings (n, 3) [rad/s] on the stand before this run (kangaroo_pin.robot.stand_gyro), for
        #: :meth:`gyro_at_rest`; None: none were taken
        self.gyro_rest_readings: np.ndarray | None = None
        try:
            self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self._sock.connect((host, port))  # a connected UDP socket only receives from the board's address
        except OSError as exc:
            raise LinkError(f"cannot open a UDP link to {host}:{port}: {exc}") from None
        self._sock.setblocking(False)
        self.address = (host, port)
        self.stats = LinkStats()
        self._tx_seq = 0
        self._newest_seq = -1  # the newest sensor packet taken or pending this episode (-1: none yet)
        self._pending: SensorPacket | None = None
        self.last_sensor_seq = -1  # the sensor packet the last returned sample came in
        self.last_arrival_s = math.nan  # time.perf_counter() when it arrived [s]
        self._closed = False

    # ------------------------------------------------------------------ Backend
    @property
    def control_period_s(self) -> float:
        return self._period

    def reset(self, seed: int) -> SensorSample:
        """Ask the board for a new episode from ``seed``; return its first sample (LinkError if none comes)."""
        self._require_open()
        self.stats = LinkStats()
        self._newest_seq, self._pending = -1, None
        reset_seq = self._next_seq()
        datagram = protocol.encode(protocol.RESET, reset_seq, ResetPacket(seed, self.config_json, self.stand))
        give_up = time.perf_counter() + self.reply_timeout_s
        while time.perf_counter() < give_up:
            self._send_datagram(datagram)
            resend = min(give_up, time.perf_counter() + 0.1)
            while (now := time.perf_counter()) < resend:
                for pkt, arrival in self._receive(resend - now):
                    body = pkt.body
                    if pkt.kind == protocol.SENSOR and isinstance(body, SensorPacket):
                        if pkt.seq == 0 and body.command_seq == reset_seq:
                            self._newest_seq = self.last_sensor_seq = 0
                            self.last_arrival_s = arrival
                            self.stats.sensor_received = 1
                            return self._homed(body.sample)
                    else:
                        self.on_packet(pkt)
        raise LinkError(
            f"no answer from the board at {self.address[0]}:{self.address[1]} to a reset within "
            f"{self.reply_timeout_s:g} s (is `kangaroo robot-sim --port {self.address[1]}` or the robot running?)"
        )

    def step(self, command: MotorCommand) -> SensorSample:
        """Send ``command``; return the next fresh sensor sample (LinkError after ``step_timeout_s`` without one)."""
        self.send(command)
        sample = self.wait(self.step_timeout_s)
        if sample is None:
            raise LinkError(f"no sensor packet from the board within {self.step_timeout_s:g} s of a command")
        return sample

    def close(self) -> None:
        """Tell the board the episode is over and release the socket (idempotent). The bye goes out
        :data:`BYE_COPIES` times: the link may lose one, and the board ignores a bye between episodes."""
        if self._closed:
            return
        try:
            for _ in range(BYE_COPIES):
                self._send_datagram(protocol.encode(protocol.BYE, self._next_seq()))
        except LinkError:
            pass
        self._sock.close()
        self._closed = True

    # ------------------------------------------------------------------ real-time use
    def send(self, command: MotorCommand, *, enable: bool = True) -> None:
        """Send ``command`` (answering the last sample returned) to the board; it holds it from its next tick."""
        self._require_open()
        seq = self._next_seq()
        self._send_datagram(protocol.encode_command(seq, CommandPacket(command, max(self.last_sensor_seq, 0), enable)))
        self.stats.commands_sent += 1

    def poll(self) -> SensorSample | None:
        """The newest fresh sensor sample received by now, or None (never blocks)."""
        return self.wait(0.0)

    def wait(self, timeout_s: float) -> SensorSample | None:
        """The newest fresh sensor sample, waiting up to ``timeout_s`` [s] for one; None if none came."""
        self._require_open()
        give_up = time.perf_counter() + timeout_s
        while True:
            for pkt, arrival in self._receive(0.0 if self._pending is not None else give_up - time.perf_counter()):
                self._take(pkt, arrival)
            if self._pending is not None or time.perf_counter() >= give_up:
                break
        packet, self._pending = self._pending, None
        if packet is None:
            return None
        self.last_sensor_seq = self._newest_seq
        return self._homed(packet.sample)

    def gyro_at_rest(self, duration_s: float) -> np.ndarray:
        """The gyro's readings (n, 3) [rad/s] taken on the stand before this run (``gyro_rest_readings``, from
        :func:`kangaroo_pin.robot.stand_gyro.gyro_at_rest_on_stand` over ``duration_s``); LinkError if none were
        taken (a board cannot hold the robot still in the middle of an episode)."""
        if self.gyro_rest_readings is None:
            raise LinkError(
                f"no gyro readings at rest for a {duration_s:g} s calibration: take them on the stand before the run "
                "(kangaroo_pin.robot.stand_gyro.gyro_at_rest_on_stand; the real-time runner does when the controller "
                "asks for a calibration)"
            )
        return self.gyro_rest_readings

    def push(self, impulse_world_ns: np.ndarray) -> None:
        """Ask the simulated board for an impulsive push [N s, world axes] (a real board ignores it)."""
        self._require_open()
        body = np.asarray(impulse_world_ns, dtype=float)
        self._send_datagram(protocol.encode(protocol.PUSH, self._next_seq(), body))

    def on_packet(self, packet: Packet) -> None:
        """Called with each packet of this episode that is not a sensor packet (the base class ignores them)."""

    # ------------------------------------------------------------------ internals
    def _homed(self, sample: SensorSample) -> SensorSample:
        return sample if self.encoder_offsets is None else self.encoder_offsets.sample(sample)

    def _take(self, pkt: Packet, arrival_s: float) -> None:
        body = pkt.body
        if pkt.kind != protocol.SENSOR or not isinstance(body, SensorPacket):
            self.on_packet(pkt)
            return
        if self._newest_seq < 0:  # a straggler of an earlier episode, before the reset's answer
            return
        self.stats.sensor_received += 1
        if pkt.seq <= self._newest_seq:  # out of order: counted lost when the newer one came
            self.stats.sensor_late += 1
            self.stats.sensor_lost = max(0, self.stats.sensor_lost - 1)
            return
        if self._pending is not None:  # superseded within one poll: it came after the next one was due
            self.stats.sensor_late += 1
        self.stats.sensor_lost += pkt.seq - self._newest_seq - 1
        self._newest_seq, self._pending = pkt.seq, body
        self.last_arrival_s = arrival_s

    def _receive(self, timeout_s: float) -> list[tuple[Packet, float]]:
        """Every decodable datagram waiting (after waiting up to ``timeout_s`` [s] for the first)."""
        out: list[tuple[Packet, float]] = []
        try:
            ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        except (OSError, ValueError) as exc:
            raise LinkError(f"the link to {self.address} failed: {exc}") from None
        while ready:
            try:
                data = self._sock.recv(MAX_DATAGRAM_BYTES)
            except BlockingIOError:
                break
            except ConnectionRefusedError:  # an ICMP port-unreachable: nothing listens at the board's address yet
                continue
            except OSError as exc:
                raise LinkError(f"the link to {self.address} failed: {exc}") from None
            try:
                out.append((protocol.decode(data), time.perf_counter()))
            except ProtocolError as exc:
                self.stats.corrupt += 1
                self.stats.corrupt_reasons[exc.reason] = self.stats.corrupt_reasons.get(exc.reason, 0) + 1
        return out

    def _send_datagram(self, datagram: bytes) -> None:
        try:
            self._sock.send(datagram)
        except ConnectionRefusedError:  # nothing listens (yet); UDP: the datagram is lost, as it would be on a wire
            pass
        except OSError as exc:
            raise LinkError(f"cannot send to the board at {self.address}: {exc}") from None

    def _next_seq(self) -> int:
        self._tx_seq += 1
        return self._tx_seq

    def _require_open(self) -> None:
        if self._closed:
            raise LinkError("the NetworkBackend is closed")
