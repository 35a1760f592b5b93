"""What one scripted experiment is: its length and seed, the controller's config, the plant, the disturbances.

All nested frozen dataclasses in SI units, read and written as TOML or JSON by :mod:`kangaroo_pin.config_io`
(``kangaroo run --config FILE.toml``, ``kangaroo config show RUN``); any field is reachable by its dotted name
(``controller.qp.w_tail``, ``plant.body_mass_scale``, ``disturbances.pushes``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from kangaroo_pin.config_io import from_dict
from kangaroo_pin.control.controller import ControllerConfig
from kangaroo_pin.errors import check_range

__all__ = ["ExperimentConfig", "PlantSetup", "Disturbances", "experiment_config_from_log_dict"]


@dataclass(frozen=True)
class PlantSetup:
    """The simulated robot and ground as they differ from what the controller believes.

    Attributes:
        body_mass_scale: plant body mass / the controller's (0.5-1.5).
        leg_stiffness_scale: plant leg spring stiffness / the controller's (0.5-1.5).
        terrain_amplitude_m: uneven ground, a sum of three sines whose peak-to-peak stays within twice this [m]
            (0: flat; at most 0.05).
    """

    body_mass_scale: float = 1.0
    leg_stiffness_scale: float = 1.0
    terrain_amplitude_m: float = 0.0

    def __post_init__(self) -> None:
        check_range("body_mass_scale", self.body_mass_scale, 0.5, 1.5)
        check_range("leg_stiffness_scale", self.leg_stiffness_scale, 0.5, 1.5)
        check_range("terrain_amplitude_m", self.terrain_amplitude_m, 0.0, 0.05, "m")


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
    """

    strides: int = 20
    seed: int = 0
    max_time_s: float | None = None
    log_every_ticks: int = 1
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    plant: PlantSetup = field(default_factory=PlantSetup)
    disturbances: Disturbances = field(default_factory=Disturbances)

    def __post_init__(self) -> None:
        check_range("strides", self.strides, 1, 100000)
        check_range("log_every_ticks", self.log_every_ticks, 1, 1000)
        if self.max_time_s is not None:
            check_range("max_time_s", self.max_time_s, 0.0, math.inf, "s", low_open=True, high_open=True)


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
