"""Load the kangaroo robot into Pinocchio and print its mass properties; optionally sample configurations.

python examples/load_model.py                 # summary at the nominal configuration
python examples/load_model.py --samples 100   # COM spread over random joint configurations
"""

from __future__ import annotations

import argparse

import numpy as np

from kangaroo_pin import load_robot


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", choices=("sagittal", "free-flyer"), default="sagittal")
    parser.add_argument("--samples", type=int, default=20, help="random configurations to evaluate")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=None, help="accepted for uniformity; unused")
    args = parser.parse_args()

    robot = load_robot(args.root)
    q = robot.nominal_configuration(z=0.2)
    print(f"URDF: {robot.urdf_path}")
    print(f"nq = {robot.nq}, nv = {robot.nv}, joints: {', '.join(robot.joint_names)}")
    print(f"total mass: {robot.total_mass_kg:.3f} kg")
    print(f"COM at the nominal configuration (world) [m]: {np.round(robot.com(q), 4)}")
    for frame in ("arc_tip_left", "tail_tip", "imu"):
        print(f"{frame:>13} at {np.round(robot.frame_placement(q, frame).translation, 4)} m")

    rng = np.random.default_rng(args.seed)
    lo, hi = robot.model.lowerPositionLimit, robot.model.upperPositionLimit
    coms = []
    for _ in range(args.samples):
        qi = q.copy()
        for j in ("hip_left", "hip_right", "tail"):
            i = robot.q_index(j)
            qi[i] = rng.uniform(lo[i], hi[i])
        coms.append(robot.com(qi))
    coms = np.array(coms)
    print(
        f"COM over {args.samples} random hip/tail angles: x {coms[:, 0].mean():+.4f} +- {coms[:, 0].std():.4f} m, "
        f"z {coms[:, 2].mean():+.4f} +- {coms[:, 2].std():.4f} m"
    )


if __name__ == "__main__":
    main()
