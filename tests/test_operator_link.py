"""The operator link on loopback with a real WebSocket client speaking the Foxglove protocol: commands need the
session's token, a set-point the robot cannot honour is refused with the reason, accepted ones reach the controller
at the runner's tick, telemetry flows, and a lost heartbeat requests the safe stop."""

from __future__ import annotations

import asyncio
import json
import math
import struct
import threading
import time

import pytest
import websockets

from kangaroo_pin.control.controller import Controller
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.operator_link import TELEMETRY_TOPIC, OperatorLink, OperatorSettings
from kangaroo_pin.experiment.realtime import RealtimeSettings, run_realtime_experiment
from kangaroo_pin.experiment.robot_sim import RobotSimServer


class Client:
    """A minimal Foxglove WebSocket client: service calls (binary opcode 2, answers 3 or serviceCallFailure)."""

    def __init__(self, ws) -> None:
        self.ws, self.services, self.channels, self.call_id = ws, {}, {}, 0

    async def hello(self) -> None:
        while not self.services or not self.channels:
            msg = json.loads(await asyncio.wait_for(self.ws.recv(), 5))
            if msg["op"] == "advertiseServices":
                self.services.update({s["name"]: s["id"] for s in msg["services"]})
            elif msg["op"] == "advertise":
                self.channels.update({c["topic"]: c["id"] for c in msg["channels"]})

    async def call(self, name: str, body: dict) -> tuple[bool, dict | str]:
        self.call_id += 1
        enc = b"json"
        payload = json.dumps(body).encode()
        head = struct.pack("<BIII", 2, self.services[name], self.call_id, len(enc))
        await self.ws.send(head + enc + payload)
        while True:
            msg = await asyncio.wait_for(self.ws.recv(), 5)
            if isinstance(msg, bytes) and msg[0] == 3:
                _, _, call_id, n = struct.unpack_from("<BIII", msg)
                if call_id == self.call_id:
                    return True, json.loads(msg[13 + n :])
            elif isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "serviceCallFailure" and m["callId"] == self.call_id:
                    return False, m["message"]


def _session(link: OperatorLink, script) -> object:
    async def main():
        async with websockets.connect(f"ws://127.0.0.1:{link.port}", subprotocols=["foxglove.sdk.v1"]) as ws:
            client = Client(ws)
            await client.hello()
            return await script(client, ws)

    return asyncio.run(main())


@pytest.fixture(scope="module")
def controller() -> Controller:
    return Controller()


def test_binds_to_loopback_with_a_random_token_by_default():
    s = OperatorSettings()
    assert s.host == "127.0.0.1"
    a, b = OperatorLink(OperatorSettings(port=0)), OperatorLink(OperatorSettings(port=0))
    try:
        assert a.token != b.token and len(a.token) >= 16
    finally:
        a.close()
        b.close()


def test_commands_need_the_token_and_are_validated_with_the_reason(controller):
    link = OperatorLink(OperatorSettings(port=0))
    link.bind(controller)
    tok = link.token

    async def script(c: Client, ws):
        return [
            await c.call("/kangaroo/set_speed", {"token": "wrong", "speed_m_per_s": 1.6}),
            await c.call("/kangaroo/set_speed", {"token": tok, "speed_m_per_s": 9.0}),
            await c.call("/kangaroo/set_trim", {"token": tok, "trim_deg": 7.0}),
            await c.call("/kangaroo/set_speed", {"token": tok, "speed_m_per_s": "fast"}),
            await c.call("/kangaroo/set_speed", {"token": tok, "speed_m_per_s": 1.7}),
            await c.call("/kangaroo/set_trim", {"token": tok, "trim_deg": -2.0}),
            await c.call("/kangaroo/start", {"token": tok}),
        ]

    try:
        wrong, fast, trim, text, speed, trim_ok, start = _session(link, script)
        assert wrong[0] is False and wrong[1].endswith(
            'refused: wrong or missing token (give the session\'s token as "token")'
        )
        assert fast[0] is False and "outside the database's coverage: speed 1.0..2.5 m/s" in fast[1]
        assert trim[0] is False and "beyond its limit of +-5.0 deg" in trim[1]
        assert text[0] is False and "must be a finite number" in text[1]
        assert speed == (True, {"accepted": True, "speed_m_per_s": 1.7})
        assert trim_ok[0] is True and link.started.is_set() and start[0] is True
        assert controller.speed_setpoint_m_per_s == 1.5  # applied only at the runner's tick
        link.on_tick(0.0)
        assert controller.speed_setpoint_m_per_s == 1.7
        assert controller.nominal_entry.speed_m_per_s == pytest.approx(1.7)
        assert math.degrees(controller.landing_trim_rad) == pytest.approx(-2.0)
    finally:
        link.close()


def test_telemetry_reaches_a_subscriber(controller):
    link = OperatorLink(OperatorSettings(port=0))
    link.bind(controller)

    async def script(c: Client, ws):
        sub = {"op": "subscribe", "subscriptions": [{"id": 7, "channelId": c.channels[TELEMETRY_TOPIC]}]}
        await ws.send(json.dumps(sub))
        for i in range(200):  # until the subscription is in place and a message comes (bounded)
            link.on_tick(i * 0.02, lambda: {"pitch_deg": 1.5, "phase": "flight", "deadline_misses": 0})
            try:
                msg = await asyncio.wait_for(ws.recv(), 0.05)
            except asyncio.TimeoutError:
                continue
            if isinstance(msg, bytes) and msg[0] == 1:
                (sub_id,) = struct.unpack_from("<I", msg, 1)
                return sub_id, json.loads(msg[13:])
        return None

    try:
        got = _session(link, script)
        assert got is not None
        assert got == (7, {"pitch_deg": 1.5, "phase": "flight", "deadline_misses": 0})
    finally:
        link.close()


def test_a_lost_heartbeat_brings_the_robot_to_a_safe_stop():
    ctl = Controller()
    link = OperatorLink(OperatorSettings(port=0, heartbeat_timeout_s=0.2))
    link.bind(ctl)

    async def script(c: Client, ws):
        return await c.call("/kangaroo/heartbeat", {"token": link.token})

    try:
        assert _session(link, script)[0] is True
        link.on_tick(0.0)
        assert link.stop_requested is None and ctl.safe_stop.stage == "idle"
        time.sleep(0.3)  # the operator is gone: no heartbeat for longer than the timeout
        link.on_tick(0.3)
        assert link.stop_requested is not None and "no heartbeat" in link.stop_requested
        assert ctl.safe_stop.stage != "idle"
    finally:
        link.close()


def test_an_operator_starts_a_run_changes_its_speed_mid_run_and_stops_it():
    """End to end on loopback: the real-time runner (lock-step, against robot-sim in a thread) waits for the
    operator's start; the operator's speed set-point shows in the telemetry mid-run; its stop ends the run safely."""
    server = RobotSimServer(0, lockstep_delay_ticks=2)
    board = threading.Thread(target=server.serve, args=(1,), daemon=True)
    board.start()
    link = OperatorLink(OperatorSettings(port=0, telemetry_hz=20.0))
    out: dict = {}

    def run() -> None:
        out["result"] = run_realtime_experiment(
            ExperimentConfig(strides=50), f"udp://127.0.0.1:{server.port}", settings=RealtimeSettings(lockstep=True),
            progress=False, operator=link,
        )  # fmt: skip

    runner = threading.Thread(target=run, daemon=True)
    runner.start()
    tok = link.token

    async def script(c: Client, ws):
        await ws.send(
            json.dumps({"op": "subscribe", "subscriptions": [{"id": 1, "channelId": c.channels[TELEMETRY_TOPIC]}]})
        )
        assert (await c.call("/kangaroo/start", {"token": tok}))[0]
        seen: list[dict] = []
        speed_sent = stop_sent = False
        deadline = time.monotonic() + 120.0
        while runner.is_alive() and time.monotonic() < deadline:
            await c.call("/kangaroo/heartbeat", {"token": tok})
            try:
                msg = await asyncio.wait_for(ws.recv(), 0.2)
            except asyncio.TimeoutError:
                continue
            if not (isinstance(msg, bytes) and msg[0] == 1):
                continue
            seen.append(json.loads(msg[13:]))
            t = seen[-1]["t_s"]
            if t > 0.5 and not speed_sent:
                speed_sent = (await c.call("/kangaroo/set_speed", {"token": tok, "speed_m_per_s": 1.7}))[0]
            if t > 1.5 and not stop_sent:
                stop_sent = (await c.call("/kangaroo/stop", {"token": tok}))[0]
        return seen, speed_sent, stop_sent

    try:
        seen, speed_sent, stop_sent = _session(link, script)
        runner.join(timeout=60)
    finally:
        link.close()
        board.join(timeout=10)
        server.close()
    assert speed_sent and stop_sent
    result = out["result"]
    assert result.failure_cause is None and result.stopped == "stopped safely: operator: stop"
    # the operator's set-point shows mid-run; a stop from a flight faster than the braking takes may lower it back
    # to the braking's 1.5 m/s while it slows the gait (control/safe_stop.py)
    setpoints = [m["speed_setpoint_m_per_s"] for m in seen]
    assert setpoints[0] == 1.5 and 1.7 in setpoints and setpoints[-1] in (1.5, 1.7)
    assert {"pitch_deg", "phase", "forward_speed_m_per_s", "estimator_health", "deadline_misses"} <= set(seen[-1])
    assert seen[-1]["safe_stop"] != "idle"
