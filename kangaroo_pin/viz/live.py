"""Live meshcat view of a running experiment (``kangaroo run --view``).

>>> with LiveViewer(load_robot(), open_browser=True) as viewer:
...     for t, q in simulation:
...         viewer.show(q, contacts=contact_points, t_s=t)     # drawn at most max_rate_hz times per second

The view is side-on (camera on -y, x to the right) and follows the base along x, over the run's ground. A box at the
top left of the page reads the time, the phase (stance while a contact is given), the strides, the true pitch and the
estimated one, as the replay's does (:func:`kangaroo_pin.viz.readout.readout_text`); what ``show`` is not told it
derives (the pitch from a sagittal ``q``, the strides from the contacts' touchdowns) or shows as ``-``. The meshcat
server is a subprocess owned by the viewer and is killed by ``close()``, on leaving the ``with`` block (also on
exceptions), at interpreter exit and when this process dies.
"""

from __future__ import annotations

import math
import time
import webbrowser
from collections.abc import Callable
from typing import Any

import numpy as np
import pinocchio as pin
import umsgpack

from kangaroo_pin.sim.terrain import Terrain
from kangaroo_pin.viz._server import MeshcatServer, ViewerError
from kangaroo_pin.viz.readout import LIVE_READOUT_SCRIPT, readout_text
from kangaroo_pin.viz.scene import RobotScene

__all__ = ["LiveViewer", "RealTimePacer", "StrideCounter"]

READOUT_NODE: str = "/kangaroo_readout"
"""The scene node whose ``kangaroo_text`` property carries the readout's text to the page."""


class StrideCounter:
    """Strides from the contacts drawn: touchdown to touchdown, as the runner's judge and the replay count them (a
    touchdown is a call with contacts after one without)."""

    def __init__(self) -> None:
        self.touchdowns = 0
        self._in_stance = False

    def update(self, in_stance: bool) -> int:
        """Note the phase of one call; the strides completed so far."""
        if in_stance and not self._in_stance:
            self.touchdowns += 1
        self._in_stance = in_stance
        return max(0, self.touchdowns - 1)


class RealTimePacer:
    """Holds a loop to real time: each :meth:`tick` stands for ``step_s`` of simulated time and waits until at least
    that much wall time has passed since the first tick (a loop slower than real time is never waited on).

    Args:
        step_s: simulated time per tick [s] (the control period).
        clock, sleep: the wall clock [s] and the wait (``time.monotonic``, ``time.sleep``; tests pass fakes).
    """

    def __init__(
        self, step_s: float, *, clock: Callable[[], float] = time.monotonic, sleep: Callable[[float], None] = time.sleep
    ) -> None:
        if not step_s > 0:
            raise ViewerError(f"the real-time step must be a positive time [s], got {step_s!r}")
        self.step_s = float(step_s)
        self._clock, self._sleep = clock, sleep
        self._start: float | None = None
        self.ticks = 0
        self.waited_s = 0.0

    def tick(self) -> None:
        """One step of simulated time: wait until the wall clock has caught up with it."""
        now = self._clock()
        if self._start is None:
            self._start = now
        self.ticks += 1
        ahead = self._start + self.ticks * self.step_s - now
        if ahead > 1e-4:  # waits shorter than the sleep's own resolution are not worth a call
            self._sleep(ahead)
            self.waited_s += ahead


def _set_control(name: str, script: str) -> bytes:
    """The page command that evaluates ``script`` (meshcat's ``set_control`` evaluates its callback; the function
    it returns becomes a button of that name in the page's controls)."""
    return bytes(umsgpack.packb({"type": "set_control", "name": name, "callback": script}))


def _set_text(text: str) -> bytes:
    """The page command that sets the readout's text (LIVE_READOUT_SCRIPT shows it)."""
    return bytes(
        umsgpack.packb({"type": "set_property", "path": READOUT_NODE, "property": "kangaroo_text", "value": text})
    )


class LiveViewer:
    """A browser view of the robot, updated by ``show(q)``.

    Args:
        robot: the KangarooModel being simulated.
        open_browser: open the viewer page in the default web browser.
        max_rate_hz: draw at most this often; calls in between return False without drawing [1/s].
        follow: keep the base centred along x (and y, on the 3-D robot) (the stage moves, the camera stays put).
        camera: ``"side"`` (side-on, x to the right and z up) or ``"top"`` (from above, x to the right and y up:
            the 3-D robot's turns).
        camera_distance_m: distance of the camera from the sagittal plane (the top camera: from the view
            height's horizontal plane) [m] (default: 1.6 side-on, 4 from above).
        view_height_m: height at the centre of the view [m].
        n_contacts: most contact points shown at once.
        terrain: the ground to draw (default flat; uneven ground and inclines as their profile).
        real_time_step_s: simulated time per :meth:`show` call [s] (the control period): each call then waits so the
            robot moves in real time; None (default): as fast as the caller runs.
    """

    def __init__(
        self,
        robot: Any,
        *,
        open_browser: bool = False,
        max_rate_hz: float = 30.0,
        follow: bool = True,
        camera: str = "side",
        camera_distance_m: float | None = None,
        view_height_m: float = 0.2,
        n_contacts: int = 4,
        terrain: Terrain | None = None,
        real_time_step_s: float | None = None,
    ) -> None:
        if not max_rate_hz > 0:
            raise ViewerError(f"max_rate_hz must be positive, got {max_rate_hz!r}")
        if camera not in ("side", "top"):
            raise ViewerError(f"camera={camera!r} is not valid; choose 'side' or 'top'")
        self.robot = robot
        self.max_rate_hz = float(max_rate_hz)
        self.follow = bool(follow)
        self.view_height_m = float(view_height_m)
        self._last_draw = -np.inf
        self.frames_drawn = 0
        self.strides = StrideCounter()
        self.readout = ""  # the text on the page
        self.pacer = RealTimePacer(real_time_step_s) if real_time_step_s is not None else None
        self._server: MeshcatServer | None = MeshcatServer()
        try:
            planar = robot.root == "sagittal"  # the 3-D robot turns: ground on both sides of its start
            self.scene = RobotScene(
                self._server.visualizer,
                robot,
                ground_x_range_m=(-2.0, 20.0) if planar else (-10.0, 20.0),
                ground_y_range_m=None if planar else (-12.0, 12.0),
                n_contacts=n_contacts,
                terrain=terrain,
            )
            if camera == "top":
                self.scene.set_top_camera(camera_distance_m or 4.0)
            else:
                self.scene.set_side_camera(camera_distance_m or 1.6)
            self.scene.set_view_centre(0.0, self.view_height_m)
            self.scene.display(robot.nominal_configuration())
            self._send_raw(
                "set_object", "/kangaroo_readout_script", _set_control("kangaroo readout", LIVE_READOUT_SCRIPT)
            )
            if open_browser:
                webbrowser.open(self.url, new=2)
        except BaseException:
            self.close()
            raise

    @property
    def url(self) -> str:
        """The viewer page (open it in a browser)."""
        if self._server is None:
            raise ViewerError("the live viewer is closed")
        return self._server.web_url

    @property
    def server_pid(self) -> int | None:
        """Process id of the meshcat server (None once closed)."""
        return None if self._server is None else self._server.pid

    @property
    def closed(self) -> bool:
        return self._server is None

    def show(
        self,
        q: np.ndarray,
        contacts: Any = None,
        *,
        force: bool = False,
        t_s: float | None = None,
        pitch_rad: float | None = None,
        pitch_est_rad: float | None = None,
        strides: int | None = None,
    ) -> bool:
        """Draw configuration ``q`` and the ``contacts`` ((k, 3) world points [m], or None) if at least
        1/max_rate_hz has passed since the last drawing (or ``force``), with the readout: the time ``t_s`` [s], the
        true pitch ``pitch_rad`` (default: ``q``'s, sagittal root) and the estimated ``pitch_est_rad`` [rad], the
        strides completed (default: counted from the contacts). Returns True if it drew."""
        if self._server is None:
            raise ViewerError("the live viewer is closed")
        if self.pacer is not None:
            self.pacer.tick()
        in_stance = contacts is not None and len(contacts) > 0
        counted = self.strides.update(in_stance)  # every call: a touchdown between two drawings still counts
        now = time.monotonic()
        if not force and now - self._last_draw < 1.0 / self.max_rate_hz:
            return False
        q = np.asarray(q, dtype=float)
        if q.shape != (self.robot.nq,):
            raise ViewerError(f"q must have shape ({self.robot.nq},), got {q.shape}")
        if pitch_rad is None and self.robot.root == "sagittal":
            pitch_rad = float(q[2])  # (x, z, pitch, joints...)
        text = readout_text(
            t_s,
            "stance" if in_stance else "flight",
            counted if strides is None else strides,
            None if pitch_rad is None else math.degrees(pitch_rad),
            None if pitch_est_rad is None else math.degrees(pitch_est_rad),
        )
        try:
            if self.follow:
                pin.forwardKinematics(self.robot.model, self.scene.data, q)
                x, y, _ = self.scene.data.oMi[1].translation
                y_view = 0.0 if self.robot.root == "sagittal" else float(y)
                self.scene.set_view_centre(float(x), self.view_height_m, y_view)
            self.scene.display(q)
            self.scene.show_contacts(contacts)
            if text != self.readout:
                self._send_raw("set_object", "/kangaroo_readout_text", _set_text(text))
                self.readout = text
        except Exception as exc:  # zmq timeouts and the like: say what failed
            if isinstance(exc, ViewerError):
                raise
            raise ViewerError(f"drawing in the meshcat viewer failed: {type(exc).__name__}: {exc}") from exc
        self._last_draw = now
        self.frames_drawn += 1
        return True

    def _send_raw(self, server_cmd: str, server_path: str, payload: bytes) -> None:
        """One command to the meshcat server: stored under ``server_path`` as a ``server_cmd`` (``set_object``: the
        newest replaces the last, and pages that connect later get it too), its ``payload`` passed to the page."""
        if self._server is None:
            raise ViewerError("the live viewer is closed")
        sock = self._server.visualizer.window.zmq_socket
        sock.send_multipart([server_cmd.encode(), server_path.encode(), payload])
        sock.recv()

    def close(self) -> None:
        """Shut the meshcat server down. Idempotent."""
        server, self._server = self._server, None
        if server is not None:
            server.close()

    def __enter__(self) -> LiveViewer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover
        try:
            self.close()
        except Exception:
            pass
