"""Reference set-ups for validating the plant: the robot reduced to the R-SLIP template.

``rslip_equivalent(...)`` builds the robot with its legs and tail at a small fraction of their mass (the rest in
the body, so the total stays 5.4 kg), undamped springs, and a plant configuration with the body pitch locked,
the rim treated as a full circle, free hips (drives disabled, no rotor inertia) and ample friction: the R-SLIP's
assumptions. One stance of it should reproduce ``kangaroo_pin.rslip.stride`` with both springs in parallel
(``RobotParams.rslip()``: stiffness 2 x 16.2 N m/rad).
"""

from __future__ import annotations

import tempfile
from dataclasses import replace
from pathlib import Path

from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.params import RobotParams
from kangaroo_pin.sim.plant import PlantConfig
from kangaroo_pin.urdf_gen import write_urdf


def light_params(mass_fraction: float = 0.01, base: RobotParams | None = None) -> RobotParams:
    """Parameters with legs and tail at ``mass_fraction`` of their mass, the body carrying the rest; no damping."""
    base = base or RobotParams()
    ml = base.legs_mass_total_kg * mass_fraction
    mt = base.tail_mass_kg * mass_fraction
    return replace(
        base,
        legs_mass_total_kg=ml,
        tail_mass_kg=mt,
        body_mass_kg=base.total_mass_kg - ml - mt,
        spring_damping_nms_per_rad=0.0,
    )


def rslip_equivalent(
    mass_fraction: float = 0.01,
    dt_s: float = 2.5e-4,
    directory: str | Path | None = None,
    friction_coefficient: float = 10.0,
) -> tuple[KangarooModel, PlantConfig]:
    """(robot, plant config) of the R-SLIP-equivalent robot; its URDF is written to ``directory`` (default: tmp)."""
    params = light_params(mass_fraction)
    directory = Path(directory) if directory is not None else Path(tempfile.mkdtemp(prefix="kangaroo_light_"))
    path = write_urdf(directory / f"kangaroo_light_{mass_fraction:g}.urdf", params)
    robot = load_robot(urdf_path=path, params=params)
    cfg = PlantConfig(
        dt_s=dt_s,
        rim="full-circle",
        lock_pitch=True,
        motors_enabled=False,
        reflect_rotor_inertia=False,
        friction_coefficient=friction_coefficient,
    )
    return robot, cfg


__all__ = ["light_params", "rslip_equivalent"]
