"""Issue 20's headline: the 3-D robot running straight, in circles and in figure-eights, on seeds nobody tuned on
(10000 up).

Cases (``kangaroo run --model 3d [--turn-rate R] [--turn-path figure-eight]``, the lateral layer at its defaults,
each case's seeds from ``--first-seed``):

* straight: 300 strides x 20 seeds;
* circles at 10, 20 and 40 deg/s: 100 strides x 20 seeds each;
* a figure-eight at 20 deg/s (two circles of opposite sense, 18 s each): 100 strides x 20 seeds.

Targets (issue 20): every run completes; roll RMS <= 3 deg; the heading change within 10 % of the commanded (the
turning cases; a figure-eight's net change is near zero, so it is judged on its heading error against the path,
``heading_error_rms_deg``, reported). Every run is an item of the sweep task ``run`` (``kangaroo_pin.sweep``), stored
as it finishes: a stopped run resumes (same command). Writes benchmarks/results/running_3d.json (every run, with its
path in the plane), draws the paths (running_3d_paths.png beside it) and prints the table.

    python benchmarks/running_3d.py [--workers 2] [--cases "NAME|NAME"] [--store sweeps/running_3d]
    python benchmarks/running_3d.py --max-seeds 2 --max-strides 20        # a reduced run, labelled as such
    python benchmarks/running_3d.py --plot-only                           # the paths figure again
    python benchmarks/running_3d.py --disturbed      # pushes from every side, uneven across: running_3d_disturbed.json
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from headline import add_case_set_options, case_items, selected_cases, sweep_cases, write_result  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "running_3d.json"
ROLL_RMS_MAX_DEG = 3.0
HEADING_ERROR_MAX = 0.10  # of the commanded change

_3D = {"model": "3d", "controller.lateral.enabled": True}


def _turn(rate_deg_per_s: float, path: str = "circle") -> dict[str, Any]:
    return {
        **_3D,
        "controller.lateral.turn_rate_rad_per_s": math.radians(rate_deg_per_s),
        "controller.lateral.turn_path": path,
    }


#: case -> (ExperimentConfig fields by dotted name, seeds, strides)
CASES: dict[str, tuple[dict[str, Any], int, int]] = {
    "straight": (dict(_3D), 20, 300),
    "circle 10 deg/s": (_turn(10.0), 20, 100),
    "circle 20 deg/s": (_turn(20.0), 20, 100),
    "circle 40 deg/s": (_turn(40.0), 20, 100),
    "figure-eight 20 deg/s": (_turn(20.0, "figure-eight"), 20, 100),
}

_PUSHES = {"disturbances.pushes": True, "disturbances.push_impulse_ns": 0.5}

#: ``--disturbed``: the 3-D robot against what the sagittal headline's disturbances become in 3-D (no target in
#: issue 20; judged by the same rules): pushes from every direction in space, ground uneven along and across
#: (``terrain(..., model="3d")``), both in a turn.
DISTURBED_CASES: dict[str, tuple[dict[str, Any], int, int]] = {
    "straight, pushes 0.5 N s": ({**_3D, **_PUSHES}, 20, 100),
    "straight, ground 5 mm": ({**_3D, "plant.terrain_amplitude_m": 0.005}, 20, 100),
    "circle 20 deg/s, pushes 0.5 N s": ({**_turn(20.0), **_PUSHES}, 20, 100),
    "circle 20 deg/s, ground 5 mm": ({**_turn(20.0), "plant.terrain_amplitude_m": 0.005}, 20, 100),
}
OUT_DISTURBED = OUT.with_name("running_3d_disturbed.json")
ALL_CASES = {**CASES, **DISTURBED_CASES}

RUN_FIGURES_3D: tuple[str, ...] = (
    "strides_completed",
    "completed",
    "failure_cause",
    "failure_time_s",
    "pitch_rms_deg",
    "roll_rms_deg",
    "roll_max_deg",
    "roll_mean_deg",
    "heading_change_deg",
    "heading_change_commanded_deg",
    "heading_error_rms_deg",
    "heading_error_final_deg",
    "forward_speed_m_per_s",
    "lateral_offset_m",
    "path_xy_m",
    "real_time_factor",
)
"""The figures of each run kept in running_3d.json."""


def items(cases: list[str], first_seed: int, max_seeds: int | None, max_strides: int | None) -> list[tuple[str, dict]]:
    """(case, the ``run`` task's parameters) of every run."""
    return case_items(cases, CASES, first_seed, max_seeds, max_strides)


def run_row(case: str, record: dict) -> dict:
    """One run's row from its sweep record (the heading change against the commanded as a ratio)."""
    if record["status"] != "ok":
        raise RuntimeError(f"{case}, seed {record['params']['seed']}: the run raised {record['error']}")
    r = {"case": case, "seed": record["params"]["seed"], **{k: record["result"][k] for k in RUN_FIGURES_3D}}
    r["path_xy_m"] = [[round(x, 3), round(y, 3)] for x, y in r["path_xy_m"]]  # to the mm: the file stays small
    cmd = r["heading_change_commanded_deg"]
    r["heading_change_error"] = (r["heading_change_deg"] - cmd) / abs(cmd) if abs(cmd) > 90.0 else None
    return r


def case_row(case: str, runs: list[dict], strides: int) -> dict[str, Any]:
    """One case's figures and the targets it meets."""
    n = np.array([r["strides_completed"] for r in runs])
    roll = np.array([r["roll_rms_deg"] for r in runs])
    herr = [r["heading_change_error"] for r in runs if r["heading_change_error"] is not None]
    completed = int(sum(r["completed"] for r in runs))
    meets = {
        "completion": completed == ALL_CASES[case][1] == len(runs),
        "roll_rms": bool(np.all(roll <= ROLL_RMS_MAX_DEG)),
    }
    if herr:
        meets["heading"] = bool(np.all(np.abs(herr) <= HEADING_ERROR_MAX))
    return {
        "case": case,
        "seeds": len(runs),
        "seeds_planned": ALL_CASES[case][1],
        "strides_requested": strides,
        "runs_completed": completed,
        "strides_min": int(n.min()),
        "strides_median": float(np.median(n)),
        "roll_rms_deg_median": float(np.median(roll)),
        "roll_rms_deg_max": float(np.max(roll)),
        "roll_max_deg_max": float(np.max([r["roll_max_deg"] for r in runs])),
        "roll_mean_deg_median": float(np.median([r.get("roll_mean_deg", math.nan) for r in runs])),
        "pitch_rms_deg_median": float(np.median([r["pitch_rms_deg"] for r in runs])),
        "heading_change_deg_median": float(np.median([r["heading_change_deg"] for r in runs])),
        "heading_change_error_median": float(np.median(herr)) if herr else None,
        "heading_change_error_range": [float(min(herr)), float(max(herr))] if herr else None,
        "heading_error_rms_deg_median": float(np.median([r["heading_error_rms_deg"] for r in runs])),
        "heading_error_rms_deg_max": float(np.max([r["heading_error_rms_deg"] for r in runs])),
        "forward_speed_m_per_s_median": float(np.median([r["forward_speed_m_per_s"] for r in runs])),
        "failure_causes": {
            k: sum((r["failure_cause"] or "none").split(" (")[0] == k for r in runs)
            for k in {(r["failure_cause"] or "none").split(" (")[0] for r in runs}
        },
        "meets": meets,
    }


def plot_paths(result: dict[str, Any], out_png: Path) -> None:
    """The runs' paths in the plane (the base at each touchdown), one panel per case, every seed drawn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cases = [t["case"] for t in result["table"]]
    fig, axes = plt.subplots(1, len(cases), figsize=(3.2 * len(cases), 3.6))
    for ax, case in zip(np.atleast_1d(axes), cases):
        for r in (r for r in result["runs"] if r["case"] == case):
            xy = np.array(r["path_xy_m"])
            ax.plot(xy[:, 0], xy[:, 1], lw=0.7, color="C0" if r["completed"] else "C3", alpha=0.6)
        ax.plot([0.0], [0.0], "k.", ms=6)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(case, fontsize=9)
        ax.set_xlabel("x [m]")
        ax.grid(alpha=0.3)
    np.atleast_1d(axes)[0].set_ylabel("y [m] (left)")
    title = f"the base at each touchdown, seeds from {result['first_seed']} (red: did not complete)"
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_case_set_options(ap, OUT, "sweeps/running_3d")
    ap.add_argument("--plot-only", action="store_true", help="only draw the paths figure from --out's result")
    ap.add_argument(
        "--disturbed",
        action="store_true",
        help=f"the disturbed cases instead ({', '.join(DISTURBED_CASES)}); default --out {OUT_DISTURBED.name}",
    )
    return ap


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = _parser()
    args = ap.parse_args(argv)
    table = DISTURBED_CASES if args.disturbed else CASES
    if args.disturbed and args.out == OUT:
        args.out = OUT_DISTURBED
    png = args.out.with_name("running_3d_disturbed_paths.png" if args.disturbed else "running_3d_paths.png")
    if args.plot_only:
        result = json.loads(args.out.read_text())
        plot_paths(result, png)
        return result
    cases = selected_cases(ap, args.cases, table)
    result = sweep_cases(args, "running_3d", cases, table, run_row, case_row)
    result = {
        **result,
        "targets": {"roll_rms_deg_max": ROLL_RMS_MAX_DEG, "heading_change_error_max": HEADING_ERROR_MAX},
        "figures_per_run": list(RUN_FIGURES_3D),
    }
    write_result(args.out, result)
    plot_paths(result, png)
    table = result["table"]
    if result["reduced"]:
        print("running_3d: a REDUCED run (--max-seeds / --max-strides): not the issue's headline")
    for t in table:
        he = t["heading_change_error_median"]
        miss = [k for k, ok in t["meets"].items() if not ok]
        print(
            f"{t['case']:32s} completed {t['runs_completed']:2d}/{t['seeds']:<2d} strides min {t['strides_min']:3d} of "
            f"{t['strides_requested']}  roll RMS med/max {t['roll_rms_deg_median']:.2f}/{t['roll_rms_deg_max']:.2f}"
            f" deg  pitch RMS med {t['pitch_rms_deg_median']:.2f}  heading err med "
            f"{'-' if he is None else f'{100 * he:+.1f} %'}  heading err RMS med "
            f"{t['heading_error_rms_deg_median']:.1f} deg  misses {miss or 'none'}"
        )
    return result


if __name__ == "__main__":
    main()
