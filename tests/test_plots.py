"""The standard figure set: all figures from a full log, skipped-with-a-note for missing channels, stance bands."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.model import load_robot
from kangaroo_pin.plots import FIGURES, plot_run, stance_intervals
from kangaroo_pin.runlog import RunLogWriter, read_run_log
from kangaroo_pin.viz.synthetic import write_synthetic_log


@pytest.fixture(scope="module")
def robot():
    return load_robot()


@pytest.fixture(scope="module")
def full_log(tmp_path_factory, robot) -> Path:
    return write_synthetic_log(tmp_path_factory.mktemp("run") / "log.h5", robot=robot, duration_s=0.9)


def _png(path: Path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"), dtype=float) / 255.0


def test_full_figure_set(full_log: Path, tmp_path: Path, robot) -> None:
    notes: list[str] = []
    paths = plot_run(full_log, tmp_path / "figs", robot=robot, notes=notes)
    assert [p.name for p in paths] == list(FIGURES) and notes == []
    for p in paths:
        img = _png(p)
        assert img.shape[0] > 300 and img.shape[1] > 600
        assert (img.std(axis=2) > 0.1).sum() > 2000  # coloured curves/bands, not a blank canvas
    # stance bands are drawn in the band colour on the time plots
    band = np.array([0xF4, 0xC2, 0x7A]) / 255.0
    blended = 0.35 * band + 0.65  # alpha 0.35 over white
    pitch = _png(tmp_path / "figs" / "pitch.png")
    assert (np.abs(pitch - blended).max(axis=2) < 0.03).sum() > 5000


def test_stance_intervals_from_events_or_in_stance(full_log: Path, tmp_path: Path) -> None:
    run = read_run_log(full_log)
    iv = stance_intervals(run)
    assert len(iv) == 3
    assert iv[0][0] == pytest.approx(0.0) and iv[0][1] == pytest.approx(0.14)
    assert iv[1][0] == pytest.approx(0.4) and iv[2][0] == pytest.approx(0.8)
    # the same bands from truth/in_stance when no events were logged
    with RunLogWriter(tmp_path / "noev.h5", {}) as w:
        for k, t in enumerate(run.channels["truth"]["t_s"]):
            w.append("truth", {"t_s": t, "in_stance": bool(run.channels["truth"]["in_stance"][k])})
    iv2 = stance_intervals(read_run_log(tmp_path / "noev.h5"))
    assert len(iv2) == 3 and all(abs(a[0] - b[0]) < 0.003 and abs(a[1] - b[1]) < 0.003 for a, b in zip(iv, iv2))


def test_missing_channels_are_skipped_with_notes(tmp_path: Path, robot) -> None:
    with RunLogWriter(tmp_path / "est.h5", {}) as w:  # only an estimate: pitch figure only
        for i in range(50):
            w.append("estimate", {"t_s": i * 0.01, "pitch_rad": 0.01 * i})
    notes: list[str] = []
    paths = plot_run(tmp_path / "est.h5", tmp_path / "a", robot=robot, notes=notes)
    assert [p.name for p in paths] == ["pitch.png"]
    assert any("joints.png skipped" in n for n in notes) and any("com_path.png skipped" in n for n in notes)
    assert any("no phase bands" in n for n in notes)
    with RunLogWriter(tmp_path / "empty.h5", {}):
        pass
    notes = []
    assert plot_run(tmp_path / "empty.h5", tmp_path / "b", robot=robot, notes=notes) == []
    assert any("pitch.png skipped" in n for n in notes)
    with RunLogWriter(tmp_path / "q.h5", {}) as w:  # truth q only: pitch from q, joints, COM from the model
        q = robot.nominal_configuration(z=0.25, pitch=0.1)
        for i in range(20):
            w.append("truth", {"t_s": i * 0.01, "q": q})
    notes = []
    paths = plot_run(tmp_path / "q.h5", tmp_path / "c", robot=robot, notes=notes)
    assert [p.name for p in paths] == list(FIGURES)


def test_plot_cli(full_log: Path, tmp_path: Path, capsys) -> None:
    assert main(["plot", str(full_log.parent), "--out", str(tmp_path / "o"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [Path(p).name for p in out["figure_paths"]] == list(FIGURES)
    assert all(Path(p).is_file() for p in out["figure_paths"])
    assert main(["plot", str(tmp_path / "missing")]) == 2
    assert "no such file or directory" in capsys.readouterr().err


def test_failure_events_are_marked(tmp_path: Path, robot) -> None:
    def red_columns(path: Path) -> int:
        img = _png(path)
        red = (img[..., 0] > 0.9) & (img[..., 1] < 0.15) & (img[..., 2] < 0.15)
        return int((red.sum(axis=0) > 40).sum())  # columns holding a tall red line

    for name, fail in (("ok", False), ("failed", True)):
        with RunLogWriter(tmp_path / f"{name}.h5", {}) as w:
            for i in range(100):
                w.append("truth", {"t_s": i * 0.01, "pitch_rad": 0.002 * i})
            if fail:
                w.event(0.5, "failure", "pitch beyond 60 deg")
        plot_run(tmp_path / f"{name}.h5", tmp_path / name, robot=robot, notes=[])
    assert red_columns(tmp_path / "ok" / "pitch.png") == 0
    assert red_columns(tmp_path / "failed" / "pitch.png") >= 1
