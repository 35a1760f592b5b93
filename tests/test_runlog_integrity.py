"""Run logs a user can trust: put in place atomically, never truncated by another run, kept on a full disk, fsync'd,
and reported as damaged when they are."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.runlog import RunLogError, RunLogExistsError, RunLogWriter, read_run_log


def _leftovers(directory: Path) -> list[str]:
    return [p.name for p in directory.iterdir() if p.name.endswith(".tmp")]


def test_a_log_is_in_place_only_once_it_recorded_something(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    log = RunLogWriter(path, {"run": 1})
    assert not path.exists() and not log.in_place  # started, nothing recorded yet
    log.append("truth", {"t_s": 0.0, "x_m": 1.0})
    log.flush()
    assert path.exists() and log.in_place and read_run_log(path).status == "running"
    log.close()
    assert read_run_log(path).channel("truth")["x_m"].tolist() == [1.0] and not _leftovers(tmp_path)


def test_a_run_that_fails_before_recording_leaves_nothing_and_keeps_the_old_log(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    with RunLogWriter(path, {"run": "good"}) as log:
        log.append("truth", {"t_s": 0.0, "x_m": 1.0})
    with pytest.raises(ValueError, match="bad seed"):
        with RunLogWriter(path, {"run": "bad"}, overwrite=True):
            raise ValueError("bad seed")  # what --seed -1 did: a 'failed' stub replaced the good run at bedc92d
    run = read_run_log(path)
    assert run.config == {"run": "good"} and run.status == "complete" and not _leftovers(tmp_path)
    with pytest.raises(ValueError):
        with RunLogWriter(tmp_path / "new" / "log.h5", {"run": "bad"}):
            raise ValueError("bad seed")
    assert not (tmp_path / "new" / "log.h5").exists() and not _leftovers(tmp_path / "new")


def test_two_runs_into_one_path_one_wins_and_the_other_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    a = RunLogWriter(path, {"run": "a"})
    b = RunLogWriter(path, {"run": "b"})  # both started before either recorded anything
    a.append("truth", {"t_s": 0.0, "x_m": 1.0})
    a.flush()
    b.append("truth", {"t_s": 0.0, "x_m": 2.0})
    with pytest.raises(RunLogExistsError, match="created by another run"):
        b.flush()
    a.append("truth", {"t_s": 0.1, "x_m": 3.0})
    a.close()
    run = read_run_log(path)
    assert run.config == {"run": "a"} and run.channel("truth")["x_m"].tolist() == [1.0, 3.0]
    assert not _leftovers(tmp_path)


_HOLDER = textwrap.dedent("""
    import sys, time
    from kangaroo_pin.runlog import RunLogWriter
    log = RunLogWriter(sys.argv[1], {"live": True})
    for i in range(30):
        log.append("truth", {"t_s": i * 0.01, "x_m": float(i)})
    log.flush()
    print("ready", flush=True)
    time.sleep(60)
""")


def test_overwrite_refuses_a_log_another_run_is_writing(tmp_path: Path) -> None:
    script, path = tmp_path / "holder.py", tmp_path / "live.h5"
    script.write_text(_HOLDER)
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == b"ready"
        with pytest.raises(RunLogError, match="being written by another run"):
            RunLogWriter(path, {"live": False}, overwrite=True)
        run = read_run_log(path)  # the live log was not truncated
        assert run.config == {"live": True} and len(run.channel("truth")["x_m"]) == 30
    finally:
        proc.kill()
        proc.wait()


def test_every_flush_is_fsynced(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    synced: list[int] = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (synced.append(fd), real(fd))[1])
    with RunLogWriter(tmp_path / "log.h5", {}, flush_every=10) as log:
        for i in range(35):
            log.append("truth", {"t_s": i * 0.01, "x_m": float(i)})
        assert len(synced) >= 3  # three flushes of ten records
    assert read_run_log(tmp_path / "log.h5").status == "complete"


_FILLER = textwrap.dedent("""
    import resource, signal, sys
    import numpy as np
    from kangaroo_pin.runlog import RunLogError, RunLogWriter
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (4_000_000, 4_000_000))  # the disk fills at 4 MB
    log = RunLogWriter(sys.argv[1], {"seed": 1}, flush_every=100)
    try:
        for i in range(10**6):
            log.append("truth", {"t_s": i * 0.002, "q": np.full(8, float(i)), "phase": "stance"})
    except RunLogError as exc:
        print(exc)
        sys.exit(1)
""")


def test_a_full_disk_keeps_what_was_flushed(tmp_path: Path) -> None:
    script, path = tmp_path / "filler.py", tmp_path / "log.h5"
    script.write_text(_FILLER)
    proc = subprocess.run([sys.executable, str(script), str(path)], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1, proc.stderr  # one clean error, not tracebacks and a segfault (exit 139 at bedc92d)
    assert "the disk is full" in proc.stdout and "keeps what was flushed" in proc.stdout and not proc.stderr
    run = read_run_log(path)
    assert run.status == "failed" and "disk is full" in run.error
    q = run.channel("truth")["q"]
    assert len(q) >= 5000  # everything flushed before the disk filled
    np.testing.assert_array_equal(q, np.repeat(np.arange(len(q), dtype=float)[:, None], 8, axis=1))
    assert set(run.channel("truth")["phase"]) == {"stance"}


def test_a_damaged_log_is_reported_as_damaged(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from kangaroo_pin.cli import main

    path = tmp_path / "run" / "log.h5"
    with RunLogWriter(path, {}) as log:
        for i in range(2000):
            log.append("truth", {"t_s": i * 0.002, "q": np.zeros(8)})
    size = path.stat().st_size
    with path.open("r+b") as f:
        f.truncate(size // 2)  # cut off mid-write
    with pytest.raises(RunLogError, match="damaged"):
        read_run_log(path)
    for cmd in (["plot", str(path.parent)], ["replay", str(path.parent)]):
        assert main(cmd) == 2
        err = capsys.readouterr().err
        assert "damaged" in err and "(none)" not in err and "Traceback" not in err


def test_unclosed_log_still_reads_with_its_channels(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    log = RunLogWriter(path, {}, flush_interval_s=1e-9)
    log.append("truth", {"t_s": 0.0, "x_m": 1.0})
    time.sleep(0.01)
    log.append("truth", {"t_s": 0.1, "x_m": 2.0})
    assert read_run_log(path).channel("truth")["x_m"].tolist() == [1.0, 2.0]
    log.close()


def test_reading_selected_fields_and_every_kth_row(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    with RunLogWriter(path, {}) as log:
        for i in range(1000):
            log.append("truth", {"t_s": i * 0.002, "q": np.full(3, float(i)), "big": np.zeros((6, 3))})
            log.append("estimate", {"t_s": i * 0.002, "pitch_rad": 0.1})
        for i in range(30):
            log.event(2.0 + i, "touchdown", "truth")
    run = read_run_log(path, fields={"truth": ["q"], "events": ["kind"]}, max_rows=100)
    assert set(run.channels) == {"truth", "events"} and set(run.channels["truth"]) == {"t_s", "q"}
    q = run.channels["truth"]["q"]
    assert len(q) == 100 and q[1, 0] == 10.0 and run.channels["truth"]["t_s"][1] == 10 * 0.002
    assert len(run.channels["events"]["kind"]) == 30  # the events are read whole
    assert len(read_run_log(path).channels["truth"]["big"]) == 1000
