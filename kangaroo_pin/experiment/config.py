"""What one scripted experiment is: its length and seed, the controller's config, the plant, the disturbances.

All nested frozen dataclasses in SI units, read and written as TOML or JSON by :mod:`kangaroo_pin.config_io`
(``kangaroo run --config FILE.toml``, ``kangaroo config show RUN``); any field is reachable by its dotted name
(``controller.qp.w_tail``, ``plant.body_mass_scale``, ``disturbances.pushes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Literal

from kangaroo_pin.config_io import from_dict
from kangaroo_pin.control.controller import ControllerConfig
from kangaroo_pin.errors import ConfigError, check_range

__all__ = [
    "ExperimentConfig",
    "PlantSetup",
    "Disturbances",
    "PLANT_SETUP_RANGES",
    "PlantModel",
    "PLANT_MODELS",
    "experiment_config_from_log_dict",
]

PlantModel = Literal["sagittal", "3d"]
PLANT_MODELS: tuple[PlantModel, ...] = ("sagittal", "3d")
"""The plants a run can simulate: the sagittal root (x, z, pitch; the default) or the free-flyer root in 3-D."""


@dataclass(frozen=True)
class PlantSetup:
    """The simulated robot and ground as they differ from what the controller believes (the controller always
    keeps the shipped model; the defaults are that model on rigid, flat ground).

    The ranges below are what each field accepts; the randomized plant (:mod:`kangaroo_pin.experiment.randomize`,
    ``ExperimentConfig.randomize``) draws within narrower ones (docs/sim.md, "The randomized plant").

    Attributes:
        body_mass_scale: plant body mass / the controller's (0.5-1.5).
        body_com_offset_x_m, body_com_offset_z_m: the body's COM moved along body x (forwards) / z (up) [m]
            (+-0.05; through the URDF and the Pinocchio model).
        leg_stiffness_scale: plant leg spring stiffness / the controller's (0.5-1.5).
        spring_damping_scale: plant leg spring damping / the model's 0.01 N m s/rad (0-10).
        tail_mass_scale: plant tail mass / the controller's (0.5-1.5).
        motor_resistance_scale: the three drives' terminal resistance / the datasheet's (0.5-1.5).
        motor_torque_constant_scale: the three drives' torque (and back-EMF) constant / the datasheet's (0.5-1.5).
        gear_efficiency: the three gearheads' efficiency (0.3-1; the datasheet's 0.70).
        friction_coefficient: Coulomb mu between the robot and the ground (0.1-2; 0.8).
        terrain_amplitude_m: uneven ground, a sum of three sines whose peak-to-peak stays within twice this [m]
            (0: flat; at most 0.05).
        terrain_slope_rad: the ground's incline [rad] (+-0.1745, i.e. +-10 deg; positive uphill), ramped in from
            0.2 m behind the start over 1 m, with the sines.
        ground_sinkage_m: a compliant ground that yields this under the robot's weight on its two legs [m]
            (0: rigid; at most 0.05).
        ground_damping_ratio: that ground's damping ratio (0-2; 0.5).
        imu_misalignment_rad: the IMU mounted pitched by this about body y [rad] (+-0.0873, i.e. +-5 deg).
        ir_front_offset_x_m, ir_front_offset_z_m, ir_rear_offset_x_m, ir_rear_offset_z_m: each IR sensor
            mounted this far off its nominal place, along body x / z [m] (+-0.02).
        sensor_latency_s: extra latency of the IMU and IR readings [s] (0-0.02; resolved to the 0.5 ms step).
    """

    body_mass_scale: float = 1.0
    body_com_offset_x_m: float = 0.0
    body_com_offset_z_m: float = 0.0
    leg_stiffness_scale: float = 1.0
    spring_damping_scale: float = 1.0
    tail_mass_scale: float = 1.0
    motor_resistance_scale: float = 1.0
    motor_torque_constant_scale: float = 1.0
    gear_efficiency: float = 0.70
    friction_coefficient: float = 0.8
    terrain_amplitude_m: float = 0.0
    terrain_slope_rad: float = 0.0
    ground_sinkage_m: float = 0.0
    ground_damping_ratio: float = 0.5
    imu_misalignment_rad: float = 0.0
    ir_front_offset_x_m: float = 0.0
    ir_front_offset_z_m: float = 0.0
    ir_rear_offset_x_m: float = 0.0
    ir_rear_offset_z_m: float = 0.0
    sensor_latency_s: float = 0.0

    def __post_init__(self) -> None:
        for name, lo, hi, unit in PLANT_SETUP_RANGES:
            check_range(name, getattr(self, name), lo, hi, unit)


PLANT_SETUP_RANGES: tuple[tuple[str, float, float, str], ...] = (
    ("body_mass_scale", 0.5, 1.5, ""),
    ("body_com_offset_x_m", -0.05, 0.05, "m"),
    ("body_com_offset_z_m", -0.05, 0.05, "m"),
    ("leg_stiffness_scale", 0.5, 1.5, ""),
    ("spring_damping_scale", 0.0, 10.0, ""),
    ("tail_mass_scale", 0.5, 1.5, ""),
    ("motor_resistance_scale", 0.5, 1.5, ""),
    ("motor_torque_constant_scale", 0.5, 1.5, ""),
    ("gear_efficiency", 0.3, 1.0, ""),
    ("friction_coefficient", 0.1, 2.0, ""),
    ("terrain_amplitude_m", 0.0, 0.05, "m"),
    ("terrain_slope_rad", -math.radians(10.0), math.radians(10.0), "rad"),
    ("ground_sinkage_m", 0.0, 0.05, "m"),
    ("ground_damping_ratio", 0.0, 2.0, ""),
    ("imu_misalignment_rad", -math.radians(5.0), math.radians(5.0), "rad"),
    ("ir_front_offset_x_m", -0.02, 0.02, "m"),
    ("ir_front_offset_z_m", -0.02, 0.02, "m"),
    ("ir_rear_offset_x_m", -0.02, 0.02, "m"),
    ("ir_rear_offset_z_m", -0.02, 0.02, "m"),
    ("sensor_latency_s", 0.0, 0.02, "s"),
)
"""(field, lowest, highest, unit) of every PlantSetup field: what the config accepts."""


@dataclass(frozen=True)
class Disturbances:
    """What happens to the robot during the run (all off by default).

    Attributes:
        pushes: random pushes on the body (about one per 2 s of the run's time limit, random directions).
        push_impulse_ns: each push's impulse [N s] (0-10).
        sensor_faults: the plant's sensor faults: a 200 ms dropout of both IR sensors at 1 s, IR outlier spikes,
            a gyro bias step of 2 deg/s at 2 s.
    """

    pushes: bool = False
    push_impulse_ns: float = 0.5
    sensor_faults: bool = False

    def __post_init__(self) -> None:
        check_range("push_impulse_ns", self.push_impulse_ns, 0.0, 10.0, "N s")


@dataclass(frozen=True)
class ExperimentConfig:
    """One scripted experiment (SI units; the CLI converts degrees).

    Attributes:
        strides: strides to run (1-100000); the run stops at the first failure.
        seed: the episode's seed (sensor noise, terrain phases, push times).
        max_time_s: simulated time limit [s] (None: 2.5 stride periods per stride + 1 s).
        log_every_ticks: log every n-th control tick (1-1000).
        controller: the controller's settings, mode and commanded touchdown condition; the plant starts at that
            same condition, 50 ms before touchdown.
        plant: the plant's differences from the controller's model, and the ground.
        disturbances: pushes and sensor faults.
        stop_at_s: request the controller's safe stop at this time [s] (a scripted stop: the robot finishes the
            stride, brakes and sits down; :mod:`kangaroo_pin.control.safe_stop`); None: only the controller's own
            reasons (a lost estimate, a lost IMU) stop it.
        speed_changes: scripted speed set-points, ``((t_s, speed_m_per_s), ...)`` in time order: at each time [s]
            the controller's touchdown speed set-point becomes that speed [m/s] (as an operator's ``set_speed``:
            played from the next lift-off, the commanded angles kept); each must be playable from the database
            (checked before the run).
        randomize: replace ``plant`` and ``disturbances`` by a randomized plant drawn from ``seed``
            (:func:`kangaroo_pin.experiment.randomize.randomized_config`; the run's log stores the draw as its
            ``plant`` and ``disturbances``).
        model: the simulated robot's root: ``"sagittal"`` (x, z, pitch; the default) or ``"3d"`` (the free-flyer
            root: roll, yaw and lateral motion, the body's eight corners as contact candidates; docs/sim.md, "The
            3-D plant"). The controller is the same either way.
    """

    strides: int = 20
    seed: int = 0
    max_time_s: float | None = None
    log_every_ticks: int = 1
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    plant: PlantSetup = field(default_factory=PlantSetup)
    disturbances: Disturbances = field(default_factory=Disturbances)
    stop_at_s: float | None = None
    speed_changes: tuple[tuple[float, float], ...] = ()
    randomize: bool = False
    model: PlantModel = "sagittal"

    def __post_init__(self) -> None:
        check_range("strides", self.strides, 1, 100000)
        if self.model not in PLANT_MODELS:
            raise ConfigError(f"model={self.model!r} is not a plant model; choose one of {PLANT_MODELS}")

        check_range("log_every_ticks", self.log_every_ticks, 1, 1000)
        if self.max_time_s is not None:
            check_range("max_time_s", self.max_time_s, 0.0, math.inf, "s", low_open=True, high_open=True)
        if self.stop_at_s is not None:
            check_range("stop_at_s", self.stop_at_s, 0.0, math.inf, "s", high_open=True)
        last_t = -math.inf
        for k, change in enumerate(self.speed_changes):
            if len(change) != 2:
                raise ConfigError(f"speed_changes[{k}] = {change!r}: must be a (t_s, speed_m_per_s) pair")
            t_s, speed = change
            check_range(f"speed_changes[{k}] time", t_s, 0.0, math.inf, "s", high_open=True)
            check_range(f"speed_changes[{k}] speed", speed, 0.0, 10.0, "m/s", low_open=True)
            if t_s < last_t:
                raise ConfigError(
                    f"speed_changes[{k}] at {t_s:g} s comes before the one before it: give them in time order"
                )
            last_t = t_s


_V1_GROUPS = {
    "controller": ("controller", "mode"),
    "speed_m_per_s": ("controller", "speed_m_per_s"),
    "alpha_rad": ("controller", "alpha_rad"),
    "beta_rad": ("controller", "beta_rad"),
    "body_mass_scale": ("plant", "body_mass_scale"),
    "leg_stiffness_scale": ("plant", "leg_stiffness_scale"),
    "terrain_amplitude_m": ("plant", "terrain_amplitude_m"),
    "pushes": ("disturbances", "pushes"),
    "push_impulse_ns": ("disturbances", "push_impulse_ns"),
    "sensor_faults": ("disturbances", "sensor_faults"),
}


def experiment_config_from_log_dict(config: dict[str, Any], format_version: int) -> tuple[ExperimentConfig, str]:
    """The ExperimentConfig a run log stored, and a note on what could not be recovered ("" if nothing).

    Format 2 logs store the config as nested JSON objects; format 1 logs stored it flat, with the controller's
    config as a Python repr: their mode and commanded condition are recovered, the controller's other settings
    are shown at this version's defaults (the note says so).
    """
    if format_version >= 2:
        return from_dict(ExperimentConfig, config), ""
    nested: dict[str, Any] = {"controller": {}, "plant": {}, "disturbances": {}}
    for key, value in config.items():
        if key in _V1_GROUPS:
            group, name = _V1_GROUPS[key]
            nested[group][name] = value
        elif key != "controller_config":
            nested[key] = value
    note = (
        (
            "read from a format-1 log: the controller's settings other than its mode and commanded condition were "
            "stored as a Python repr and are shown at this version's defaults"
        )
        if "controller_config" in config
        else ""
    )
    return from_dict(ExperimentConfig, nested), note
