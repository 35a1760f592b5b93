"""The simulated robot behind the Backend interface: the plant, its drives, and the sensor suite.

>>> backend = SimBackend()                  # paper's touchdown condition, flat ground, default sensors
>>> sample = backend.reset(seed=1)
>>> sample = backend.step(MotorCommand(hip_left_v=2.0, hip_right_v=2.0, tail_v=0.0))
>>> state = backend.truth_state()             # truth for judging runs, logs and tests only
>>> backend.apply_impulse(np.array([0.5, 0.0, 0.0]))   # a push [N s] before the next step

Each :meth:`SimBackend.step` holds the command's voltages (zero-order hold) over one control period (2 ms, the
sbRIO's 500 Hz loop), runs the plant for ``control_period / dt`` physics steps, then computes the sensors' true
quantities (:class:`~kangaroo_pin.sim.sensor_truth.SensorTruth`) from Pinocchio and hands them to the
:class:`~kangaroo_pin.sim.sensors.SensorSuite`:

* gyro: angular velocity of the ``imu`` frame, in that frame;
* specific force: (v_imu(t) - v_imu(t - T)) / T - g, in the imu frame, with v_imu the world velocity of the imu
  point and T the control period; a finite difference over the tick, so impacts show up as they would in a
  sampled accelerometer (the first tick after reset reads +g);
* IR ranges: distance along each IR frame's +x axis (the beam) to the terrain, ``inf`` beyond ``ir_max_range_m``;
* joint angles of hip_left, hip_right, tail.

Sensor mounting (:class:`SensorMounting`, ``SimConfig.mounting``; the shipped robot's: none of it): an IMU
mounted pitched by an angle reads its rates and specific force in its own rotated axes; an IR sensor mounted off
its place casts its beam from there; an extra latency hands the sensor suite the IMU's and the IR beams' true
quantities of that long ago (to the physics step: captured at the step that long before the tick's end; the
encoders' angles and the sample's time stay current; until the episode is that old, its first reading after the
start is repeated). The controller is not told: it keeps the nominal geometry.

Truth (:mod:`kangaroo_pin.sim.truth`): :meth:`SimBackend.truth_state` every tick (time, base pose and velocity,
contact flags per named candidate), :meth:`SimBackend.truth_detail` on request (COM, contact points, energy),
``truth`` for the full :class:`~kangaroo_pin.sim.plant.TruthSample` (drive currents, contact forces, ...). A runner
judges a run through these and pushes through :meth:`SimBackend.apply_impulse`; ``plant`` is exposed for tests and
tools, not for runners.

If the plant diverges, :class:`~kangaroo_pin.sim.plant.PlantDiverged` propagates; ``truth_log`` keeps every
sample up to the last good tick and further steps raise until the next reset.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import ParameterError, SimulationError, check_range
from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS
from kangaroo_pin.robot.samples import MotorCommand, SensorSample
from kangaroo_pin.sim.initial import InitialCondition, TouchdownCondition
from kangaroo_pin.sim.plant import ROOT_JOINT_ID, Plant, PlantConfig, PlantDiverged, TruthSample
from kangaroo_pin.sim.sensor_truth import SensorTruth
from kangaroo_pin.sim.sensors import SensorSuite, SensorSuiteConfig
from kangaroo_pin.sim.terrain import FlatGround, Terrain
from kangaroo_pin.sim.truth import TruthDetail, TruthState

IR_FRAMES: tuple[str, str] = ("ir_front", "ir_rear")


class SensorSuiteLike(Protocol):
    """What SimBackend needs of a sensor suite: the readings of one tick from the sensors' true quantities."""

    def sample(self, truth: SensorTruth) -> SensorSample: ...


SensorSuiteFactory = Callable[[SensorSuiteConfig, np.random.Generator], SensorSuiteLike]
"""``(config, rng) -> suite``: how SimBackend builds its sensor suite at each reset."""


def default_sensor_config() -> SensorSuiteConfig:
    """The simulated robot's sensor suite: the datasheet defaults (encoder counts matching the drives: 500 lines x4
    x 33:1 gearhead)."""
    return SensorSuiteConfig()


@dataclass(frozen=True)
class SensorMounting:
    """How the sensors sit on the simulated robot, off the model's nominal (SI units; defaults: as the model).

    Attributes:
        imu_pitch_misalignment_rad: the IMU's axes rotated about its y axis by this [rad] (|.| <= 0.2).
        ir_offsets_m: per IR frame name, its origin moved by (dx, dz) in body axes [m] (|.| <= 0.05 each).
        latency_s: extra latency of the IMU and IR readings [s] (0-0.05; rounded to the physics step).
    """

    imu_pitch_misalignment_rad: float = 0.0
    ir_offsets_m: tuple[tuple[str, float, float], ...] = ()
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        check_range("imu_pitch_misalignment_rad", self.imu_pitch_misalignment_rad, -0.2, 0.2, "rad")
        check_range("latency_s", self.latency_s, 0.0, 0.05, "s")
        for name, dx, dz in self.ir_offsets_m:
            if name not in IR_FRAMES:
                raise ParameterError(f"ir_offsets_m names {name!r}; the IR frames are {', '.join(IR_FRAMES)}")
            check_range(f"ir_offsets_m[{name}].dx", dx, -0.05, 0.05, "m")
            check_range(f"ir_offsets_m[{name}].dz", dz, -0.05, 0.05, "m")

    @property
    def is_nominal(self) -> bool:
        return self.imu_pitch_misalignment_rad == 0.0 and self.latency_s == 0.0 and not self.ir_offsets_m


@dataclass(frozen=True)
class SimConfig:
    """Settings of a simulated episode.

    Attributes:
        plant: physics settings (step, friction, drives, ...).
        sensors: a ``SensorSuiteConfig`` (None: :func:`default_sensor_config`).
        control_period_s: time one step() advances [s] (0.002: 500 Hz); a multiple of plant.dt_s.
        initial: the starting state (default: 50 ms before the paper's touchdown condition).
        ir_max_range_m: an IR beam that meets no ground within this is ``inf`` [m].
        keep_truth_log: append a TruthSample per tick to ``truth_log`` (about 50 us per tick; without a log or a
            callback the truth is only computed when ``SimBackend.truth`` is read).
        mounting: the sensors' mounting errors and extra latency (default none).
    """

    plant: PlantConfig = field(default_factory=PlantConfig)
    sensors: SensorSuiteConfig | None = None
    control_period_s: float = 0.002
    initial: InitialCondition = field(default_factory=TouchdownCondition)
    ir_max_range_m: float = 2.0
    keep_truth_log: bool = True
    mounting: SensorMounting = field(default_factory=SensorMounting)

    def __post_init__(self) -> None:
        check_range("control_period_s", self.control_period_s, 0.0, 1.0, "s", low_open=True)
        n = self.control_period_s / self.plant.dt_s
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ParameterError(
                f"control_period_s = {self.control_period_s} s must be a whole multiple of the "
                f"physics step dt_s = {self.plant.dt_s} s"
            )


class SimBackend:
    """The plant + sensors as a :class:`~kangaroo_pin.robot.backend.Backend`, and the truth about them as a
    :class:`~kangaroo_pin.sim.truth.TruthBackend`.

    Args:
        config: episode settings.
        robot: the model (default ``load_robot()``, sagittal root).
        terrain: the ground (default flat at z = 0).
        sensor_suite_factory: ``(config, rng) -> suite`` with ``suite.sample(SensorTruth) -> SensorSample``
            (default: kangaroo_pin.sim.sensors.SensorSuite).
        truth_callback: called with each tick's TruthSample (e.g. a logger).
    """

    def __init__(
        self,
        config: SimConfig | None = None,
        robot: KangarooModel | None = None,
        terrain: Terrain | None = None,
        sensor_suite_factory: SensorSuiteFactory | None = None,
        truth_callback: Callable[[TruthSample], None] | None = None,
    ) -> None:
        self.config = config or SimConfig()
        self.robot = robot or load_robot()
        self.terrain = terrain or FlatGround()
        self._plant = Plant(self.robot, self.config.plant, self.terrain)
        self._suite_factory = sensor_suite_factory or SensorSuite
        self._sensor_config = self.config.sensors if self.config.sensors is not None else default_sensor_config()
        self._truth_callback = truth_callback
        self._substeps = int(round(self.config.control_period_s / self.config.plant.dt_s))
        self._suite: SensorSuiteLike | None = None
        self._v_imu_prev = np.zeros(3)
        self._failed: SimulationError | None = None
        self._stepped = False  # a step() since the last reset (gyro_at_rest is for the stand before the first)
        self.truth_log: list[TruthSample] = []
        self.sensor_truth: SensorTruth | None = None
        self._truth: TruthSample | None = None
        self.rng: np.random.Generator | None = None
        self._closed = False
        m = self._plant.model
        self._sagittal = self.robot.root == "sagittal"
        self._fid_imu = self.robot.frame_id("imu")
        self._fid_ir = [self.robot.frame_id(n) for n in IR_FRAMES]
        self._q_act = [self.robot.q_index(j) for j in ACTUATED_JOINTS]
        g = np.array(m.gravity.linear)
        self._gravity = g
        # persistent views of the sensor frames' placements in pin.Data (updateFramePlacement writes them in place)
        d = self._plant.data
        self._imu_rotation = d.oMf[self._fid_imu].rotation
        self._ir_frame_views = [(d.oMf[f].translation, d.oMf[f].rotation[:, 0]) for f in self._fid_ir]
        self._init_mounting(self.config.mounting)

    def _init_mounting(self, mounting: SensorMounting) -> None:
        """The mounting's rotation of the IMU axes, IR offsets (body axes) and latency in physics steps."""
        a = mounting.imu_pitch_misalignment_rad
        c, s = math.cos(a), math.sin(a)
        self._imu_mount_rotation = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])  # sensor axes in imu frame
        self._misaligned = a != 0.0
        offsets = {name: np.array([dx, 0.0, dz]) for name, dx, dz in mounting.ir_offsets_m}
        self._ir_offsets_body = [offsets.get(name) for name in IR_FRAMES]
        self._latency_steps = int(round(mounting.latency_s / self.config.plant.dt_s))
        lat, n = self._latency_steps, self._substeps
        self._first_capture = n - lat % n if lat % n else n  # the first step after the start a reading is taken
        self._steps = 0
        self._last_capture = 0
        self._captures: deque[tuple[int, tuple[np.ndarray, np.ndarray, dict[str, float]]]] = deque()

    @property
    def plant(self) -> Plant:
        """The simulation's plant, for tests and tools; a runner reads the truth through :meth:`truth_state`."""
        return self._plant

    # ------------------------------------------------------------------ Backend
    @property
    def control_period_s(self) -> float:
        return self.config.control_period_s

    def reset(self, seed: int) -> SensorSample:
        """New episode from ``seed`` (sensor noise, biases and phases); the plant starts at ``config.initial``."""
        self._require_open()
        self.rng = np.random.default_rng(seed)
        q, v = self.config.initial.state(self.robot)
        self._plant.set_state(q, v, 0.0)
        self._plant.set_voltages(np.zeros(3))
        self._suite = self._suite_factory(self._sensor_config, self.rng)
        self._failed = None
        self._stepped = False
        self.truth_log = []
        _, v_imu, _ = self._plant.frame_velocity("imu")
        self._v_imu_prev = v_imu
        self._steps = 0
        self._last_capture = 0
        self._captures.clear()
        if self._latency_steps:
            self._captures.append((0, self._imu_and_ir()))
        return self._sense()

    def step(self, command: MotorCommand) -> SensorSample:
        """Hold ``command`` for one control period, advance the plant, return the new sensor sample."""
        self._require_open()
        if self._suite is None:
            raise SimulationError("SimBackend.step() before reset(seed)")
        if self._failed is not None:
            raise SimulationError(f"the episode has failed ({self._failed}); call reset(seed) to start a new one")
        volts = command.as_array()
        self._stepped = True
        isf = math.isfinite
        if not (isf(volts[0]) and isf(volts[1]) and isf(volts[2])):
            raise ParameterError(f"motor command must be finite voltages [V]; got {command!r}")
        plant = self._plant
        plant.set_voltages(volts)
        try:
            if self._latency_steps:
                self._steps_capturing()
            else:
                plant.advance(self._substeps)
        except PlantDiverged as exc:
            self._failed = exc
            raise
        return self._sense()

    def gyro_at_rest(self, duration_s: float) -> np.ndarray:
        """The gyro's readings (n, 3) [rad/s] over ``duration_s`` [s] of the robot held still before the episode
        (at the IMU's rate; after :meth:`reset`, before the first :meth:`step`): for a calibration of its bias."""
        self._require_open()
        if self._suite is None or self._stepped:
            raise SimulationError("SimBackend.gyro_at_rest() is for the stand after reset(seed), before any step()")
        if not (math.isfinite(duration_s) and duration_s > 0.0):
            raise ParameterError(f"gyro_at_rest: duration_s must be a positive time [s]; got {duration_s!r}")
        at_rest = getattr(self._suite, "gyro_at_rest", None)
        if at_rest is None:
            raise SimulationError(f"this backend's sensor suite ({type(self._suite).__name__}) has no gyro_at_rest")
        period = self._sensor_config.imu.sample_period_s
        return np.asarray(at_rest(max(int(round(duration_s / period)), 1)), dtype=float)

    def close(self) -> None:
        self._closed = True

    def _require_open(self) -> None:
        if self._closed:
            raise SimulationError("the SimBackend is closed")

    def _steps_capturing(self) -> None:
        """One control period of physics steps, capturing the IMU and IR quantities at the steps that a tick's
        reading, ``latency`` steps before its end, will want (a latency of whole periods captures at the period's
        end, so the period is :meth:`Plant.advance` as without latency; another steps one by one)."""
        plant, n, lat = self._plant, self._substeps, self._latency_steps
        if lat % n == 0:  # whole periods: the capture is at the period's end, so the period steps as without latency
            plant.advance(n)
            self._steps += n
            elapsed = self._steps - self._last_capture
            interval = None if elapsed == n else elapsed * self.config.plant.dt_s
            self._captures.append((self._steps, self._imu_and_ir(interval)))
            self._last_capture = self._steps
            return
        for _ in range(n):
            plant.step()
            self._steps += 1
            if (self._steps + lat) % n == 0:
                elapsed = self._steps - self._last_capture
                interval = None if elapsed == n else elapsed * self.config.plant.dt_s
                self._captures.append((self._steps, self._imu_and_ir(interval)))
                self._last_capture = self._steps

    # ------------------------------------------------------------------ sensors and truth
    def _imu_and_ir(self, interval_s: float | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """(gyro [rad/s], specific force [m/s^2], IR ranges [m]) as the mounted sensors sense them now (advances
        the accelerometer's finite difference, over ``interval_s`` since the last call; None: one control
        period). Reads the frames' placements through persistent views of pin.Data and the IMU's velocity from
        the fresh Motion Pinocchio returns, without copying them (the reference: :meth:`_imu_and_ir_reference`)."""
        plant = self._plant
        m, d = plant.model, plant.data
        pin.forwardKinematics(m, d, plant.q, plant.v)
        pin.updateFramePlacement(m, d, self._fid_imu)
        vel = pin.getFrameVelocity(m, d, self._fid_imu, pin.LOCAL_WORLD_ALIGNED)
        rot_t = self._imu_rotation.T
        v_imu = vel.linear  # a view of this call's own Motion: kept as the next difference's start
        gyro = rot_t @ vel.angular
        acc = (v_imu - self._v_imu_prev) / (self.config.control_period_s if interval_s is None else interval_s)
        self._v_imu_prev = v_imu
        f_spec = rot_t @ (acc - self._gravity)
        if self._misaligned:
            gyro = self._imu_mount_rotation.T @ gyro
            f_spec = self._imu_mount_rotation.T @ f_spec
        ranges = {}
        max_range, terrain = self.config.ir_max_range_m, self.terrain
        for name, fid, offset, (origin, axis) in zip(
            IR_FRAMES, self._fid_ir, self._ir_offsets_body, self._ir_frame_views
        ):
            pin.updateFramePlacement(m, d, fid)
            if offset is not None:
                origin = origin + d.oMi[ROOT_JOINT_ID].rotation @ offset
            ranges[name] = float(terrain.ray_distance_m(origin, axis, max_range))
        return gyro, f_spec, ranges

    def _imu_and_ir_reference(self, interval_s: float | None = None) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        """:meth:`_imu_and_ir` with copies of Pinocchio's frame quantities: its readable reference (the same
        products on the same values, ``tests/test_speed4_sensor_truth.py``)."""
        plant = self._plant
        m, d = plant.model, plant.data
        pin.forwardKinematics(m, d, plant.q, plant.v)
        oMf = pin.updateFramePlacement(m, d, self._fid_imu)
        vel = pin.getFrameVelocity(m, d, self._fid_imu, pin.LOCAL_WORLD_ALIGNED)
        rot = np.array(oMf.rotation)
        v_imu = np.array(vel.linear)
        gyro = rot.T @ np.array(vel.angular)
        acc = (v_imu - self._v_imu_prev) / (self.config.control_period_s if interval_s is None else interval_s)
        self._v_imu_prev = v_imu
        f_spec = rot.T @ (acc - self._gravity)
        if self._misaligned:
            gyro = self._imu_mount_rotation.T @ gyro
            f_spec = self._imu_mount_rotation.T @ f_spec
        ranges = {}
        for name, fid, offset in zip(IR_FRAMES, self._fid_ir, self._ir_offsets_body):
            P = pin.updateFramePlacement(m, d, fid)
            if offset is None:
                origin = np.array(P.translation)
            else:
                origin = np.array(P.translation) + d.oMi[ROOT_JOINT_ID].rotation @ offset
            ranges[name] = float(
                self.terrain.ray_distance_m(origin, np.array(P.rotation[:, 0]), self.config.ir_max_range_m)
            )
        return gyro, f_spec, ranges

    def compute_sensor_truth(self) -> SensorTruth:
        """The sensors' true quantities now (advances the accelerometer's finite difference: once per tick)."""
        return self._sensor_truth(*self._imu_and_ir())

    def _delayed_sensor_truth(self) -> SensorTruth:
        """The IMU and IR quantities captured ``latency`` physics steps ago, with the joint angles and the time of
        now. At the reset: its own reading; until the episode has a reading that old: its first reading after the
        start (repeating the reset's at-rest convention instead would read +1 g in the flight the episode starts
        in, which the phase detector takes for a touchdown)."""
        wanted = max(self._steps - self._latency_steps, min(self._steps, self._first_capture))
        while len(self._captures) > 1 and self._captures[0][0] < wanted:
            self._captures.popleft()
        return self._sensor_truth(*self._captures[0][1])

    def _sensor_truth(self, gyro: np.ndarray, f_spec: np.ndarray, ranges: dict[str, float]) -> SensorTruth:
        plant = self._plant
        angles = {j: float(plant.q[i]) for j, i in zip(ACTUATED_JOINTS, self._q_act)}
        return SensorTruth(
            t_s=plant.t,
            gyro_true_rad_per_s=gyro,
            specific_force_true_m_per_s2=f_spec,
            ir_range_true_m=ranges,
            joint_angles_rad=angles,
        )

    @property
    def truth(self) -> TruthSample | None:
        """The plant's truth at the last tick (computed on first access when no log or callback wants it)."""
        if self._truth is None and self._suite is not None:
            self._truth = self._plant.truth_sample()
        return self._truth

    @property
    def contact_names(self) -> tuple[str, ...]:
        """Names of the plant's contact candidates, in the order of ``TruthState.contact_active`` (CANDIDATE_NAMES;
        CANDIDATE_NAMES_3D on the free-flyer root)."""
        return self._plant.candidate_names

    def truth_state(self) -> TruthState:
        """The plant's true state now: time, base pose and forward velocity, q, v (copies) and contact flags.

        Cheap enough for every tick (a few microseconds); see :meth:`truth_detail` for COM, points and energy.
        """
        plant = self._plant
        q = plant.q
        if self._sagittal:
            x, z, pitch = q[:3].tolist()
        else:  # free-flyer root: position, and the pitch of the base's orientation (roll-pitch-yaw)
            x, z = float(q[0]), float(q[2])
            pitch = float(pin.rpy.matrixToRpy(pin.Quaternion(q[3:7]).toRotationMatrix())[1])
        return TruthState(
            t_s=plant.t,
            x_m=x,
            z_m=z,
            pitch_rad=pitch,
            vx_m_per_s=float(plant.v[0]),
            q=q.copy(),
            v=plant.v.copy(),
            contact_active=plant.contact_active,
        )

    def truth_detail(self) -> TruthDetail:
        """The plant's COM [m], contact candidates' points [m] (copies) and mechanical energy [J] now."""
        plant = self._plant
        return TruthDetail(com_m=plant.com(), contact_points_m=plant.points.copy(), energy_j=plant.energy_j())

    def apply_impulse(self, impulse_world_ns: np.ndarray) -> None:
        """An impulsive push [N s, world axes] on the body at the IMU: the velocity jumps by M^-1 J^T p."""
        self._require_open()
        p = np.asarray(impulse_world_ns, dtype=float)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ParameterError(f"impulse_world_ns must be a finite 3-vector [N s]; got {impulse_world_ns!r}")
        plant = self._plant
        m, d = plant.model, plant.data
        pin.computeJointJacobians(m, d, plant.q)
        J = pin.getFrameJacobian(m, d, self._fid_imu, pin.LOCAL_WORLD_ALIGNED)[:3]
        Minv = pin.computeMinverse(m, d, plant.q)
        Minv = np.triu(Minv) + np.triu(Minv, 1).T
        plant.add_velocity(Minv @ J.T @ p)

    def _sense(self) -> SensorSample:
        if self._suite is None:
            raise SimulationError("SimBackend: no sensor suite before reset(seed)")
        self.sensor_truth = self._delayed_sensor_truth() if self._latency_steps else self.compute_sensor_truth()
        self._truth = None
        if self.config.keep_truth_log or self._truth_callback is not None:
            truth = self._truth = self._plant.truth_sample()
            if self.config.keep_truth_log:
                self.truth_log.append(truth)
            if self._truth_callback is not None:
                self._truth_callback(truth)
        return self._suite.sample(self.sensor_truth)


__all__ = [
    "SimBackend",
    "SimConfig",
    "SensorMounting",
    "default_sensor_config",
    "IR_FRAMES",
    "TruthState",
    "TruthDetail",
]
