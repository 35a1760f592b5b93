"""Render the headline, robustness and controller tables from benchmarks/results/*.json into README.md (between
markers).

python benchmarks/render_readme_tables.py
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
START, END = "<!-- headline:start -->", "<!-- headline:end -->"
ROBUST_START, ROBUST_END = "<!-- robustness:start -->", "<!-- robustness:end -->"
RUN3D_START, RUN3D_END = "<!-- running3d:start -->", "<!-- running3d:end -->"


def _commit(part: dict) -> str:
    ident = part.get("measured_at") or {}
    if isinstance(ident, str):
        return ident.split(" ")[0]
    return (ident.get("git_commit") or "unknown")[:7] + (
        "-dirty" if str(ident.get("git_commit")).endswith("dirty") else ""
    )


def render_robustness() -> str:
    """Issue 14's case set on untuned seeds (benchmarks/results/robustness.json)."""
    r = json.loads((ROOT / "benchmarks/results/robustness.json").read_text())
    parts = r.get("parts") or [{"cases": [t["case"] for t in r["table"]], "measured_at": r.get("measured_at")}]
    lines = [
        ROBUST_START,
        "",
        f"Measured by `python benchmarks/robustness.py` (issue 14's cases; each case's seeds from {r['first_seed']}, "
        "which nobody tuned on; through the sweep executor; every run in `benchmarks/results/robustness.json`). "
        "Targets: the nominal 50 of 50 with pitch RMS <= 1 deg; every other case 19 of 20 (95 of 100 draws); "
        "median pitch RMS <= 2 deg; forward speed within 5 % of the condition's R-SLIP speed. "
        + "; ".join(
            f"{', '.join(p['cases'])}: at {_commit(p)}" + (f" ({p['note']})" if p.get("note") else "") for p in parts
        )
        + (f". Not measured: {', '.join(r['cases_not_run'])}." if r.get("cases_not_run") else "."),
        "",
        "| case | completed | strides asked | strides min / median | pitch RMS median [deg] | speed error median | "
        "misses | what ends the others |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for t in r["table"]:
        causes = ", ".join(f"{k} ({v})" for k, v in t["failure_causes"].items() if k != "none")
        miss = [k.replace("_", " ") for k, ok in t["meets"].items() if not ok]
        if t["seeds"] < t.get("seeds_planned", t["seeds"]):  # not failed: not all its seeds run yet
            miss = [
                f"completion ({t['seeds']} of {t['seeds_planned']} seeds run)" if m == "completion" else m for m in miss
            ]
        err = t["forward_speed_error_percent_median"]
        done = f"{t['runs_completed']} / {t['seeds']}"
        if t["seeds"] < t.get("seeds_planned", t["seeds"]):
            done += f" (of {t['seeds_planned']} seeds planned)"
        lines.append(
            f"| {t['case']} | {'**' + done + '**' if t['meets']['completion'] else done} | {t['strides_requested']} | "
            f"{t['strides_min']} / {t['strides_median']:.0f} | {t['pitch_rms_deg_median']:.2f} | "
            f"{'-' if err is None else f'{err:+.1f} %'} | {', '.join(miss) or 'none'} | {causes or '-'} |"
        )
    lines += ["", ROBUST_END]
    return "\n".join(lines)


def render_running_3d() -> str:
    """Issue 20's headline on untuned seeds (benchmarks/results/running_3d.json)."""
    r = json.loads((ROOT / "benchmarks/results/running_3d.json").read_text())
    tg = r["targets"]
    lines = [
        RUN3D_START,
        "",
        f"Measured by `python benchmarks/running_3d.py` at {_commit(r)} (`kangaroo run --model 3d`, the lateral "
        f"layer at its defaults; each case's seeds from {r['first_seed']}, which nobody tuned on; every run in "
        f"`benchmarks/results/running_3d.json`). Targets: every run completes, roll RMS <= "
        f"{tg['roll_rms_deg_max']:g} deg, the heading change within {100 * tg['heading_change_error_max']:.0f} % of "
        "the commanded." + (" **A reduced run.**" if r.get("reduced") else ""),
        "",
        "| case | completed | strides asked | roll RMS median / max [deg] | roll mean (the lean) median [deg] | "
        "pitch RMS median [deg] | heading change against commanded: median (range) | heading error RMS median / max "
        "[deg] | speed median [m/s] | misses |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for t in r["table"]:
        he, rng = t["heading_change_error_median"], t["heading_change_error_range"]
        heading = "-" if he is None else f"{100 * he:+.1f} % ({100 * rng[0]:+.1f} to {100 * rng[1]:+.1f} %)"
        miss = [k.replace("_", " ") for k, ok in t["meets"].items() if not ok]
        done = f"{t['runs_completed']} / {t['seeds']}"
        lean = t.get("roll_mean_deg_median")
        lines.append(
            f"| {t['case']} | {'**' + done + '**' if t['meets']['completion'] else done} | {t['strides_requested']} | "
            f"{t['roll_rms_deg_median']:.2f} / {t['roll_rms_deg_max']:.2f} | "
            f"{'-' if lean is None or lean != lean else f'{lean:+.2f}'} | {t['pitch_rms_deg_median']:.2f} | "
            f"{heading} | {t['heading_error_rms_deg_median']:.1f} / {t['heading_error_rms_deg_max']:.1f} | "
            f"{t['forward_speed_m_per_s_median']:.3f} | {', '.join(miss) or 'none'} |"
        )
    lines += ["", RUN3D_END]
    return "\n".join(lines)


def _at(result: dict) -> str:
    """ " at COMMIT" from a result's ``measured_at``, or "" for a result that did not record it."""
    return f" at {_commit(result)}" if result.get("measured_at") else ""


def _seeds(result: dict) -> str:
    """The headline's seeds: "seeds 10000-10019 per case, which nobody tuned on" (or the tuning seeds it ran on)."""
    s = result.get("seeds")
    if not s:
        return "20 seeds per case"
    first, last = s["first"], s["first"] + s["count"] - 1
    return f"seeds {first}-{last} per case, " + ("which nobody tuned on" if first >= 10000 else "tuning seeds")


def render() -> str:
    h = json.loads((ROOT / "benchmarks/results/headline.json").read_text())
    c = json.loads((ROOT / "benchmarks/results/controller.json").read_text())
    lines = [
        START,
        "",
        f"Measured by `python benchmarks/headline.py`{_at(h)} ({_seeds(h)}, 300 strides asked; the condition "
        f"1.5 m/s, 44 deg, 58 deg; R-SLIP forward speed {h['table'][0]['rslip_forward_speed_m_per_s']:.3f} m/s):",
        "",
        "| case | runs completing 300 strides | strides min / median / max | pitch RMS median [deg] | "
        "forward speed median [m/s] | failure causes |",
        "|---|---|---|---|---|---|",
    ]
    for t in h["table"]:
        causes = ", ".join(f"{k} ({v})" for k, v in t["failure_causes"].items())
        lines.append(
            f"| {t['case']} | {t['runs_completed']} / {t['seeds']} | {t['strides_min']} / "
            f"{t['strides_median']:.0f} / {t['strides_max']} | {t['pitch_rms_deg_median']:.1f} | "
            f"{t['forward_speed_m_per_s_median']:.2f} | {causes} |"
        )
    ct = c["controller_tick"]
    ce = c["closed_loop_experiment"]
    lines += [
        "",
        f"Controller tick (`python benchmarks/bench_controller.py`): {ct['tick_us_mean']:.0f} us mean, "
        f"{ct['tick_us_median']:.0f} us median, {ct['tick_us_p99']:.0f} us p99 (issue 18's target: 100 us mean, "
        f"300 us p99; the robot's budget is 2000 us), of which the QP's solve {ct['qp_solve_us_mean']:.0f} us and "
        f"the EKF "
        f"{ct['ekf_update_us_mean']:.0f} us; {ct['tick_over_reference']:.0f}x the time of one Pinocchio ABA + "
        f"computeMinverse timed in the same run ({ct['reference_workload_us']:.1f} us; absolute times on this "
        f"machine vary by tens of percent between runs). A whole closed-loop experiment runs "
        f"{ce['unlogged']['real_time_factor']:.1f}x real time ({ce['logged']['real_time_factor']:.1f}x with the "
        f"HDF5 log at 500 Hz); issue 18's target: 15x, 10x with the log.",
        "",
        END,
    ]
    return "\n".join(lines)


def _replace(readme: str, start: str, end: str, block: str) -> str:
    if start in readme:
        a, b = readme.index(start), readme.index(end) + len(end)
        return readme[:a] + block + readme[b:]
    return readme.rstrip() + "\n\n" + block + "\n"


def main() -> None:
    readme = (ROOT / "README.md").read_text()
    blocks = [(ROBUST_START, ROBUST_END, render_robustness()), (START, END, render())]
    if (ROOT / "benchmarks/results/running_3d.json").exists():
        blocks.append((RUN3D_START, RUN3D_END, render_running_3d()))
    for start, end, block in blocks:
        readme = _replace(readme, start, end, block)
        print(block)
    (ROOT / "README.md").write_text(readme)


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    main()
