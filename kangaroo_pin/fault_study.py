"""The sensor-fault catalogue and what the estimator makes of each fault (on synthetic hopping data).

A study on top of the estimator and the simulation's sensor and link models (the onboard estimator never imports
the simulation). :func:`fault_catalogue` lists the faults the estimator is judged on; :func:`synthetic_fault_run`
runs the EKF over a synthetic hopping run with one of them and measures: the largest pitch error from the fault's
start, the largest pitch error later than 0.5 s after its end, the time after its end until the error is back
within 1 deg for good, whether anything raised, and the refusals and health reasons by count.
benchmarks/faults.py runs the whole catalogue over many seeds, and in closed loop on the plant.

Targets (issue 13): no fault leaves the estimate more than 2 deg off later than 0.5 s after the fault ends; nothing
raises; fault-free runs have no false refusals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from kangaroo_pin.estimation.config import PitchEkfConfig
from kangaroo_pin.estimation.ekf import PitchEkf
from kangaroo_pin.robot.sensor_specs import SensorSpecs
from kangaroo_pin.sim.link_faults import FaultyLinkBackend, LinkFault, LinkFaultInjector
from kangaroo_pin.sim.sensors import FaultConfig, SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop import HoppingConfig, hopping_trajectory, simulate_sensors

__all__ = [
    "FaultCase",
    "fault_catalogue",
    "FaultRunResult",
    "synthetic_fault_run",
    "FALSE_REFUSALS",
    "LATE_WINDOW_S",
]

LATE_WINDOW_S = 0.5
"""The estimate is judged from this long after a fault ends [s]."""

FALSE_REFUSALS: frozenset[str] = frozenset(
    {
        "ir_gated",
        "accel_gated",
        "imu_frozen",
        "ir_frozen",
        "ir_inconsistent",
        "imu_beyond_full_scale",
        "time_glitch",
        "duplicate_sample",
        "numerical_failure",
    }
)
"""Refusal reasons that, in a fault-free run, refuse a good reading (``ir_out_of_sensor_range`` is not one: the
sensor honestly sees no ground within its range in flight)."""

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class FaultCase:
    """One fault of the catalogue.

    Attributes:
        name: e.g. ``imu_stuck_1s``.
        sensor_faults: faults of the sensors themselves (the sensor suite's schedule).
        link_faults: faults of the data link (values, stamps, duplicates).
        t_start_s, t_end_s: when the fault starts and ends [s] (a bias step ends when the dropout it comes with
            does; the bias itself stays).
    """

    name: str
    t_start_s: float
    t_end_s: float
    sensor_faults: tuple[FaultConfig, ...] = ()
    link_faults: tuple[LinkFault, ...] = ()


def fault_catalogue(t0_s: float, tick_s: float = 0.002, ir_period_s: float = 0.0165) -> list[FaultCase]:
    """The catalogue of issue 13, every fault starting at ``t0_s`` [s]: one-tick spikes (gyro, accelerometer, IR;
    moderate and extreme), stuck IMU and IR (0.2 s, 1 s), IMU dropout (0.2 s, 1 s), timestamp jumps forward and
    back, a duplicated sample, and a gyro bias step during a dropout of both IR sensors."""
    one = t0_s + tick_s
    ir_one = t0_s + ir_period_s  # a window that holds exactly one reading of each IR sensor
    cases = [
        FaultCase("gyro_spike_moderate", t0_s, one, link_faults=(LinkFault("add", "gyro", t0_s, one, 3.0),)),
        FaultCase("gyro_spike_extreme", t0_s, one, link_faults=(LinkFault("set", "gyro", t0_s, one, 1e6),)),
        FaultCase("gyro_spike_overflow", t0_s, one, link_faults=(LinkFault("set", "gyro", t0_s, one, 1e300),)),
        FaultCase("accel_spike_moderate", t0_s, one, link_faults=(LinkFault("add", "accel", t0_s, one, 30.0, 2),)),
        FaultCase("accel_spike_extreme", t0_s, one, link_faults=(LinkFault("set", "accel", t0_s, one, 1e6, 2),)),
        FaultCase("ir_spike_moderate", t0_s, ir_one, link_faults=(LinkFault("add", "ir_front", t0_s, ir_one, 300),)),
        FaultCase("ir_spike_extreme", t0_s, ir_one, link_faults=(LinkFault("set", "ir_front", t0_s, ir_one, 65535),)),
    ]
    for d in (0.2, 1.0):
        tag = f"{d:g}s".replace(".", "p")
        t1 = t0_s + d
        cases += [
            FaultCase(f"imu_stuck_{tag}", t0_s, t1, sensor_faults=(FaultConfig("imu", "stuck", t0_s, t1),)),
            FaultCase(f"ir_stuck_{tag}", t0_s, t1, sensor_faults=(FaultConfig("ir_front", "stuck", t0_s, t1),)),
            FaultCase(f"imu_dropout_{tag}", t0_s, t1, sensor_faults=(FaultConfig("imu", "dropout", t0_s, t1),)),
        ]
    for name, dt in (
        ("stamp_jump_forward_0p5s", 0.5),
        ("stamp_jump_forward_1000s", 1000.0),
        ("stamp_jump_back_0p5s", -0.5),
    ):
        cases.append(FaultCase(name, t0_s, one, link_faults=(LinkFault("stamp_offset", "sample", t0_s, one, dt),)))
    cases.append(FaultCase("duplicate_sample", t0_s, one, link_faults=(LinkFault("duplicate", "sample", t0_s, one),)))
    t1 = t0_s + 0.5
    cases.append(
        FaultCase(
            "gyro_bias_step_in_ir_dropout",
            t0_s,
            t1,
            sensor_faults=(
                FaultConfig("gyro", "bias_step", t0_s, math.inf, magnitude=2.0 * _DEG, axis=1),
                FaultConfig("ir_front", "dropout", t0_s, t1),
                FaultConfig("ir_rear", "dropout", t0_s, t1),
            ),
        )
    )
    return cases


@dataclass
class FaultRunResult:
    """What one run with one fault measured (angles in degrees, times in seconds).

    Attributes:
        case: the fault's name ("none" for a fault-free run).
        seed: the run's seed.
        max_error_deg: largest |pitch error| from the fault's start to the end of the run.
        late_error_deg: largest |pitch error| later than LATE_WINDOW_S after the fault's end.
        recovery_s: time after the fault's end until |error| < 1 deg for the rest of the run (0: never above
            after the end; inf: never back).
        raised: the exception's text if ``update`` raised (it must not), else "".
        refusals: refusal reasons by count; false_refusals: those of FALSE_REFUSALS (fault-free runs: all false).
        health_counts: ticks each health reason was active; lost_ticks: ticks with health "lost".
    """

    case: str
    seed: int
    max_error_deg: float
    late_error_deg: float
    recovery_s: float
    raised: str = ""
    refusals: dict[str, int] = field(default_factory=dict)
    false_refusals: int = 0
    health_counts: dict[str, int] = field(default_factory=dict)
    lost_ticks: int = 0

    def as_dict(self) -> dict[str, Any]:
        return {
            "case": self.case,
            "seed": self.seed,
            "max_error_deg": self.max_error_deg,
            "late_error_deg": self.late_error_deg,
            "recovery_s": self.recovery_s,
            "raised": self.raised,
            "refusals": dict(self.refusals),
            "false_refusals": self.false_refusals,
            "health_counts": dict(self.health_counts),
            "lost_ticks": self.lost_ticks,
        }


def synthetic_fault_run(
    case: FaultCase | None,
    seed: int,
    *,
    hopping: HoppingConfig | None = None,
    config: PitchEkfConfig | None = None,
) -> FaultRunResult:
    """Run the EKF over a synthetic hopping run (fresh sensor noise from ``seed``) with ``case`` (None: no fault)."""
    hop = hopping or HoppingConfig(stand_s=1.0, run_s=4.0)
    cfg = config or PitchEkfConfig()
    traj = hopping_trajectory(hop)
    specs: SensorSpecs = cfg.sensors
    suite = SensorSuiteConfig.from_specs(specs, case.sensor_faults if case else ())
    run = simulate_sensors(traj, suite, rng=np.random.default_rng(seed))
    injector = LinkFaultInjector(case.link_faults if case else ())
    ekf = PitchEkf(cfg, model=run.geometry)
    est_pitch = np.empty(len(traj))
    raised = ""
    lost = 0
    for k, s in enumerate(run.samples):
        try:
            est = ekf.update(injector.apply(s))
        except Exception as exc:  # noqa: BLE001 - measured: update() must never raise
            raised = raised or f"{type(exc).__name__}: {exc}"
            est_pitch[k] = est_pitch[k - 1] if k else 0.0
            continue
        est_pitch[k] = est.pitch_rad
        lost += est.health.level == "lost"
    err_deg = np.degrees(np.abs(est_pitch - traj.pitch_rad))
    t = traj.t_s
    t_start = case.t_start_s if case else hop.stand_s + 0.5
    t_end = case.t_end_s if case else t_start
    after_start = err_deg[t >= t_start]
    late = err_deg[t >= t_end + LATE_WINDOW_S]
    refusals = dict(ekf.rejection_counts)
    false = sum(n for r, n in refusals.items() if r in FALSE_REFUSALS) if case is None else 0
    return FaultRunResult(
        case=case.name if case else "none",
        seed=seed,
        max_error_deg=float(after_start.max()) if after_start.size else math.nan,
        late_error_deg=float(late.max()) if late.size else math.nan,
        recovery_s=_recovery_s(t, err_deg, t_end),
        raised=raised,
        refusals=refusals,
        false_refusals=false,
        health_counts=ekf.health_counts,
        lost_ticks=lost,
    )


def _recovery_s(t: np.ndarray, err_deg: np.ndarray, t_end: float) -> float:
    """Time after ``t_end`` until the error stays below 1 deg [s] (0 if never above after it, inf if never back)."""
    after = t >= t_end
    above = np.nonzero(after & (err_deg >= 1.0))[0]
    if above.size == 0:
        return 0.0
    last = above[-1]
    if last == len(t) - 1:
        return math.inf
    return float(t[last + 1] - t_end)


# ---------------------------------------------------------------------------------------------- closed loop
@dataclass
class ClosedLoopFaultResult:
    """What a closed-loop run with one fault measured.

    Attributes:
        case, seed: the fault and the run's seed.
        outcome: ``completed``, ``stopped_safely`` or ``fell``; failure_cause: the judge's words if it fell.
        strides_completed: strides before the end; stopped_time_s: when a safe stop had the robot at rest [s].
        max_error_deg / late_error_deg: largest |pitch estimate error| from the fault's start / later than
            LATE_WINDOW_S after its end (while the run lasted) [deg].
    """

    case: str
    seed: int
    outcome: str
    failure_cause: str | None
    strides_completed: int
    max_error_deg: float
    late_error_deg: float
    stopped_time_s: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def closed_loop_fault_run(
    case: FaultCase | None, seed: int, strides: int = 30, overrides: tuple[str, ...] = ()
) -> ClosedLoopFaultResult:
    """Run the closed loop on the plant (shipped defaults, or with the dotted ``overrides`` of the experiment's
    config) with ``case`` in the controller's sensor stream."""
    # the experiment package loads the controller and the simulator: imported here, so that the synthetic study
    # above stays importable without them
    from kangaroo_pin.config_io import apply_overrides
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment
    from kangaroo_pin.sim.backend_sim import SimBackend, default_sensor_config

    base = default_sensor_config()
    sensors = replace(base, faults=case.sensor_faults) if case else base
    links = case.link_faults if case else ()

    def factory(sim_cfg, robot, terrain):
        backend = SimBackend(replace(sim_cfg, sensors=sensors), robot=robot, terrain=terrain)
        return FaultyLinkBackend(backend, links) if links else backend

    config = apply_overrides(ExperimentConfig(strides=strides, seed=seed), list(overrides))
    res = run_experiment(config, progress=False, backend_factory=factory)
    err = np.degrees(np.abs(res.trace_estimate_error_rad))
    t = res.trace_t_s
    t0 = case.t_start_s if case else 0.0
    t1 = case.t_end_s if case else 0.0
    during = err[t >= t0]
    late = err[t >= t1 + LATE_WINDOW_S]
    outcome = "completed" if res.ok else ("stopped_safely" if res.stopped is not None else "fell")
    return ClosedLoopFaultResult(
        case=case.name if case else "none",
        seed=seed,
        outcome=outcome,
        failure_cause=res.failure_cause,
        strides_completed=res.strides_completed,
        max_error_deg=float(during.max()) if during.size else math.nan,
        late_error_deg=float(late.max()) if late.size else math.nan,
        stopped_time_s=res.stopped_time_s,
    )


@dataclass(frozen=True)
class RecoveryResult:
    """A filter started confidently wrong: when it re-initialised and when it was back within 1 deg [s from the
    start] (inf: never), and its largest error later than 0.3 s after the re-initialisation [deg]."""

    wrong_pitch_deg: float
    seed: int
    reinit_s: float
    back_within_1deg_s: float
    error_after_deg: float


def lost_filter_recovery(
    wrong_pitch_rad: float, seed: int, *, hopping: HoppingConfig | None = None, config: PitchEkfConfig | None = None
) -> RecoveryResult:
    """Start the EKF ``wrong_pitch_rad`` off with a confident 0.5 deg std on synthetic hopping data: every IR
    reading fails its gate, the filter concludes it is lost and re-initialises from the IR pair; measure when."""
    hop = hopping or HoppingConfig(stand_s=0.5, run_s=2.5)
    base = config or PitchEkfConfig()
    traj = hopping_trajectory(hop)
    run = simulate_sensors(traj, SensorSuiteConfig.from_specs(base.sensors), rng=np.random.default_rng(seed))
    cfg = replace(
        base,
        initial_pitch_rad=wrong_pitch_rad,
        initial_pitch_std_rad=0.5 * _DEG,
        initial_height_m=float(traj.height_m[0]),
        initial_height_std_m=0.005,
    )
    ekf = PitchEkf(cfg, model=run.geometry)
    err = np.array([abs(ekf.update(s).pitch_rad - p) for s, p in zip(run.samples, traj.pitch_rad, strict=True)])
    t = traj.t_s
    reinit = ekf.reinit_times_s[0] if ekf.reinit_times_s else math.inf
    back = np.nonzero(err < _DEG)[0]
    after = err[t >= reinit + 0.3]
    return RecoveryResult(
        wrong_pitch_deg=math.degrees(wrong_pitch_rad),
        seed=seed,
        reinit_s=reinit,
        back_within_1deg_s=float(t[back[0]]) if back.size else math.inf,
        error_after_deg=float(np.degrees(after.max())) if after.size else math.nan,
    )
