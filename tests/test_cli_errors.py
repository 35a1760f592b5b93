"""The CLI on bad input, interruption and closed pipes: one clean line and exit 2 for bad input, 1 for a failed
run, 130 / 143 on SIGINT / SIGTERM with the log closed as interrupted and its path printed; nothing written or
replaced on the way."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.cli import main
from kangaroo_pin.commands.run import default_run_dir
from kangaroo_pin.runlog import RunLogError, RunLogWriter, read_run_log


@pytest.fixture
def real_run(tmp_path: Path) -> Path:
    """A small run directory holding a log that is not a --demo log."""
    run = tmp_path / "real"
    with RunLogWriter(run / "log.h5", {"seed": 5}) as log:
        for i in range(50):
            log.append("truth", {"t_s": i * 0.002, "q": np.zeros(9)})
    return run


def _one_clean_line(err: str) -> str:
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_bare_kangaroo_prints_help_and_runs_nothing(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    assert main([]) == 2
    assert "<noun>" in capsys.readouterr().out and not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["run", "--seed", "-1"], "--seed: -1 is outside the valid range [0, 4294967295]"),
        (["run", "--strides", "0"], "--strides: 0 is outside the valid range"),
        (["run", "--alpha", "nan"], "--alpha: nan deg is outside the valid range [0.0, 90.0] deg"),
        (["run", "--alpha", "10"], "--alpha [deg] = 10 is outside the gait database's coverage 20..70"),
        (["rslip", "fixed-points", "--n-betas", "1"], "--n-betas: 1 is outside the valid range [2, 10000]"),
        (["rslip", "fixed-points", "--beta-min", "60", "--beta-max", "20"], "must be below --beta-max"),
        (["replay", "--demo", "--demo-duration", "-1"], "--demo-duration: -1 s is outside the valid range"),
        (["replay", "--demo", "--fps", "1e6"], "--fps: 1e6 1/s is outside the valid range (0.0, 240.0]"),
        (["sim", "drop", "--duration", "1e9"], "--duration: 1e9 s is outside the valid range (0.0, 60.0] s"),
        (["sim", "drop", "--duration", "-1"], "--duration: -1 s is outside the valid range"),
        (["database", "show", "--alpha", "nan"], "--alpha: nan deg is outside the valid range"),
        (["database", "show", "--speed", "9"], "pass --clamp"),
        (["sweep", "check", "--workers", "-1"], "--workers: -1 is outside the valid range"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(tmp_path: Path, monkeypatch, capsys, argv: list[str], says: str) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert says in _one_clean_line(capsys.readouterr().err)
    assert not (tmp_path / "runs").exists()  # no stub log left behind


@pytest.mark.parametrize("dpi", ["0", "20000"])
def test_plot_bounds_and_unwritable_out(real_run: Path, tmp_path: Path, capsys, dpi: str) -> None:
    assert main(["plot", str(real_run), "--dpi", dpi]) == 2
    assert "--dpi" in _one_clean_line(capsys.readouterr().err)
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["plot", str(real_run), "--out", str(blocker / "figs")]) == 2
    assert "cannot write the figures" in _one_clean_line(capsys.readouterr().err)


def test_model_urdf_on_a_binary_file(tmp_path: Path, capsys) -> None:
    binary = tmp_path / "robot.urdf"
    binary.write_bytes(bytes(range(256)) * 8)
    assert main(["model", "--urdf", str(binary)]) == 2
    assert "not a text file" in _one_clean_line(capsys.readouterr().err)


def test_replay_demo_never_replaces_a_real_log(real_run: Path, capsys) -> None:
    before = (real_run / "log.h5").read_bytes()
    assert main(["replay", str(real_run), "--demo"]) == 2
    assert "holds a real run's log" in _one_clean_line(capsys.readouterr().err)
    assert (real_run / "log.h5").read_bytes() == before


def test_default_run_directories_are_unique_within_a_second(tmp_path: Path) -> None:
    dirs = {default_run_dir("closed-loop", tmp_path) for _ in range(5)}
    assert len(dirs) == 5 and all(d.is_dir() for d in dirs)


def test_overwrite_removes_the_old_figures(tmp_path: Path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["run", "--strides", "1", "--out", str(out), "--no-plots", "--json"]) == 0
    (out / "pitch.png").write_bytes(b"an old figure")
    (out / "replay.html").write_text("an old replay")
    assert main(["run", "--strides", "1", "--out", str(out), "--no-plots", "--json"]) == 2  # exists: refused
    assert "--overwrite" in capsys.readouterr().err and (out / "pitch.png").exists()
    assert main(["run", "--strides", "1", "--seed", "3", "--out", str(out), "--no-plots", "--overwrite", "--json"]) == 0
    assert not (out / "pitch.png").exists() and not (out / "replay.html").exists()
    assert read_run_log(out).config["seed"] == 3


def _kangaroo(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "kangaroo_pin.cli", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, **kw
    )


def _flushed_truth_rows(log: Path) -> int:
    """Rows of the truth channel a running writer has flushed so far (0 before its log is in place)."""
    if not log.exists():
        return 0
    try:
        return len(read_run_log(log).channels.get("truth", {}).get("t_s", []))
    except RunLogError:  # caught mid-flush: look again
        return 0


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_an_interrupted_run_closes_its_log_and_says_where(tmp_path: Path, signum: int, code: int) -> None:
    out = tmp_path / "run"
    proc = _kangaroo("run", "--strides", "1000", "--out", str(out), "--no-plots")
    try:
        deadline = time.monotonic() + 120
        while not _flushed_truth_rows(out / "log.h5"):  # in place once the run recorded something
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(signum)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == code
    text = err.decode()
    assert "Traceback" not in text and f"its log up to the last flush: {out / 'log.h5'}" in text
    run = read_run_log(out)
    assert run.status == "interrupted" and len(run.channel("truth")["t_s"]) > 0


def test_a_closed_pipe_is_not_a_traceback() -> None:
    proc = _kangaroo("model", "show", "--json")
    assert proc.stdout is not None
    proc.stdout.close()  # `kangaroo model show --json | head -0`
    _, err = proc.communicate(timeout=60)
    assert b"Traceback" not in err and b"BrokenPipeError" not in err
    assert proc.returncode == 1


def test_a_run_whose_log_cannot_be_written_exits_1(tmp_path: Path, monkeypatch, capsys) -> None:
    from kangaroo_pin import runlog

    def full(self, n_bytes: int) -> None:
        self._stop_writing("the disk is full (No space left on device)")

    monkeypatch.setattr(runlog.RunLogWriter, "_reserve", full)
    assert main(["run", "--strides", "1", "--out", str(tmp_path / "r"), "--no-plots", "--json"]) == 1
    assert "the disk is full" in _one_clean_line(capsys.readouterr().err)
    assert os.listdir(tmp_path / "r") == []


def test_a_long_run_is_replayed_within_max_frames(tmp_path: Path) -> None:
    from kangaroo_pin.viz import write_replay_html
    from kangaroo_pin.viz.synthetic import write_synthetic_log

    log = write_synthetic_log(tmp_path / "run" / "log.h5", duration_s=4.0, rate_hz=100.0)
    page = write_replay_html(log, tmp_path / "r.html", fps=50.0, max_frames=41)
    assert page.n_frames == 41 and page.fps == pytest.approx(10.0) and "replayed at 10 fps" in page.note
    assert write_replay_html(log, tmp_path / "s.html", fps=5.0, max_frames=41).note == ""


def test_plot_removes_an_earlier_figure_it_does_not_redraw(tmp_path: Path, capsys) -> None:
    run = tmp_path / "run"
    with RunLogWriter(run / "log.h5", {}) as log:  # pitch only: no q, so no joints.png or com_path.png
        for i in range(50):
            log.append("truth", {"t_s": i * 0.002, "pitch_rad": 0.01 * i})
    (run / "figures").mkdir()
    (run / "figures" / "joints.png").write_bytes(b"an earlier run's figure")
    assert main(["plot", str(run), "--json"]) == 0
    assert (run / "figures" / "pitch.png").is_file() and not (run / "figures" / "joints.png").exists()
    assert "removed the earlier file" in capsys.readouterr().out
