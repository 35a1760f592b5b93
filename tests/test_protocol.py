"""The wire protocol: every packet survives a round trip bit for bit; a corrupted, foreign-version, truncated or
padded packet is refused with a ProtocolError that says what was wrong."""

from __future__ import annotations

import struct
import zlib
from dataclasses import replace

import numpy as np
import pytest

from kangaroo_pin.errors import ProtocolError
from kangaroo_pin.robot import protocol
from kangaroo_pin.robot.protocol import CommandPacket, ResetPacket, SensorPacket, TruthPacket
from kangaroo_pin.robot.samples import EncoderSample, ImuSample, IrSample, MotorCommand, SensorSample, SwitchSample


def _sample(t: float = 1.234, *, imu: bool = True, ir_front: bool = True, ir_rear: bool = True, enc: bool = True):
    return SensorSample(
        t,
        ImuSample(t - 0.001, np.array([0.1, -2.5, 3e-7]), np.array([0.2, -0.3, 9.81])) if imu else None,
        IrSample(t - 0.002, 4095, "ir_front") if ir_front else None,
        IrSample(t - 0.003, 17, "ir_rear") if ir_rear else None,
        EncoderSample(t, 0.5, -0.25, 1.0 / 3.0) if enc else None,
    )


def _same_sample(a: SensorSample, b: SensorSample) -> None:
    assert a.t_s == b.t_s
    for name in ("ir_front", "ir_rear", "encoders"):
        assert getattr(a, name) == getattr(b, name)
    assert (a.imu is None) == (b.imu is None)
    if a.imu is not None and b.imu is not None:
        assert a.imu.t_s == b.imu.t_s
        np.testing.assert_array_equal(a.imu.gyro_rad_per_s, b.imu.gyro_rad_per_s)
        np.testing.assert_array_equal(a.imu.accel_m_per_s2, b.imu.accel_m_per_s2)


@pytest.mark.parametrize(
    "present",
    [dict(), dict(imu=False), dict(ir_front=False, ir_rear=False), dict(enc=False), dict(imu=False, enc=False)],
)
def test_sensor_round_trip_is_exact_with_absent_sensors(present):
    sample = _sample(**present)
    data = protocol.encode_sensor(77, SensorPacket(sample, command_seq=76, switches=0b101))
    assert len(data) == protocol.HEADER_SIZE + protocol.SENSOR_PAYLOAD_SIZE + protocol.CRC_SIZE == 136
    pkt = protocol.decode(data)
    assert (pkt.kind, pkt.seq) == (protocol.SENSOR, 77)
    assert isinstance(pkt.body, SensorPacket)
    assert (pkt.body.command_seq, pkt.body.switches) == (76, 0b101)
    _same_sample(sample, pkt.body.sample)


def test_command_reset_push_bye_round_trip():
    cmd = CommandPacket(MotorCommand(11.5, -3.25, 0.125), sensor_seq=41, enable=False)
    pkt = protocol.decode(protocol.encode_command(9, cmd))
    assert (pkt.kind, pkt.seq, pkt.body) == (protocol.COMMAND, 9, cmd)
    assert len(protocol.encode_command(9, cmd)) == 10 + 29 + 4
    reset = ResetPacket(2**32 - 1, '{"seed": 3, "name": "kängurú"}')
    assert protocol.decode(protocol.encode(protocol.RESET, 1, reset)).body == reset
    push = protocol.decode(protocol.encode(protocol.PUSH, 2, np.array([0.5, 0.0, -0.25])))
    np.testing.assert_array_equal(push.body, [0.5, 0.0, -0.25])
    bye = protocol.decode(protocol.encode(protocol.BYE, 3))
    assert (bye.kind, bye.seq, bye.body) == (protocol.BYE, 3, None)


def test_truth_round_trip():
    rng = np.random.default_rng(0)
    truth = TruthPacket(
        5, False, 0.01, 0.1, 0.3, -0.05, 1.5, rng.normal(size=8), rng.normal(size=8),
        np.array([True, False, False, True, False]), rng.normal(size=3), rng.normal(size=(5, 3)), 12.5,
    )  # fmt: skip
    back = protocol.decode(protocol.encode(protocol.TRUTH, 5, truth)).body
    assert isinstance(back, TruthPacket)
    for name in TruthPacket.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(back, name), getattr(truth, name), err_msg=name)


def test_every_single_bit_flip_is_refused():
    data = protocol.encode_command(3, CommandPacket(MotorCommand(1.0, 2.0, 3.0), 2))
    for i in range(len(data) * 8):
        flipped = bytearray(data)
        flipped[i // 8] ^= 1 << (i % 8)
        with pytest.raises(ProtocolError):
            protocol.decode(bytes(flipped))


def test_bad_checksum_names_the_corruption():
    data = bytearray(protocol.encode_sensor(1, SensorPacket(_sample())))
    data[20] ^= 0xFF
    with pytest.raises(ProtocolError, match="bad checksum"):
        protocol.decode(bytes(data))


def _reframed(data: bytes, **fields: int) -> bytes:
    """``data`` with header fields changed and a valid checksum again (a well-formed packet of another kind)."""
    magic, version, kind, seq, length = struct.unpack_from("<2sBBIH", data)
    head = struct.pack(
        "<2sBBIH", magic, fields.get("version", version), fields.get("kind", kind), seq, fields.get("length", length)
    )
    body = data[10:-4]
    return head + body + struct.pack("<I", zlib.crc32(head + body))


def test_other_version_and_unknown_kind_are_refused():
    data = protocol.encode_sensor(1, SensorPacket(_sample()))
    with pytest.raises(ProtocolError, match=r"version 3; this side sends version 2 and reads \(1, 2\)"):
        protocol.decode(_reframed(data, version=3))
    with pytest.raises(ProtocolError, match="unknown packet kind 99"):
        protocol.decode(_reframed(data, kind=99))
    with pytest.raises(ProtocolError, match="not a kangaroo packet"):
        protocol.decode(b"XX" + data[2:])


@pytest.mark.parametrize("cut", [0, 5, 13, 60, 135])
def test_truncated_packets_are_refused(cut):
    data = protocol.encode_sensor(1, SensorPacket(_sample()))
    with pytest.raises(ProtocolError, match="truncated"):
        protocol.decode(data[:cut])


def test_padded_packet_and_a_payload_of_the_wrong_size_are_refused():
    data = protocol.encode_command(3, CommandPacket(MotorCommand(), 2))
    with pytest.raises(ProtocolError, match="truncated or padded"):
        protocol.decode(data + b"\0")
    # a well-framed command whose payload is a sensor's: the framing is sound, the payload is not a command's
    wrong = _reframed(protocol.encode_sensor(1, SensorPacket(_sample())), kind=protocol.COMMAND)
    with pytest.raises(ProtocolError, match="command payload of 122 bytes; version 2 has 29"):
        protocol.decode(wrong)


def test_sequence_numbers_are_carried_and_wrap_to_32_bits():
    for seq in (0, 1, 2**31, 2**32 - 1):
        assert protocol.decode(protocol.encode(protocol.BYE, seq)).seq == seq
    assert protocol.decode(protocol.encode(protocol.BYE, 2**32 + 5)).seq == 5


def test_layout_is_little_endian_as_documented():
    """The first bytes of a command, as docs/hardware.md lists them."""
    data = protocol.encode_command(0x01020304, CommandPacket(MotorCommand(1.0, 0.0, 0.0), 0x0A0B0C0D, True))
    assert data[:10] == b"KP\x02\x02\x04\x03\x02\x01\x1d\x00"
    assert data[10:15] == b"\x0d\x0c\x0b\x0a\x01"
    assert struct.unpack_from("<d", data, 15)[0] == 1.0
    assert struct.unpack_from("<I", data, len(data) - 4)[0] == zlib.crc32(data[:-4])


@pytest.mark.parametrize(
    "states", [(False, False, False), (True, False, True), (False, True, False), (True, True, True)]
)
def test_switches_round_trip_in_version_2(states):
    sample = replace(_sample(), switches=SwitchSample(1.234, *states))
    pkt = protocol.decode(protocol.encode_sensor(5, SensorPacket(sample, 4)))
    assert isinstance(pkt.body, SensorPacket)
    assert pkt.body.version == 2
    assert pkt.body.sample.switches == SwitchSample(1.234, *states)
    assert pkt.body.switches == sum(bit for bit, on in zip((1, 2, 4), states) if on)


def test_version_1_packets_are_still_read_without_switches():
    sample = replace(_sample(), switches=SwitchSample(1.234, True, True, True))
    v1 = _reframed(protocol.encode_sensor(5, SensorPacket(sample, 4)), version=1)
    pkt = protocol.decode(v1)
    assert isinstance(pkt.body, SensorPacket)
    assert pkt.body.version == 1
    assert pkt.body.sample.switches is None  # version 1 reserved the byte: the switches are not read from it
    _same_sample(sample, pkt.body.sample)
    # a version-1 reset: seed and config, no flags byte
    head = struct.pack("<2sBBIH", b"KP", 1, protocol.RESET, 7, 4 + 2)
    body = struct.pack("<I", 99) + b"{}"
    reset = protocol.decode(head + body + struct.pack("<I", zlib.crc32(head + body))).body
    assert reset == ResetPacket(99, "{}", stand=False)


def test_reset_carries_the_stand_flag():
    for stand in (False, True):
        reset = ResetPacket(3, '{"strides": 1}', stand=stand)
        assert protocol.decode(protocol.encode(protocol.RESET, 1, reset)).body == reset
