"""The replay: the run's ground (the terrain the log records, drawn as its profile), a window of the run, and the
page's readout of time, phase, pitch and strides."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.model import load_robot
from kangaroo_pin.runlog import RunLogWriter, read_run_log
from kangaroo_pin.sim.terrain import SumOfSinesGround
from kangaroo_pin.terrain_io import terrain_definition
from kangaroo_pin.viz import ReplayError, write_replay_html
from kangaroo_pin.viz.readout import readout_frames
from kangaroo_pin.viz.scene import _profile_mesh, ground_profile_m

GROUND = SumOfSinesGround(0.01, (17.0, 10.3), (0.4, 2.0), ramp_start_m=-0.2, ramp_length_m=1.0)


def test_the_profile_follows_the_ground_and_faces_the_camera() -> None:
    x, h = ground_profile_m(GROUND, (-1.0, 2.0), 0.01)
    assert x[0] == -1.0 and x[-1] == 2.0 and np.diff(x).max() <= 0.01 + 1e-12
    np.testing.assert_allclose(h, [GROUND.height_m(float(xi)) for xi in x])
    assert np.all(h[x < -0.2] == 0.0) and np.ptp(h[x > 1.0]) > 0.01  # ramped in from 0.2 m behind the start
    verts, faces = _profile_mesh(x, h, 0.6, float(h.min()) - 0.02)
    assert verts.shape == (4 * len(x), 3) and faces.shape == (4 * (len(x) - 1), 3) and faces.max() < len(verts)
    normals = np.cross(verts[faces[:, 1]] - verts[faces[:, 0]], verts[faces[:, 2]] - verts[faces[:, 0]])
    top, front = normals[0::4], normals[2::4]
    assert (top[:, 2] > 0).all() and (front[:, 1] < 0).all()  # up, and towards the camera on -y (wound to face out)


def _log(path: Path, metadata: dict) -> Path:
    robot = load_robot()
    with RunLogWriter(path, {}, metadata=metadata) as log:
        for i in range(20):
            log.append("truth", {"t_s": 0.02 * i, "q": robot.nominal_configuration(x=0.02 * i)})
    return path


def test_the_replay_draws_the_logged_terrain(tmp_path: Path) -> None:
    uneven = _log(tmp_path / "uneven.h5", {"terrain": terrain_definition(GROUND)})
    flat = _log(tmp_path / "flat.h5", {})
    page = write_replay_html(uneven, tmp_path / "uneven.html", fps=10)
    assert page.terrain == "SumOfSinesGround"
    plain = write_replay_html(flat, tmp_path / "flat.html", fps=10)
    assert plain.terrain == "flat" and page.n_frames == plain.n_frames == 4
    assert page.path.stat().st_size > plain.path.stat().st_size  # the profile mesh is in the page


def test_the_replay_of_a_window(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = _log(tmp_path / "run.h5", {})  # 0 .. 0.38 s
    page = write_replay_html(log, tmp_path / "w.html", fps=10, start_s=0.1, end_s=0.3)
    assert page.start_time_s == 0.1 and page.n_frames == 3 and page.duration_s == pytest.approx(0.2)
    with pytest.raises(ReplayError, match="holds none of the run"):
        write_replay_html(log, tmp_path / "x.html", start_s=2.0)
    argv = ["replay", str(log), "--html", str(tmp_path / "c.html"), "--start", "0.2", "--fps", "10", "--json"]
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["start_time_s"] == 0.2 and out["n_frames"] == 2 and out["terrain"] == "flat"


def test_the_page_reads_out_time_phase_pitch_and_strides(tmp_path: Path) -> None:
    robot = load_robot()
    path = tmp_path / "hop.h5"
    with RunLogWriter(path, {}) as log:
        for i in range(50):
            t = 0.01 * i
            stance = 0.1 <= t < 0.2 or 0.35 <= t
            q = robot.nominal_configuration(x=0.01 * i, pitch=0.001 * i)
            log.append("truth", {"t_s": t, "q": q, "pitch_rad": 0.001 * i, "in_stance": stance})
            log.append("estimate", {"t_s": t, "pitch_rad": 0.001 * i + 0.0002})
        for t in (0.1, 0.35):
            log.event(t, "touchdown", "truth")
    run = read_run_log(path)
    frames = readout_frames(run, np.array([0.0, 0.15, 0.3, 0.4]))
    assert frames["phase"] == ["flight", "stance", "flight", "stance"] and frames["strides"] == [0, 0, 0, 1]
    assert frames["pitch_deg"][1] == pytest.approx(np.degrees(0.015), abs=0.01)
    assert frames["pitch_est_deg"][1] == pytest.approx(np.degrees(0.0152), abs=0.01)
    page = write_replay_html(path, tmp_path / "hop.html", fps=20)
    html = page.path.read_text()
    assert 'box.id = "kangaroo-readout"' in html and html.count('"stance"') >= 1
    assert '"strides":[0,0,0' in html
