"""``kangaroo model``: print the robot model (DoFs, joints with limits, masses, COM); regenerate the URDF."""

from __future__ import annotations

import argparse
import math
from typing import Any

from kangaroo_pin.commands._common import add_json_flag, print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="the robot model: summary (default) or URDF regeneration")
    p.add_argument("--root", choices=["sagittal", "free-flyer"], default="sagittal", help="root joint")
    p.add_argument("--urdf", default=None, help="URDF to load instead of the shipped one")
    add_json_flag(p)
    p.set_defaults(func=_summary)
    verbs = p.add_subparsers(dest="verb", metavar="<verb>")
    s = verbs.add_parser("show", help="print DoFs, joints with limits, link masses, total mass and COM")
    s.add_argument("--root", choices=["sagittal", "free-flyer"], default="sagittal")
    s.add_argument("--urdf", default=None)
    add_json_flag(s)
    s.set_defaults(func=_summary)
    u = verbs.add_parser("urdf", help="write the URDF generated from the default parameters")
    u.add_argument("--out", default=None, help="output path (default: the repository's urdf/kangaroo.urdf)")
    u.add_argument("--check", action="store_true", help="exit 1 if the file differs from what would be written")
    u.set_defaults(func=_urdf)


def json_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """``KangarooModel.summary()`` in the CLI's JSON key convention (docs/cli.md): ``urdf`` -> ``urdf_path``,
    ``nq`` / ``nv`` -> ``n_q`` / ``n_v``; the rest as it is."""
    renamed = {"urdf": "urdf_path", "nq": "n_q", "nv": "n_v"}
    return {renamed.get(k, k): v for k, v in summary.items()}


def _summary(args: argparse.Namespace) -> int:
    from kangaroo_pin.model import load_robot

    robot = load_robot(args.root, urdf_path=args.urdf)
    s = robot.summary()
    if args.json:
        print_json(json_summary(s))
        return 0
    print(f"kangaroo robot from {s['urdf']}")
    print(f"root: {s['root']}   nq = {s['nq']}   nv = {s['nv']}")
    print_table(
        [
            {
                "joint": j["name"],
                "q": j["idx_q"],
                "v": j["idx_v"],
                "lower_deg": math.degrees(j["lower_rad"]),
                "upper_deg": math.degrees(j["upper_rad"]),
                "vel_limit_deg_s": math.degrees(j["velocity_limit_rad_per_s"]),
                "effort_Nm": j["effort_limit_nm"],
                "actuated": "yes" if j["actuated"] else "passive",
            }
            for j in s["joints"]
        ],
        floatfmt=".1f",
    )
    print()
    print_table([{"body (of joint)": k, "mass_kg": v} for k, v in s["link_masses_kg"].items()], floatfmt=".4f")
    c = s["com_in_world_m"]
    print(f"\ntotal mass: {s['total_mass_kg']:.3f} kg")
    print(f"COM in world: x = {c[0]:+.4f} m, y = {c[1]:+.4f} m, z = {c[2]:+.4f} m ({s['configuration']})")
    return 0


def _urdf(args: argparse.Namespace) -> int:
    from pathlib import Path

    from kangaroo_pin.urdf_gen import default_urdf_path, urdf_text, write_urdf

    out = Path(args.out) if args.out else default_urdf_path()
    if args.check:
        current = out.read_text() if out.exists() else ""
        if current != urdf_text():
            print(f"{out} is out of date; regenerate with `kangaroo model urdf --out {out}`")
            return 1
        print(f"{out} is current")
        return 0
    print(write_urdf(out))
    return 0
