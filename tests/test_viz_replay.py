"""Replay pages: written, self-contained (no network scripts), carrying the animation; no server left behind."""

from __future__ import annotations

import os
import re
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.runlog import RunLogWriter
from kangaroo_pin.viz import ReplayError, write_replay_html
from kangaroo_pin.viz._server import child_server_pids as meshcat_servers_of
from kangaroo_pin.viz.synthetic import write_synthetic_log


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory, robot) -> Path:
    d = tmp_path_factory.mktemp("runs") / "hop"
    write_synthetic_log(d / "log.h5", robot=robot, duration_s=0.6)
    return d


def test_replay_page_is_self_contained(run_dir: Path, tmp_path: Path, robot) -> None:
    assert meshcat_servers_of(os.getpid()) == []
    page = write_replay_html(run_dir, tmp_path / "out" / "replay.html", robot=robot, fps=25)
    assert meshcat_servers_of(os.getpid()) == []  # the server it started is gone
    html = page.path.read_text()
    assert page.path == tmp_path / "out" / "replay.html"
    assert page.n_frames == 16 and page.duration_s == pytest.approx(0.6) and page.camera == "fixed"
    # no network: every <script> is inline, no http(s) src/href anywhere in tags
    assert re.search(r"<script[^>]*\bsrc\s*=", html, re.I) is None
    assert re.search(r"""<(link|img|iframe)[^>]*(src|href)\s*=\s*["']?https?:""", html, re.I) is None
    assert "MeshCat.Viewer" in html and "window.kangarooReplay" in html
    # meshcat's data: fetch()es were made synchronous and ordered; one command per scene element at least
    assert 'fetch("data:' not in html
    n_cmds = html.count('_kpB64("')
    assert n_cmds > 60  # 46 robot geometries + ground + ticks + contacts + camera + animation
    assert "kangaroo-pin replay" in html


def test_replay_follow_camera_and_errors(tmp_path: Path, robot) -> None:
    log = write_synthetic_log(tmp_path / "long.h5", robot=robot, duration_s=0.5, rate_hz=100.0, speed_m_per_s=4.0)
    page = write_replay_html(log, tmp_path / "long.html", robot=robot, fps=10)
    assert page.camera == "follow"  # 2 m of travel > FOLLOW_SPAN_M
    with RunLogWriter(tmp_path / "empty.h5", {}) as w:
        w.append("estimate", {"t_s": 0.0, "pitch_rad": 0.0})
    with pytest.raises(ReplayError, match="no 'truth' channel"):
        write_replay_html(tmp_path / "empty.h5", tmp_path / "x.html", robot=robot)
    with RunLogWriter(tmp_path / "wrong.h5", {}) as w:
        w.append("truth", {"t_s": 0.0, "q": np.zeros(5)})
    with pytest.raises(ReplayError, match="5 columns"):
        write_replay_html(tmp_path / "wrong.h5", tmp_path / "x.html", robot=robot)
    with RunLogWriter(tmp_path / "blowup.h5", {}) as w:  # a run that diverged: replayed up to the last finite q
        for i in range(10):
            q = robot.nominal_configuration(x=0.01 * i)
            if i >= 6:
                q[1] = np.nan
            w.append("truth", {"t_s": 0.1 * i, "q": q})
    page = write_replay_html(tmp_path / "blowup.h5", tmp_path / "blowup.html", robot=robot, fps=10)
    assert page.n_frames == 6 and page.duration_s == pytest.approx(0.5)
    with pytest.raises(ReplayError, match="camera"):
        write_replay_html(log, tmp_path / "x.html", robot=robot, camera="overhead")
    assert not (tmp_path / "x.html").exists()
    assert meshcat_servers_of(os.getpid()) == []
