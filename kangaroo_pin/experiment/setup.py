"""Building an experiment from its config: the controller, the plant's robot, the ground, the sensors, the backend,
and the push schedule.

The controller is built first, so a commanded condition outside the gait database raises ``ControlError`` before
anything else is built or written.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from kangaroo_pin.control.controller import Controller
from kangaroo_pin.control.database import GaitDatabase
from kangaroo_pin.errors import ConfigError, ControlError
from kangaroo_pin.experiment.config import Disturbances, ExperimentConfig, PlantSetup
from kangaroo_pin.experiment.plant3d import FreeFlyerTouchdown
from kangaroo_pin.experiment.randomize import randomized_config
from kangaroo_pin.model import KangarooModel, RootKind, load_robot
from kangaroo_pin.params import RobotParams
from kangaroo_pin.robot.drives import MotorParams
from kangaroo_pin.sim.backend_sim import SensorMounting, SimBackend, SimConfig, default_sensor_config
from kangaroo_pin.sim.initial import InitialCondition, TouchdownCondition
from kangaroo_pin.sim.plant import PlantConfig
from kangaroo_pin.sim.sensors import FaultConfig, SensorSuiteConfig
from kangaroo_pin.sim.terrain import FlatGround, SumOfSinesGround, SumOfSinesGround2D, Terrain
from kangaroo_pin.sim.truth import TruthBackend

__all__ = [
    "Experiment",
    "PushSchedule",
    "build_experiment",
    "plant_robot",
    "plant_params",
    "plant_config",
    "sensor_mounting",
    "terrain",
    "sensor_config",
    "BackendFactory",
    "TERRAIN_WAVELENGTHS_M",
]

TERRAIN_WAVELENGTHS_M: tuple[float, float, float] = (0.37, 0.61, 1.13)
"""Wavelengths of the uneven ground's three sines [m]."""

BackendFactory = Callable[..., TruthBackend]
"""``factory(sim_config, robot=..., terrain=...) -> backend``: SimBackend's signature (tests pass a subclass)."""


def plant_params(plant: PlantSetup) -> RobotParams:
    """The plant robot's parameters: the shipped RobotParams with the setup's masses and springs (the body COM
    offset goes to the URDF writer, :func:`plant_robot`)."""
    base = RobotParams()
    return replace(
        base,
        body_mass_kg=base.body_mass_kg * plant.body_mass_scale,
        spring_stiffness_nm_per_rad=base.spring_stiffness_nm_per_rad * plant.leg_stiffness_scale,
        spring_damping_nms_per_rad=base.spring_damping_nms_per_rad * plant.spring_damping_scale,
        tail_mass_kg=base.tail_mass_kg * plant.tail_mass_scale,
    )


def plant_robot(plant: PlantSetup, root: RootKind = "sagittal") -> KangarooModel:
    """The plant's robot on ``root``: the shipped one, or one built (URDF and Pinocchio model) from
    :func:`plant_params` and the body COM offset."""
    p = plant_params(plant)
    offset = (plant.body_com_offset_x_m, plant.body_com_offset_z_m)
    if p == RobotParams() and offset == (0.0, 0.0):
        return load_robot(root)
    # measured start-up cost: urdf_gen imports yourdfpy, trimesh and networkx (0.4 s of the runner's ~1.5 s import,
    # `python -X importtime`), needed only for a perturbed robot
    from kangaroo_pin.urdf_gen import write_urdf

    path = Path(tempfile.mkdtemp(prefix="kangaroo_plant_")) / "plant.urdf"
    return load_robot(root, urdf_path=write_urdf(path, p, offset), params=p)


def _drive(motor: MotorParams, plant: PlantSetup) -> MotorParams:
    if (plant.motor_resistance_scale, plant.motor_torque_constant_scale, plant.gear_efficiency) == (
        1.0,
        1.0,
        motor.gear_efficiency,
    ):
        return motor
    return replace(
        motor,
        terminal_resistance_ohm=motor.terminal_resistance_ohm * plant.motor_resistance_scale,
        torque_constant_nm_per_a=motor.torque_constant_nm_per_a * plant.motor_torque_constant_scale,
        gear_efficiency=plant.gear_efficiency,
    )


def plant_config(plant: PlantSetup) -> PlantConfig:
    """The plant's physics settings: the drives (resistance, torque constant, gear efficiency), the friction and
    the compliant ground of the setup; the rest at PlantConfig's defaults."""
    base = PlantConfig()
    return replace(
        base,
        friction_coefficient=plant.friction_coefficient,
        ground_sinkage_m=plant.ground_sinkage_m,
        ground_damping_ratio=plant.ground_damping_ratio,
        hip_motor=_drive(base.hip_motor, plant),
        tail_motor=_drive(base.tail_motor, plant),
    )


def sensor_mounting(plant: PlantSetup) -> SensorMounting:
    """The sensors' mounting errors and extra latency of the setup (none by default)."""
    offsets = tuple(
        (name, dx, dz)
        for name, dx, dz in (
            ("ir_front", plant.ir_front_offset_x_m, plant.ir_front_offset_z_m),
            ("ir_rear", plant.ir_rear_offset_x_m, plant.ir_rear_offset_z_m),
        )
        if dx != 0.0 or dz != 0.0
    )
    return SensorMounting(
        imu_pitch_misalignment_rad=plant.imu_misalignment_rad, ir_offsets_m=offsets, latency_s=plant.sensor_latency_s
    )


def _urdf_plant(urdf: str | Path, plant: PlantSetup, root: RootKind = "sagittal") -> KangarooModel:
    """The plant's robot from a given URDF (the scales would need the parameters it was made from)."""
    offset = (plant.body_com_offset_x_m, plant.body_com_offset_z_m)
    if plant_params(plant) != RobotParams() or offset != (0.0, 0.0):
        raise ConfigError(
            "plant.body_mass_scale, leg_stiffness_scale, spring_damping_scale, tail_mass_scale must be 1 and the "
            "body COM offsets 0 with a given URDF (the changed plant is generated from the default parameters); "
            "change the masses in the URDF instead"
        )
    return load_robot(root, urdf_path=urdf)


def terrain(plant: PlantSetup, seed: int, model: str = "sagittal") -> Terrain:
    """Flat ground, or three sines (:data:`TERRAIN_WAVELENGTHS_M`, random phases from ``seed``) whose peak-to-peak
    stays within twice ``terrain_amplitude_m``, and the incline ``terrain_slope_rad``, both ramped in from 0.2 m
    behind the start (the robot lands on level ground).

    For the 3-D model (``model="3d"``) uneven level ground varies across too: the same three sines along x and
    three more along y (the same wavelengths, their own phases), six of a sixth of the amplitude each, so the
    peak-to-peak still stays within twice it (:class:`~kangaroo_pin.sim.terrain.SumOfSinesGround2D`). With an
    incline the 3-D ground is the sagittal one (uneven along x only)."""
    if plant.terrain_amplitude_m <= 0 and plant.terrain_slope_rad == 0.0:
        return FlatGround()
    rng = np.random.default_rng(seed + 1000)
    k = 2 * np.pi / np.array(TERRAIN_WAVELENGTHS_M)  # wavenumbers [rad/m]
    ph = rng.uniform(0, 2 * np.pi, 3)
    if model == "3d" and plant.terrain_slope_rad == 0.0:
        ph_y = rng.uniform(0, 2 * np.pi, 3)
        wavenumbers = tuple(float(x) for x in k)
        return SumOfSinesGround2D(
            plant.terrain_amplitude_m / 6.0,
            wavenumbers,
            tuple(float(x) for x in ph),
            wavenumbers,
            tuple(float(x) for x in ph_y),
            ramp_start_m=-0.2,
            ramp_length_m=1.0,
        )
    return SumOfSinesGround(
        plant.terrain_amplitude_m / 3.0,
        tuple(float(x) for x in k),
        tuple(float(x) for x in ph),
        ramp_start_m=-0.2,
        ramp_length_m=1.0,
        slope_rad=plant.terrain_slope_rad,
    )


def sensor_config(disturbances: Disturbances) -> SensorSuiteConfig:
    """The sensor suite's defaults, with the plant's scheduled sensor faults if asked."""
    base = default_sensor_config()
    if not disturbances.sensor_faults:
        return base
    faults = (
        FaultConfig("ir_front", "dropout", 1.0, 1.2),
        FaultConfig("ir_rear", "dropout", 1.0, 1.2),
        FaultConfig("ir_front", "spike", 0.0, math.inf, magnitude=0.5, probability=0.02),
        FaultConfig("ir_rear", "spike", 0.0, math.inf, magnitude=0.5, probability=0.02),
        FaultConfig("gyro", "bias_step", 2.0, math.inf, magnitude=math.radians(2.0), axis=1),
    )
    return replace(base, faults=faults)


class PushSchedule:
    """Random pushes: about one per 2 s of ``max_time_s`` at uniform times after 0.5 s, each ``impulse_ns`` in a
    uniformly random direction of the sagittal plane, all drawn from ``default_rng(seed + 7)``; with
    ``three_d`` (the 3-D model) a uniformly random direction in space instead (sideways pushes too)."""

    def __init__(self, impulse_ns: float, max_time_s: float, seed: int, *, three_d: bool = False) -> None:
        self.impulse_ns = impulse_ns
        self.three_d = three_d
        self._rng = np.random.default_rng(seed + 7)
        self.times_s = sorted(self._rng.uniform(0.5, max_time_s, size=max(1, int(max_time_s / 2.0))))

    def due(self, t_s: float) -> tuple[np.ndarray, float] | None:
        """The next push (impulse [N s] in world axes, and its direction's angle [rad] from +x towards +z in the
        sagittal plane; in 3-D its azimuth from +x towards +y) if it is due at ``t_s``."""
        if not self.times_s or t_s < self.times_s[0]:
            return None
        self.times_s.pop(0)
        ang = self._rng.uniform(0, 2 * np.pi)
        if self.three_d:  # uniform on the sphere: the azimuth, and the height z uniform in [-1, 1]
            z = self._rng.uniform(-1.0, 1.0)
            r = math.sqrt(1.0 - z * z)
            return self.impulse_ns * np.array([r * math.cos(ang), r * math.sin(ang), z]), ang
        return self.impulse_ns * np.array([math.cos(ang), 0.0, math.sin(ang)]), ang


@dataclass
class Experiment:
    """The pieces of one run, built and ready (nothing has run yet).

    Attributes:
        config: what was asked.
        controller: the controller, built from ``config.controller``.
        backend: the simulated robot (a :class:`~kangaroo_pin.sim.truth.TruthBackend`).
        max_time_s: the simulated time limit [s].
        n_ticks: control ticks within that limit.
        pushes: the push schedule, or None without pushes.
    """

    config: ExperimentConfig
    controller: Controller
    backend: TruthBackend
    max_time_s: float
    n_ticks: int
    pushes: PushSchedule | None


def check_scripted_speeds(ctl: Controller, speed_changes: tuple[tuple[float, float], ...]) -> None:
    """ControlError before the run if a scripted speed set-point [m/s] cannot be played at the commanded angles
    (the controller's lookup's reason, with the change's index); the controller's set-point is left as it was."""
    for k, (t_s, speed) in enumerate(speed_changes):
        try:
            ctl.setpoint_entry(speed)
        except ControlError as exc:
            raise ControlError(f"speed_changes[{k}] ({speed:g} m/s at {t_s:g} s): {exc}") from exc


def build_experiment(
    config: ExperimentConfig,
    backend_factory: BackendFactory | None = None,
    *,
    urdf: str | Path | None = None,
    database: GaitDatabase | None = None,
) -> Experiment:
    """Build the controller (first: an unplayable condition raises ControlError), the plant and the backend.

    With ``config.randomize`` the plant and disturbances are first replaced by the seed's draw; the returned
    ``Experiment.config`` holds the draw (the runner logs it). The plant starts at the controller's commanded
    touchdown condition (speed, alpha, beta), 50 ms before touchdown. ``urdf`` (a robot description for the
    controller and the plant, whose masses, springs and COM the setup must then leave as they are) and
    ``database`` replace the shipped ones.
    """
    if config.randomize:
        config = randomized_config(config)
    c = config.controller
    ctl = Controller(c, robot=load_robot(urdf_path=urdf) if urdf is not None else None, database=database)
    check_scripted_speeds(ctl, config.speed_changes)
    root: RootKind = "free-flyer" if config.model == "3d" else "sagittal"
    touchdown = TouchdownCondition(speed_m_per_s=c.speed_m_per_s, alpha_rad=c.alpha_rad, beta_rad=c.beta_rad)
    initial: InitialCondition = FreeFlyerTouchdown(touchdown) if root == "free-flyer" else touchdown
    sim_cfg = SimConfig(
        plant=plant_config(config.plant),
        sensors=sensor_config(config.disturbances),
        keep_truth_log=False,
        initial=initial,
        mounting=sensor_mounting(config.plant),
    )
    factory = backend_factory or SimBackend
    plant = plant_robot(config.plant, root) if urdf is None else _urdf_plant(urdf, config.plant, root)
    backend = factory(sim_cfg, robot=plant, terrain=terrain(config.plant, config.seed, config.model))
    max_time = config.max_time_s or (config.strides * ctl.nominal_entry.period_s * 2.5 + 1.0)
    n_ticks = int(math.ceil(max_time / backend.control_period_s))
    d = config.disturbances
    pushes = PushSchedule(d.push_impulse_ns, max_time, config.seed, three_d=config.model == "3d") if d.pushes else None
    return Experiment(
        config=config, controller=ctl, backend=backend, max_time_s=max_time, n_ticks=n_ticks, pushes=pushes
    )
