"""``kangaroo database build | show | plot``: the offline gait database."""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from kangaroo_pin.commands._common import add_json_flag, bounded, check_writable_dir, print_json
from kangaroo_pin.errors import DatabaseError, KangarooError

DEFAULT_BUILD_OUT: str = "gait_database.npz"
"""Where ``kangaroo database build`` writes without ``--out`` (in the current directory; never the shipped file)."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("database", help="the offline gait database (build, show, plot)")
    verbs = p.add_subparsers(dest="verb", metavar="<verb>", required=True)
    b = verbs.add_parser("build", help="build the database over a grid of touchdown conditions")
    from kangaroo_pin.control.database import (
        DEFAULT_ALPHAS_DEG,
        DEFAULT_BETAS_DEG,
        DEFAULT_SPEEDS,
    )

    b.add_argument(
        "--speeds",
        nargs=3,
        type=float,
        metavar=("START", "STOP", "STEP"),
        default=DEFAULT_SPEEDS,
        help="touchdown speed range [m/s] (default %(default)s)",
    )
    b.add_argument(
        "--alphas",
        nargs=3,
        type=float,
        metavar=("START", "STOP", "STEP"),
        default=DEFAULT_ALPHAS_DEG,
        help="touchdown velocity angle range [deg] (default %(default)s)",
    )
    b.add_argument(
        "--betas",
        nargs=3,
        type=float,
        metavar=("START", "STOP", "STEP"),
        default=DEFAULT_BETAS_DEG,
        help="landing angle range [deg] (default %(default)s)",
    )
    b.add_argument("--workers", type=bounded(int, 1, 256), default=2, help="worker processes (default 2)")
    b.add_argument(
        "--out",
        default=DEFAULT_BUILD_OUT,
        help=f"output file (default ./{DEFAULT_BUILD_OUT}; the shipped database is replaced only if named here)",
    )
    b.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    add_json_flag(b)
    b.set_defaults(func=_build)
    for name, helptext in (
        ("show", "print the entry for a touchdown condition"),
        ("plot", "draw Fig. 4 (leg) and Fig. 6 (tail) for a touchdown condition"),
    ):
        s = verbs.add_parser(name, help=helptext)
        s.add_argument(
            "--speed", type=bounded(float, 0.0, 20.0, "m/s", low_open=True), default=1.5, help="touchdown speed [m/s]"
        )
        s.add_argument(
            "--alpha", type=bounded(float, 0.0, 90.0, "deg"), default=44.0, help="touchdown velocity angle [deg]"
        )
        s.add_argument("--beta", type=bounded(float, 0.0, 90.0, "deg"), default=58.0, help="landing angle [deg]")
        s.add_argument("--mode", choices=["exact", "nearest", "interpolate"], default="interpolate")
        s.add_argument("--clamp", action="store_true", help="clamp a condition outside the covered range")
        s.add_argument("--database", default=None, help="database file (default: the shipped one)")
        if name == "show":
            add_json_flag(s)
            s.set_defaults(func=_show)
        else:
            s.add_argument("--out-dir", default=".", help="directory for fig4_leg.png and fig6_tail.png")
            s.set_defaults(func=_plot)


def _load(args: argparse.Namespace):
    from kangaroo_pin.control.database import load_database, load_default_database

    return load_database(args.database) if args.database else load_default_database()


def _build(args: argparse.Namespace) -> int:
    from kangaroo_pin.control.database import (
        Grid,
        build_database,
        default_database_path,
        save_database,
    )

    grid = Grid.from_ranges(tuple(args.speeds), tuple(args.alphas), tuple(args.betas))
    out = args.out
    if Path(out).exists() and not args.overwrite:
        shipped = " (the shipped database)" if Path(out).resolve() == default_database_path() else ""
        raise KangarooError(f"{out}{shipped} exists already; pass --overwrite to replace it, or another --out")
    check_writable_dir(Path(out).resolve().parent, "database")  # before the build, not after it
    from tqdm import tqdm

    t0 = time.perf_counter()
    with tqdm(total=grid.size, desc="conditions", file=sys.stderr, dynamic_ncols=True) as bar:
        db = build_database(grid, workers=args.workers, progress=bar.update)
    elapsed = time.perf_counter() - t0
    save_database(db, out)
    summary = {
        "database_path": str(out),
        "n_conditions": grid.size,
        "build_time_s": elapsed,
        "conditions_per_s": grid.size / elapsed,
        "n_conditions_by_status": db.status_counts(),
        "coverage": db.coverage(),
    }
    if args.json:
        print_json(summary)
    else:
        print(f"built {grid.size} conditions in {elapsed:.1f} s ({grid.size / elapsed:.0f} /s) -> {out}")
        for k, v in db.status_counts().items():
            print(f"  {k}: {v}")
    return 0


def entry_figures(e) -> dict:
    return {
        "speed_m_per_s": e.speed_m_per_s,
        "alpha_deg": math.degrees(e.alpha_rad),
        "beta_deg": math.degrees(e.beta_rad),
        "stance_time_s": e.stance_time_s,
        "flight_time_s": e.flight_time_s,
        "period_s": e.period_s,
        "liftoff_angle_deg": math.degrees(e.liftoff_angle_rad),
        "landing_angle_deg": math.degrees(e.landing_angle_rad),
        "next_alpha_deg": math.degrees(e.next_alpha_rad),
        "mean_forward_speed_m_per_s": e.mean_forward_speed_m_per_s,
        "apex_height_m": e.apex_height_m,
        "leg_coeffs_rad_per_s_k": list(e.leg_stance.coeffs),
        "tail_coeffs_rad_per_s_k": list(e.tail_flight.coeffs),
    }


def _lookup(args: argparse.Namespace, db):
    """The entry at the CLI's condition (degrees); the error names the CLI's flags, not the API's arguments."""
    try:
        return db.lookup(args.speed, math.radians(args.alpha), math.radians(args.beta), args.mode, clamp=args.clamp)
    except DatabaseError as exc:
        raise DatabaseError(
            str(exc).replace("pass clamp=True", "pass --clamp").replace("use mode=", "use --mode ")
        ) from None


def _show(args: argparse.Namespace) -> int:
    db = _load(args)
    e = _lookup(args, db)
    fig = entry_figures(e)
    fig["mode"] = args.mode
    if args.json:
        print_json(fig)
        return 0
    print(
        f"touchdown condition V = {fig['speed_m_per_s']:.3f} m/s, alpha = {fig['alpha_deg']:.2f} deg, "
        f"beta = {fig['beta_deg']:.2f} deg ({args.mode})"
    )
    for k in (
        "stance_time_s",
        "flight_time_s",
        "period_s",
        "liftoff_angle_deg",
        "landing_angle_deg",
        "next_alpha_deg",
        "mean_forward_speed_m_per_s",
        "apex_height_m",
    ):
        print(f"  {k:28s} {fig[k]:.5g}")
    print("  leg stance quintic a0..a5  " + " ".join(f"{c:+.5e}" for c in fig["leg_coeffs_rad_per_s_k"]))
    print("  tail flight quintic b0..b5 " + " ".join(f"{c:+.5e}" for c in fig["tail_coeffs_rad_per_s_k"]))
    return 0


def _plot(args: argparse.Namespace) -> int:
    from pathlib import Path

    from kangaroo_pin.control.plots import plot_leg_stride, plot_tail_flight
    from kangaroo_pin.control.tail_law import tail_flight_trajectory
    from kangaroo_pin.model import load_robot
    from kangaroo_pin.rslip import stride

    db = _load(args)
    e = _lookup(args, db)
    res = stride(e.speed_m_per_s, e.alpha_rad, e.beta_rad, db.rslip_params, history=True)
    law = tail_flight_trajectory(
        load_robot(params=db.robot_params), e.leg_flight(), tail_start_rad=db.settings.tail_start_rad
    )
    if res.t_s is None or res.theta_rad is None:  # history=True gives them
        raise KangarooError("the R-SLIP stride returned no stance history to plot")
    out = Path(args.out_dir)
    a = plot_leg_stride(
        e, out / "fig4_leg.png", rslip_theta=(res.t_s, res.theta_rad), zeta_rad=db.rslip_params.zeta_rad
    )
    b = plot_tail_flight(
        e,
        out / "fig6_tail.png",
        law_samples=(law.t_s, law.tail_rad),
        stops_rad=(db.robot_params.tail_lower_limit_rad, db.robot_params.tail_upper_limit_rad),
    )
    print(a)
    print(b)
    return 0
