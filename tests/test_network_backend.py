"""NetworkBackend against a scripted board on loopback: the reset handshake, fresh samples, and the counts of lost,
late and corrupt sensor packets."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from kangaroo_pin.config_io import to_json
from kangaroo_pin.errors import LinkError, ParameterError
from kangaroo_pin.experiment import ExperimentConfig, build_experiment
from kangaroo_pin.experiment.robot_sim import RobotSimServer
from kangaroo_pin.robot import protocol
from kangaroo_pin.robot.backend import Backend
from kangaroo_pin.robot.network_backend import NetworkBackend, parse_udp_url
from kangaroo_pin.robot.protocol import CommandPacket, ResetPacket, SensorPacket
from kangaroo_pin.robot.samples import MotorCommand, SensorSample


def _sensor(seq: int, command_seq: int = 0) -> bytes:
    return protocol.encode_sensor(seq, SensorPacket(SensorSample(seq * 0.002, None, None, None, None), command_seq))


class _Board:
    """A UDP socket playing the board: answers a reset with ``before`` datagrams then its sensor packet 0."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.port = self.sock.getsockname()[1]
        self.peer: tuple[str, int] | None = None
        self.reset: protocol.Packet | None = None

    def answer_reset(self, before: list[bytes]) -> threading.Thread:
        def run() -> None:
            data, self.peer = self.sock.recvfrom(65536)
            self.reset = protocol.decode(data)
            for d in [*before, _sensor(0, self.reset.seq)]:
                self.sock.sendto(d, self.peer)

        thread = threading.Thread(target=run, daemon=True)
        thread.start()
        return thread

    def send(self, *datagrams: bytes) -> None:
        assert self.peer is not None
        for d in datagrams:
            self.sock.sendto(d, self.peer)

    def receive(self) -> protocol.Packet:
        return protocol.decode(self.sock.recvfrom(65536)[0])


@pytest.fixture
def linked():
    board = _Board()
    backend = NetworkBackend("127.0.0.1", board.port, config_json='{"strides": 3}', step_timeout_s=1.0)
    board.answer_reset([_sensor(7, 999)])  # a straggler of an earlier episode first: not the reset's answer
    sample = backend.reset(42)
    yield board, backend, sample
    backend.close()
    board.sock.close()


def test_parse_udp_url():
    assert parse_udp_url("udp://127.0.0.1:9750") == ("127.0.0.1", 9750)
    assert parse_udp_url("udp://robot.local:1") == ("robot.local", 1)
    for bad in ("udp://127.0.0.1", "tcp://h:1", "udp://:5", "udp://h:70000", "udp://h:0", "h:5", "udp://h:5/x"):
        with pytest.raises(ParameterError, match="udp://HOST:PORT|port 0"):
            parse_udp_url(bad)


def test_reset_handshake_carries_seed_and_config(linked):
    board, backend, sample = linked
    assert isinstance(backend, Backend)
    assert board.reset is not None and board.reset.kind == protocol.RESET
    assert board.reset.body == ResetPacket(42, '{"strides": 3}')
    assert sample.t_s == 0.0 and backend.last_sensor_seq == 0
    assert backend.stats.sensor_received == 1


def test_sequence_gaps_count_lost_and_stragglers_late(linked):
    board, backend, _ = linked
    board.send(_sensor(1))
    assert backend.wait(1.0).t_s == pytest.approx(0.002)
    board.send(_sensor(2), _sensor(4))  # 3 lost on the way
    seen = [backend.wait(1.0)]
    if backend.last_sensor_seq != 4:  # 2 and 4 arrived in two polls
        seen.append(backend.wait(1.0))
    assert backend.last_sensor_seq == 4
    board.send(_sensor(6), _sensor(5))  # 5 overtaken by 6
    s = backend.wait(1.0)
    assert s is not None and s.t_s == pytest.approx(0.012)
    assert backend.wait(0.05) is None  # 5 is not fresh: it came after 6
    st = backend.stats
    assert st.sensor_lost == 1  # 3 (5 was counted lost when 6 came, then late when it arrived)
    assert st.sensor_late >= 1
    assert st.sensor_received == 6


def test_superseded_packets_in_one_poll_are_late(linked):
    board, backend, _ = linked
    board.send(_sensor(1), _sensor(2), _sensor(3))
    time.sleep(0.05)  # all three are waiting when the stack polls
    s = backend.poll()
    assert s is not None and s.t_s == pytest.approx(0.006)
    assert (backend.stats.sensor_late, backend.stats.sensor_lost) == (2, 0)


def test_corrupt_packets_are_counted_and_skipped(linked):
    board, backend, _ = linked
    bad = bytearray(_sensor(1))
    bad[12] ^= 1
    board.send(bytes(bad), _sensor(1)[:-3], _sensor(2))
    assert backend.wait(1.0).t_s == pytest.approx(0.004)
    assert backend.stats.corrupt == 2
    assert set(backend.stats.corrupt_reasons) == {"checksum", "length"}


def test_commands_answer_the_last_sample_with_increasing_sequence(linked):
    board, backend, _ = linked
    board.send(_sensor(1))
    backend.wait(1.0)
    backend.send(MotorCommand(1.5, -1.5, 0.25))
    backend.send(MotorCommand(2.0, 2.0, 2.0), enable=False)
    a, b = board.receive(), board.receive()
    assert a.kind == b.kind == protocol.COMMAND and b.seq == a.seq + 1
    assert a.body == CommandPacket(MotorCommand(1.5, -1.5, 0.25), sensor_seq=1, enable=True)
    assert isinstance(b.body, CommandPacket) and not b.body.enable


def test_step_returns_the_next_sample_and_times_out_with_link_error(linked):
    board, backend, _ = linked
    threading.Timer(0.05, board.send, args=(_sensor(1),)).start()
    assert backend.step(MotorCommand()).t_s == pytest.approx(0.002)
    backend.step_timeout_s = 0.05
    with pytest.raises(LinkError, match="no sensor packet"):
        backend.step(MotorCommand())


def test_push_is_sent_as_a_simulation_only_packet(linked):
    board, backend, _ = linked
    backend.push(np.array([0.5, 0.0, 0.1]))
    pkt = board.receive()
    assert pkt.kind == protocol.PUSH
    np.testing.assert_array_equal(pkt.body, [0.5, 0.0, 0.1])


def test_reset_without_a_board_fails_with_link_error_and_close_is_idempotent():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound but silent
        backend = NetworkBackend("127.0.0.1", port, reply_timeout_s=0.3)
        with pytest.raises(LinkError, match="no answer from the board"):
            backend.reset(0)
    backend.close()
    backend.close()
    with pytest.raises(LinkError, match="closed"):
        backend.poll()


# ---------------------------------------------------------------- against the simulated board
def test_against_robot_sim_first_sample_is_the_simulations_and_the_board_keeps_its_rules():
    """The board in a thread: its reset answer is the in-process simulation's first sample bit for bit; commands
    are applied, a corrupt datagram is refused, the watchdog fires without commands, a bye ends the episode."""
    config = ExperimentConfig(strides=2, seed=4)
    server = RobotSimServer(0, command_timeout_s=0.05)
    thread = threading.Thread(target=server.serve, args=(1,), daemon=True)
    thread.start()
    backend = NetworkBackend("127.0.0.1", server.port, config_json=to_json(config), step_timeout_s=1.0)
    try:
        first = backend.reset(4)
        expected = build_experiment(config).backend.reset(4)
        assert first.t_s == expected.t_s and first.encoders == expected.encoders
        assert first.imu is not None and expected.imu is not None
        np.testing.assert_array_equal(first.imu.gyro_rad_per_s, expected.imu.gyro_rad_per_s)
        times = [backend.step(MotorCommand(1.0, 1.0, 0.0)).t_s for _ in range(50)]
        assert np.all(np.diff(times) > 0)  # each step returns a newer sample
        backend._sock.send(b"KP\x01garbage-of-the-wrong-size")
        time.sleep(0.2)  # no command for 0.2 s: the watchdog (0.05 s) puts 0 V on the motors
        backend.poll()
    finally:
        backend.close()
    thread.join(timeout=10)
    assert not thread.is_alive()
    (report,) = server.reports
    server.close()
    assert report.end == "bye"
    assert report.commands_applied >= 45 and report.corrupt == 1 and report.watchdog_ticks > 0
