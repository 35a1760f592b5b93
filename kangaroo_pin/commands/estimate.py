"""``kangaroo estimate RUN``: the pitch EKF run again offline on a run log's sensor samples, scored on its truth.

With the run's own config the figures are the run's exactly; ``--config FILE`` (an experiment config, as ``kangaroo
run --config`` reads) and ``--set controller.ekf.NAME=VALUE`` change the EKF, and the output compares the two.
"""

from __future__ import annotations

import argparse
from typing import Any

from kangaroo_pin.commands._common import add_json_flag, print_json, print_table
from kangaroo_pin.config_io import apply_overrides, load_config
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.runlog import read_run_log

SCHEMA: str = "kangaroo.estimate/2"
"""The ``schema`` key of ``kangaroo estimate --json``."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "estimate",
        help="re-run the pitch EKF offline on a run log's sensors (same config: the run's figures exactly)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo estimate runs/NAME\n"
        "  kangaroo estimate runs/NAME --set controller.ekf.gyro_noise_rad_per_s=0.01 --json\n",
    )
    p.add_argument("run", metavar="RUN", help="a run directory or its log.h5 (format 3: with a sensors channel)")
    p.add_argument(
        "--config", default=None, metavar="FILE", help="experiment config whose controller.ekf to use (.toml/.json)"
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="DOTTED.NAME=VALUE",
        dest="overrides",
        help="set one field of the experiment config, e.g. controller.ekf.<field>=VALUE (repeatable; after --config)",
    )
    p.add_argument("--urdf", default=None, metavar="FILE", help="the controller's URDF (default: the run's)")
    add_json_flag(p)
    p.set_defaults(func=_estimate)


def _estimate(args: argparse.Namespace) -> int:
    # imported when the command runs: the estimator and the experiment load Pinocchio and the controller (about 2 s,
    # see commands/run.py), and cli.py imports every command module to build its parser
    from kangaroo_pin.experiment import ExperimentConfig
    from kangaroo_pin.experiment.rebuild import logged_config
    from kangaroo_pin.experiment.reestimate import reestimate

    run = read_run_log(args.run)
    logged = logged_config(run)
    cfg = load_config(ExperimentConfig, args.config) if args.config else logged
    cfg = apply_overrides(cfg, args.overrides)
    changed = cfg.controller.ekf != logged.controller.ekf
    result = reestimate(run, cfg.controller.ekf, urdf=args.urdf)
    logged_rms = (run.summary or {}).get("estimate_rms_error_deg")
    if logged_rms is None:
        raise KangarooError(f"{run.path}: the log has no summary (status {run.status}); nothing to compare with")
    out: dict[str, Any] = {
        "schema": SCHEMA,
        "log_path": str(run.path),
        "ekf_config": "changed" if changed else "the run's",
        "reestimate": result.figures(),
        "run": {"estimate_rms_error_deg": logged_rms},
        "identical_to_run": result.estimate_rms_error_deg == logged_rms,
        "difference_deg": result.estimate_rms_error_deg - logged_rms,
    }
    if args.json:
        print_json(out)
        return 0
    print(f"{run.path}: the EKF ({out['ekf_config']} config) on {result.n_ticks} logged sensor samples")
    same = "identical to the run's" if out["identical_to_run"] else f"{out['difference_deg']:+.4f} deg against the run"
    print(
        f"estimate RMS error {result.estimate_rms_error_deg:.4f} deg ({same}: {logged_rms:.4f} deg), max "
        f"{result.estimate_max_error_deg:.3f} deg over {result.n_scored_ticks} ticks"
    )
    print_table([{"health": k, "ticks": v} for k, v in result.n_ticks_by_health.items()])
    if result.n_refusals_by_reason:
        print("refused readings: " + ", ".join(f"{k} {v}" for k, v in result.n_refusals_by_reason.items()))
    return 0
