"""Issue 14's headline: the closed loop on plants that are not its model, on seeds nobody tuned on (10000 up).

Cases (each case's seeds from ``--first-seed``, default 10000):

* nominal: 1,000 strides x 50 seeds;
* the widened single cases (body mass -+15 %, leg stiffness -+20 %, ground of 10 mm amplitude, a compliant ground
  yielding 15 mm, 1 N s pushes, the sensor faults) and the combined case (mass +10 %, stiffness -10 %, 5 mm
  amplitude, 0.5 N s pushes, faults): 300 strides x 20 seeds each;
* the randomized plant (``--randomize``, every range of docs/sim.md at once): 300 strides x 100 draws;
* speeds 1.2, 1.5, 1.8 and 2.0 m/s: 300 strides x 20 seeds each, each the template's periodic gait at that speed
  and the paper's velocity angle (:func:`speed_condition`).

Targets (issue 14): nominal 50/50 with pitch RMS <= 1 deg; every other case >= 19/20; randomized >= 95/100;
median pitch RMS <= 2 deg everywhere; forward speed within 5 % of the commanded condition's R-SLIP speed. The
table says, per case, which it meets and which it misses, with the figures.

    python benchmarks/robustness.py [--workers 2] [--cases "NAME|NAME"] [--store sweeps/robustness]
    python benchmarks/robustness.py --max-seeds 5 --max-strides 100      # a reduced run, labelled as such
    python benchmarks/robustness.py --cases "nominal" --merge-with benchmarks/results/robustness.json
                                      # measure some cases, keep the others' figures from an earlier result

Every run is an item of the sweep task ``run`` (``kangaroo_pin.sweep``), stored as it finishes: a stopped run
resumes where it was (same command), and the same executors as benchmarks/headline.py (``--scheduler local``,
``tcp://``, ``slurm`` ...) take it to a cluster. The full set is 146,000 strides (about 3.6 h on one worker at
11 strides/s). Writes benchmarks/results/robustness.json (``--out``) and prints the table.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from headline import (  # noqa: E402
    RUN_FIGURES,
    add_case_set_options,
    case_items,
    run_row,
    selected_cases,
    sweep_cases,
    write_result,
)

from kangaroo_pin.robot.conventions import PAPER_TOUCHDOWN  # noqa: E402
from kangaroo_pin.rslip import periodic_landing_angle  # noqa: E402

OUT = Path(__file__).resolve().parent / "results" / "robustness.json"

_FAULTS = {"disturbances.sensor_faults": True}
SPEEDS_M_PER_S = (1.2, 1.5, 1.8, 2.0)


def speed_condition(speed_m_per_s: float) -> dict[str, float]:
    """The commanded condition of a speed case: the touchdown speed, the paper's velocity angle (44 deg) and the
    landing angle that makes it the template's periodic gait (63.3, 58.3, 53.3, 49.8 deg at 1.2, 1.5, 1.8, 2.0 m/s).
    The paper's 58 deg at every speed is not a gait at the others: at 1.2 m/s a stride from (44, 58 deg) lands at
    54.6 deg, and the condition's one-stride R-SLIP speed (0.71 m/s) is no speed the robot can hold."""
    alpha = PAPER_TOUCHDOWN.alpha_rad
    return {
        "controller.speed_m_per_s": speed_m_per_s,
        "controller.alpha_rad": alpha,
        "controller.beta_rad": periodic_landing_angle(speed_m_per_s, alpha),
    }


#: case -> (ExperimentConfig fields by dotted name, seeds, strides)
CASES: dict[str, tuple[dict[str, Any], int, int]] = {
    "nominal": ({}, 50, 1000),
    "body mass -15 %": ({"plant.body_mass_scale": 0.85}, 20, 300),
    "body mass +15 %": ({"plant.body_mass_scale": 1.15}, 20, 300),
    "leg stiffness -20 %": ({"plant.leg_stiffness_scale": 0.8}, 20, 300),
    "leg stiffness +20 %": ({"plant.leg_stiffness_scale": 1.2}, 20, 300),
    "ground 10 mm amplitude": ({"plant.terrain_amplitude_m": 0.01}, 20, 300),
    "compliant ground 15 mm": ({"plant.ground_sinkage_m": 0.015}, 20, 300),
    "pushes 1 N s": ({"disturbances.pushes": True, "disturbances.push_impulse_ns": 1.0}, 20, 300),
    "sensor faults": (_FAULTS, 20, 300),
    "combined": (
        {
            "plant.body_mass_scale": 1.1,
            "plant.leg_stiffness_scale": 0.9,
            "plant.terrain_amplitude_m": 0.005,
            "disturbances.pushes": True,
            "disturbances.push_impulse_ns": 0.5,
            **_FAULTS,
        },
        20,
        300,
    ),
    "randomized plant": ({"randomize": True}, 100, 300),
    **{f"speed {v:.1f} m/s": (speed_condition(v), 20, 300) for v in SPEEDS_M_PER_S},
}

PITCH_RMS_MEDIAN_MAX_DEG = 2.0
NOMINAL_PITCH_RMS_MAX_DEG = 1.0
SPEED_ERROR_MAX_PERCENT = 5.0


def completion_target(case: str, seeds: int) -> int:
    """Runs that must complete: all of the nominal's, 95 % of the randomized draws, 19 of 20 elsewhere."""
    if case == "nominal":
        return seeds
    return int(np.ceil(0.95 * seeds))


def items(cases: list[str], first_seed: int, max_seeds: int | None, max_strides: int | None) -> list[tuple[str, dict]]:
    """(case, the ``run`` task's parameters) of every run."""
    return case_items(cases, CASES, first_seed, max_seeds, max_strides)


def case_row(case: str, runs: list[dict], strides: int) -> dict[str, Any]:
    """One case's figures and its targets met or missed."""
    n = np.array([r["strides_completed"] for r in runs])
    completed = int(sum(r["completed"] for r in runs))
    pitch = float(np.median([r["pitch_rms_deg"] for r in runs]))
    err = [r["forward_speed_error_percent"] for r in runs if r["forward_speed_error_percent"] is not None]
    speed_err = float(np.median(err)) if err else None
    need = completion_target(case, max(len(runs), CASES[case][1]))  # a case short of its seeds has not met it yet
    pitch_max = NOMINAL_PITCH_RMS_MAX_DEG if case == "nominal" else PITCH_RMS_MEDIAN_MAX_DEG
    causes: dict[str, int] = {}
    for r in runs:
        key = (r["failure_cause"] or "none").split(" (")[0]
        causes[key] = causes.get(key, 0) + 1
    return {
        "case": case,
        "seeds": len(runs),
        "seeds_planned": CASES[case][1],
        "strides_requested": strides,
        "runs_completed": completed,
        "runs_needed": need,
        "strides_min": int(n.min()),
        "strides_median": float(np.median(n)),
        "pitch_rms_deg_median": pitch,
        "forward_speed_error_percent_median": speed_err,
        "failure_causes": causes,
        "meets": {
            "completion": completed >= need,
            "pitch_rms": pitch <= pitch_max,
            "forward_speed": speed_err is not None and abs(speed_err) <= SPEED_ERROR_MAX_PERCENT,
        },
    }


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_case_set_options(ap, OUT, "sweeps/robustness")
    ap.add_argument(
        "--merge-with",
        type=Path,
        default=None,
        help="an earlier result: the cases not run now keep its rows and runs (each part says which code measured it)",
    )
    return ap


def merge_earlier(result: dict[str, Any], earlier: dict[str, Any], cases_now: list[str]) -> dict[str, Any]:
    """``result`` with the cases it did not run taken from ``earlier`` (its table rows and runs), in CASES order;
    ``parts`` says which cases each measurement holds and which code measured it."""
    old_cases = [t["case"] for t in earlier["table"] if t["case"] not in cases_now]
    rows = {t["case"]: t for t in earlier["table"]} | {t["case"]: t for t in result["table"]}
    order = [c for c in CASES if c in rows]
    earlier_parts = earlier.get("parts") or [
        {"cases": [t["case"] for t in earlier["table"]], "measured_at": earlier.get("measured_at"),
         "wall_time_s": earlier.get("wall_time_s"), "sweep": earlier.get("sweep")}
    ]  # fmt: skip
    parts = [{**p, "cases": [c for c in p["cases"] if c in old_cases]} for p in earlier_parts]
    parts = [p for p in parts if p["cases"]] + [
        {"cases": list(cases_now), "measured_at": result["measured_at"], "wall_time_s": result["wall_time_s"],
         "sweep": result["sweep"]}
    ]  # fmt: skip
    return {
        **result,
        "cases_not_run": [c for c in CASES if c not in order],
        "parts": parts,
        "table": [rows[c] for c in order],
        "runs": [r for r in earlier["runs"] if r["case"] in old_cases] + result["runs"],
    }


def main(argv: list[str] | None = None) -> dict[str, Any]:
    ap = _parser()
    args = ap.parse_args(argv)
    cases = selected_cases(ap, args.cases, CASES)
    result = sweep_cases(args, "robustness", cases, CASES, run_row, case_row)
    result = {**result, "cases_not_run": [c for c in CASES if c not in cases], "figures_per_run": list(RUN_FIGURES)}
    if args.merge_with is not None:
        result = merge_earlier(result, json.loads(args.merge_with.read_text()), cases)
    write_result(args.out, result)
    table = result["table"]
    if result["reduced"]:
        print("robustness: a REDUCED run (--max-seeds / --max-strides): not the issue's headline")
    for t in table:
        miss = [k for k, ok in t["meets"].items() if not ok]
        err = t["forward_speed_error_percent_median"]
        print(
            f"{t['case']:24s} completed {t['runs_completed']:3d}/{t['seeds']:<3d} (need {t['runs_needed']})  strides "
            f"min/med {t['strides_min']}/{t['strides_median']:.0f} of {t['strides_requested']}  pitch RMS med "
            f"{t['pitch_rms_deg_median']:.2f} deg  speed err med {'-' if err is None else f'{err:+.1f} %'}  "
            f"misses {miss or 'none'}"
        )
    return result


if __name__ == "__main__":
    main()
