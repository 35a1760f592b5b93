"""``kangaroo run``: one scripted experiment (the project's main job with no arguments).

The experiment is ``--config FILE`` (TOML or JSON, any field of ExperimentConfig and its controller; see
``kangaroo config defaults``) or ``--from-log RUN`` (a logged run's config), then each ``--set DOTTED.NAME=VALUE``,
then the named flags given (angles in degrees at the flags, radians in files and ``--set``). ``--from-log`` alone
reruns the logged experiment and says whether its summary came out the same; with ``--replay`` the onboard stack
runs on the log's sensor samples instead of the simulator (kangaroo_pin.experiment.backend_replay).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from kangaroo_pin import interrupts
from kangaroo_pin.commands._common import (
    CommandFailed,
    add_json_flag,
    bounded,
    print_json,
    print_table,
)
from kangaroo_pin.commands._from_log import from_log_source
from kangaroo_pin.config_io import apply_overrides, load_config
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.robot.network_backend import parse_udp_url
from kangaroo_pin.runlog import LOG_FILE_NAME, RunLogError, read_run_log

if TYPE_CHECKING:
    from kangaroo_pin.control.database import GaitDatabase
    from kangaroo_pin.experiment import ExperimentConfig

FIGURE_FILES: tuple[str, ...] = (
    "pitch.png",
    "joints.png",
    "com_path.png",
    "estimator.png",
    "actuators.png",
    "strides.png",
    "biases.png",
    "replay.html",
)
"""What earlier commands may have left beside a log that --overwrite replaces (the run's figures, its replay)."""

MODES: tuple[str, ...] = ("open-loop", "tail-feedforward", "closed-loop")  # ControllerConfig.mode's values
PLANT_MODELS: tuple[str, ...] = ("sagittal", "3d")  # ExperimentConfig.model's values
TURN_PATHS: tuple[str, ...] = ("circle", "figure-eight")  # control.heading.TURN_PATHS (not imported: start-up)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run",
        help="run a scripted experiment against the simulated robot (default: closed loop)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo run --strides 30 --seed 2\n"
        "  kangaroo config defaults > exp.toml   # edit, then\n"
        "  kangaroo run --config exp.toml --set controller.qp.w_tail=2 --pushes\n"
        "  kangaroo run --from-log runs/NAME --out runs/NAME-again   # the same summary\n",
    )
    p.add_argument(
        "--from-log",
        default=None,
        metavar="RUN",
        help="start from a logged run's config (its directory or log.h5) instead of --config; alone: rerun it",
    )
    p.add_argument(
        "--replay",
        action="store_true",
        help="with --from-log: feed the log's sensor samples to the controller instead of simulating (no simulator)",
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
    p.add_argument(
        "--model",
        choices=list(PLANT_MODELS),
        default=None,
        help="the simulated robot: sagittal (x, z, pitch; default) or 3d (the free-flyer root: roll, yaw, lateral; "
        "turns the controller's lateral layer on unless --set controller.lateral.enabled=false)",
    )
    p.add_argument(
        "--turn-rate",
        type=bounded(float, -57.0, 57.0, "deg/s"),
        default=None,
        metavar="DEG_PER_S",
        help="with --model 3d: the commanded yaw rate [deg/s] (positive: turning left; default 0, straight)",
    )
    p.add_argument(
        "--turn-path",
        choices=list(TURN_PATHS),
        default=None,
        help="with --turn-rate: circle (the rate held; default) or figure-eight (the rate reversed after each full "
        "turn: two circles of opposite sense)",
    )
    p.add_argument("--strides", type=bounded(int, 1, 100000), default=None, help="strides to run (default 20)")
    p.add_argument("--seed", type=bounded(int, 0, 2**32 - 1), default=None, help="random seed, 0..2^32-1 (default 0)")
    p.add_argument(
        "--speed",
        type=bounded(float, 0.0, 10.0, "m/s", low_open=True),
        default=None,
        help="commanded touchdown speed [m/s] (default 1.5)",
    )
    p.add_argument(
        "--alpha",
        type=bounded(float, 0.0, 90.0, "deg"),
        default=None,
        help="commanded touchdown velocity angle [deg] (default 44)",
    )
    p.add_argument(
        "--beta", type=bounded(float, 0.0, 90.0, "deg"), default=None, help="commanded landing angle [deg] (default 58)"
    )
    p.add_argument(
        "--body-mass-scale",
        type=bounded(float, 0.0, 10.0, low_open=True),
        default=None,
        help="plant body mass / controller's (e.g. 1.1)",
    )
    p.add_argument(
        "--leg-stiffness-scale",
        type=bounded(float, 0.0, 10.0, low_open=True),
        default=None,
        help="plant leg stiffness / controller's",
    )
    p.add_argument(
        "--terrain-amplitude", type=bounded(float, 0.0, 0.2, "m"), default=None, help="uneven ground amplitude [m]"
    )
    p.add_argument("--urdf", default=None, metavar="FILE", help="robot description for the controller and the plant")
    p.add_argument("--database", default=None, metavar="FILE", help="gait database (default: the shipped one)")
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
    p.add_argument(
        "--out", default=None, help="run directory (default runs/<controller>-<time>, never an existing one)"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an existing log in --out once the new run has started (its old figures are removed)",
    )
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--view", action="store_true", help="watch it live in meshcat (in real time; kept open at the end)")
    p.add_argument("--fast", action="store_true", help="with --view: as fast as the simulation, not in real time")
    p.add_argument("--no-keep", action="store_true", help="with --view: close the viewer when the run ends")
    p.add_argument(
        "--view-camera",
        choices=("side", "top"),
        default="side",
        help="with --view: side-on (default) or from above (the 3-D robot's turns)",
    )
    p.add_argument("--strict", action="store_true", help="exit 1 if the robot fails before the requested strides")
    p.add_argument(
        "--backend",
        type=_backend,
        default="sim",
        metavar="sim|udp://HOST:PORT",
        help="the in-process simulation (default), or a board over UDP on the real-time clock (kangaroo robot-sim)",
    )
    p.add_argument(
        "--operator",
        type=bounded(int, 0, 65535),
        default=None,
        metavar="PORT",
        help="with --backend udp://...: serve the operator link (Foxglove WebSocket, docs/hardware.md) on PORT; it "
        "prints the session's token and the run waits for the operator's start",
    )
    p.add_argument("--operator-host", default="127.0.0.1", help="the operator link's address (default loopback only)")
    p.add_argument(
        "--home",
        action="store_true",
        help="home the joints on the stand first (hall sensors, tail photo interrupter; docs/hardware.md): in "
        "process, the simulated encoders then count from random power-up angles drawn from --seed",
    )
    add_json_flag(p)
    p.set_defaults(func=_run)


def _backend(text: str) -> str:
    """An argparse ``type``: ``sim`` or ``udp://HOST:PORT``."""
    if text == "sim":
        return text
    try:
        parse_udp_url(text)
    except KangarooError as exc:
        raise argparse.ArgumentTypeError(f"{exc}; or sim (the in-process simulation)") from None
    return text


# flag -> (dotted field, conversion from the flag's unit)
_FLAGS: dict[str, tuple[str, Callable[[Any], Any]]] = {
    "controller": ("controller.mode", str),
    "model": ("model", str),
    "turn_rate": ("controller.lateral.turn_rate_rad_per_s", math.radians),
    "turn_path": ("controller.lateral.turn_path", str),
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

    if getattr(args, "from_log", None):
        if args.config:
            raise KangarooError("--config and --from-log both give the experiment: pass one of them")
        from kangaroo_pin.experiment.rebuild import logged_config

        cfg = logged_config(read_run_log(args.from_log, channels=False))
    else:
        cfg = load_config(ExperimentConfig, args.config) if args.config else ExperimentConfig()
    cfg = apply_overrides(cfg, args.overrides)
    flags = {
        name: conv(getattr(args, attr)) for attr, (name, conv) in _FLAGS.items() if getattr(args, attr) is not None
    }
    if getattr(args, "model", None) == "3d" and not any(
        o.startswith("controller.lateral.enabled=") for o in args.overrides
    ):
        flags["controller.lateral.enabled"] = True  # the 3-D robot's roll damping and turning (control/lateral.py)
    cfg = apply_overrides(cfg, flags)
    if cfg.controller.lateral.turn_rate_rad_per_s != 0.0 and cfg.model != "3d":
        raise KangarooError("--turn-rate needs --model 3d (the sagittal plant cannot turn)")
    if cfg.controller.lateral.turn_path != "circle" and cfg.controller.lateral.turn_rate_rad_per_s == 0.0:
        raise KangarooError(f"--turn-path {cfg.controller.lateral.turn_path} needs a --turn-rate (its circles' rate)")
    return cfg


def default_run_dir(mode: str, root: Path = Path("runs")) -> Path:
    """A new run directory ``root/<mode>-<YYYYmmdd-HHMMSS>[-N]``, created here (atomically: two runs started in the
    same second get different directories)."""
    stamp = f"{mode}-{time.strftime('%Y%m%d-%H%M%S')}"
    root.mkdir(parents=True, exist_ok=True)
    for n in range(1, 10000):
        out = root / (stamp if n == 1 else f"{stamp}-{n}")
        try:
            out.mkdir()
        except FileExistsError:
            continue
        return out
    raise KangarooError(f"{root}: no free run directory name for {stamp}; pass --out")


def check_condition(cfg: ExperimentConfig, db: GaitDatabase) -> None:
    """KangarooError, in degrees, if the commanded touchdown condition is outside the database's coverage."""
    c = cfg.controller
    cov = db.coverage()
    asked = {
        "speed_m_per_s": c.speed_m_per_s,
        "alpha_deg": math.degrees(c.alpha_rad),
        "beta_deg": math.degrees(c.beta_rad),
    }
    flags = {"speed_m_per_s": "--speed [m/s]", "alpha_deg": "--alpha [deg]", "beta_deg": "--beta [deg]"}
    for name, value in asked.items():
        lo, hi = cov[name]
        if not lo - 1e-9 <= value <= hi + 1e-9:
            raise KangarooError(
                f"{flags[name]} = {value:.4g} is outside the gait database's coverage {lo:.4g}..{hi:.4g}; the database "
                f"covers speed {cov['speed_m_per_s'][0]:.3g}..{cov['speed_m_per_s'][1]:.3g} m/s, alpha "
                f"{cov['alpha_deg'][0]:.1f}..{cov['alpha_deg'][1]:.1f} deg, beta {cov['beta_deg'][0]:.1f}.."
                f"{cov['beta_deg'][1]:.1f} deg"
            )


def _database(path: str | Path | None) -> GaitDatabase:
    from kangaroo_pin.control.database import load_database, load_default_database  # see experiment_config_from_args

    return load_database(path) if path else load_default_database()


def _remove_stale_figures(out: Path) -> None:
    """The figures and replay an earlier run left in ``out`` (they no longer match its log)."""
    for name in FIGURE_FILES:
        (out / name).unlink(missing_ok=True)


def _report_interrupted(log: Path) -> None:
    """Say where the interrupted run's log is (or that it had recorded nothing)."""
    try:
        status = read_run_log(log, channels=False).status if log.is_file() else ""
    except RunLogError:
        status = ""
    if status == "interrupted":
        print(f"kangaroo: run interrupted; its log up to the last flush: {log} (status interrupted)", file=sys.stderr)
    else:
        print("kangaroo: run interrupted before it recorded anything; no log was written", file=sys.stderr)


def _run(args: argparse.Namespace) -> int:
    from kangaroo_pin.experiment import run_experiment  # see experiment_config_from_args

    cfg = experiment_config_from_args(args)
    source = from_log_source(args)
    if args.replay and args.backend != "sim":
        raise KangarooError(f"--replay runs the stack in-process on a log; not with --backend {args.backend}")
    urdf = source.urdf if source is not None and not args.urdf else args.urdf
    mode = cfg.controller.mode
    db = _database(source.database if source is not None and not args.database else args.database)
    check_condition(cfg, db)
    if args.out:
        out = Path(args.out)
        if (out / LOG_FILE_NAME).exists() and not args.overwrite:
            raise KangarooError(
                f"{out / LOG_FILE_NAME} exists already; pass --overwrite to replace it, or another --out"
            )
    else:
        out = default_run_dir(mode)
    viewer = _live_viewer(args, cfg) if args.view else None
    operator = _operator_link(args)
    try:
        if args.home:
            from kangaroo_pin.experiment.homing_run import run_homed_experiment  # see experiment_config_from_args

            result = run_homed_experiment(
                cfg, args.backend, out, progress=not args.json, overwrite=args.overwrite, viewer=viewer, urdf=urdf,
                database=db, operator=operator,
            )  # fmt: skip
        elif args.backend == "sim":
            result = run_experiment(
                cfg,
                out,
                progress=not args.json,
                overwrite=args.overwrite,
                viewer=viewer,
                urdf=urdf,
                database=db,
                backend_factory=source.backend_factory() if source is not None else None,
            )
        else:
            from kangaroo_pin.experiment.realtime import run_realtime_experiment  # see experiment_config_from_args

            result = run_realtime_experiment(
                cfg, args.backend, out, progress=not args.json, overwrite=args.overwrite, viewer=viewer, urdf=urdf,
                database=db, operator=operator,
            )  # fmt: skip
    except BaseException as exc:
        if viewer is not None:
            viewer.close()
        if isinstance(exc, KeyboardInterrupt):
            _report_interrupted(out / LOG_FILE_NAME)
        if isinstance(exc, RunLogError):  # the log could not be written (a full disk, a name taken meanwhile)
            raise CommandFailed(str(exc)) from None
        raise
    finally:
        if operator is not None:
            operator.close()
    try:
        status = _report(args, cfg, result, out, source)
    except BaseException:
        if viewer is not None:
            viewer.close()
        raise
    if viewer is not None:
        _hold(viewer, keep=not args.no_keep)
    return status


def _operator_link(args: argparse.Namespace) -> Any:
    """The operator link of ``--operator PORT`` (None without it); its address and token go to stderr."""
    if args.operator is None:
        return None
    if args.backend == "sim":
        raise KangarooError("--operator drives the real-time runner: give --backend udp://HOST:PORT")
    # imported here: the Foxglove SDK is an extra (kangaroo-pin[operator]) and loads a native module
    from kangaroo_pin.experiment.operator_link import OperatorLink, OperatorSettings

    link = OperatorLink(OperatorSettings(host=args.operator_host, port=args.operator))
    print(f"operator: {link.url} token {link.token} (waiting for /kangaroo/start)", file=sys.stderr, flush=True)
    return link


def _live_viewer(args: argparse.Namespace, cfg: ExperimentConfig) -> Any:
    """The live viewer of ``--view``: the run's ground, paced to real time unless ``--fast`` or a board's real-time
    loop already is (``--backend udp://``: a pacer would sleep inside it); its URL printed (on stderr under
    ``--json``: stdout carries only the JSON)."""
    from kangaroo_pin.experiment.randomize import randomized_config  # see experiment_config_from_args
    from kangaroo_pin.experiment.setup import terrain
    from kangaroo_pin.model import load_robot
    from kangaroo_pin.viz import LiveViewer

    ground = terrain((randomized_config(cfg) if cfg.randomize else cfg).plant, cfg.seed, cfg.model)  # the run's ground
    period = None if args.fast or args.backend != "sim" else cfg.controller.control_period_s  # a show() per tick
    robot = load_robot("free-flyer" if cfg.model == "3d" else "sagittal")
    viewer = LiveViewer(robot, open_browser=False, terrain=ground, real_time_step_s=period, camera=args.view_camera)
    print(f"meshcat: {viewer.url}", file=sys.stderr if args.json else sys.stdout)
    return viewer


def _hold(viewer: Any, *, keep: bool) -> None:
    """Keep the live viewer open until Ctrl-C (``keep``), then close it."""
    try:
        if keep:
            print(f"kangaroo: the run has ended; the viewer stays open at {viewer.url} until Ctrl-C", file=sys.stderr)
            while True:
                time.sleep(0.2)
                interrupts.check()
    except KeyboardInterrupt:
        interrupts.clear()  # the Ctrl-C that closes the viewer ends the command normally
    finally:
        viewer.close()


def _report(args: argparse.Namespace, cfg: ExperimentConfig, result: Any, out: Path, source: Any) -> int:
    """The run's figures, then its summary as JSON or a table (with the comparison to the log it came from); the exit
    status: 1 with --strict for a run the robot failed, else 0."""
    if args.overwrite:
        _remove_stale_figures(out)
    plots = []
    if not args.no_plots:
        from kangaroo_pin.plots import plot_run

        plots = [str(p) for p in plot_run(out, out)]
    s = result.summary()
    s["log_path"] = str(out / "log.h5")
    s["plot_paths"] = plots
    s["per_stride"] = [asdict(r) for r in result.rows]  # as the log's summary_json has them
    if source is not None:
        s.update(source.report(result.summary() | {"per_stride": s["per_stride"]}))
    if args.json:
        print_json(s)
        return 1 if (args.strict and result.failure_cause is not None) else 0
    print(
        f"{cfg.controller.mode} run, seed {cfg.seed}: {result.strides_completed} of {cfg.strides} strides"
        + (
            ""
            if result.failure_cause is None
            else f"; failed at t = {result.failure_time_s:.3f} s: {result.failure_cause}"
        )
        + (f"; {result.stopped} (at rest at t = {result.stopped_time_s:.3f} s)" if result.stopped else "")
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
    if "roll_rms_deg" in s:  # a run on the 3-D plant
        x, y = s["path_xy_m"][-1]
        print(
            f"3-D: roll RMS {s['roll_rms_deg']:.2f} deg, max {s['roll_max_deg']:.2f} deg; heading change "
            f"{s['heading_change_deg']:.1f} deg (commanded {s['heading_change_commanded_deg']:.1f} deg); last "
            f"touchdown at x {x:.2f} m, y {y:.2f} m"
        )
    if result.realtime:
        rt = result.realtime
        print(
            f"real time ({args.backend}): {rt['deadline_misses']} deadline misses in {rt['ticks']} ticks, tick start "
            f"late {rt['tick_start_late_mean_us']:.0f} us mean ({rt['tick_start_late_max_us']:.0f} max); sensor "
            f"packets lost {rt['packets_lost']}, late {rt['packets_late']}; {rt['ticks_held']} ticks held"
        )
    print(f"log: {s['log_path']}")
    for p in plots:
        print(f"plot: {p}")
    if source is not None:
        source.print_report()
    # a run the robot failed is still a complete, judged experiment (exit 0); --strict makes it exit 1
    return 1 if (args.strict and result.failure_cause is not None) else 0
