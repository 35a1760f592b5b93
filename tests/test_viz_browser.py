"""The replay page rendered in headless Chromium shows the robot where it should be, at two animation times.

The page is opened at ``replay.html#t=T`` (its seek hook pauses the animation at T seconds). In each screenshot
the robot's colours are located: the body (blue) must sit where the side camera projects the body at that time,
the tail (green) behind it (to the left: x runs to the right) and above it, the legs (orange) below it; between
the two times the body must move right by the projected distance the base travelled.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
WIDTH, HEIGHT = 1000, 600
TIMES_S = (0.1, 0.8)


def _screenshot(page: Path, t_s: float, out: Path, profile: Path) -> np.ndarray:
    from PIL import Image

    cmd = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--screenshot={out}",
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=5000",
        f"{page.resolve().as_uri()}#t={t_s}",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.is_file(), f"chromium wrote no screenshot (code {res.returncode}): {res.stderr[-2000:]}"
    return np.asarray(Image.open(out).convert("RGB"), dtype=float) / 255.0


def _masks(img: np.ndarray) -> dict[str, np.ndarray]:
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    return {  # URDF colours, shaded: body (0.12, 0.35, 0.80), legs (0.95, 0.55, 0.05), tail (0.15, 0.65, 0.25)
        "body": (b > 0.45) & (b - r > 0.35) & (b - g > 0.2),
        "legs": (r > 0.6) & (g > 0.3) & (g < 0.8) & (b < 0.3) & (r - g > 0.15),
        "tail": (g > 0.35) & (g - r > 0.2) & (g - b > 0.15),
    }


def _centroid(mask: np.ndarray) -> tuple[float, float]:
    v, u = np.nonzero(mask)
    return float(u.mean()), float(v.mean())


def _project(page, x_m: float, z_m: float) -> tuple[float, float]:
    """Pixel (u right, v down) of world point (x, 0, z) for the page's fixed side camera."""
    f_px = (HEIGHT / 2.0) / np.tan(np.radians(page.fov_deg) / 2.0)
    cx, cz = page.view_centre_m
    return (
        WIDTH / 2.0 + (x_m - cx) * f_px / page.camera_distance_m,
        HEIGHT / 2.0 - (z_m - cz) * f_px / page.camera_distance_m,
    )


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_replay_renders_robot_at_two_times(tmp_path: Path) -> None:
    import pinocchio as pin

    from kangaroo_pin.model import load_robot
    from kangaroo_pin.runlog import read_run_log
    from kangaroo_pin.viz import write_replay_html
    from kangaroo_pin.viz.synthetic import write_synthetic_log

    robot = load_robot()
    log_path = write_synthetic_log(tmp_path / "run" / "log.h5", robot=robot, duration_s=1.0, speed_m_per_s=0.8)
    page = write_replay_html(log_path, tmp_path / "replay.html", robot=robot, fps=50)
    assert page.camera == "fixed"
    truth = read_run_log(log_path).channel("truth")
    data = robot.create_data()
    body_frame = robot.frame_id("base_link")

    shots = {}
    for t in TIMES_S:
        img = _screenshot(page.path, t, tmp_path / f"shot_{t}.png", tmp_path / "profile")
        m = _masks(img)
        counts = {k: int(v.sum()) for k, v in m.items()}
        assert counts["body"] > 3000 and counts["legs"] > 300 and counts["tail"] > 300, (
            f"robot colours missing at t={t}: pixel counts {counts} (screenshot {tmp_path / f'shot_{t}.png'})"
        )
        k = int(np.searchsorted(truth["t_s"], page.start_time_s + t, side="right") - 1)
        pin.forwardKinematics(robot.model, data, truth["q"][k])
        body = pin.updateFramePlacement(robot.model, data, body_frame).act(np.array([0.017, 0.0, 0.0]))
        u_exp, v_exp = _project(page, body[0], body[2])
        u, v = _centroid(m["body"])
        assert abs(u - u_exp) < 0.05 * WIDTH and abs(v - v_exp) < 0.08 * HEIGHT, (
            f"t={t}: body seen at ({u:.0f}, {v:.0f}) px, expected near ({u_exp:.0f}, {v_exp:.0f})"
        )
        ut, vt = _centroid(m["tail"])
        ul, vl = _centroid(m["legs"])
        assert ut < u and vt < v, f"t={t}: the tail must be behind (left of) and above the body"
        assert vl > v, f"t={t}: the legs must be below the body"
        shots[t] = (u, u_exp)
        print(f"t={t}: body ({u:.0f},{v:.0f}) expected ({u_exp:.0f},{v_exp:.0f}); counts {counts}")
    (u0, e0), (u1, e1) = shots[TIMES_S[0]], shots[TIMES_S[1]]
    assert e1 - e0 > 100  # the run moves the robot visibly
    assert (u1 - u0) == pytest.approx(e1 - e0, rel=0.15), "the robot did not move as the log says between frames"


def _project_top(page, x_m: float, y_m: float) -> tuple[float, float]:
    """Pixel (u right, v down) of world point (x, y) at the base's mean height for the page's top camera."""
    f_px = (HEIGHT / 2.0) / np.tan(np.radians(page.fov_deg) / 2.0)
    cx, cy = page.view_centre_m
    return (
        WIDTH / 2.0 + (x_m - cx) * f_px / page.camera_distance_m,
        HEIGHT / 2.0 - (y_m - cy) * f_px / page.camera_distance_m,
    )


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_the_top_view_shows_the_3d_robot_where_its_turn_has_taken_it(tmp_path: Path) -> None:
    """A 3-D run turning left at 40 deg/s, replayed from above: at two times the body is where the top camera
    projects the base (x to the right, y up on the page), and it has moved up the page (to the left of its start
    heading) between them."""
    import math

    from kangaroo_pin.config_io import apply_overrides
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment
    from kangaroo_pin.runlog import read_run_log
    from kangaroo_pin.viz import write_replay_html

    cfg = apply_overrides(
        ExperimentConfig(),
        {"model": "3d", "controller.lateral.enabled": True, "strides": 8,
         "controller.lateral.turn_rate_rad_per_s": math.radians(40.0)},
    )  # fmt: skip
    run_experiment(cfg, tmp_path / "run", progress=False)
    page = write_replay_html(tmp_path / "run", tmp_path / "top.html", fps=50, camera="top")
    assert page.camera == "top"
    truth = read_run_log(tmp_path / "run").channel("truth")
    found = {}
    for t in (0.3, 2.6):
        img = _screenshot(page.path, t, tmp_path / f"top_{t}.png", tmp_path / "profile")
        body = _masks(img)["body"]
        assert body.sum() > 40, f"t={t}: the body is not in the top view (screenshot {tmp_path / f'top_{t}.png'})"
        k = int(np.searchsorted(truth["t_s"], page.start_time_s + t, side="right") - 1)
        x, y = truth["q"][k][:2]
        u_exp, v_exp = _project_top(page, x, y)
        u, v = _centroid(body)
        assert abs(u - u_exp) < 0.04 * WIDTH and abs(v - v_exp) < 0.06 * HEIGHT, (
            f"t={t}: body seen at ({u:.0f}, {v:.0f}) px, expected near ({u_exp:.0f}, {v_exp:.0f})"
        )
        found[t] = (v, y)
    assert found[2.6][1] - found[0.3][1] > 0.2  # the turn to the left has taken the base to +y
    assert found[2.6][0] < found[0.3][0] - 20  # ... which the top view shows up the page
