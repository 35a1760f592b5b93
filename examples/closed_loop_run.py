"""One closed-loop run of the kangaroo robot in the simulation: EKF + database playback + gait stabiliser + pitch QP.

    python examples/closed_loop_run.py --duration 5 --out runs/example

Prints the summary; with --out, writes the run log (HDF5) and the standard plots there.
"""

from __future__ import annotations

import argparse
import json

from kangaroo_pin.config_io import apply_overrides
from kangaroo_pin.experiment import ExperimentConfig, run_experiment


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=5.0, help="simulated time [s]")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--controller", default="closed-loop", choices=["open-loop", "tail-feedforward", "closed-loop"])
    ap.add_argument("--out", default=None, help="run directory for the log and plots")
    args = ap.parse_args()
    cfg = apply_overrides(
        ExperimentConfig(strides=100000, seed=args.seed, max_time_s=args.duration), {"controller.mode": args.controller}
    )
    result = run_experiment(cfg, args.out, progress=False, overwrite=True)
    summary = result.summary()
    if args.out:
        from kangaroo_pin.plots import plot_run

        summary["plots"] = [str(p) for p in plot_run(args.out, args.out)]
    print(
        json.dumps(
            {
                k: summary[k]
                for k in (
                    "controller",
                    "strides_completed",
                    "failure_cause",
                    "pitch_rms_deg",
                    "forward_speed_m_per_s",
                    "sim_time_s",
                    "real_time_factor",
                )
            },
            indent=2,
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
