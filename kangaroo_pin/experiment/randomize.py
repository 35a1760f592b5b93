"""The randomized plant: a robot and ground that are not the controller's model, drawn from the run's seed.

``ExperimentConfig(randomize=True)`` (``kangaroo run --randomize``, or ``--param randomize=true`` in a sweep) runs
on :func:`randomized_config`: every :data:`RANDOMIZED_RANGES` field of ``PlantSetup`` drawn uniformly within its
range, pushes of a uniformly drawn impulse up to 1 N s, and the sensor faults. The draw comes from
``numpy.random.default_rng([seed, DRAW_STREAM])``, a stream of its own (the sensor noise, terrain phases and push
times keep theirs), so one seed is one robot; the run's log stores the draw as the config's ``plant`` and
``disturbances`` (``read_run_log(RUN).config``), and running that stored config again draws the same robot. The
controller is built from ``config.controller`` alone: it keeps the nominal model and is not told the draw.

Each field can be set on its own, without the randomizer (``--set plant.gear_efficiency=0.6``, ``--config``);
PlantSetup checks its (wider) valid range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from kangaroo_pin.experiment.config import Disturbances, ExperimentConfig, PlantSetup

__all__ = [
    "RandomizedRange",
    "RANDOMIZED_RANGES",
    "PUSH_IMPULSE_RANGE_NS",
    "DRAW_STREAM",
    "draw_plant",
    "randomized_config",
]

DRAW_STREAM: int = 14
"""Second word of the draw's seed sequence [seed, DRAW_STREAM]: the randomized plant's own random stream."""


@dataclass(frozen=True)
class RandomizedRange:
    """One randomized PlantSetup field: drawn uniformly in [low, high] (SI units; ``shown`` converts for tables).

    Attributes:
        field: the PlantSetup field.
        low, high: the range [SI].
        label: what it is, in words, with the unit of ``shown``.
        shown: factor from SI to the unit the tables print (e.g. 1000 for mm, 180 / pi for deg).
    """

    field: str
    low: float
    high: float
    label: str
    shown: float = 1.0


_MM, _DEG = 1000.0, 180.0 / math.pi

RANDOMIZED_RANGES: tuple[RandomizedRange, ...] = (
    RandomizedRange("body_mass_scale", 0.85, 1.15, "body mass [x nominal]"),
    RandomizedRange("body_com_offset_x_m", -0.01, 0.01, "body COM offset x [mm]", _MM),
    RandomizedRange("body_com_offset_z_m", -0.01, 0.01, "body COM offset z [mm]", _MM),
    RandomizedRange("leg_stiffness_scale", 0.8, 1.2, "leg stiffness [x nominal]"),
    RandomizedRange("spring_damping_scale", 0.5, 3.0, "leg spring damping [x nominal]"),
    RandomizedRange("tail_mass_scale", 0.9, 1.1, "tail mass [x nominal]"),
    RandomizedRange("motor_resistance_scale", 0.85, 1.15, "motor resistance [x nominal]"),
    RandomizedRange("motor_torque_constant_scale", 0.9, 1.1, "motor torque constant [x nominal]"),
    RandomizedRange("gear_efficiency", 0.6, 0.8, "gear efficiency [-]"),
    RandomizedRange("friction_coefficient", 0.5, 1.0, "ground friction coefficient [-]"),
    RandomizedRange("terrain_amplitude_m", 0.0, 0.01, "ground height amplitude [mm]", _MM),
    RandomizedRange("terrain_slope_rad", -math.radians(3.0), math.radians(3.0), "ground slope [deg]", _DEG),
    RandomizedRange("ground_sinkage_m", 0.0, 0.015, "ground sinkage under the robot's weight [mm]", _MM),
    RandomizedRange("imu_misalignment_rad", -math.radians(1.0), math.radians(1.0), "IMU misalignment [deg]", _DEG),
    RandomizedRange("ir_front_offset_x_m", -0.005, 0.005, "front IR offset x [mm]", _MM),
    RandomizedRange("ir_front_offset_z_m", -0.005, 0.005, "front IR offset z [mm]", _MM),
    RandomizedRange("ir_rear_offset_x_m", -0.005, 0.005, "rear IR offset x [mm]", _MM),
    RandomizedRange("ir_rear_offset_z_m", -0.005, 0.005, "rear IR offset z [mm]", _MM),
    RandomizedRange("sensor_latency_s", 0.0, 0.004, "extra IMU / IR latency [ms]", _MM),
)
"""The randomized PlantSetup fields and their ranges (issue 14's list; docs/sim.md, "The randomized plant")."""

PUSH_IMPULSE_RANGE_NS: tuple[float, float] = (0.0, 1.0)
"""The pushes' impulse, drawn uniformly in this range [N s] (pushes and sensor faults are always on)."""


def draw_plant(seed: int) -> tuple[PlantSetup, Disturbances]:
    """The randomized plant and disturbances of ``seed`` (the other PlantSetup fields at their defaults, e.g. the
    compliant ground's damping ratio)."""
    rng = np.random.default_rng([int(seed), DRAW_STREAM])
    values = {r.field: float(rng.uniform(r.low, r.high)) for r in RANDOMIZED_RANGES}
    impulse = float(rng.uniform(*PUSH_IMPULSE_RANGE_NS))
    return PlantSetup(**values), Disturbances(pushes=True, push_impulse_ns=impulse, sensor_faults=True)


def randomized_config(config: ExperimentConfig) -> ExperimentConfig:
    """``config`` with its plant and disturbances replaced by the draw of ``config.seed`` (``randomize`` kept)."""
    plant, disturbances = draw_plant(config.seed)
    return replace(config, plant=plant, disturbances=disturbances, randomize=True)
