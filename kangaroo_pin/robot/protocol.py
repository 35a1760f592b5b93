"""The wire protocol between the onboard stack and the robot's I/O board (version 2; docs/hardware.md byte by byte).

Every packet is one UDP datagram, little-endian, struct-packed::

    header (10 bytes)   magic b"KP" | version u8 | kind u8 | seq u32 | payload length u16
    payload             by kind (below)
    crc (4 bytes)       CRC-32 (zlib.crc32) of header and payload, u32

Kinds: ``SENSOR`` (board -> stack, each control period), ``COMMAND`` (stack -> board), ``RESET`` (stack -> board:
start an episode; the board answers with a sensor packet of sequence 0), ``BYE`` (stack -> board: the episode is
over), and two that exist only between the stack and the simulated board (``kangaroo robot-sim``): ``TRUTH`` (the
simulation's true state at a sensor packet's tick, for judging runs) and ``PUSH`` (an impulse on the body). A real
board neither sends nor accepts them.

Each side numbers the packets it sends with its own sequence (u32, wrapping is not handled: 2^32 ticks at 500 Hz are
99 days). A command names the sensor packet it answers; a sensor packet names the last command the board applied,
so either side can tell what the other has seen. :func:`decode` refuses a packet with a bad checksum, another
version, an unknown kind, or a length that does not match (truncated or padded) with :class:`ProtocolError`.

Version 2 (this side sends it) carries the homing switches in the sensor packet (``present`` bit 4, the ``switches``
byte) and a flags byte in the reset (bit 0: the episode is on the homing stand). Version 1 packets are still read:
a version-1 sensor packet has no switches (``SensorSample.switches`` is None), a version-1 reset no flags.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import ProtocolError
from kangaroo_pin.robot.samples import EncoderSample, ImuSample, IrSample, MotorCommand, SensorSample, SwitchSample

__all__ = [
    "PROTOCOL_VERSION",
    "READABLE_VERSIONS",
    "MAGIC",
    "SENSOR",
    "COMMAND",
    "RESET",
    "BYE",
    "TRUTH",
    "PUSH",
    "HEADER_SIZE",
    "CRC_SIZE",
    "SENSOR_PAYLOAD_SIZE",
    "COMMAND_PAYLOAD_SIZE",
    "Packet",
    "SensorPacket",
    "CommandPacket",
    "ResetPacket",
    "TruthPacket",
    "encode",
    "decode",
    "encode_sensor",
    "encode_command",
]

PROTOCOL_VERSION = 2
READABLE_VERSIONS = (1, 2)
"""The versions :func:`decode` reads (it sends :data:`PROTOCOL_VERSION` only)."""
MAGIC = b"KP"

SENSOR, COMMAND, RESET, BYE, TRUTH, PUSH = 1, 2, 3, 4, 5, 6
KIND_NAMES: dict[int, str] = {
    SENSOR: "sensor",
    COMMAND: "command",
    RESET: "reset",
    BYE: "bye",
    TRUTH: "truth (simulation only)",
    PUSH: "push (simulation only)",
}

_HEADER = struct.Struct("<2sBBIH")
_CRC = struct.Struct("<I")
HEADER_SIZE = _HEADER.size  # 10
CRC_SIZE = _CRC.size  # 4

# t_s, command_seq, present flags, switches | imu t, gyro xyz, accel xyz | ir_front t, code | ir_rear t, code |
# encoders t, hip_left, hip_right, tail
_SENSOR = struct.Struct("<dIBB7ddHdHd3d")
SENSOR_PAYLOAD_SIZE = _SENSOR.size  # 122
_IMU, _IR_FRONT, _IR_REAR, _ENCODERS, _SWITCHES = 1, 2, 4, 8, 16
_HALL_LEFT, _HALL_RIGHT, _TAIL_PHOTO = 1, 2, 4

# sensor_seq, enable flags, hip_left_v, hip_right_v, tail_v
_COMMAND = struct.Struct("<IB3d")
COMMAND_PAYLOAD_SIZE = _COMMAND.size  # 29
_ENABLE = 1

_RESET_V1 = struct.Struct("<I")  # seed, then the experiment config as UTF-8 JSON (simulation only; may be empty)
_RESET = struct.Struct("<IB")  # version 2: seed, flags, then the config
RESET_STAND = 1
_PUSH = struct.Struct("<3d")
_TRUTH_HEAD = struct.Struct("<IBd4dHHH")  # sensor_seq, flags, t_s, x, z, pitch, vx, n_q, n_v, n_contacts
TRUTH_DIVERGED = 1


@dataclass(frozen=True)
class SensorPacket:
    """A sensor packet: the board's sample of one tick, the last command it applied and its switch states.

    Attributes:
        sample: the readings (a sensor absent on this tick is ``None``).
        command_seq: sequence number of the last command the board applied (0: none yet).
        switches: the ``switches`` byte as received (bit 0 hall sensor of the left leg, bit 1 of the right leg,
            bit 2 the tail's photo interrupter; 1: triggered); when encoding, ``sample.switches`` (if not None)
            sets it.
        version: the protocol version the packet came in.
    """

    sample: SensorSample
    command_seq: int = 0
    switches: int = 0
    version: int = PROTOCOL_VERSION


@dataclass(frozen=True)
class CommandPacket:
    """A command packet: the motor voltages [V] to hold from now on, and the sensor packet they answer.

    Attributes:
        command: terminal voltages [V].
        sensor_seq: sequence number of the sensor packet the command was computed from.
        enable: the drives are enabled; a board given ``enable=False`` puts 0 V on every motor.
    """

    command: MotorCommand
    sensor_seq: int
    enable: bool = True


@dataclass(frozen=True)
class ResetPacket:
    """Start an episode from ``seed``; ``config_json`` is the experiment (read by the simulated board only);
    ``stand``: the episode is on the homing stand (the simulated board holds the body; a real board ignores it)."""

    seed: int
    config_json: str = ""
    stand: bool = False


@dataclass(frozen=True)
class TruthPacket:
    """The simulation's true state at the tick of sensor packet ``sensor_seq`` (simulation only; world frame, SI).

    Attributes:
        sensor_seq: the sensor packet of the same tick.
        diverged: the plant diverged at this tick (the state is the last good one; no further packets follow).
        t_s, x_m, z_m, pitch_rad, vx_m_per_s: time [s], base position [m], pitch [rad], forward velocity [m/s].
        q, v: configuration and velocity (Pinocchio order).
        contact_active: per contact candidate, whether it pushed on the ground.
        com_m: whole-robot centre of mass (3,) [m].
        contact_points_m: (n_contacts, 3) contact candidates' points [m].
        energy_j: mechanical energy [J].
    """

    sensor_seq: int
    diverged: bool
    t_s: float
    x_m: float
    z_m: float
    pitch_rad: float
    vx_m_per_s: float
    q: np.ndarray
    v: np.ndarray
    contact_active: np.ndarray
    com_m: np.ndarray
    contact_points_m: np.ndarray
    energy_j: float


Body = SensorPacket | CommandPacket | ResetPacket | TruthPacket | np.ndarray | None


@dataclass(frozen=True)
class Packet:
    """A decoded packet: its kind, its sender's sequence number and its body (``PUSH``: the impulse (3,) [N s],
    world axes; ``BYE``: None)."""

    kind: int
    seq: int
    body: Body


# ---------------------------------------------------------------- framing
def _frame(kind: int, seq: int, payload: bytes, version: int = PROTOCOL_VERSION) -> bytes:
    head = _HEADER.pack(MAGIC, version, kind, seq & 0xFFFFFFFF, len(payload))
    return head + payload + _CRC.pack(zlib.crc32(head + payload))


def _unframe(data: bytes) -> tuple[int, int, int, bytes]:
    """(version, kind, seq, payload) of a datagram whose framing is sound; ProtocolError saying what is wrong
    otherwise."""
    if len(data) < HEADER_SIZE + CRC_SIZE:
        raise ProtocolError(
            f"truncated packet: {len(data)} bytes, a packet has at least {HEADER_SIZE + CRC_SIZE}", "truncated"
        )
    magic, version, kind, seq, length = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ProtocolError(f"not a kangaroo packet: magic {magic!r}, expected {MAGIC!r}", "magic")
    if len(data) != HEADER_SIZE + length + CRC_SIZE:
        raise ProtocolError(
            f"packet length {len(data)} bytes does not match its header's payload length {length} "
            f"(+{HEADER_SIZE + CRC_SIZE}): truncated or padded",
            "length",
        )
    (crc,) = _CRC.unpack_from(data, HEADER_SIZE + length)
    if crc != zlib.crc32(data[: HEADER_SIZE + length]):
        raise ProtocolError(f"bad checksum on a packet of kind {kind}, seq {seq}: corrupted in transit", "checksum")
    if version not in READABLE_VERSIONS:
        raise ProtocolError(
            f"protocol version {version}; this side sends version {PROTOCOL_VERSION} and reads {READABLE_VERSIONS}",
            "version",
        )
    if kind not in KIND_NAMES:
        raise ProtocolError(f"unknown packet kind {kind}; known kinds: {KIND_NAMES}", "kind")
    return version, kind, seq, data[HEADER_SIZE : HEADER_SIZE + length]


def _expect_size(kind: int, payload: bytes, size: int, version: int = PROTOCOL_VERSION) -> None:
    if len(payload) != size:
        raise ProtocolError(f"{KIND_NAMES[kind]} payload of {len(payload)} bytes; version {version} has {size}")


# ---------------------------------------------------------------- sensor
def encode_sensor(seq: int, packet: SensorPacket) -> bytes:
    """A sensor packet's datagram (version 2)."""
    s = packet.sample
    flags = 0
    switches = packet.switches
    if s.switches is not None:
        flags |= _SWITCHES
        w = s.switches
        switches = (_HALL_LEFT if w.hall_left else 0) | (_HALL_RIGHT if w.hall_right else 0)
        switches |= _TAIL_PHOTO if w.tail_photo else 0
    imu = [0.0] * 7
    if s.imu is not None:
        flags |= _IMU
        imu = [s.imu.t_s, *map(float, s.imu.gyro_rad_per_s), *map(float, s.imu.accel_m_per_s2)]
    ir = []
    for bit, r in ((_IR_FRONT, s.ir_front), (_IR_REAR, s.ir_rear)):
        if r is not None:
            flags |= bit
        ir += [r.t_s, int(r.adc_code)] if r is not None else [0.0, 0]
    enc = [0.0] * 4
    if s.encoders is not None:
        flags |= _ENCODERS
        e = s.encoders
        enc = [e.t_s, e.hip_left_rad, e.hip_right_rad, e.tail_rad]
    payload = _SENSOR.pack(s.t_s, packet.command_seq, flags, switches, *imu, *ir, *enc)
    return _frame(SENSOR, seq, payload)


def _decode_sensor(payload: bytes, version: int) -> SensorPacket:
    _expect_size(SENSOR, payload, SENSOR_PAYLOAD_SIZE, version)
    f = _SENSOR.unpack(payload)
    t_s, command_seq, flags, switches = f[0], f[1], f[2], f[3]
    imu = ImuSample(f[4], np.array(f[5:8]), np.array(f[8:11])) if flags & _IMU else None
    ir_front = IrSample(f[11], f[12], "ir_front") if flags & _IR_FRONT else None
    ir_rear = IrSample(f[13], f[14], "ir_rear") if flags & _IR_REAR else None
    enc = EncoderSample(f[15], f[16], f[17], f[18]) if flags & _ENCODERS else None
    sw = None
    if version >= 2 and flags & _SWITCHES:  # version 1 reserved the byte: no switches
        sw = SwitchSample(t_s, bool(switches & _HALL_LEFT), bool(switches & _HALL_RIGHT), bool(switches & _TAIL_PHOTO))
    return SensorPacket(SensorSample(t_s, imu, ir_front, ir_rear, enc, sw), command_seq, switches, version)


# ---------------------------------------------------------------- command, reset, push
def encode_command(seq: int, packet: CommandPacket) -> bytes:
    """A command packet's datagram."""
    c = packet.command
    payload = _COMMAND.pack(packet.sensor_seq, _ENABLE if packet.enable else 0, c.hip_left_v, c.hip_right_v, c.tail_v)
    return _frame(COMMAND, seq, payload)


def _decode_command(payload: bytes, version: int) -> CommandPacket:
    _expect_size(COMMAND, payload, COMMAND_PAYLOAD_SIZE, version)
    sensor_seq, flags, hl, hr, tail = _COMMAND.unpack(payload)
    return CommandPacket(MotorCommand(hl, hr, tail), sensor_seq, bool(flags & _ENABLE))


def _decode_reset(payload: bytes, version: int) -> ResetPacket:
    head = _RESET if version >= 2 else _RESET_V1
    if len(payload) < head.size:
        fields = "seed, flags" if version >= 2 else "seed"
        raise ProtocolError(
            f"reset payload of {len(payload)} bytes; version {version} has at least {head.size} ({fields})"
        )
    seed, flags = (*_RESET.unpack_from(payload),) if version >= 2 else (_RESET_V1.unpack_from(payload)[0], 0)
    try:
        text = payload[head.size :].decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ProtocolError(f"reset packet's config is not UTF-8: {exc}") from None
    return ResetPacket(seed, text, bool(flags & RESET_STAND))


def _decode_push(payload: bytes, version: int) -> np.ndarray:
    _expect_size(PUSH, payload, _PUSH.size, version)
    return np.array(_PUSH.unpack(payload))


# ---------------------------------------------------------------- truth (simulation only)
def _encode_truth(t: TruthPacket) -> bytes:
    q, v = np.asarray(t.q, dtype="<f8"), np.asarray(t.v, dtype="<f8")
    contacts = np.asarray(t.contact_active, dtype=np.uint8)
    head = _TRUTH_HEAD.pack(
        t.sensor_seq,
        TRUTH_DIVERGED if t.diverged else 0,
        t.t_s,
        t.x_m,
        t.z_m,
        t.pitch_rad,
        t.vx_m_per_s,
        q.size,
        v.size,
        contacts.size,
    )
    points = np.asarray(t.contact_points_m, dtype="<f8").reshape(contacts.size, 3)
    tail = np.concatenate([np.asarray(t.com_m, dtype="<f8"), points.ravel(), [t.energy_j]]).astype("<f8")
    return head + q.tobytes() + v.tobytes() + contacts.tobytes() + tail.tobytes()


def _decode_truth(payload: bytes, version: int) -> TruthPacket:
    if len(payload) < _TRUTH_HEAD.size:
        raise ProtocolError(f"truth payload of {len(payload)} bytes; its fixed part has {_TRUTH_HEAD.size}")
    seq, flags, t_s, x, z, pitch, vx, nq, nv, nc = _TRUTH_HEAD.unpack_from(payload)
    size = _TRUTH_HEAD.size + 8 * (nq + nv) + nc + 8 * (3 + 3 * nc + 1)
    _expect_size(TRUTH, payload, size, version)
    o = _TRUTH_HEAD.size
    q = np.frombuffer(payload, "<f8", nq, o).copy()
    o += 8 * nq
    v = np.frombuffer(payload, "<f8", nv, o).copy()
    o += 8 * nv
    contacts = np.frombuffer(payload, np.uint8, nc, o).astype(bool)
    o += nc
    rest = np.frombuffer(payload, "<f8", 3 + 3 * nc + 1, o).copy()
    return TruthPacket(
        seq,
        bool(flags & TRUTH_DIVERGED),
        t_s,
        x,
        z,
        pitch,
        vx,
        q,
        v,
        contacts,
        rest[:3],
        rest[3:-1].reshape(nc, 3),
        float(rest[-1]),
    )


# ---------------------------------------------------------------- entry points
def encode(kind: int, seq: int, body: Body = None) -> bytes:
    """The datagram of a packet of ``kind`` with sequence number ``seq`` and ``body`` (see :class:`Packet`)."""
    if kind == SENSOR and isinstance(body, SensorPacket):
        return encode_sensor(seq, body)
    if kind == COMMAND and isinstance(body, CommandPacket):
        return encode_command(seq, body)
    if kind == RESET and isinstance(body, ResetPacket):
        head = _RESET.pack(body.seed, RESET_STAND if body.stand else 0)
        return _frame(RESET, seq, head + body.config_json.encode("utf-8"))
    if kind == BYE and body is None:
        return _frame(BYE, seq, b"")
    if kind == TRUTH and isinstance(body, TruthPacket):
        return _frame(TRUTH, seq, _encode_truth(body))
    if kind == PUSH and isinstance(body, np.ndarray) and body.shape == (3,):
        return _frame(PUSH, seq, _PUSH.pack(*map(float, body)))
    raise ProtocolError(f"cannot encode a packet of kind {kind} with body {type(body).__name__}; kinds: {KIND_NAMES}")


def decode(data: bytes) -> Packet:
    """The packet in datagram ``data`` (version 1 or 2); ProtocolError if its checksum, version, kind or length is
    wrong."""
    version, kind, seq, payload = _unframe(data)
    if kind == SENSOR:
        return Packet(kind, seq, _decode_sensor(payload, version))
    if kind == COMMAND:
        return Packet(kind, seq, _decode_command(payload, version))
    if kind == RESET:
        return Packet(kind, seq, _decode_reset(payload, version))
    if kind == TRUTH:
        return Packet(kind, seq, _decode_truth(payload, version))
    if kind == PUSH:
        return Packet(kind, seq, _decode_push(payload, version))
    _expect_size(kind, payload, 0, version)
    return Packet(kind, seq, None)
