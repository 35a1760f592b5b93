"""Scripted closed-loop experiments: the controller against the simulated robot, with a log, a summary, plots.

>>> from kangaroo_pin.experiment import ExperimentConfig, run_experiment
>>> from kangaroo_pin.config_io import apply_overrides
>>> cfg = apply_overrides(ExperimentConfig(strides=20, seed=3), {"controller.mode": "closed-loop"})
>>> result = run_experiment(cfg, out_dir="runs/demo")
>>> result.summary()["strides_completed"]

The controller only sees sensor samples and sends motor voltages (:class:`~kangaroo_pin.robot.backend.Backend`);
the runner alone reads the simulation's truth (:class:`~kangaroo_pin.sim.truth.TruthBackend`), to judge the run
(strides, failures, pitch) and to log it.

Modules, one part of a run each:

* :mod:`~kangaroo_pin.experiment.config`: ``ExperimentConfig`` (strides, seed, time limit, log rate) with its
  groups ``controller`` (``ControllerConfig``), ``plant`` (``PlantSetup``) and ``disturbances``
  (``Disturbances``);
* :mod:`~kangaroo_pin.experiment.setup`: building the controller, the plant's robot, the ground, the sensors, the
  backend and the push schedule from the config;
* :mod:`~kangaroo_pin.experiment.runner`: the tick loop (controller, pushes, backend);
* :mod:`~kangaroo_pin.experiment.judge`: strides from the truth, and the failure rules;
* :mod:`~kangaroo_pin.experiment.log`: the run log's channels and events;
* :mod:`~kangaroo_pin.experiment.result`: what the run measured, and its summary.

Disturbance cases (all off by default): a plant whose body mass and leg stiffness differ from what the
controller believes (``plant.body_mass_scale``, ``plant.leg_stiffness_scale``), uneven ground
(``plant.terrain_amplitude_m``: a sum of sines, peak-to-peak twice the amplitude), random pushes on the body
(``disturbances.pushes``: impulses of ``disturbances.push_impulse_ns`` at random times), and the sensor faults of
the plant (``disturbances.sensor_faults``: a 200 ms dropout of both IR sensors, IR outlier spikes, a gyro bias
step).

A run that fails (the body pitches beyond 45 deg, the body or tail hits the ground, the robot stalls or moves
backwards, or the simulation diverges) stops with the cause recorded; the log holds everything up to that
moment and is closed with status ``failed`` only when the software itself raised.
"""

from kangaroo_pin.experiment.config import Disturbances, ExperimentConfig, PlantSetup
from kangaroo_pin.experiment.judge import Judge, StrideRow
from kangaroo_pin.experiment.result import ExperimentResult
from kangaroo_pin.experiment.runner import run, run_experiment
from kangaroo_pin.experiment.setup import Experiment, build_experiment

__all__ = [
    "ExperimentConfig",
    "PlantSetup",
    "Disturbances",
    "ExperimentResult",
    "StrideRow",
    "Judge",
    "Experiment",
    "build_experiment",
    "run",
    "run_experiment",
]
