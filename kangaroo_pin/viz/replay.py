"""Replay a saved run as a self-contained HTML page that plays offline (meshcat animation, JS inlined).

>>> from kangaroo_pin.viz import write_replay_html
>>> write_replay_html("runs/demo", "demo.html")          # a run directory (log.h5) or the .h5 file

The log's ``truth`` channel must hold ``t_s`` (n,) and ``q`` (n, nq) for the robot model; optional
``contact_points_m`` (n, k, 3) world contact points with ``contact_active`` (n, k) booleans. Without them the
contact points are estimated from the model (rim centre at rim-radius height, see ``model_contact_points``).
A run whose state became non-finite (a simulation that blew up) is replayed up to its last finite sample.

The page plays the animation once on load (the meshcat controls, top right, replay and scrub it). Open it at a
moment with ``page.html#t=0.42`` (seconds from the first sample): it is then paused there. Scripts can call
``window.kangarooReplay.seek(t_s)``. The browser test uses both.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import meshcat.animation as ma
import meshcat.transformations as tf
import numpy as np
import pinocchio as pin

from kangaroo_pin.model import ROOT_KINDS, load_robot
from kangaroo_pin.runlog import RunLog, read_run_log
from kangaroo_pin.sim.terrain import Terrain
from kangaroo_pin.terrain_io import terrain_from_definition
from kangaroo_pin.viz._server import MeshcatServer, ViewerError
from kangaroo_pin.viz.readout import READOUT_FIELDS, readout_frames, readout_script
from kangaroo_pin.viz.scene import RobotScene, model_contact_points

__all__ = ["write_replay_html", "ReplayPage", "ReplayError", "CAMERAS", "FOLLOW_SPAN_M", "MAX_FRAMES"]

CAMERAS: tuple[str, ...] = ("auto", "fixed", "follow", "top")
"""The replay's camera choices (:func:`write_replay_html`)."""

FOLLOW_SPAN_M: float = 1.5
"""With camera="auto", a run whose base travels further than this along x is followed by the camera [m]."""
MAX_FRAMES: int = 6000
"""The most frames a page holds (2 min at 50 fps): a longer run is replayed at a lower frame rate, so the page and
the memory that builds it stay bounded (about 0.1 MB of page per frame)."""
REPLAY_FIELDS: dict[str, tuple[str, ...]] = {
    "truth": ("q", "contact_points_m", "contact_active", *READOUT_FIELDS["truth"]),
    "estimate": READOUT_FIELDS["estimate"],
    "events": READOUT_FIELDS["events"],
}
"""The only channels and fields a replay reads (the robot's motion, the contacts, the readout's values)."""

_FETCH_RE = re.compile(
    r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]*)"\)\s*'
    r"\.then\(res => res\.arrayBuffer\(\)\)\s*"
    r"\.then\(buffer => viewer\.handle_command_bytearray\(new Uint8Array\(buffer\)\)\);"
)
_VIEWER_INIT = "var viewer = new MeshCat.Viewer("
_B64_FN = (
    "function _kpB64(s){var b=atob(s),n=b.length,u=new Uint8Array(n);"
    "for(var i=0;i<n;i++){u[i]=b.charCodeAt(i);}return u;}\n"
)


class ReplayError(ViewerError):
    """The run log cannot be replayed (missing channel/fields, or q does not fit the robot model)."""


@dataclass(frozen=True)
class ReplayPage:
    """What write_replay_html wrote.

    Attributes:
        path: the HTML page.
        n_frames, fps, duration_s: the animation (frame i shows the log at start_time_s + i / fps).
        start_time_s: log time of the first frame [s].
        camera: ``"fixed"``, ``"follow"`` or ``"top"``.
        view_centre_m: world (x, z) at the centre of the view at the first frame [m] (the top view: (x, y)).
        camera_distance_m: camera distance from the sagittal plane (y = 0) [m] (the top view: from the
            horizontal plane at the base's mean height).
        fov_deg: vertical field of view [deg].
        note: why the frame rate is lower than asked (a run longer than MAX_FRAMES frames), or "".
        terrain: the ground drawn: ``"flat"``, or the class of the log's terrain (its profile drawn).
    """

    path: Path
    n_frames: int
    fps: float
    duration_s: float
    start_time_s: float
    camera: str
    view_centre_m: tuple[float, float]
    camera_distance_m: float
    fov_deg: float
    note: str = ""
    terrain: str = "flat"


def _hook_script(duration_s: float, t0_s: float, synchronous: bool) -> str:
    body = f"""
(function () {{
  var a = viewer.animator;
  window.kangarooReplay = {{
    duration_s: {duration_s!r},
    start_time_s: {t0_s!r},
    seek: function (t) {{
      a.pause(); a.seek(t); a.display_progress(Math.max(0, Math.min(a.duration, t))); viewer.set_dirty();
    }},
    play: function () {{ a.play(); }},
    pause: function () {{ a.pause(); }}
  }};
  var m = /(?:^|[#&?])t=([-+0-9.eE]+)/.exec(location.hash + "&" + location.search);
  if (m) {{ window.kangarooReplay.seek(parseFloat(m[1])); }}
}})();"""
    if not synchronous:  # meshcat's own asynchronous command loading: wait for it
        body = f"window.addEventListener('load', function () {{ setTimeout(function () {{ {body} }}, 500); }});"
    return f"<script>{body}\n</script>\n"


def _postprocess(html: str, *, title: str, duration_s: float, t0_s: float, extra: str = "") -> str:
    """Run meshcat's drawing commands synchronously and in order (its page fetch()es each one from a data:
    URL), then add the seek hook; set the page title."""
    html, n = _FETCH_RE.subn(lambda m: f'viewer.handle_command_bytearray(_kpB64("{m.group(1)}"));', html)
    synchronous = n > 0 and _VIEWER_INIT in html
    if synchronous:
        html = html.replace(_VIEWER_INIT, _B64_FN + _VIEWER_INIT, 1)
    html = html.replace("<title>MeshCat</title>", f"<title>{title}</title>", 1)
    marker = '<script id="embedded-json"></script>'
    hook = _hook_script(duration_s, t0_s, synchronous) + extra
    if marker in html:
        return html.replace(marker, hook + marker, 1)
    return html.replace("</body>", hook + "</body>", 1)


def _pick_robot(run: Any, nq: int) -> Any:
    root = (run.config.get("robot") or {}).get("root") if isinstance(run.config.get("robot"), dict) else None
    roots = [root] if root in ROOT_KINDS else list(ROOT_KINDS)
    for r in roots:
        robot = load_robot(r)
        if robot.nq == nq:
            return robot
    raise ReplayError(
        f"{run.path}: truth/q has {nq} columns, but the robot model has nq = "
        f"{load_robot(roots[0]).nq} ({roots[0]} root); was this log written for another model?"
    )


def write_replay_html(
    log: Any,
    out_html: str | Path,
    *,
    robot: Any = None,
    fps: float = 50.0,
    camera: str = "auto",
    autoplay: bool = True,
    title: str | None = None,
    max_frames: int = MAX_FRAMES,
    start_s: float | None = None,
    end_s: float | None = None,
) -> ReplayPage:
    """Write the replay of a run as a self-contained HTML page; returns a ReplayPage (``.path``, framing).

    Args:
        log: a RunLog, a run directory (holding ``log.h5``) or a ``.h5`` run log.
        out_html: the page to write (parent directories are created; an existing file is replaced).
        robot: the KangarooModel the run used (default: the shipped model with the root that fits ``q``).
        fps: animation frame rate [1/s]; the log is sampled at these times (nearest earlier sample).
        camera: ``"fixed"`` (the whole run in view), ``"follow"`` (the view tracks the base along x),
            ``"auto"`` (follow when the base travels more than FOLLOW_SPAN_M), or ``"top"`` (from above, the whole
            path in the plane in view and drawn on the ground: for the 3-D robot's turns).
        autoplay: play the animation when the page opens.
        title: the page title (default: the log's file path).
        max_frames: the most frames the page holds; a longer run is played at the frame rate that fits (the
            page's ``note`` says so).
        start_s, end_s: replay only this window of the log's time [s] (default: the whole run); the camera frames
            the window.
    Raises:
        ReplayError: no ``truth`` channel, missing ``t_s``/``q``, or q does not fit the model.
        ViewerError: the meshcat server failed.
    """
    if camera not in CAMERAS:
        raise ReplayError(f"camera={camera!r} is not valid; choose one of {', '.join(CAMERAS)}")
    if not (fps > 0 and np.isfinite(fps)):
        raise ReplayError(f"fps must be a positive number, got {fps!r}")
    if max_frames < 2:
        raise ReplayError(f"max_frames must be at least 2, got {max_frames}")
    run = log if isinstance(log, RunLog) else read_run_log(log, fields=REPLAY_FIELDS)
    t_log, q_log = _replayable_truth(run)
    if robot is None:
        robot = _pick_robot(run, q_log.shape[1])
    elif q_log.shape[1] != robot.nq:
        raise ReplayError(f"{run.path}: truth/q has {q_log.shape[1]} columns but the robot has nq = {robot.nq}")
    t0, t1 = _window(run, t_log, start_s, end_s)
    note = ""
    if (t1 - t0) * fps + 1 > max_frames:
        note = f"{fps:g} fps would take more than {max_frames} frames for this {t1 - t0:.1f} s run"
        fps = (max_frames - 1) / (t1 - t0)
        note += f": replayed at {fps:.3g} fps"
    n_frames = int(np.floor((t1 - t0) * fps + 1e-9)) + 1
    t_frames = t0 + np.arange(n_frames) / fps
    idx = np.clip(np.searchsorted(t_log, t_frames, side="right") - 1, 0, len(t_log) - 1)
    contacts = _logged_contacts(run)
    data = robot.create_data()
    base = np.empty((n_frames, 3))  # base positions over the run: framing and following
    for i, k in enumerate(idx):
        pin.forwardKinematics(robot.model, data, q_log[k])
        base[i] = data.oMi[1].translation
    ground = terrain_from_definition(run.provenance.get("terrain"))
    with MeshcatServer() as server:
        vis = server.visualizer
        n_contacts = 2 if contacts is None else contacts[0].shape[1]
        if camera == "top":
            scene, follow, z_mid = _top_scene(vis, robot, base, n_contacts, ground), False, float(base[:, 2].mean())
        else:
            scene, follow, z_mid = _framed_scene(vis, robot, base, camera, n_contacts=n_contacts, terrain=ground)
        points = [_frame_contact_points(robot, data, q_log[k], k, contacts, scene) for k in idx]
        stage_x = base[:, 0] if follow else None
        anim = _animation(vis, scene, [q_log[k] for k in idx], points, fps, stage_x, z_mid)
        # the static scene shows frame 0 (what a page that does not autoplay displays)
        scene.display(q_log[idx[0]])
        for path, pt in zip(scene.contact_paths, points[0]):  # shown or hidden by the clip's scale track
            vis[path].set_property("visible", True)
            vis[path].set_property("scale", [1.0, 1.0, 1.0] if pt is not None else [1e-6] * 3)
            if pt is not None:
                vis[path].set_transform(tf.translation_matrix(pt))
        vis.set_animation(anim, play=autoplay, repetitions=1)
        html = vis.static_html()
        view_centre = scene.view_centre_m
    duration = float((n_frames - 1) / fps)
    readout = readout_script(readout_frames(run, t_frames), float(fps))
    page = _postprocess(
        html, title=title or f"kangaroo-pin replay: {run.path}", duration_s=duration, t0_s=t0, extra=readout
    )
    out = Path(out_html)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")  # a new file renamed into place: never half a page
        tmp.write_text(page, encoding="utf-8")
        tmp.replace(out)
    except OSError as exc:
        raise ReplayError(f"cannot write the replay page {out}: {exc}") from exc
    return ReplayPage(
        path=out,
        n_frames=n_frames,
        fps=float(fps),
        duration_s=duration,
        start_time_s=t0,
        camera="top" if camera == "top" else "follow" if follow else "fixed",
        view_centre_m=(view_centre[0], scene.view_centre_y_m) if camera == "top" else view_centre,
        camera_distance_m=scene.camera_distance_m,
        fov_deg=scene.style.fov_deg,
        note=note,
        terrain="flat" if ground is None or ground.is_flat else type(ground).__name__,
    )


def _window(run: RunLog, t_log: np.ndarray, start_s: float | None, end_s: float | None) -> tuple[float, float]:
    """The replayed time window [s]: the log's span, cut to ``start_s`` .. ``end_s``; ReplayError if that leaves
    nothing."""
    lo, hi = float(t_log[0]), float(t_log[-1])
    t0 = lo if start_s is None else max(lo, float(start_s))
    t1 = hi if end_s is None else min(hi, float(end_s))
    if not t0 <= t1:
        raise ReplayError(
            f"{run.path}: the window {start_s} .. {end_s} s holds none of the run; its truth covers {lo:.3f} .. "
            f"{hi:.3f} s"
        )
    return t0, t1


def _animation(
    vis: Any,
    scene: RobotScene,
    frames_q: list[np.ndarray],
    points: list[list],
    fps: float,
    stage_x_m: np.ndarray | None,
    z_mid_m: float,
) -> ma.Animation:
    """The clip: per frame the bodies' placements, the contact markers (hidden by scaling: three.js boolean tracks,
    "visible", do not play in meshcat 0.3.2) and, when following, the stage moved against the base's x [m]."""
    anim = ma.Animation(default_framerate=fps)
    for i, q in enumerate(frames_q):
        with anim.at_frame(vis, i) as frame:
            for path, T in zip(scene.geometry_paths, scene.placements(q)):
                frame[path].set_transform(T)
            for path, pt in zip(scene.contact_paths, points[i]):
                frame[path].set_property("scale", "vector3", [1.0, 1.0, 1.0] if pt is not None else [1e-6] * 3)
                if pt is not None:
                    frame[path].set_transform(tf.translation_matrix(pt))
            if stage_x_m is not None:
                frame[RobotScene.STAGE].set_transform(tf.translation_matrix([-stage_x_m[i], 0.0, -z_mid_m]))
    return anim


def _replayable_truth(run: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """(t [s], q) of the run's truth channel, cut before the first non-finite sample; ReplayError if unusable."""
    if not run.has("truth"):
        raise ReplayError(
            f"{run.path}: no 'truth' channel to replay; channels present: {', '.join(sorted(run.channels)) or '(none)'}"
        )
    truth = run.channels["truth"]
    missing = [k for k in ("t_s", "q") if k not in truth]
    if missing:
        raise ReplayError(f"{run.path}: the truth channel lacks {missing}; it has {sorted(truth)}")
    t_log, q_log = np.asarray(truth["t_s"], dtype=float), np.asarray(truth["q"], dtype=float)
    if len(t_log) == 0:
        raise ReplayError(f"{run.path}: the truth channel is empty (the run stopped before its first flush?)")
    if q_log.ndim != 2:
        raise ReplayError(f"{run.path}: truth/q must be (n, nq); got shape {q_log.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(q_log), axis=1) | ~np.isfinite(t_log))
    if len(bad):  # a run that blew up: replay it up to its last finite state
        if bad[0] == 0:
            raise ReplayError(f"{run.path}: truth/q is not finite from the first sample on; nothing to replay")
        t_log, q_log = t_log[: bad[0]], q_log[: bad[0]]
    return t_log, q_log


def _logged_contacts(run: RunLog) -> tuple[np.ndarray, np.ndarray] | None:
    """(points (n, k, 3) [m], active (n, k)) as the run logged them, or None when it did not."""
    truth = run.channels["truth"]
    if "contact_points_m" not in truth:
        return None
    cp = np.asarray(truth["contact_points_m"], dtype=float)
    if cp.ndim != 3 or cp.shape[2] != 3:
        raise ReplayError(f"{run.path}: truth/contact_points_m must be (n, k, 3); got {cp.shape}")
    active = (
        np.asarray(truth["contact_active"], dtype=bool)
        if "contact_active" in truth
        else np.ones(cp.shape[:2], dtype=bool)
    )
    return cp, active


def _framed_scene(
    vis: Any, robot: Any, base: np.ndarray, camera: str, n_contacts: int, terrain: Terrain | None = None
) -> tuple[RobotScene, bool, float]:
    """The scene (on ``terrain``, default flat) with its camera framing the base's path: (scene, follow, view height
    [m])."""
    x_lo, x_hi = float(base[:, 0].min()), float(base[:, 0].max())
    z_mid = float(np.clip((base[:, 2].min() + base[:, 2].max()) / 2.0, 0.12, None))
    follow = camera == "follow" or (camera == "auto" and x_hi - x_lo > FOLLOW_SPAN_M)
    scene = RobotScene(vis, robot, ground_x_range_m=(x_lo - 1.5, x_hi + 1.5), n_contacts=n_contacts, terrain=terrain)
    fov = scene.style.fov_deg
    if follow:
        scene.set_side_camera(RobotScene.distance_to_fit(1.6, 0.7, fov))
        scene.set_view_centre(base[0, 0], z_mid)
    else:
        scene.set_side_camera(RobotScene.distance_to_fit(x_hi - x_lo + 1.0, 0.7, fov))
        scene.set_view_centre((x_lo + x_hi) / 2.0, z_mid)
    return scene, follow, z_mid


def _top_scene(vis: Any, robot: Any, base: np.ndarray, n_contacts: int, terrain: Terrain | None) -> RobotScene:
    """The top view's scene: the ground under the whole path in the plane (0.5 m around it), the camera above
    framing it, the base's path drawn on the ground; the view centred on the path at the base's mean height."""
    lo, hi = base[:, :2].min(axis=0), base[:, :2].max(axis=0)
    scene = RobotScene(
        vis,
        robot,
        ground_x_range_m=(lo[0] - 0.5, hi[0] + 0.5),
        ground_y_range_m=(lo[1] - 0.5, hi[1] + 0.5),
        n_contacts=n_contacts,
        terrain=terrain,
    )
    span = hi - lo + 0.6
    scene.set_top_camera(RobotScene.distance_to_fit(float(span[0]), float(span[1]), scene.style.fov_deg))
    mid = (lo + hi) / 2.0
    scene.set_view_centre(float(mid[0]), float(base[:, 2].mean()), float(mid[1]))
    scene.draw_path(base[:, :2])
    return scene


def _frame_contact_points(
    robot: Any, data: Any, q: np.ndarray, k: int, contacts: tuple[np.ndarray, np.ndarray] | None, scene: RobotScene
) -> list:
    """The contact markers of one frame: the logged active points, else the model's contacts at ``q``."""
    n = len(scene.contact_paths)
    if contacts is not None:
        cp, active = contacts
        return [cp[k, j] if active[k, j] else None for j in range(n)]
    found = model_contact_points(robot, q, data=data)
    return [found[j] if j < len(found) else None for j in range(n)]
