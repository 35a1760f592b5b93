"""``kangaroo run``: one scripted experiment (the project's main job with no arguments).

The experiment is ``--config FILE`` (TOML or JSON, any field of ExperimentConfig and its controller; see
``kangaroo config defaults``), then each ``--set DOTTED.NAME=VALUE``, then the named flags given (angles in
degrees at the flags, radians in files and ``--set``).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kangaroo_pin.commands._common import add_json_flag, print_json, print_table
from kangaroo_pin.config_io import apply_overrides, load_config

if TYPE_CHECKING:
    from kangaroo_pin.experiment import ExperimentConfig

MODES: tuple[str, ...] = ("open-loop", "tail-feedforward", "closed-loop")  # ControllerConfig.mode's values


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scripted experiment against the simulated robot (default: closed loop)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo run --strides 30 --seed 2\n"
        "  kangaroo config defaults > exp.toml   # edit, then\n"
        "  kangaroo run --config exp.toml --set controller.qp.w_tail=2 --pushes\n",
    )
    p.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help="experiment config (.toml or .json; any field of the experiment and the controller)",
    )
    p.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="DOTTED.NAME=VALUE",
        dest="overrides",
        help="set one field, e.g. controller.qp.w_tail=2 (repeatable; after --config)",
    )
    p.add_argument("--controller", choices=list(MODES), default=None, help="controller mode (default closed-loop)")
    p.add_argument("--strides", type=int, default=None, help="strides to run (default 20)")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--speed", type=float, default=None, help="commanded touchdown speed [m/s] (default 1.5)")
    p.add_argument("--alpha", type=float, default=None, help="commanded touchdown velocity angle [deg] (default 44)")
    p.add_argument("--beta", type=float, default=None, help="commanded landing angle [deg] (default 58)")
    p.add_argument("--body-mass-scale", type=float, default=None, help="plant body mass / controller's (e.g. 1.1)")
    p.add_argument("--leg-stiffness-scale", type=float, default=None, help="plant leg stiffness / controller's")
    p.add_argument("--terrain-amplitude", type=float, default=None, help="uneven ground amplitude [m]")
    p.add_argument("--pushes", action="store_const", const=True, default=None, help="random pushes on the body")
    p.add_argument(
        "--sensor-faults", action="store_const", const=True, default=None, help="IR dropout, IR spikes, gyro bias step"
    )
    p.add_argument(
        "--randomize",
        action="store_const",
        const=True,
        default=None,
        help="a randomized plant drawn from the seed (masses, springs, drives, ground, sensors, pushes, faults)",
    )
    p.add_argument("--out", default=None, help="run directory (default runs/<controller>-<time>)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing log in --out")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--view", action="store_true", help="watch it live in meshcat")
    p.add_argument("--strict", action="store_true", help="exit 1 if the robot fails before the requested strides")
    add_json_flag(p)
    p.set_defaults(func=_run)


# flag -> (dotted field, conversion from the flag's unit)
_FLAGS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "controller": ("controller.mode", str),
    "strides": ("strides", int),
    "seed": ("seed", int),
    "speed": ("controller.speed_m_per_s", float),
    "alpha": ("controller.alpha_rad", math.radians),
    "beta": ("controller.beta_rad", math.radians),
    "body_mass_scale": ("plant.body_mass_scale", float),
    "leg_stiffness_scale": ("plant.leg_stiffness_scale", float),
    "terrain_amplitude": ("plant.terrain_amplitude_m", float),
    "pushes": ("disturbances.pushes", bool),
    "sensor_faults": ("disturbances.sensor_faults", bool),
    "randomize": ("randomize", bool),
}


def experiment_config_from_args(args: argparse.Namespace) -> ExperimentConfig:
    """The experiment the command line asks for: ``--config`` FILE (or the defaults), then each ``--set``, then
    the named flags that were given (degrees converted to radians)."""
    # imported when a command runs, here and in _run: kangaroo_pin.experiment loads the controller and the simulator
    # (about 2 s measured with -X importtime, against 0.2 s for kangaroo_pin), and cli.py imports every command
    # module to build its parser, so a top-level import would slow every `kangaroo` command
    from kangaroo_pin.experiment import ExperimentConfig

    cfg = load_config(ExperimentConfig, args.config) if args.config else ExperimentConfig()
    cfg = apply_overrides(cfg, args.overrides)
    flags = {
        name: conv(getattr(args, attr)) for attr, (name, conv) in _FLAGS.items() if getattr(args, attr) is not None
    }
    return apply_overrides(cfg, flags)


def _run(args: argparse.Namespace) -> int:
    from kangaroo_pin.experiment import run_experiment  # see experiment_config_from_args

    cfg = experiment_config_from_args(args)
    mode = cfg.controller.mode
    out = Path(args.out) if args.out else Path("runs") / f"{mode}-{time.strftime('%Y%m%d-%H%M%S')}"
    viewer = None
    if args.view:
        from kangaroo_pin.model import load_robot
        from kangaroo_pin.viz import LiveViewer

        viewer = LiveViewer(load_robot(), open_browser=False)
        print(f"meshcat: {viewer.url}")
    try:
        result = run_experiment(cfg, out, progress=not args.json, overwrite=args.overwrite, viewer=viewer)
    finally:
        if viewer is not None:
            viewer.close()
    plots = []
    if not args.no_plots:
        from kangaroo_pin.plots import plot_run

        plots = [str(p) for p in plot_run(out, out)]
    s = result.summary()
    s["log"] = str(out / "log.h5")
    s["plots"] = plots
    if args.json:
        print_json(s)
        return 1 if (args.strict and result.failure_cause is not None) else 0
    print(
        f"{mode} run, seed {cfg.seed}: {result.strides_completed} of {cfg.strides} strides"
        + (
            ""
            if result.failure_cause is None
            else f"; failed at t = {result.failure_time_s:.3f} s: {result.failure_cause}"
        )
    )
    if result.rows:
        print_table(
            [
                {
                    "stride": r.index,
                    "touchdown_s": r.touchdown_s,
                    "stance_s": r.stance_time_s,
                    "flight_s": r.flight_time_s,
                    "pitch_td_deg": r.pitch_at_touchdown_deg,
                    "apex_m": r.apex_height_m,
                    "speed_m_s": r.forward_speed_m_per_s,
                }
                for r in result.rows[-20:]
            ]
        )
    print(
        f"pitch RMS {s['pitch_rms_deg']:.2f} deg, max {s['pitch_max_deg']:.2f} deg; estimate RMS error "
        f"{s['estimate_rms_error_deg']:.2f} deg"
    )
    print(
        f"forward speed {s['forward_speed_m_per_s']:.3f} m/s (R-SLIP {s['rslip_forward_speed_m_per_s']:.3f} m/s); "
        f"real-time factor {s['real_time_factor']:.1f}x; QP failures {s['qp_failures']} of {s['qp_solves']}"
    )
    print(f"log: {s['log']}")
    for p in plots:
        print(f"plot: {p}")
    # a run the robot failed is still a complete, judged experiment (exit 0); --strict makes it exit 1
    return 1 if (args.strict and result.failure_cause is not None) else 0
