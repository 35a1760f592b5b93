"""Homing before a run: on the stand, through the in-process simulation or across the wire to ``robot-sim``.

``kangaroo run --home`` (and ``--backend udp://... --home``) first runs an episode on the homing stand
(:mod:`kangaroo_pin.sim.stand`; over the wire, a reset with the stand flag), where
:func:`~kangaroo_pin.control.homing.home` finds the encoder offsets; the run then gets every encoder reading with
those offsets added (:class:`HomedBackend`, or ``NetworkBackend.encoder_offsets``) and its summary a ``homing``
group (offsets, edges, time; in simulation also the error against the true joint angles at the end of homing).

The simulated robot's encoders count from a power-up offset only when its sensors have a homing part
(:class:`~kangaroo_pin.sim.homing_sensors.HomingSensorsConfig`: in process, the ``homing_sensors`` given here; for
``robot-sim``, its ``--homing-sensors`` options). Without homing nothing of this runs and a run is as before.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from kangaroo_pin.config_io import to_json
from kangaroo_pin.control.homing import HomingConfig, HomingResult, home
from kangaroo_pin.experiment.config import ExperimentConfig
from kangaroo_pin.experiment.realtime import NetworkTruthBackend, OperatorTick, run_realtime_experiment
from kangaroo_pin.experiment.result import ExperimentResult
from kangaroo_pin.experiment.runner import run_experiment
from kangaroo_pin.experiment.setup import BackendFactory, plant_config, plant_robot, sensor_config
from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.robot.homing_switches import EncoderOffsets
from kangaroo_pin.robot.network_backend import NetworkBackend, parse_udp_url
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig, default_sensor_config
from kangaroo_pin.sim.homing_sensors import HomingSensorsConfig, random_encoder_offsets
from kangaroo_pin.sim.stand import stand_robot, stand_sim_config
from kangaroo_pin.sim.terrain import Terrain
from kangaroo_pin.sim.truth import TruthBackend, TruthDetail, TruthState

__all__ = [
    "HomedBackend",
    "homing_sensors_factory",
    "stand_backend",
    "home_in_process",
    "home_over_network",
    "homing_error_rad",
    "homing_report",
    "run_homed_experiment",
]


def homing_sensors_factory(homing_sensors: HomingSensorsConfig | None) -> BackendFactory:
    """A SimBackend factory whose sensors have ``homing_sensors`` (None: SimBackend as it is)."""

    def factory(sim_config: SimConfig, *, robot: KangarooModel, terrain: Terrain) -> SimBackend:
        if homing_sensors is not None:
            base = sim_config.sensors if sim_config.sensors is not None else default_sensor_config()
            sim_config = replace(sim_config, sensors=replace(base, homing=homing_sensors))
        return SimBackend(sim_config, robot=robot, terrain=terrain)

    return factory


def stand_backend(
    config: ExperimentConfig, homing_sensors: HomingSensorsConfig | None, urdf: str | Path | None = None
) -> SimBackend:
    """The experiment's simulated robot on the homing stand, its joints at their power-up angles."""
    robot = plant_robot(config.plant) if urdf is None else load_robot(urdf_path=urdf)
    sensors = sensor_config(config.disturbances)
    if homing_sensors is not None:
        sensors = replace(sensors, homing=homing_sensors)
    start = homing_sensors.encoder_offsets_rad if homing_sensors is not None else (0.0, 0.0, 0.785)
    return SimBackend(stand_sim_config(sensors, start, plant_config(config.plant)), robot=stand_robot(robot))


def homing_error_rad(result: HomingResult, true_q: np.ndarray, robot: KangarooModel) -> dict[str, float]:
    """Per joint, its true angle minus the homed reading (encoder + offset) at homing's last sample [rad]."""
    enc = result.last_sample.encoders
    if enc is None:
        return {}
    homed = result.offsets.encoders(enc)
    readings = dict(zip(ACTUATED_JOINTS, (homed.hip_left_rad, homed.hip_right_rad, homed.tail_rad)))
    return {j: float(true_q[robot.q_index(j)] - readings[j]) for j in ACTUATED_JOINTS}


def home_in_process(
    config: ExperimentConfig,
    homing_sensors: HomingSensorsConfig | None,
    homing: HomingConfig | None = None,
    urdf: str | Path | None = None,
) -> HomingResult:
    """Home the in-process simulated robot on its stand (HomingError if it cannot be homed)."""
    backend = stand_backend(config, homing_sensors, urdf)
    try:
        result = home(backend, config.seed, homing)
        result.error_rad = homing_error_rad(result, backend.truth_state().q, backend.robot)
    finally:
        backend.close()
    return result


def home_over_network(
    config: ExperimentConfig, url: str, homing: HomingConfig | None = None, *, truth: bool = True
) -> HomingResult:
    """Home the robot at ``url`` (``udp://HOST:PORT``) on its stand; ``truth``: the board is ``robot-sim``, whose
    TRUTH packets give the error against the true joint angles."""
    host, port = parse_udp_url(url)
    cfg_json = to_json(replace(config, randomize=False), indent=None)
    backend: NetworkBackend = (NetworkTruthBackend if truth else NetworkBackend)(
        host, port, config_json=cfg_json, stand=True, step_timeout_s=0.5
    )
    try:
        result = home(backend, config.seed, homing)
        if isinstance(backend, NetworkTruthBackend):
            result.error_rad = homing_error_rad(result, backend.truth_state().q, load_robot())
    finally:
        backend.close()
    return result


def homing_report(result: HomingResult) -> dict[str, Any]:
    """The summary's ``homing`` group (JSON-ready)."""
    out = result.as_dict()
    out["completed"] = True
    return out


class HomedBackend:
    """A judged backend (the simulation) whose encoder readings come with the homing's offsets added.

    ``homing_report`` is the summary's ``homing`` group (the runner reads it into the result).
    """

    def __init__(self, backend: TruthBackend, offsets: EncoderOffsets, homing_report: dict[str, Any]) -> None:
        self.backend = backend
        self.offsets = offsets
        self.homing_report = homing_report

    @property
    def control_period_s(self) -> float:
        return self.backend.control_period_s

    @property
    def contact_names(self) -> tuple[str, ...]:
        return self.backend.contact_names

    def reset(self, seed: int) -> SensorSample:
        return self.offsets.sample(self.backend.reset(seed))

    def step(self, command: MotorCommand) -> SensorSample:
        return self.offsets.sample(self.backend.step(command))

    def close(self) -> None:
        self.backend.close()

    def truth_state(self) -> TruthState:
        return self.backend.truth_state()

    def truth_detail(self) -> TruthDetail:
        return self.backend.truth_detail()

    def apply_impulse(self, impulse_world_ns: np.ndarray) -> None:
        self.backend.apply_impulse(impulse_world_ns)


def homed_factory(homing_sensors: HomingSensorsConfig | None, result: HomingResult) -> BackendFactory:
    """A factory of the run's backend: the simulation with ``homing_sensors``, readings homed by ``result``."""
    inner = homing_sensors_factory(homing_sensors)
    report = homing_report(result)

    def factory(sim_config: SimConfig, *, robot: KangarooModel, terrain: Terrain) -> TruthBackend:
        return HomedBackend(inner(sim_config, robot=robot, terrain=terrain), result.offsets, report)

    return factory


def run_homed_experiment(
    config: ExperimentConfig,
    backend: str,
    out_dir: str | Path | None = None,
    *,
    homing: HomingConfig | None = None,
    operator: OperatorTick | None = None,
    **run_kwargs: Any,
) -> ExperimentResult:
    """Home, then run: ``backend`` ``"sim"`` (the in-process simulation, whose power-up joint angles are drawn from
    the run's seed) or ``udp://HOST:PORT`` (a board: ``kangaroo robot-sim --homing-sensors``, or the robot).
    ``run_kwargs`` go to :func:`run_experiment` / :func:`run_realtime_experiment`. HomingError before the run if
    homing fails. ``operator`` (a board only): homing waits for the operator's start, the run gets the link."""
    if backend == "sim":
        offsets = random_encoder_offsets(np.random.default_rng(config.seed))
        sensors = HomingSensorsConfig(encoder_offsets_rad=offsets)
        result = home_in_process(config, sensors, homing, run_kwargs.get("urdf"))
        return run_experiment(config, out_dir, backend_factory=homed_factory(sensors, result), **run_kwargs)
    if operator is not None:  # homing moves the joints: the operator starts it
        operator.wait_for_start()
    result = home_over_network(config, backend, homing)
    report = homing_report(result)
    return run_realtime_experiment(
        config, backend, out_dir, encoder_offsets=result.offsets, homing_report=report, operator=operator, **run_kwargs
    )
