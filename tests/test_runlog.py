"""Run logs: round trip, crash safety (SIGKILL'd writer), schema and path errors, overwrite protection."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

from kangaroo_pin import __version__
from kangaroo_pin.runlog import (
    FORMAT_VERSION,
    RunLogError,
    RunLogExistsError,
    RunLogSchemaError,
    RunLogWriter,
    read_run_log,
    resolve_log_path,
)

CONFIG = {"duration_s": 1.5, "seed": 7, "controller": {"rate_hz": 500, "gains": [1.0, 2.5]}, "name": "demo"}


def _q(t: float) -> np.ndarray:
    return np.array([0.5 * t, 0.2 + 0.05 * np.sin(10 * t), 0.1 * t, 0.3, 0.0, -0.3, 0.0, 0.78])


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "runs" / "demo" / "log.h5"
    with RunLogWriter(path, CONFIG, flush_every=7) as log:
        for i in range(100):
            t = i * 0.002
            log.append("truth", {"t_s": t, "q": _q(t), "pitch_rad": 0.1 * t, "in_stance": i % 20 < 10, "phase": i % 4})
            if i % 2 == 0:
                log.append("estimate", {"t_s": t, "pitch_rad": 0.1 * t + 0.01})
        log.event(0.05, "touchdown", "both")
        log.event(0.09, "liftoff", "both")
        log.set_summary({"hops": 1, "max_pitch_error_rad": 0.01})
    run = read_run_log(path.parent)  # the run directory
    assert run.path == path
    assert run.config == CONFIG
    assert run.software_version == __version__
    assert run.summary == {"hops": 1, "max_pitch_error_rad": 0.01}
    assert run.status == "complete"
    assert set(run.channels) == {"truth", "estimate", "events"}
    tr = run.channel("truth")
    assert tr["t_s"].shape == (100,) and tr["q"].shape == (100, 8)
    np.testing.assert_allclose(tr["q"][37], _q(37 * 0.002))
    assert tr["in_stance"].dtype == np.bool_ and tr["in_stance"][:10].all() and not tr["in_stance"][10:20].any()
    assert tr["phase"].dtype == np.int64 and list(tr["phase"][:5]) == [0, 1, 2, 3, 0]
    assert run.channel("estimate")["pitch_rad"].shape == (50,)
    assert run.events() == [(0.05, "touchdown", "both"), (0.09, "liftoff", "both")]
    # standard tools read it: plain h5py, the documented layout
    with h5py.File(path, "r") as f:
        assert json.loads(f.attrs["config_json"]) == CONFIG
        assert f["channels/truth"].attrs["n_records"] == 100
        assert f["channels/truth/q"].chunks is not None and f["channels/truth/q"].maxshape == (None, 8)
        assert list(f["channels/events/kind"].asstr()[:]) == ["touchdown", "liftoff"]
        assert f.attrs["format_version"] == FORMAT_VERSION == 3
    assert run.format_version == FORMAT_VERSION
    meta = read_run_log(path, channels=False)  # the attributes only
    assert meta.channels == {} and meta.config == CONFIG and meta.summary == run.summary


def test_exception_in_block_marks_failed_and_keeps_data(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    with pytest.raises(ZeroDivisionError):
        with RunLogWriter(path, CONFIG) as log:
            log.append("truth", {"t_s": 0.0, "q": _q(0.0)})
            log.append("truth", {"t_s": 0.1, "q": _q(0.1)})
            raise ZeroDivisionError("simulated crash")
    run = read_run_log(path)
    assert run.status == "failed" and "ZeroDivisionError" in run.error
    assert run.channel("truth")["q"].shape == (2, 8)


_WRITER = textwrap.dedent("""
    import sys, time
    import numpy as np
    from kangaroo_pin.runlog import RunLogWriter
    path = sys.argv[1]
    with RunLogWriter(path, {"seed": 3}, flush_every=25, flush_interval_s=0.05) as log:
        i = 0
        while True:
            t = i * 0.002
            log.append("truth", {"t_s": t, "q": np.full(8, float(i)), "pitch_rad": 0.001 * i})
            if i % 10 == 0:
                log.append("sensors", {"t_s": t, "ir_m": np.array([0.1, 0.2]) * i})
            if i % 100 == 0:
                log.event(t, "touchdown", "left")
            if i == 500:
                print("ready", flush=True)
            i += 1
""")


@pytest.mark.parametrize("extra_delay_s", [0.0, 0.137, 0.31])
def test_sigkill_mid_run_leaves_a_readable_log(tmp_path: Path, extra_delay_s: float) -> None:
    script = tmp_path / "writer.py"
    script.write_text(_WRITER)
    path = tmp_path / "killed.h5"
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        line = proc.stdout.readline()
        assert line.strip() == b"ready", proc.stderr.read().decode()
        time.sleep(extra_delay_s)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    run = read_run_log(path)
    assert run.status == "running"  # the writer never closed it
    assert run.config == {"seed": 3}
    tr = run.channel("truth")
    n = tr["t_s"].shape[0]
    assert n >= 500
    # every committed row is whole and right, not zeros or garbage from an interrupted write
    np.testing.assert_array_equal(tr["q"], np.repeat(np.arange(n, dtype=float)[:, None], 8, axis=1))
    np.testing.assert_allclose(tr["t_s"], np.arange(n) * 0.002)
    assert tr["pitch_rad"].shape == (n,)
    s = run.channel("sensors")
    np.testing.assert_allclose(s["ir_m"][:, 1], 0.2 * 10 * np.arange(s["t_s"].shape[0]))
    assert len(run.events()) >= 6 and all(k == "touchdown" for _, k, _ in run.events())


def test_refuses_to_overwrite_unless_asked(tmp_path: Path) -> None:
    path = tmp_path / "log.h5"
    with RunLogWriter(path, {"a": 1}) as log:
        log.append("truth", {"t_s": 0.0, "x_m": 1.0})
    with pytest.raises(RunLogExistsError, match="overwrite"):
        RunLogWriter(path, {"a": 2})
    assert read_run_log(path).config == {"a": 1}
    with RunLogWriter(path, {"a": 2}, overwrite=True):
        pass
    run = read_run_log(path)
    assert run.config == {"a": 2} and run.channels == {}


def test_bad_paths_give_clear_errors(tmp_path: Path) -> None:
    with pytest.raises(RunLogError, match="no such file or directory"):
        read_run_log(tmp_path / "nope")
    with pytest.raises(RunLogError, match="holds no log.h5"):
        read_run_log(tmp_path)
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5")
    with pytest.raises(RunLogError, match="not a readable HDF5 file"):
        read_run_log(junk)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1
    with pytest.raises(RunLogError, match="not a kangaroo-pin run log"):
        read_run_log(other)
    with pytest.raises(RunLogError, match="is a directory"):
        RunLogWriter(tmp_path, {})
    blocker = tmp_path / "file"
    blocker.write_text("")
    with pytest.raises(RunLogError, match="cannot create the directory"):
        RunLogWriter(blocker / "run" / "log.h5", {})
    assert resolve_log_path(other) == other


def test_schema_errors(tmp_path: Path) -> None:
    with RunLogWriter(tmp_path / "log.h5", {}) as log:
        log.append("truth", {"t_s": 0.0, "q": np.zeros(3)})
        with pytest.raises(RunLogSchemaError, match=r"expected shape \(3,\)"):
            log.append("truth", {"t_s": 0.1, "q": np.zeros(4)})
        with pytest.raises(RunLogSchemaError, match=r"missing \['q'\]"):
            log.append("truth", {"t_s": 0.1})
        with pytest.raises(RunLogSchemaError, match="must not decrease"):
            log.append("truth", {"t_s": -1.0, "q": np.zeros(3)})
        with pytest.raises(RunLogSchemaError, match="t_s"):
            log.append("command", {"tau_nm": 1.0})
        with pytest.raises(RunLogError, match="channel name"):
            log.append("bad name", {"t_s": 0.0})
        with pytest.raises(RunLogSchemaError, match="numbers"):
            log.append("misc", {"t_s": 0.0, "obj": object()})
        with pytest.raises(RunLogError, match="JSON"):
            log.set_summary({"x": object()})
    with pytest.raises(RunLogError, match="JSON"):
        RunLogWriter(tmp_path / "b.h5", {"x": object()})


_HOLDER = textwrap.dedent("""
    import sys, time
    from kangaroo_pin.runlog import RunLogWriter
    log = RunLogWriter(sys.argv[1], {"live": True})
    for i in range(30):
        log.append("truth", {"t_s": i * 0.01, "x_m": float(i)})
    log.flush()
    log.append("truth", {"t_s": 1.0, "x_m": -1.0})  # buffered, not flushed: invisible to readers
    print("ready", flush=True)
    time.sleep(60)
""")


def test_read_while_a_run_is_in_progress(tmp_path: Path) -> None:
    script = tmp_path / "holder.py"
    script.write_text(_HOLDER)
    path = tmp_path / "live.h5"
    proc = subprocess.Popen([sys.executable, str(script), str(path)], stdout=subprocess.PIPE)
    try:
        assert proc.stdout.readline().strip() == b"ready"
        run = read_run_log(path)  # the writer holds the HDF5 lock
        assert run.status == "running" and run.config == {"live": True}
        np.testing.assert_array_equal(run.channel("truth")["x_m"], np.arange(30.0))
    finally:
        proc.kill()
        proc.wait()


def test_buffered_events_wait_for_the_regular_flush(tmp_path: Path) -> None:
    """events_at_once=False: an event is buffered like a row and written with the next flush (here the 10th
    record); with the default, at once."""
    for at_once in (True, False):
        path = tmp_path / f"events_{at_once}.h5"
        with RunLogWriter(path, CONFIG, flush_every=10, flush_interval_s=3600.0, events_at_once=at_once) as log:
            log.append("truth", {"t_s": 0.0, "q": _q(0.0)})
            log.event(0.0, "touchdown", "left")
            events = log._channels["events"]
            assert events.n_written == (1 if at_once else 0)
            if not at_once:
                for i in range(1, 9):
                    log.append("truth", {"t_s": i * 0.002, "q": _q(i * 0.002)})  # the 10th record: a flush
                assert events.n_written == 1 and log._channels["truth"].n_written == 9
        assert [e[1] for e in read_run_log(path).events()] == ["touchdown"]
