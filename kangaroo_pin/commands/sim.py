"""``kangaroo sim``: run the plant on its own (passive drop, one passive stance); degrees at this edge."""

from __future__ import annotations

import argparse
import math
import time

from kangaroo_pin.commands._common import (
    add_json_flag,
    bounded,
    deg,
    print_json,
    print_table,
    rad,
)


def _plant(args: argparse.Namespace):
    from kangaroo_pin.model import load_robot
    from kangaroo_pin.sim.plant import Plant, PlantConfig

    cfg = PlantConfig(dt_s=args.dt_ms * 1e-3, friction_coefficient=args.mu, motors_enabled=args.motors == "short")
    return Plant(load_robot(), cfg)


def _print(fig: dict, as_json: bool) -> None:
    if as_json:
        print_json(fig)
    else:
        print_table([{"figure": k, "value": v} for k, v in fig.items()], floatfmt=".6g")


def _drop(args: argparse.Namespace) -> int:
    from kangaroo_pin.sim.initial import drop_state

    plant = _plant(args)
    q, v = drop_state(plant.robot, args.height, pitch_rad=rad(args.pitch))
    plant.set_state(q, v)
    e0 = plant.energy_j()
    isp = [plant.robot.q_index(j) for j in ("spring_left", "spring_right")]
    max_def = 0.0
    n = int(round(args.duration / plant.dt))
    wall = time.perf_counter()
    for _ in range(n):
        plant.step()
        max_def = max(max_def, abs(float(plant.q[isp[0]])), abs(float(plant.q[isp[1]])))
    wall = time.perf_counter() - wall
    e1 = plant.energy_j()
    fig = {
        "height_m": args.height,
        "duration_s": args.duration,
        "dt_s": args.dt_ms * 1e-3,
        "motors": args.motors,
        "max_spring_deflection_deg": deg(max_def),
        "final_hip_height_m": float(plant.q[1]),
        "final_com_height_m": float(plant.com()[2]),
        "final_pitch_deg": deg(float(plant.q[2])),
        "energy_start_j": e0,
        "energy_end_j": e1,
        "work_drives_j": plant.work_drives_j,
        "work_spring_damping_j": plant.work_damping_j,
        # what the drives and the damping do not explain: impacts, friction, stops (<= 0) and integration error
        "energy_unexplained_j": e1 - e0 - plant.work_drives_j - plant.work_damping_j,
        "n_contact_steps": plant.steps - plant.smooth_steps,
        "wall_time_s": wall,
        "real_time_factor": args.duration / wall if wall > 0 else math.inf,
    }
    _print(fig, args.json)
    return 0


def _stance(args: argparse.Namespace) -> int:
    from kangaroo_pin.sim.initial import touchdown_state
    from kangaroo_pin.sim.stance import run_stance

    plant = _plant(args)
    t0 = 0.01
    q, v = touchdown_state(plant.robot, args.speed, rad(args.alpha), rad(args.beta), time_before_s=t0)
    plant.set_state(q, v)
    res = run_stance(plant, touchdown_time_s=t0)
    fig = {
        "speed_m_per_s": args.speed,
        "alpha_deg": args.alpha,
        "beta_deg": args.beta,
        "dt_s": args.dt_ms * 1e-3,
        "stance_time_s": res.stance_time_s,
        "liftoff_angle_deg": deg(res.liftoff_angle_rad),
        "liftoff_velocity_x_m_per_s": float(res.liftoff_v[0]),
        "liftoff_velocity_z_m_per_s": float(res.liftoff_v[1]),
        "liftoff_pitch_deg": deg(float(res.liftoff_q[2])),
        "max_spring_deflection_deg": deg(res.max_spring_deflection_rad),
        "max_friction_ratio": res.max_friction_ratio,
        "n_slip_steps": res.slip_steps,
    }
    _print(fig, args.json)
    return 0


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--dt-ms",
        type=bounded(float, 0.0, 5.0, "ms", low_open=True),
        default=0.5,
        help="physics step [ms] (default 0.5)",
    )
    p.add_argument(
        "--mu", type=bounded(float, 0.0, 10.0), default=0.8, help="Coulomb friction coefficient (default 0.8)"
    )
    p.add_argument(
        "--motors",
        choices=("off", "short"),
        default="off",
        help="drivers disabled (windings open, default) or holding 0 V (windings shorted: braking)",
    )
    add_json_flag(p)


def register(sub) -> None:
    p = sub.add_parser("sim", help="run the plant alone (passive drop, one passive stance)")
    verbs = p.add_subparsers(dest="verb", metavar="<verb>")
    d = verbs.add_parser("drop", help="drop the robot passively from a height and report springs, height, energy")
    d.add_argument(
        "--height", type=bounded(float, 0.0, 5.0, "m"), default=0.1, help="height of the leg tips above the ground [m]"
    )
    d.add_argument(
        "--duration",
        type=bounded(float, 0.0, 60.0, "s", low_open=True),
        default=1.0,
        help="simulated time [s] (up to 60)",
    )
    d.add_argument(
        "--pitch", type=bounded(float, -90.0, 90.0, "deg"), default=0.0, help="initial pitch [deg] (positive nose down)"
    )
    _common(d)
    d.set_defaults(func=_drop)
    s = verbs.add_parser("stance", help="one passive stance from a touchdown condition (V, alpha, beta)")
    s.add_argument(
        "--speed", type=bounded(float, 0.0, 20.0, "m/s", low_open=True), default=1.5, help="touchdown speed [m/s]"
    )
    s.add_argument(
        "--alpha", type=bounded(float, 0.0, 90.0, "deg"), default=44.0, help="velocity angle below the horizontal [deg]"
    )
    s.add_argument("--beta", type=bounded(float, 0.0, 90.0, "deg"), default=58.0, help="landing angle [deg]")
    _common(s)
    s.set_defaults(func=_stance)
    p.set_defaults(func=lambda args: (p.print_help(), 2)[1])
