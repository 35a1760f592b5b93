"""``kangaroo rslip``: strides, fixed points and the Fig. 3 map of the R-SLIP template (degrees at this edge)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from kangaroo_pin.commands._common import (
    add_json_flag,
    bounded,
    check_writable_dir,
    deg,
    finite_float,
    print_json,
    print_table,
    progress,
    rad,
)
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.params import RSlipParams


def _add_params(p: argparse.ArgumentParser) -> None:
    d = RSlipParams()
    p.add_argument(
        "--stiffness",
        type=bounded(float, 0.0, 1e4, "N m/rad", low_open=True),
        default=d.stiffness_nm_per_rad,
        help="virtual-leg stiffness [N·m/rad] (default 2 x 16.2: both legs in parallel)",
    )
    p.add_argument(
        "--mass", type=bounded(float, 0.0, 1e3, "kg", low_open=True), default=d.mass_kg, help="point mass [kg]"
    )


_SPEED = bounded(float, 0.0, 20.0, "m/s", low_open=True)
_ANGLE = finite_float  # the template says which angles are valid, and why (they depend on the leg's geometry)
_N_BETAS = bounded(int, 2, 10000)


def _beta_range(args: argparse.Namespace) -> None:
    if not args.beta_min < args.beta_max:
        raise KangarooError(f"--beta-min ({args.beta_min} deg) must be below --beta-max ({args.beta_max} deg)")


def _params(args: argparse.Namespace) -> RSlipParams:
    return RSlipParams(mass_kg=args.mass, stiffness_nm_per_rad=args.stiffness)


def _stride(args: argparse.Namespace) -> int:
    from kangaroo_pin.rslip import stride

    res = stride(args.speed, rad(args.alpha), rad(args.beta), _params(args), history=False)
    fig = res.figures()
    if args.json:
        print_json(fig)
    else:
        print_table([{"figure": k, "value": v} for k, v in fig.items()], floatfmt=".6g")
    return 0 if res.ok else 1


def _fp_rows(points) -> list[dict]:
    return [
        {
            "speed_m_per_s": p.speed_m_per_s,
            "beta_deg": deg(p.beta_rad),
            "alpha_star_deg": deg(p.alpha_rad),
            "eigenvalue": p.eigenvalue,
            "stable": p.stable,
        }
        for p in points
    ]


def _fixed_points(args: argparse.Namespace) -> int:
    from kangaroo_pin.rslip import find_fixed_points

    params = _params(args)
    if args.beta is not None:
        betas = [rad(b) for b in args.beta]
    else:
        _beta_range(args)
        n = args.n_betas
        betas = [rad(args.beta_min + (args.beta_max - args.beta_min) * i / (n - 1)) for i in range(n)]
    points = []
    for b in progress(betas, desc="fixed points", enabled=not args.json and len(betas) > 10):
        points.extend(find_fixed_points(args.speed, b, params))
    rows = _fp_rows(points)
    if args.json:
        print_json({"speed_m_per_s": args.speed, "fixed_points": rows})
    else:
        print_table([{k: v for k, v in r.items() if k != "speed_m_per_s"} for r in rows], floatfmt=".6g")
    return 0


def _map(args: argparse.Namespace) -> int:
    import numpy as np

    from kangaroo_pin.rslip import fixed_point_map
    from kangaroo_pin.rslip.plot import plot_fixed_point_map

    _beta_range(args)
    check_writable_dir(Path(args.out).parent, "figure")
    betas = np.radians(np.linspace(args.beta_min, args.beta_max, args.n_betas))
    t0 = time.perf_counter()
    pts = fixed_point_map(
        args.speeds, betas, _params(args), progress=lambda jobs: progress(jobs, total=len(jobs), desc="Fig. 3 map")
    )
    elapsed = time.perf_counter() - t0
    out = plot_fixed_point_map(pts, args.out)
    summary = {
        "figure_path": str(out),
        "elapsed_s": elapsed,
        "n_fixed_points": len(pts),
        "n_stable_fixed_points": sum(p.stable for p in pts),
        "speeds_m_per_s": list(args.speeds),
    }
    if args.json:
        summary["fixed_points"] = _fp_rows(pts)
        print_json(summary)
    else:
        print(f"wrote {out}: {len(pts)} fixed points ({summary['n_stable_fixed_points']} stable) in {elapsed:.2f} s")
    return 0


def register(sub) -> None:
    """Add the ``rslip`` noun with verbs ``stride``, ``fixed-points``, ``map``."""
    noun = sub.add_parser("rslip", help="R-SLIP template: strides, fixed points, Fig. 3")
    verbs = noun.add_subparsers(dest="verb", metavar="<verb>")

    p = verbs.add_parser("stride", help="one stride from a touchdown condition")
    p.add_argument("--speed", type=_SPEED, default=1.5, help="touchdown speed V_amp [m/s]")
    p.add_argument("--alpha", type=_ANGLE, default=44.0, help="touchdown velocity angle below horizontal [deg]")
    p.add_argument("--beta", type=_ANGLE, default=58.0, help="landing angle [deg]")
    _add_params(p)
    add_json_flag(p)
    p.set_defaults(func=_stride)

    p = verbs.add_parser("fixed-points", help="fixed points alpha* and their stability at one speed")
    p.add_argument("--speed", type=_SPEED, default=1.5, help="touchdown speed V_amp [m/s]")
    p.add_argument("--beta", type=_ANGLE, nargs="+", default=None, help="landing angle(s) [deg] (default: a sweep)")
    p.add_argument("--beta-min", type=_ANGLE, default=10.0, help="sweep start [deg]")
    p.add_argument("--beta-max", type=_ANGLE, default=85.0, help="sweep end [deg]")
    p.add_argument("--n-betas", type=_N_BETAS, default=101, help="sweep points (2..10000)")
    _add_params(p)
    add_json_flag(p)
    p.set_defaults(func=_fixed_points)

    p = verbs.add_parser("map", help="Fig. 3: fixed points over (alpha, beta) for several speeds, as a PNG")
    p.add_argument("--speeds", type=_SPEED, nargs="+", default=[1.5, 1.8, 2.0, 2.5], help="touchdown speeds [m/s]")
    p.add_argument("--beta-min", type=_ANGLE, default=10.0, help="landing angle sweep start [deg]")
    p.add_argument("--beta-max", type=_ANGLE, default=85.0, help="landing angle sweep end [deg]")
    p.add_argument("--n-betas", type=_N_BETAS, default=101, help="landing angles per speed (2..10000)")
    p.add_argument("--out", default="fig3.png", help="PNG to write")
    _add_params(p)
    add_json_flag(p)
    p.set_defaults(func=_map)

    noun.set_defaults(func=lambda args: (noun.print_help(), 2)[1])
