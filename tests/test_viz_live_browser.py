"""The live view's page in headless Chromium: the ground's top edge follows the run's terrain (level on flat ground),
and the readout box shows the time, phase, strides and the true and estimated pitch of the newest drawing, also to a
page that connects after it was drawn (the meshcat server keeps the newest readout only)."""

from __future__ import annotations

import math
import os
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.sim.terrain import SumOfSinesGround
from kangaroo_pin.viz import LiveViewer

pytestmark = pytest.mark.browser

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if os.path.exists("/usr/bin/chromium") else None)
WIDTH, HEIGHT = 1000, 600
GROUND = SumOfSinesGround(0.03, (2 * math.pi / 0.6,), (0.0,), ramp_start_m=-10.0, ramp_length_m=1.0)


def _chromium(url: str, profile: Path, *args: str) -> subprocess.CompletedProcess:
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
        f"--window-size={WIDTH},{HEIGHT}",
        "--virtual-time-budget=4000",
        *args,
        url,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _screenshot(url: str, out: Path, profile: Path) -> np.ndarray:
    from PIL import Image

    res = _chromium(url, profile, f"--screenshot={out}")
    assert out.is_file(), f"chromium wrote no screenshot (code {res.returncode}): {res.stderr[-2000:]}"
    return np.asarray(Image.open(out).convert("RGB"), dtype=float) / 255.0


def _ground_top_rows(img: np.ndarray) -> np.ndarray:
    """Per pixel column, the first row (from the top) of the ground's grey (NaN where the column has none)."""
    grey = (np.abs(img - 0.55).max(axis=2) < 0.06) & (np.ptp(img, axis=2) < 0.03)
    grey[:80] = False  # the readout box
    rows = np.argmax(grey, axis=0).astype(float)
    rows[~grey.any(axis=0)] = np.nan
    return rows


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_the_live_page_shows_the_terrain(tmp_path: Path) -> None:
    robot = load_robot()
    q = robot.nominal_configuration(x=-0.4, z=0.45)  # high above the ground, left of the view's centre
    with LiveViewer(robot, terrain=GROUND, follow=False) as uneven, LiveViewer(robot, follow=False) as flat:
        for viewer in (uneven, flat):
            viewer.show(q, force=True, t_s=0.0)
        img_u = _screenshot(uneven.url, tmp_path / "uneven.png", tmp_path / "profile")
        img_f = _screenshot(flat.url, tmp_path / "flat.png", tmp_path / "profile")
        cx, cz = uneven.scene.view_centre_m
    top_u, top_f = _ground_top_rows(img_u), _ground_top_rows(img_f)
    cols = np.flatnonzero(np.isfinite(top_u) & np.isfinite(top_f))
    cols = cols[cols > 0.45 * WIDTH]  # right of the robot
    assert len(cols) > 0.4 * WIDTH, f"too little ground seen (screenshots in {tmp_path})"
    assert np.nanstd(top_f[cols]) < 1.5  # flat ground: one level edge
    v_flat = float(np.nanmedian(top_f[cols]))  # the flat edge is z = 0, the centre row the view centre's height
    scale = (v_flat - HEIGHT / 2.0) / cz  # [px/m]
    x = cx + (cols - WIDTH / 2.0) / scale
    expected = v_flat - np.array([GROUND.height_m(float(xi)) for xi in x]) * scale
    assert np.ptp(top_u[cols]) > 0.8 * np.ptp(expected) > 8
    assert np.median(np.abs(top_u[cols] - expected)) < 3.0, "the ground's edge is not where the terrain is"
    box = img_u[5:50, 5:300]  # the readout: dark text in a light box at the top left
    assert np.count_nonzero(box.max(axis=2) < 0.35) > 150


@pytest.mark.skipif(CHROMIUM is None, reason="headless Chromium not installed (Debian: apt-get install chromium)")
def test_the_live_page_reads_out_the_newest_drawing(tmp_path: Path) -> None:
    robot = load_robot()
    with LiveViewer(robot) as viewer:
        viewer.show(robot.nominal_configuration(z=0.3), force=True, t_s=0.5, pitch_est_rad=0.0, strides=1)
        contacts = np.array([[0.05, -0.1175, 0.0]])
        q = robot.nominal_configuration(x=0.3, z=0.25, pitch=math.radians(2.5))
        assert viewer.show(q, contacts, force=True, t_s=0.75, pitch_est_rad=math.radians(2.25), strides=4)
        dom = _chromium(viewer.url, tmp_path / "profile", "--dump-dom").stdout
    found = re.search(r'<div id="kangaroo-readout"[^>]*>(.*?)</div>', dom, re.S)
    assert found, f"no readout box on the live page: {dom[-1500:]}"
    assert found.group(1) == "t = 0.750 s   stance   strides 4\npitch 2.50 deg   estimated 2.25 deg"
