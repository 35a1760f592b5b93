"""Memory of logging, plotting and replaying a long run: a closed-loop run of 1,000 strides (default), logged and
unlogged, then `plot_run` and `write_replay_html` of its log, each in its own process.

Figures: the resident memory (RSS) of the run process after its first 10 % of simulated strides and at the end
(growth = end - 10 %), logged and unlogged; the log's size; the peak RSS of plotting and of replaying the log, and
the RSS those processes had before reading it (their imports). With ``--baseline DIR`` the same children also run
with ``PYTHONPATH=DIR`` (a checkout of other code, e.g. ``git worktree add /tmp/base main``), for a before/after
table in one run.

Writes benchmarks/results/runlog.json and prints it.  Run:  python benchmarks/bench_runlog.py [--strides 1000]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from _results import write_results

_HERE = Path(__file__).resolve()


def _rss_mb() -> float:
    """This process's resident memory [MB] (Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 1e6


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3  # Linux: kB


def child_run(strides: int, log_dir: str | None) -> dict:
    """One experiment, sampling RSS every 0.2 s: the RSS at 10 % of the run's wall time and at its end [MB]."""
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    samples: list[tuple[float, float]] = []
    done = threading.Event()

    def sample() -> None:
        while not done.is_set():
            samples.append((time.perf_counter(), _rss_mb()))
            time.sleep(0.2)

    t0 = time.perf_counter()
    thread = threading.Thread(target=sample, daemon=True)
    thread.start()
    result = run_experiment(ExperimentConfig(strides=strides), log_dir, progress=False)
    done.set()
    thread.join()
    t1 = time.perf_counter()
    at_10 = next(r for t, r in samples if t >= t0 + 0.1 * (t1 - t0))
    end = _rss_mb()
    return {
        "strides_completed": result.strides_completed,
        "wall_time_s": t1 - t0,
        "rss_at_10_percent_mb": at_10,
        "rss_end_mb": end,
        "rss_growth_mb": end - at_10,
    }


def child_plot(log: str, out: str) -> dict:
    from kangaroo_pin.plots import plot_run

    before = _rss_mb()
    t0 = time.perf_counter()
    paths = plot_run(log, out, notes=[])
    return {
        "figures": len(paths),
        "time_s": time.perf_counter() - t0,
        "rss_before_mb": before,
        "peak_mb": _peak_rss_mb(),
    }


def child_replay(log: str, out: str) -> dict:
    from kangaroo_pin.viz import write_replay_html

    before = _rss_mb()
    t0 = time.perf_counter()
    page = write_replay_html(log, out, fps=50.0)
    return {
        "frames": page.n_frames,
        "fps": page.fps,
        "page_mb": Path(out).stat().st_size / 1e6,
        "time_s": time.perf_counter() - t0,
        "rss_before_mb": before,
        "peak_mb": _peak_rss_mb(),
    }


def _child(kind: str, args: list[str], pythonpath: str | None) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath + os.pathsep + env.get("PYTHONPATH", "")
    cmd = [sys.executable, str(_HERE), "--child", kind, *args]
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    if proc.returncode != 0:
        raise SystemExit(f"{kind} child failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def measure(strides: int, pythonpath: str | None, work: Path) -> dict:
    """The figures of one code tree (``pythonpath``; None: this one)."""
    log_dir = work / "run"
    _child("run", ["2", ""], pythonpath)  # compiles (or loads) the tree's numba kernels: not part of the figures
    logged = _child("run", [str(strides), str(log_dir)], pythonpath)
    unlogged = _child("run", [str(strides), ""], pythonpath)
    log = str(log_dir / "log.h5")
    plot = _child("plot", [log, str(work / "figures")], pythonpath)
    replay = _child("replay", [log, str(work / "replay.html")], pythonpath)
    return {
        "logged_run": logged,
        "unlogged_run": unlogged,
        "log_mb": Path(log).stat().st_size / 1e6,
        "logging_growth_mb": logged["rss_growth_mb"] - unlogged["rss_growth_mb"],
        "plot": plot,
        "replay": replay,
    }


def main() -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--strides", type=int, default=1000, help="strides of the closed-loop run (default 1000)")
    ap.add_argument("--baseline", default=None, metavar="DIR", help="also measure the code tree in DIR")
    ap.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        kind, rest = args.child[0], args.child[1:]
        fig = (
            child_run(int(rest[0]), rest[1] or None)
            if kind == "run"
            else child_plot(*rest)
            if kind == "plot"
            else child_replay(*rest)
        )
        print(json.dumps(fig))
        return fig
    result: dict = {"strides": args.strides, "machine": platform.machine(), "python": platform.python_version()}
    with tempfile.TemporaryDirectory(prefix="bench_runlog_") as tmp:
        result["this_tree"] = measure(args.strides, None, Path(tmp) / "this")
        if args.baseline:
            result["baseline"] = {"tree": args.baseline, **measure(args.strides, args.baseline, Path(tmp) / "base")}
    return write_results("runlog", result)


if __name__ == "__main__":
    main()
