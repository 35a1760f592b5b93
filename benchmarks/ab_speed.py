"""Controller tick and closed-loop real-time factor of this tree against another commit, in one run, as ratios.

    python benchmarks/ab_speed.py --base COMMIT [--rounds 3] [--seconds 2.0]

The machine's speed drifts by tens of percent between runs, so an absolute figure from another day says little.
This script checks ``COMMIT`` out into a temporary git worktree with its own virtual environment (the installed
dependencies shared, the package itself installed from the worktree), then alternates the two trees round by round
(base, this tree, base, this tree, ...), each round a fresh process running THIS tree's
``benchmarks/bench_controller.py`` functions (``tick_timings``, ``experiment_rtf``, ``reference_workload_us``: the
same measurement for both, through the public API both trees have) on that tree's package. The tick is timed in
wall and thread CPU time, each against the reference workload on the same clock (the 2 shared cores make wall time
swing; CPU time is steadier). It reports each tree's median over the rounds and the ratio this tree / base, and
the paired figures: ``paired_ticks``, every tick of two closed-loop runs timed in thread CPU time, replayed five
times per round, the minimum per tick over all replays and rounds of a tree, compared tick by tick, valid when
both trees ran the same ticks (their command checksums agree, as for a bit-identical change); and
``replayed_ticks``, the same on the sensor samples this tree recorded once (``bench_controller.record_samples``)
fed to each tree's controller, so the ticks pair up even when a change moves rounding and the closed loops part.
Contention only adds time, so these are the steadiest comparisons on a shared machine.

Writes benchmarks/results/ab_speed.json (or ``--name NAME``: NAME.json) and prints it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _results import write_results  # noqa: E402
from bench_controller import record_samples  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent

_PROBE = """
import json, sys, time
from pathlib import Path
sys.path.insert(0, {bench!r})
import kangaroo_pin
import bench_controller as b
assert kangaroo_pin.__file__.startswith({tree!r}), kangaroo_pin.__file__
ref, ref_cpu = b.reference_workload_us(), b.reference_workload_us(clock=time.thread_time)
tick = b.tick_timings(seconds={seconds!r}, seeds=2)
ref = 0.5 * (ref + b.reference_workload_us())
ref_cpu = 0.5 * (ref_cpu + b.reference_workload_us(clock=time.thread_time))
rtf = b.experiment_rtf()
paired, checksum = b.paired_tick_cpu_us()
replayed = b.replayed_tick_cpu_us(Path({samples!r}))
c = tick["tick_cpu_us"]
print("AB-RESULT " + json.dumps({{"reference_workload_us": ref, "reference_workload_cpu_us": ref_cpu,
    "tick_us_mean": tick["tick_us_mean"], "tick_us_median": tick["tick_us_median"], "tick_us_p99": tick["tick_us_p99"],
    "tick_cpu_us_mean": c["mean"], "tick_cpu_us_p99": c["p99"],
    "rtf_unlogged": rtf["unlogged"]["real_time_factor"], "rtf_logged": rtf["logged"]["real_time_factor"],
    "rtf_cpu_unlogged": rtf["unlogged"]["real_time_factor_cpu"],
    "rtf_cpu_logged": rtf["logged"]["real_time_factor_cpu"], "paired_tick_cpu_us": paired,
    "replayed_tick_cpu_us": replayed, "command_checksum_v": checksum}}))
"""

FIGURES = (
    "tick_us_mean",
    "tick_us_median",
    "tick_us_p99",
    "tick_over_reference",
    "tick_cpu_us_mean",
    "tick_cpu_us_p99",
    "tick_cpu_over_reference_cpu",
    "tick_cpu_p99_over_reference_cpu",
    "rtf_unlogged",
    "rtf_logged",
    "rtf_cpu_unlogged",
    "rtf_cpu_logged",
)


def _python_for(commit: str, workdir: Path) -> tuple[Path, Path]:
    """(python, tree) of ``commit`` checked out under ``workdir`` with the package installed there."""
    tree = workdir / "tree"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(tree), commit], check=True)
    env_dir = workdir / "venv"
    venv.EnvBuilder(system_site_packages=True, with_pip=True).create(env_dir)
    python = env_dir / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "-e", str(tree)], check=True, capture_output=True
    )
    return python, tree


def _measure(python: Path, tree: Path, seconds: float, samples: Path) -> dict[str, float]:
    code = _PROBE.format(
        bench=str(ROOT / "benchmarks"), tree=str(tree.resolve()), seconds=seconds, samples=str(samples)
    )
    out = subprocess.run(
        [str(python), "-c", code], check=True, capture_output=True, text=True, cwd=tempfile.gettempdir()
    )
    line = next(x for x in out.stdout.splitlines() if x.startswith("AB-RESULT "))
    r = json.loads(line[len("AB-RESULT ") :])
    r["tick_over_reference"] = r["tick_us_mean"] / r["reference_workload_us"]
    r["tick_cpu_over_reference_cpu"] = r["tick_cpu_us_mean"] / r["reference_workload_cpu_us"]
    r["tick_cpu_p99_over_reference_cpu"] = r["tick_cpu_us_p99"] / r["reference_workload_cpu_us"]
    return r


def _paired(base: np.ndarray, this: np.ndarray, checksums: list[float] | None) -> dict:
    """The per-tick minimum CPU times of both trees over all rounds (the same ticks when the checksums agree):
    mean, median and p99 [us] and their ratios this / base."""
    figs = {
        "mean": lambda a: float(a.mean()),
        "median": lambda a: float(np.median(a)),
        "p99": lambda a: float(np.percentile(a, 99)),
    }
    out: dict = {"ticks": int(base.size)}
    if checksums is not None:
        out |= {"same_ticks": len(checksums) == 1, "command_checksums_v": checksums}
    for name, f in figs.items():
        out[f"base_us_{name}"], out[f"this_us_{name}"] = f(base), f(this)
        out[f"ratio_{name}"] = f(this) / f(base)
    return out


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the commit to compare against (any git revision)")
    ap.add_argument("--rounds", type=int, default=3, help="alternating rounds per tree (default 3)")
    ap.add_argument("--seconds", type=float, default=2.0, help="simulated seconds of timed ticks per seed")
    ap.add_argument(
        "--name", default="ab_speed", help="the result file's name: benchmarks/results/NAME.json (default ab_speed)"
    )
    args = ap.parse_args(argv)
    if args.rounds < 1 or not 0.1 <= args.seconds <= 60:
        ap.error("--rounds must be >= 1 and --seconds within [0.1, 60]")
    if not args.name.replace("_", "").isalnum():
        ap.error(f"--name must be letters, digits and _ (a file name under benchmarks/results); got {args.name!r}")
    base_rev = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", args.base], check=True, capture_output=True, text=True
    ).stdout.strip()
    head_rev = subprocess.run(
        ["git", "-C", str(ROOT), "rev-parse", "HEAD"], check=True, capture_output=True, text=True
    ).stdout.strip()
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="kangaroo_ab_") as d:
        base_python, base_tree = _python_for(base_rev, Path(d))
        samples = Path(d) / "samples.pickle"
        record_samples(samples)
        try:
            runs: dict[str, list[dict[str, float]]] = {"base": [], "this": []}
            with tqdm(total=2 * args.rounds, desc="A/B rounds", file=sys.stderr) as bar:
                for _ in range(args.rounds):
                    runs["base"].append(_measure(base_python, base_tree, args.seconds, samples))
                    bar.update(1)
                    runs["this"].append(_measure(Path(sys.executable), ROOT, args.seconds, samples))
                    bar.update(1)
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base_tree)], check=False)
    paired = {k: np.min([r.pop("paired_tick_cpu_us") for r in v], axis=0) for k, v in runs.items()}
    replayed = {k: np.min([r.pop("replayed_tick_cpu_us") for r in v], axis=0) for k, v in runs.items()}
    checksums = sorted({r["command_checksum_v"] for v in runs.values() for r in v})
    med = {k: {f: float(np.median([r[f] for r in v])) for f in FIGURES} for k, v in runs.items()}
    result = {
        "base_commit": base_rev,
        "this_commit": head_rev,
        "rounds": args.rounds,
        "load_avg_1min_before": load_before,
        "median": med,
        "ratio_this_over_base": {f: med["this"][f] / med["base"][f] for f in FIGURES},
        "paired_ticks": _paired(paired["base"], paired["this"], checksums),
        "replayed_ticks": _paired(replayed["base"], replayed["this"], None),
        "runs": runs,
        "load_avg_1min_after": os.getloadavg()[0],
        "note": "tick figures [us] per controller tick on closed-loop runs against the plant (wall, and thread CPU "
        "time: cpu); rtf = simulated over wall (or process CPU) time of a 3 s closed-loop experiment without and "
        "with the HDF5 log; ratios < 1 for tick times and > 1 for rtf mean this tree is faster",
    }
    return write_results(args.name, result)


if __name__ == "__main__":
    main()
