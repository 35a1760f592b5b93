"""``kangaroo replay``: a run directory or a .h5 file in, one self-contained page out, no server left."""

from __future__ import annotations

import json
import os
from pathlib import Path

from kangaroo_pin.cli import main
from kangaroo_pin.viz._server import child_server_pids as meshcat_servers_of
from kangaroo_pin.viz.synthetic import write_synthetic_log


def test_replay_cli(tmp_path: Path, capsys) -> None:
    run = tmp_path / "runs" / "hop"
    write_synthetic_log(run / "log.h5", duration_s=0.4, rate_hz=200.0)
    assert main(["replay", str(run), "--html", str(tmp_path / "out.html"), "--fps", "20", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)  # stdout is pure JSON: meshcat's URL banner is swallowed
    assert out["html_path"] == str(tmp_path / "out.html") and out["n_frames"] == 9 and out["camera"] == "fixed"
    assert (tmp_path / "out.html").stat().st_size == out["size_bytes"]
    assert main(["replay", str(run / "log.h5")]) == 0  # default page next to the log
    assert (run / "replay.html").is_file()
    assert meshcat_servers_of(os.getpid()) == []
    assert main(["replay", str(tmp_path / "nope")]) == 2
    assert "no such file or directory" in capsys.readouterr().err


def test_max_frames_bounds_the_page(tmp_path: Path, capsys) -> None:
    from kangaroo_pin.commands import viz as viz_command
    from kangaroo_pin.viz import replay

    assert viz_command.MAX_FRAMES == replay.MAX_FRAMES  # the CLI's bound is the page writer's
    run = tmp_path / "hop"
    write_synthetic_log(run / "log.h5", duration_s=2.0, rate_hz=200.0)
    sizes = {}
    for n in (6, 60):
        argv = ["replay", str(run), "--html", str(tmp_path / f"{n}.html"), "--max-frames", str(n), "--json"]
        assert main(argv) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["n_frames"] <= n and abs(out["duration_s"] - 2.0) < 1e-9 and "replayed at" in out["note"]
        sizes[n] = out["size_bytes"]
    assert 0.5 * 54 * 6000 < sizes[60] - sizes[6] < 2 * 54 * 6000  # about 6 kB a frame
    assert main(["replay", str(run), "--max-frames", "1"]) == 2
    assert "--max-frames" in capsys.readouterr().err


def test_run_view_json_keeps_stdout_for_the_json(tmp_path: Path, capsys) -> None:
    argv = ["run", "--strides", "1", "--out", str(tmp_path / "r"), "--no-plots", "--view", "--fast", "--no-keep"]
    assert main([*argv, "--json"]) == 0
    captured = capsys.readouterr()
    out = json.loads(captured.out)  # the viewer's URL is not on stdout
    assert out["schema"] == "kangaroo.run/2" and out["strides_completed"] == 1
    assert "meshcat: http://127.0.0.1:" in captured.err
    assert meshcat_servers_of(os.getpid()) == []  # --no-keep: closed when the run ended
