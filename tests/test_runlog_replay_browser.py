"""The replay page in headless Chromium: the ground's top edge follows the logged terrain's profile (and is level on
flat ground), the readout box shows at the top left, and a window of the run (``start_s``/``end_s``) bounded to
``max_frames`` reads out the log's time at each moment of the page."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.runlog import RunLogWriter
from kangaroo_pin.sim.terrain import SumOfSinesGround
from kangaroo_pin.terrain_io import terrain_definition
from kangaroo_pin.viz import write_replay_html

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
WIDTH, HEIGHT = 1000, 600
GROUND = SumOfSinesGround(0.03, (2 * math.pi / 0.6,), (0.0,), ramp_start_m=-10.0, ramp_length_m=1.0)


def _screenshot(page: Path, out: Path, profile: Path) -> np.ndarray:
    from PIL import Image

    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--enable-unsafe-swiftshader",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        f"--user-data-dir={profile}",
        f"--screenshot={out}",
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=5000",
        f"{page.resolve().as_uri()}#t=0",
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.is_file(), f"chromium wrote no screenshot (code {res.returncode}): {res.stderr[-2000:]}"
    return np.asarray(Image.open(out).convert("RGB"), dtype=float) / 255.0


def _ground_top_rows(img: np.ndarray) -> np.ndarray:
    """Per pixel column, the first row (from the top) of the ground's grey (NaN where the column has none)."""
    grey = (np.abs(img - 0.55).max(axis=2) < 0.06) & (np.ptp(img, axis=2) < 0.03)
    grey[:80] = False  # the readout box
    rows = np.argmax(grey, axis=0).astype(float)
    rows[~grey.any(axis=0)] = np.nan
    return rows


def _page(tmp_path: Path, name: str, metadata: dict) -> object:
    robot = load_robot()
    path = tmp_path / f"{name}.h5"
    with RunLogWriter(path, {}, metadata=metadata) as log:
        for i in range(11):  # high above the ground, moving 1 m: at t = 0 the right of the view shows only ground
            log.append("truth", {"t_s": 0.02 * i, "q": robot.nominal_configuration(x=0.1 * i, z=0.45)})
    return write_replay_html(path, tmp_path / f"{name}.html", robot=robot, fps=50, camera="fixed")


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_the_replay_shows_the_terrain_and_the_readout(tmp_path: Path) -> None:
    uneven = _page(tmp_path, "uneven", {"terrain": terrain_definition(GROUND)})
    flat = _page(tmp_path, "flat", {})
    img_u = _screenshot(uneven.path, tmp_path / "uneven.png", tmp_path / "profile")  # type: ignore[attr-defined]
    img_f = _screenshot(flat.path, tmp_path / "flat.png", tmp_path / "profile")  # type: ignore[attr-defined]
    top_u, top_f = _ground_top_rows(img_u), _ground_top_rows(img_f)
    cols = np.flatnonzero(np.isfinite(top_u) & np.isfinite(top_f))
    cols = cols[cols > 0.6 * WIDTH]  # right of the robot
    assert len(cols) > 0.35 * WIDTH
    assert np.nanstd(top_f[cols]) < 1.5  # flat ground: one level edge
    # the uneven ground's edge: the profile as the side camera projects it (x to the right, z up), at the scale the
    # flat page shows (its level edge is z = 0, the view's centre row the view centre's height)
    cx, cz = uneven.view_centre_m  # type: ignore[attr-defined]
    v_flat = float(np.nanmedian(top_f[cols]))
    scale = (v_flat - HEIGHT / 2.0) / cz  # [px/m]
    x = cx + (cols - WIDTH / 2.0) / scale
    expected = v_flat - np.array([GROUND.height_m(float(xi)) for xi in x]) * scale
    assert np.ptp(top_u[cols]) > 0.8 * np.ptp(expected) > 8
    assert np.median(np.abs(top_u[cols] - expected)) < 3.0, "the ground's edge is not where the terrain is"
    # the readout: dark text in a light box at the top left
    box = img_u[5:50, 5:300]
    assert np.count_nonzero(box.max(axis=2) < 0.35) > 150


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_a_windowed_bounded_replay_reads_out_the_logged_time(tmp_path: Path) -> None:
    import re

    robot = load_robot()
    path = tmp_path / "long.h5"
    with RunLogWriter(path, {}) as log:
        for i in range(101):  # 0 .. 2 s
            log.append("truth", {"t_s": 0.02 * i, "q": robot.nominal_configuration(x=0.01 * i, z=0.3)})
    # the window 0.5 .. 1.5 s at 50 fps would take 51 frames: bounded to 11, it plays at 10 fps
    page = write_replay_html(path, tmp_path / "w.html", robot=robot, fps=50, start_s=0.5, end_s=1.5, max_frames=11)
    assert page.n_frames == 11 and page.fps == pytest.approx(10.0) and page.start_time_s == 0.5
    cmd = [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader"]
    cmd += ["--no-first-run", f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=3000", "--dump-dom"]
    for t_page, t_log in ((0.0, "0.500"), (0.3, "0.800"), (1.0, "1.500")):
        res = subprocess.run([*cmd, f"{page.path.resolve().as_uri()}#t={t_page}"], capture_output=True, text=True)
        found = re.search(r'<div id="kangaroo-readout"[^>]*>t = ([0-9.]+) s', res.stdout)
        assert found and found.group(1) == t_log, f"#t={t_page}: {found and found.group(0)} ({res.stderr[-500:]})"
