"""3-D truth for the attitude estimator's tests: hopping with a roll oscillation and a constant turn rate.

The vertical channel, the pitch motion and the stance's forward specific force are the sagittal run's
(:func:`kangaroo_pin.sim.synthetic_hop.hopping_trajectory`, consistent by construction); on top of it:

* attitude ``R = Rz(yaw) Ry(pitch) Rx(roll)`` (ZYX, pinocchio's ``rpyToMatrix``), roll
  ``A_r sin(w t + phase)`` at the stride frequency and a turn rate ``yaw_dot`` both ramped in over the first stride
  (smoothstep ``s(u) = 3u^2 - 2u^3``, so yaw = ``yaw_dot * stride * (u^3 - u^4/2)`` during the ramp); the Euler
  rates are analytic;
* the body angular velocity the gyro measures, ``omega_body = J_local(rpy) rpy_dot`` (pinocchio
  ``computeRpyJacobian``, LOCAL); a test checks it against ``log(R(t)^T R(t + dt)) / dt`` of the rotations;
* the IMU point's horizontal velocity ``V(t) d(yaw)``: forward speed ``V`` from rest to ``forward_speed_m_per_s``
  over the launch plus the stance's brake-then-push, along the heading ``d = (cos yaw, sin yaw, 0)``; its
  acceleration ``V_dot d + V yaw_dot d_perp`` (the centripetal term of the turn) and the vertical one give the world
  specific force ``a + g e_z``, which the IMU reads rotated into body axes, ``R^T (a + g e_z)``;
* IR ranges by intersecting each sensor's beam (its frame's +x, the frame placed by the URDF relative to the IMU,
  composed with the IMU's world pose) with the ground plane z = 0: an independent computation from the filter's
  closed form.

:func:`simulate_sensors_3d` passes the truth through the existing :class:`~kangaroo_pin.sim.sensors.SensorSuite`
(noise, biases on all three axes, quantisation, saturation, IR curve, latency and cycle, ADC) and keeps the sensor
biases for NEES.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.robot.conventions import IR_SENSORS
from kangaroo_pin.robot.samples import SensorSample
from kangaroo_pin.robot.sensor_specs import SensorSpecs
from kangaroo_pin.sim.sensor_truth import SensorTruth
from kangaroo_pin.sim.sensors import SensorSuite, SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop import HoppingConfig, hopping_trajectory

__all__ = ["Hopping3dConfig", "Truth3d", "hopping_trajectory_3d", "ir_placements_from_model", "SimulatedRun3d",
           "simulate_sensors_3d"]  # fmt: skip

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Hopping3dConfig:
    """A 3-D synthetic hopping run.

    Attributes:
        base: the sagittal run (stand, launch, strides, vertical and forward specific force, pitch profile).
        roll_amplitude_rad, roll_phase_rad: roll = A sin(w t + phase) at the stride frequency [rad].
        turn_rate_rad_per_s: constant yaw rate once running [rad/s] (ramped in over the first stride).
        forward_speed_m_per_s: forward speed reached over the launch [m/s] (sets the turn's centripetal term).
    """

    base: HoppingConfig = field(default_factory=HoppingConfig)
    roll_amplitude_rad: float = 3.0 * _DEG
    roll_phase_rad: float = 0.5
    turn_rate_rad_per_s: float = 20.0 * _DEG
    forward_speed_m_per_s: float = 1.0

    def __post_init__(self) -> None:
        if not isinstance(self.base, HoppingConfig):
            raise ParameterError(f"Hopping3dConfig.base must be a HoppingConfig; got {type(self.base).__name__}")
        check_range("roll_amplitude_rad", self.roll_amplitude_rad, 0.0, 0.5, "rad")
        check_range("turn_rate_rad_per_s", self.turn_rate_rad_per_s, -3.0, 3.0, "rad/s")
        check_range("forward_speed_m_per_s", self.forward_speed_m_per_s, 0.0, 10.0, "m/s")


@dataclass(frozen=True)
class Truth3d:
    """True 3-D motion on the tick grid (N ticks).

    Attributes:
        t_s: (N,) [s]. rpy_rad: (N, 3) roll, pitch, yaw [rad]. rotation: (N, 3, 3) body-to-world.
        body_rate_rad_per_s: (N, 3) angular velocity of the body in body axes [rad/s] (what the gyro measures).
        height_m, vertical_velocity_m_per_s: (N,) of the IMU origin above flat ground [m], [m/s].
        specific_force_body_m_per_s2: (N, 3) [m/s^2]. ir_range_m: (N, 2) true beam ranges (IR_SENSORS order) [m].
        in_flight: (N,) no foot on the ground.
    """

    t_s: np.ndarray
    rpy_rad: np.ndarray
    rotation: np.ndarray
    body_rate_rad_per_s: np.ndarray
    height_m: np.ndarray
    vertical_velocity_m_per_s: np.ndarray
    specific_force_body_m_per_s2: np.ndarray
    ir_range_m: np.ndarray
    in_flight: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)

    def sensor_truth(self, k: int) -> SensorTruth:
        """What the sensors physically see at tick k."""
        return SensorTruth(
            t_s=float(self.t_s[k]),
            gyro_true_rad_per_s=self.body_rate_rad_per_s[k].copy(),
            specific_force_true_m_per_s2=self.specific_force_body_m_per_s2[k].copy(),
            ir_range_true_m={n: float(r) for n, r in zip(IR_SENSORS, self.ir_range_m[k])},
        )


def _smoothstep(t: np.ndarray, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, ds/dt, integral of s dt from 0) of the smoothstep ramp over ``length`` [s] (0 before t = 0)."""
    u = np.clip(t / length, 0.0, 1.0)
    s = u * u * (3.0 - 2.0 * u)
    ds = np.where((t > 0.0) & (t < length), 6.0 * u * (1.0 - u) / length, 0.0)
    integral = np.where(t < length, length * (u**3 - 0.5 * u**4), 0.5 * length + (t - length))
    return s, ds, np.where(t > 0.0, integral, 0.0)


def ir_placements_from_model(model=None) -> list[pin.SE3]:
    """Placement of each IR sensor frame (IR_SENSORS order) relative to the IMU frame, from the URDF."""
    if model is None:
        from kangaroo_pin.model import load_robot  # here: loading the URDF costs ~0.1 s, only when no model is given

        model = load_robot()
    q = model.nominal_configuration(x=0.0, z=0.5, pitch=0.0)
    imu = model.frame_placement(q, "imu")
    return [imu.actInv(model.frame_placement(q, name)) for name in IR_SENSORS]


def _attitude(cfg: Hopping3dConfig, t: np.ndarray, pitch: np.ndarray, pitch_rate: np.ndarray):
    """(rpy (N, 3), rpy rates (N, 3)) [rad, rad/s] of the run (module docstring)."""
    b = cfg.base
    stride = b.stance_s + b.flight_s
    tr = t - (b.stand_s + b.launch_s)
    w = 2.0 * math.pi / stride
    s, ds, s_int = _smoothstep(tr, stride)
    arg = w * tr + cfg.roll_phase_rad
    roll = cfg.roll_amplitude_rad * s * np.sin(arg)
    roll_rate = cfg.roll_amplitude_rad * (ds * np.sin(arg) + s * w * np.cos(arg))
    yaw = cfg.turn_rate_rad_per_s * s_int
    yaw_rate = cfg.turn_rate_rad_per_s * s
    return np.stack([roll, pitch, yaw], axis=1), np.stack([roll_rate, pitch_rate, yaw_rate], axis=1)


def hopping_trajectory_3d(cfg: Hopping3dConfig | None = None, model=None) -> Truth3d:
    """The 3-D run of ``cfg`` (defaults: the sagittal run with roll 3 deg at the stride frequency, turning at
    20 deg/s at 1 m/s); IR placements from ``model`` (default the shipped URDF)."""
    cfg = cfg or Hopping3dConfig()
    b = cfg.base
    sag = hopping_trajectory(b)
    t = sag.t_s
    n = len(t)
    th = sag.pitch_rad
    # the sagittal run's world specific force (forward, vertical) from its body-axes reading
    fb = sag.specific_force_body_m_per_s2
    f_fwd = np.cos(th) * fb[:, 0] + np.sin(th) * fb[:, 2]
    f_up = -np.sin(th) * fb[:, 0] + np.cos(th) * fb[:, 2]
    rpy, rpy_rate = _attitude(cfg, t, th, sag.pitch_rate_rad_per_s)
    s_l, ds_l, _ = _smoothstep(t - b.stand_s, b.launch_s)
    a_fwd = f_fwd + cfg.forward_speed_m_per_s * ds_l  # forward acceleration [m/s^2]
    speed = cfg.forward_speed_m_per_s * s_l + np.concatenate(
        [[0.0], np.cumsum(0.5 * (f_fwd[1:] + f_fwd[:-1]) * np.diff(t))]
    )
    yaw, yaw_rate = rpy[:, 2], rpy_rate[:, 2]
    a_lat = speed * yaw_rate  # centripetal, towards the turn [m/s^2]
    f_world = np.stack([a_fwd * np.cos(yaw) - a_lat * np.sin(yaw), a_fwd * np.sin(yaw) + a_lat * np.cos(yaw), f_up], 1)
    rot = np.empty((n, 3, 3))
    omega = np.empty((n, 3))
    f_body = np.empty((n, 3))
    ranges = np.empty((n, len(IR_SENSORS)))
    placements = ir_placements_from_model(model)
    for k in range(n):
        R = pin.rpy.rpyToMatrix(rpy[k])
        rot[k] = R
        omega[k] = pin.rpy.computeRpyJacobian(rpy[k], pin.LOCAL) @ rpy_rate[k]
        f_body[k] = R.T @ f_world[k]
        imu_world = pin.SE3(R, np.array([0.0, 0.0, sag.height_m[k]]))
        for i, pl in enumerate(placements):
            ranges[k, i] = _beam_range_to_ground(imu_world.act(pl))
    return Truth3d(
        t_s=t, rpy_rad=rpy, rotation=rot, body_rate_rad_per_s=omega, height_m=sag.height_m.copy(),
        vertical_velocity_m_per_s=sag.vertical_velocity_m_per_s.copy(), specific_force_body_m_per_s2=f_body,
        ir_range_m=ranges, in_flight=sag.in_flight.copy(),
    )  # fmt: skip


def _beam_range_to_ground(sensor_world: pin.SE3) -> float:
    """Distance along the sensor frame's +x from its origin to the plane z = 0 [m] (inf when the beam does not
    point down; 0 when the sensor is at or below the ground)."""
    p = np.asarray(sensor_world.translation)
    d = np.asarray(sensor_world.rotation)[:, 0]
    if p[2] <= 0.0:
        return 0.0
    return float(p[2] / -d[2]) if d[2] < -1e-9 else math.inf


@dataclass
class SimulatedRun3d:
    """A 3-D truth passed through the sensor models, with the sensors' true biases per tick.

    Attributes:
        truth, samples (one per tick), gyro_bias_rad_per_s (N, 3), accel_bias_m_per_s2 (N, 3).
    """

    truth: Truth3d
    samples: list[SensorSample]
    gyro_bias_rad_per_s: np.ndarray
    accel_bias_m_per_s2: np.ndarray

    def truth_nominal(self, k: int) -> np.ndarray:
        """True state at tick k in the 3-D EKF's nominal layout (17,): rotation row-major, gyro bias, height,
        vertical velocity, accel bias."""
        tr = self.truth
        return np.concatenate(
            [tr.rotation[k].ravel(), self.gyro_bias_rad_per_s[k], [tr.height_m[k], tr.vertical_velocity_m_per_s[k]],
             self.accel_bias_m_per_s2[k]]
        )  # fmt: skip


def simulate_sensors_3d(
    truth: Truth3d, sensors: SensorSpecs | None = None, rng: np.random.Generator | None = None
) -> SimulatedRun3d:
    """Pass ``truth`` through a fresh :class:`SensorSuite` (plain :class:`SensorSpecs` are simulated without
    faults)."""
    suite = SensorSuite(sensors or SensorSuiteConfig(), rng if rng is not None else np.random.default_rng(0))
    n = len(truth)
    samples, bg, ba = [], np.empty((n, 3)), np.empty((n, 3))
    for k in range(n):
        samples.append(suite.sample(truth.sensor_truth(k)))
        bg[k] = suite.gyro_bias_rad_per_s
        ba[k] = suite.accel_bias_m_per_s2
    if n and not np.isfinite(truth.ir_range_m).all():
        raise ParameterError("a beam of the 3-D run misses the ground (attitude beyond 90 deg)")
    return SimulatedRun3d(truth=truth, samples=samples, gyro_bias_rad_per_s=bg, accel_bias_m_per_s2=ba)
