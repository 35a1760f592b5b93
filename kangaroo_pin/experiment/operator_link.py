"""The operator link: commands in, telemetry out, over the Foxglove SDK's WebSocket server.

The operator's console is the Foxglove app (``docs/operator_layout.json``: a layout with the telemetry plots and a
Service Call panel per command). :class:`OperatorLink` serves:

* services (Foxglove's client-to-server calls; each request is JSON with the session's ``token``):
  ``/kangaroo/start``, ``/kangaroo/stop`` (the controller's safe stop), ``/kangaroo/set_speed``
  (``{"token", "speed_m_per_s"}``), ``/kangaroo/set_trim`` (``{"token", "trim_deg"}``), ``/kangaroo/heartbeat``;
  the response is JSON ``{"accepted": true, ...}``; a refused call fails with the reason (a wrong token, a speed
  outside the gait database, a trim beyond its limit) as the service call's error message;
* the topic ``/kangaroo/telemetry`` (JSON: time, pitch, phase, forward speed, the estimator's health, the deadline
  statistics), published at ``telemetry_hz``.

Safe by default: it binds to loopback unless given another host, accepts a command only with the session's token
(random per link unless given), validates a set-point before accepting it, and once an operator has sent a heartbeat,
no heartbeat for ``heartbeat_timeout_s`` requests the controller's safe stop
(:meth:`~kangaroo_pin.control.controller.Controller.request_stop`). Accepted commands are queued and applied by the
runner's thread at its next tick (:meth:`OperatorLink.on_tick`), never from the server's thread.
"""

from __future__ import annotations

import json
import math
import queue
import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import foxglove
from foxglove.websocket import Capability, Service, ServiceRequest, ServiceSchema

from kangaroo_pin import interrupts
from kangaroo_pin.control.controller import Controller
from kangaroo_pin.errors import ControlError, check_range

__all__ = ["OperatorLink", "OperatorSettings", "SERVICES", "TELEMETRY_TOPIC"]

TELEMETRY_TOPIC = "/kangaroo/telemetry"
SERVICES = ("/kangaroo/start", "/kangaroo/stop", "/kangaroo/set_speed", "/kangaroo/set_trim", "/kangaroo/heartbeat")

Command = tuple[str, float]


@dataclass(frozen=True)
class OperatorSettings:
    """The link's settings.

    Attributes:
        host: the address to bind (default loopback only; "0.0.0.0" exposes the robot to the network).
        port: the WebSocket port (0: any free one; ``OperatorLink.port`` says which).
        token: the session's token (None: a random one, ``OperatorLink.token``).
        heartbeat_timeout_s: no heartbeat for this long (after the first) brings the robot to a safe stop [s].
        telemetry_hz: telemetry messages per second [Hz].
    """

    host: str = "127.0.0.1"
    port: int = 8765
    token: str | None = None
    heartbeat_timeout_s: float = 0.5
    telemetry_hz: float = 50.0

    def __post_init__(self) -> None:
        check_range("port", self.port, 0, 65535)
        check_range("heartbeat_timeout_s", self.heartbeat_timeout_s, 0.0, 60.0, "s", low_open=True)
        check_range("telemetry_hz", self.telemetry_hz, 0.0, 500.0, "Hz", low_open=True)


class OperatorLink:
    """The Foxglove WebSocket server of one session (module docstring); :meth:`close` stops it.

    ``validate`` checks a set-point before it is accepted: ``validate("set_speed", m_per_s)`` /
    ``validate("set_trim", rad)`` raises ControlError with the reason (default: against the controller given to
    :meth:`bind`, on a copy-free dry run of its database look-up).
    """

    def __init__(self, settings: OperatorSettings | None = None) -> None:
        self.settings = s = settings or OperatorSettings()
        self.token = s.token or secrets.token_urlsafe(16)
        self._commands: queue.Queue[Command] = queue.Queue()
        self._lock = threading.Lock()
        self._last_heartbeat_s: float | None = None
        self._controller: Controller | None = None
        self.started = threading.Event()
        self.stop_requested: str | None = None
        self.refused: list[str] = []
        self._next_telemetry_s = 0.0
        self._context = foxglove.Context()
        self._channel = foxglove.Channel(TELEMETRY_TOPIC, message_encoding="json", context=self._context)
        schema = ServiceSchema("kangaroo.Command")
        handlers: dict[str, Callable[[dict[str, Any]], dict[str, Any]]] = {
            "/kangaroo/start": self._start,
            "/kangaroo/stop": self._stop,
            "/kangaroo/set_speed": self._set_speed,
            "/kangaroo/set_trim": self._set_trim,
            "/kangaroo/heartbeat": self._heartbeat,
        }
        services = [Service(name, schema=schema, handler=self._handler(h)) for name, h in handlers.items()]
        self._server = foxglove.start_server(
            name="kangaroo-pin",
            host=s.host,
            port=s.port,
            capabilities=[Capability.Services],
            services=services,
            supported_encodings=["json"],
            context=self._context,
        )
        self.port = self._server.port

    # ------------------------------------------------------------------ the runner's side
    def bind(self, controller: Controller) -> None:
        """The controller the commands go to (validated against its database)."""
        self._controller = controller

    def on_tick(self, t_s: float, telemetry: Callable[[], dict[str, Any]] | None = None) -> None:
        """Apply the queued commands to the bound controller, check the heartbeat (a lost link requests the safe
        stop), publish telemetry when due. Call from the runner's thread once per tick; ``t_s`` the run's time."""
        ctl = self._controller
        while True:
            try:
                name, value = self._commands.get_nowait()
            except queue.Empty:
                break
            if ctl is None:
                continue
            try:
                if name == "set_speed":
                    ctl.set_speed_setpoint(value)
                elif name == "set_trim":
                    ctl.set_landing_trim(value)
                elif name == "stop":
                    ctl.request_stop("operator: stop")
            except ControlError as exc:  # the state changed since it was validated
                self.refused.append(str(exc))
        with self._lock:
            last = self._last_heartbeat_s
        if last is not None and self.stop_requested is None:
            silent = time.monotonic() - last
            if silent > self.settings.heartbeat_timeout_s:
                self.stop_requested = f"operator link lost: no heartbeat for {silent:.2f} s"
                if ctl is not None:
                    ctl.request_stop(self.stop_requested)
        if telemetry is not None and t_s >= self._next_telemetry_s:
            self._next_telemetry_s = t_s + 1.0 / self.settings.telemetry_hz
            self._channel.log(telemetry())

    def wait_for_start(self, timeout_s: float | None = None) -> bool:
        """Block until an operator calls ``/kangaroo/start`` (True) or ``timeout_s`` [s] passes (False; None: no
        limit); a Ctrl-C ends the wait."""
        give_up = math.inf if timeout_s is None else time.monotonic() + timeout_s
        while not self.started.wait(0.1):
            interrupts.check()
            if time.monotonic() >= give_up:
                return False
        return True

    @property
    def url(self) -> str:
        """The address an operator's Foxglove app connects to."""
        return f"ws://{self.settings.host}:{self.port}"

    def close(self) -> None:
        self._server.stop()

    # ------------------------------------------------------------------ the server's side (its own thread)
    def _handler(self, h: Callable[[dict[str, Any]], dict[str, Any]]) -> Callable[[ServiceRequest], bytes]:
        def handle(request: ServiceRequest) -> bytes:
            try:
                body = json.loads(request.payload.decode("utf-8") or "{}")
            except (UnicodeDecodeError, json.JSONDecodeError) as exc:
                raise ValueError(f"refused: the request is not JSON ({exc})") from None
            if not isinstance(body, dict) or not secrets.compare_digest(str(body.get("token", "")), self.token):
                raise ValueError('refused: wrong or missing token (give the session\'s token as "token")')
            return json.dumps({"accepted": True} | h(body)).encode("utf-8")

        return handle

    def _start(self, body: dict[str, Any]) -> dict[str, Any]:
        self.started.set()
        return {}

    def _stop(self, body: dict[str, Any]) -> dict[str, Any]:
        self._commands.put(("stop", 0.0))
        return {}

    def _heartbeat(self, body: dict[str, Any]) -> dict[str, Any]:
        with self._lock:
            self._last_heartbeat_s = time.monotonic()
        return {}

    def _set_speed(self, body: dict[str, Any]) -> dict[str, Any]:
        value = _number(body, "speed_m_per_s")
        self._validate("set_speed", value)
        self._commands.put(("set_speed", value))
        return {"speed_m_per_s": value}

    def _set_trim(self, body: dict[str, Any]) -> dict[str, Any]:
        value = math.radians(_number(body, "trim_deg"))
        self._validate("set_trim", value)
        self._commands.put(("set_trim", value))
        return {"trim_deg": math.degrees(value)}

    def _validate(self, name: str, value: float) -> None:
        ctl = self._controller
        if ctl is None:
            raise ValueError("refused: no run is bound to the link yet")
        c = ctl.config
        try:
            if name == "set_trim":
                if not abs(value) <= ctl.LANDING_TRIM_LIMIT_RAD:
                    raise ControlError(
                        f"landing-angle trim {math.degrees(value):.2f} deg is beyond its limit of "
                        f"+-{math.degrees(ctl.LANDING_TRIM_LIMIT_RAD):.1f} deg"
                    )
                ctl.database.lookup(ctl.speed_setpoint_m_per_s, c.alpha_rad, c.beta_rad + value, c.lookup)
            else:
                ctl.database.lookup(value, c.alpha_rad, c.beta_rad + ctl.landing_trim_rad, c.lookup)
        except Exception as exc:  # noqa: BLE001 - any reason the controller cannot honour it goes back to the operator
            raise ValueError(f"refused: {exc}") from None


def _number(body: dict[str, Any], key: str) -> float:
    value = body.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(float(value)):
        raise ValueError(f"refused: {key!r} must be a finite number, got {value!r}")
    return float(value)
