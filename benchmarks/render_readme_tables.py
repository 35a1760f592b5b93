"""Render the headline and controller tables from benchmarks/results/*.json into README.md (between markers).

python benchmarks/render_readme_tables.py
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
START, END = "<!-- headline:start -->", "<!-- headline:end -->"


def render() -> str:
    h = json.loads((ROOT / "benchmarks/results/headline.json").read_text())
    c = json.loads((ROOT / "benchmarks/results/controller.json").read_text())
    lines = [
        START,
        "",
        f"Measured by `python benchmarks/headline.py` (20 seeds per case, 300 strides asked; the condition "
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
        f"{ct['tick_us_median']:.0f} us median, {ct['tick_us_p99']:.0f} us p99 (target 200 us; the robot's "
        f"budget is 2000 us), of which OSQP's solve {ct['osqp_solve_us_mean']:.0f} us and the EKF "
        f"{ct['ekf_update_us_mean']:.0f} us; {ct['tick_over_reference']:.0f}x the time of one Pinocchio ABA + "
        f"computeMinverse timed in the same run ({ct['reference_workload_us']:.1f} us; absolute times on this "
        f"machine vary by tens of percent between runs). A whole closed-loop experiment runs "
        f"{ce['unlogged']['real_time_factor']:.1f}x real time ({ce['logged']['real_time_factor']:.1f}x with the "
        f"HDF5 log at 500 Hz); target 10x.",
        "",
        END,
    ]
    return "\n".join(lines)


def main() -> None:
    readme = (ROOT / "README.md").read_text()
    block = render()
    if START in readme:
        a, b = readme.index(START), readme.index(END) + len(END)
        readme = readme[:a] + block + readme[b:]
    else:
        readme = readme.rstrip() + "\n\n" + block + "\n"
    (ROOT / "README.md").write_text(readme)
    print(block)


if __name__ == "__main__":
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args()
    main()
