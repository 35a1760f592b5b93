"""Scripted closed-loop experiments: the controller against the simulated robot, with a log, a summary, plots.

>>> from kangaroo_pin.experiment import ExperimentConfig, run_experiment
>>> result = run_experiment(ExperimentConfig(controller="closed-loop", strides=20, seed=3), out_dir="runs/demo")
>>> result.summary()["strides_completed"]

The controller only sees sensor samples and sends motor voltages (:class:`~kangaroo_pin.robot.backend.Backend`);
the runner alone reads the simulation's truth, to judge the run (strides, failures, pitch) and to log it.

Disturbance cases (all off by default): a plant whose body mass and leg stiffness differ from what the
controller believes (``body_mass_scale``, ``leg_stiffness_scale``), uneven ground (``terrain_amplitude_m``: a
sum of sines, peak-to-peak twice the amplitude), random pushes on the body (``pushes``: impulses of
``push_impulse_ns`` at random times), and the sensor faults of the plant (``sensor_faults``: a 200 ms dropout
of both IR sensors, IR outlier spikes, a gyro bias step).

A run that fails (the body pitches beyond 45 deg, the body or tail hits the ground, the robot stalls or moves
backwards, or the simulation diverges) stops with the cause recorded; the log holds everything up to that
moment and is closed with status ``failed`` only when the software itself raised.
"""

from __future__ import annotations

import math
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from kangaroo_pin.errors import ParameterError, SimulationError, check_range

ControllerKind = Literal["open-loop", "tail-feedforward", "closed-loop"]
LEG_CANDIDATES = (0, 1)  # arc_left, arc_right in kangaroo_pin.sim.plant.CANDIDATE_NAMES
PITCH_LIMIT_RAD = math.radians(45.0)


@dataclass(frozen=True)
class ExperimentConfig:
    """One scripted experiment (SI units; the CLI converts degrees)."""

    controller: ControllerKind = "closed-loop"
    strides: int = 20
    seed: int = 0
    speed_m_per_s: float = 1.5
    alpha_rad: float = math.radians(44.0)
    beta_rad: float = math.radians(58.0)
    body_mass_scale: float = 1.0
    leg_stiffness_scale: float = 1.0
    terrain_amplitude_m: float = 0.0
    pushes: bool = False
    push_impulse_ns: float = 0.5
    sensor_faults: bool = False
    max_time_s: float | None = None
    log_every_ticks: int = 1

    def __post_init__(self) -> None:
        from kangaroo_pin.control.controller import MODES

        if self.controller not in MODES:
            raise ParameterError(f"controller = {self.controller!r}; valid: {', '.join(MODES)}")
        check_range("strides", self.strides, 1, 100000)
        check_range("body_mass_scale", self.body_mass_scale, 0.5, 1.5)
        check_range("leg_stiffness_scale", self.leg_stiffness_scale, 0.5, 1.5)
        check_range("terrain_amplitude_m", self.terrain_amplitude_m, 0.0, 0.05, "m")
        check_range("push_impulse_ns", self.push_impulse_ns, 0.0, 10.0, "N s")
        check_range("log_every_ticks", self.log_every_ticks, 1, 1000)


@dataclass
class StrideRow:
    index: int
    touchdown_s: float
    stance_time_s: float
    flight_time_s: float
    pitch_at_touchdown_deg: float
    apex_height_m: float
    forward_speed_m_per_s: float


@dataclass
class ExperimentResult:
    """What a run measured (from the simulation's truth)."""

    config: ExperimentConfig
    strides_completed: int
    failure_cause: str | None
    failure_time_s: float | None
    sim_time_s: float
    wall_time_s: float
    pitch_rms_deg: float
    pitch_max_deg: float
    estimate_rms_error_deg: float
    forward_speed_m_per_s: float
    rslip_forward_speed_m_per_s: float
    qp_failures: int
    qp_solves: int
    rows: list[StrideRow] = field(default_factory=list)
    out_dir: str | None = None

    @property
    def ok(self) -> bool:
        return self.failure_cause is None and self.strides_completed >= self.config.strides

    def summary(self) -> dict:
        c = self.config
        speed_err = (100.0 * (self.forward_speed_m_per_s - self.rslip_forward_speed_m_per_s)
                     / self.rslip_forward_speed_m_per_s) if math.isfinite(self.forward_speed_m_per_s) else math.nan
        return {
            "controller": c.controller, "seed": c.seed, "strides_requested": c.strides,
            "strides_completed": self.strides_completed, "completed": self.ok,
            "failure_cause": self.failure_cause, "failure_time_s": self.failure_time_s,
            "pitch_rms_deg": self.pitch_rms_deg, "pitch_max_deg": self.pitch_max_deg,
            "estimate_rms_error_deg": self.estimate_rms_error_deg,
            "forward_speed_m_per_s": self.forward_speed_m_per_s,
            "rslip_forward_speed_m_per_s": self.rslip_forward_speed_m_per_s,
            "forward_speed_error_percent": speed_err,
            "qp_failures": self.qp_failures, "qp_solves": self.qp_solves,
            "sim_time_s": self.sim_time_s, "wall_time_s": self.wall_time_s,
            "real_time_factor": self.sim_time_s / self.wall_time_s if self.wall_time_s > 0 else math.nan,
            "condition": {"speed_m_per_s": c.speed_m_per_s, "alpha_deg": math.degrees(c.alpha_rad),
                          "beta_deg": math.degrees(c.beta_rad)},
            "disturbances": {"body_mass_scale": c.body_mass_scale, "leg_stiffness_scale": c.leg_stiffness_scale,
                             "terrain_amplitude_m": c.terrain_amplitude_m, "pushes": c.pushes,
                             "sensor_faults": c.sensor_faults},
            "out_dir": self.out_dir,
        }


# ---------------------------------------------------------------- building the pieces
def _plant_robot(config: ExperimentConfig):
    """The plant's robot: the shipped one, or one whose body mass / leg stiffness differ from the controller's."""
    from kangaroo_pin.model import load_robot
    from kangaroo_pin.params import RobotParams
    from kangaroo_pin.urdf_gen import write_urdf

    if config.body_mass_scale == 1.0 and config.leg_stiffness_scale == 1.0:
        return load_robot()
    base = RobotParams()
    p = RobotParams(body_mass_kg=base.body_mass_kg * config.body_mass_scale,
                    spring_stiffness_nm_per_rad=base.spring_stiffness_nm_per_rad * config.leg_stiffness_scale)
    path = Path(tempfile.mkdtemp(prefix="kangaroo_plant_")) / "plant.urdf"
    return load_robot(urdf_path=write_urdf(path, p), params=p)


def _terrain(config: ExperimentConfig):
    """Flat ground, or three sines (wavelengths 0.37, 0.61, 1.13 m, random phases from the seed) whose peak-to-peak
    stays within twice ``terrain_amplitude_m``, ramped in from 0.2 m behind the start (the robot lands on level
    ground)."""
    from kangaroo_pin.sim.terrain import FlatGround, SumOfSinesGround

    if config.terrain_amplitude_m <= 0:
        return FlatGround()
    rng = np.random.default_rng(config.seed + 1000)
    k = 2 * np.pi / np.array([0.37, 0.61, 1.13])  # wavelengths [m]
    ph = rng.uniform(0, 2 * np.pi, 3)
    return SumOfSinesGround(config.terrain_amplitude_m / 3.0, tuple(float(x) for x in k),
                            tuple(float(x) for x in ph), ramp_start_m=-0.2, ramp_length_m=1.0)


def _sensor_config(config: ExperimentConfig):
    from kangaroo_pin.sim.backend_sim import default_sensor_config
    from kangaroo_pin.sim.sensors import FaultConfig

    base = default_sensor_config()
    if not config.sensor_faults:
        return base
    faults = (FaultConfig("ir_front", "dropout", 1.0, 1.2), FaultConfig("ir_rear", "dropout", 1.0, 1.2),
              FaultConfig("ir_front", "spike", 0.0, math.inf, magnitude=0.5, probability=0.02),
              FaultConfig("ir_rear", "spike", 0.0, math.inf, magnitude=0.5, probability=0.02),
              FaultConfig("gyro", "bias_step", 2.0, math.inf, magnitude=math.radians(2.0), axis=1))
    from dataclasses import replace

    return replace(base, faults=faults)


def _push(plant, robot, impulse_world: np.ndarray) -> None:
    """An impulsive push on the body at its COM: dv = M^-1 J^T (impulse)."""
    import pinocchio as pin

    m, d = plant.model, plant.data
    pin.computeJointJacobians(m, d, plant.q)
    J = pin.getFrameJacobian(m, d, robot.frame_id("imu"), pin.LOCAL_WORLD_ALIGNED)[:3]
    Minv = pin.computeMinverse(m, d, plant.q)
    Minv = np.triu(Minv) + np.triu(Minv, 1).T
    plant.add_velocity(Minv @ J.T @ impulse_world)


# ---------------------------------------------------------------- the run
def run_experiment(config: ExperimentConfig | None = None, out_dir: str | Path | None = None, *,
                   progress: bool = True, overwrite: bool = False, viewer=None) -> ExperimentResult:
    """Run one experiment; log it to ``out_dir/log.h5`` (if given) and return what it measured.

    Raises ControlError before the run if the commanded condition is not in the database.
    """
    config = config or ExperimentConfig()
    from kangaroo_pin import __version__
    from kangaroo_pin.control.controller import Controller, ControllerConfig
    from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig
    from kangaroo_pin.sim.initial import TouchdownCondition

    ctl = Controller(ControllerConfig(mode=config.controller, speed_m_per_s=config.speed_m_per_s,
                                      alpha_rad=config.alpha_rad, beta_rad=config.beta_rad))
    entry = ctl.entry
    plant_robot = _plant_robot(config)
    sim_cfg = SimConfig(sensors=_sensor_config(config), keep_truth_log=False,
                        initial=TouchdownCondition(speed_m_per_s=config.speed_m_per_s, alpha_rad=config.alpha_rad,
                                                   beta_rad=config.beta_rad))
    backend = SimBackend(sim_cfg, robot=plant_robot, terrain=_terrain(config))
    max_time = config.max_time_s or (config.strides * entry.period_s * 2.5 + 1.0)
    n_ticks = int(math.ceil(max_time / backend.control_period_s))
    rng = np.random.default_rng(config.seed + 7)
    push_times = sorted(rng.uniform(0.5, max_time, size=max(1, int(max_time / 2.0)))) if config.pushes else []
    writer = None
    if out_dir is not None:
        from kangaroo_pin.runlog import RunLogWriter

        cfg = asdict(config)
        cfg["controller_config"] = repr(ctl.config)
        writer = RunLogWriter(Path(out_dir) / "log.h5", cfg, software_version=__version__, overwrite=overwrite)
    pitches, est_err, rows = [], [], []
    strides = 0
    failure: str | None = None
    failure_t: float | None = None
    in_contact = False
    last_td = None
    last_lo = None
    apex = 0.0
    stride_x0 = None
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=config.strides, desc=f"{config.controller} strides", file=sys.stderr, leave=False,
                   dynamic_ncols=True)
    t_wall = time.perf_counter()
    tick = 0
    try:
        sample = backend.reset(config.seed)
        plant = backend.plant
        ctl.reset(sample.t_s)
        seen_events = 0
        for tick in range(n_ticks):
            cmd = ctl.step(sample)
            if push_times and backend.truth is not None and backend.truth.t_s >= push_times[0]:
                push_times.pop(0)
                ang = rng.uniform(0, 2 * np.pi)
                _push(backend.plant, plant_robot, config.push_impulse_ns * np.array([math.cos(ang), 0.0, math.sin(ang)]))
                if writer:
                    writer.event(backend.truth.t_s, "push", f"{config.push_impulse_ns} N s at {math.degrees(ang):.0f} deg")
            try:
                sample = backend.step(cmd)
            except SimulationError as exc:
                failure, failure_t = f"simulation diverged: {exc}", backend.plant.t
                break
            # the truth this runner needs, read from the plant (a full TruthSample per tick, with its drive
            # currents and contact forces, costs more than a third of the plant's own step)
            t = plant.t
            q_now = plant.q
            contact = plant.contact_active
            x_now, z_now, pitch = q_now[:3].tolist()
            pitches.append(pitch)
            rec = ctl.last
            est_err.append(rec.pitch_est_rad - pitch)
            legs = bool(contact[LEG_CANDIDATES[0]] or contact[LEG_CANDIDATES[1]])
            apex = max(apex, z_now)
            if legs and not in_contact:  # truth touchdown
                if last_td is not None and last_lo is not None:
                    strides += 1
                    dx = x_now - stride_x0
                    rows.append(StrideRow(strides, last_td, last_lo - last_td, t - last_lo, math.degrees(pitch), apex,
                                          dx / (t - last_td)))
                    if bar:
                        bar.update(1)
                last_td, stride_x0, apex = t, x_now, 0.0
                if writer:
                    writer.event(t, "touchdown", "truth")
            if not legs and in_contact:
                last_lo = t
                if writer:
                    writer.event(t, "liftoff", "truth")
            in_contact = legs
            while seen_events < len(ctl.events):
                te, kind = ctl.events[seen_events]
                seen_events += 1
                if writer:
                    writer.event(t, f"detected_{kind}", f"controller; estimated at {te:.4f} s")
            if writer and tick % config.log_every_ticks == 0:
                writer.append("truth", {"t_s": t, "q": q_now.copy(), "v": plant.v.copy(), "pitch_rad": pitch,
                                        "com_m": plant.com(), "contact_active": contact,
                                        "contact_points_m": plant.points.copy(), "in_stance": legs,
                                        "energy_j": plant.energy_j()})
                e = ctl._estimate
                writer.append("estimate", {"t_s": t, "pitch_rad": e.pitch_rad, "pitch_rate_rad_per_s": e.pitch_rate_rad_per_s,
                                           "height_m": e.height_m, "vertical_velocity_m_per_s": e.vertical_velocity_m_per_s,
                                           "pitch_std_rad": e.pitch_std_rad})
                writer.append("command", {"t_s": t, "volts": rec.volts, "hip_ref_rad": rec.hip_ref_rad,
                                          "tail_ref_rad": rec.tail_ref_rad, "hip_torque_nm": rec.hip_torque_nm,
                                          "tail_torque_nm": rec.tail_torque_nm, "stance": rec.phase == "stance"})
                if rec.qp is not None:
                    writer.append("qp", {"t_s": t, "solved": rec.qp.solved, "tail_acc_rad_per_s2": rec.qp.x[0],
                                         "hip_correction_nm": rec.qp.x[1], "solve_time_s": rec.qp.solve_time_s,
                                         "primal_residual": rec.qp.primal_residual, "active": ",".join(rec.qp.active),
                                         "status": rec.qp.status})
            if viewer is not None:
                viewer.show(q_now.copy(), plant.points[contact].copy())
            # judge the run
            if abs(pitch) > PITCH_LIMIT_RAD:
                failure = f"body pitch beyond {math.degrees(PITCH_LIMIT_RAD):.0f} deg ({math.degrees(pitch):.1f} deg)"
            elif contact[2:].any():
                from kangaroo_pin.sim.plant import CANDIDATE_NAMES

                hit = [CANDIDATE_NAMES[i] for i in range(2, len(CANDIDATE_NAMES)) if contact[i]]
                failure = f"{', '.join(hit)} hit the ground"
            elif float(plant.v[0]) < -0.2:
                failure = "the robot moves backwards"
            elif last_td is not None and t - last_td > 3.0 * entry.period_s + 0.5:
                failure = "stalled: no touchdown for 3 stride periods"
            if failure:
                failure_t = t
                break
            if strides >= config.strides:
                break
        else:
            if strides < config.strides:
                failure, failure_t = "time limit reached before the requested strides", backend.plant.t
    except BaseException as exc:
        if writer:
            writer.close("interrupted" if isinstance(exc, KeyboardInterrupt) else "failed", repr(exc))
        raise
    finally:
        if bar:
            bar.close()
    wall = time.perf_counter() - t_wall
    p = np.array(pitches) if pitches else np.zeros(1)
    speeds = [r.forward_speed_m_per_s for r in rows]
    result = ExperimentResult(
        config=config, strides_completed=strides, failure_cause=failure, failure_time_s=failure_t,
        sim_time_s=(tick + 1) * backend.control_period_s, wall_time_s=wall,
        pitch_rms_deg=math.degrees(float(np.sqrt(np.mean(p * p)))), pitch_max_deg=math.degrees(float(np.max(np.abs(p)))),
        estimate_rms_error_deg=math.degrees(float(np.sqrt(np.mean(np.square(est_err))))) if est_err else math.nan,
        forward_speed_m_per_s=float(np.mean(speeds)) if speeds else math.nan,
        rslip_forward_speed_m_per_s=entry.mean_forward_speed_m_per_s,
        qp_failures=ctl.qp_failures, qp_solves=ctl.qp.solves, rows=rows,
        out_dir=str(out_dir) if out_dir is not None else None)
    if writer:
        if failure:
            writer.event(failure_t or 0.0, "failure", failure)
        writer.set_summary(result.summary() | {"per_stride": [asdict(r) for r in rows]})
        writer.close("complete")
    backend.close()
    return result


def sweep_run_task(controller: str = "closed-loop", strides: int = 20, seed: int = 0, body_mass_scale: float = 1.0,
                   leg_stiffness_scale: float = 1.0, terrain_amplitude_m: float = 0.0, pushes: bool = False,
                   sensor_faults: bool = False) -> dict:
    """The ``run`` task of ``kangaroo sweep``: one experiment, its summary (no log)."""
    cfg = ExperimentConfig(controller=controller, strides=int(strides), seed=int(seed),  # type: ignore[arg-type]
                           body_mass_scale=float(body_mass_scale), leg_stiffness_scale=float(leg_stiffness_scale),
                           terrain_amplitude_m=float(terrain_amplitude_m), pushes=bool(pushes),
                           sensor_faults=bool(sensor_faults))
    s = run_experiment(cfg, None, progress=False).summary()
    return {k: s[k] for k in ("controller", "seed", "strides_completed", "completed", "failure_cause", "pitch_rms_deg",
                              "pitch_max_deg", "forward_speed_m_per_s", "forward_speed_error_percent")}


def _register_sweep_task() -> None:
    from kangaroo_pin.sweep import TASKS, register_task

    if "run" not in TASKS:
        register_task("run", sweep_run_task, description="one scripted experiment (kangaroo run) per seed/parameter set",
                      defaults={"controller": ["closed-loop"], "strides": [20]},
                      columns=("controller", "seed", "strides_completed", "failure_cause", "pitch_rms_deg",
                               "forward_speed_m_per_s"))


_register_sweep_task()
