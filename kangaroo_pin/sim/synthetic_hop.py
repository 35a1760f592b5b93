"""Truth trajectories for estimator tests, and running them through the sensor models.

:class:`TruthTrajectory` is the interface: time, pitch, pitch rate, IMU height and vertical velocity and the
specific force in body axes, on the control tick grid. :func:`hopping_trajectory` builds a synthetic hopping run
(stand, launch, then periodic stance/flight with touchdown impacts); a plant log can be fed in instead through
:meth:`TruthTrajectory.from_arrays`. :func:`simulate_sensors` passes any trajectory through a
:class:`~kangaroo_pin.sim.sensors.SensorSuite` and keeps the sensor truth (biases) needed for NEES.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.robot.conventions import GRAVITY_M_PER_S2
from kangaroo_pin.robot.conventions import STANDARD_GRAVITY_M_PER_S2 as STANDARD_GRAVITY
from kangaroo_pin.robot.samples import SensorSample
from kangaroo_pin.robot.sensor_geometry import (
    SensorGeometry,
    sensor_geometry_from_model,
)
from kangaroo_pin.robot.sensor_specs import SensorSpecs
from kangaroo_pin.sim.sensor_truth import SensorTruth
from kangaroo_pin.sim.sensors import SensorSuite, SensorSuiteConfig

_DEG = math.pi / 180.0


@dataclass(frozen=True)
class TruthTrajectory:
    """True body motion on the tick grid (all arrays of length N).

    Attributes:
        t_s: strictly increasing times [s].
        pitch_rad: body pitch about +y [rad].
        pitch_rate_rad_per_s: its derivative [rad/s] (= gyro y in the sagittal plane).
        height_m: IMU origin above flat ground [m].
        vertical_velocity_m_per_s: its derivative [m/s].
        specific_force_body_m_per_s2: (N, 3) specific force at the IMU in body axes [m/s^2].
        in_flight: (N,) True where no foot touches the ground (for analysis only).
        joint_angles_rad: optional per-joint arrays for the encoders.
    """

    t_s: np.ndarray
    pitch_rad: np.ndarray
    pitch_rate_rad_per_s: np.ndarray
    height_m: np.ndarray
    vertical_velocity_m_per_s: np.ndarray
    specific_force_body_m_per_s2: np.ndarray
    in_flight: np.ndarray
    joint_angles_rad: dict[str, np.ndarray] = field(default_factory=dict)

    def __post_init__(self) -> None:
        n = len(self.t_s)
        for name in ("pitch_rad", "pitch_rate_rad_per_s", "height_m", "vertical_velocity_m_per_s", "in_flight"):
            if np.shape(getattr(self, name)) != (n,):
                raise ParameterError(
                    f"TruthTrajectory.{name} must have shape ({n},); got {np.shape(getattr(self, name))}"
                )
        if np.shape(self.specific_force_body_m_per_s2) != (n, 3):
            raise ParameterError(f"specific_force_body_m_per_s2 must have shape ({n}, 3)")
        if n < 2 or not np.all(np.diff(self.t_s) > 0):
            raise ParameterError("TruthTrajectory.t_s must hold at least two strictly increasing times")

    @classmethod
    def from_arrays(
        cls,
        t_s,
        pitch_rad,
        pitch_rate_rad_per_s,
        height_m,
        vertical_velocity_m_per_s,
        specific_force_body_m_per_s2,
        in_flight=None,
        joint_angles_rad=None,
    ) -> TruthTrajectory:
        """Build from a log (e.g. the plant's), converting to float arrays."""
        t = np.asarray(t_s, dtype=float)
        return cls(
            t_s=t,
            pitch_rad=np.asarray(pitch_rad, float),
            pitch_rate_rad_per_s=np.asarray(pitch_rate_rad_per_s, float),
            height_m=np.asarray(height_m, float),
            vertical_velocity_m_per_s=np.asarray(vertical_velocity_m_per_s, float),
            specific_force_body_m_per_s2=np.asarray(specific_force_body_m_per_s2, float),
            in_flight=np.zeros(len(t), bool) if in_flight is None else np.asarray(in_flight, bool),
            joint_angles_rad={k: np.asarray(v, float) for k, v in (joint_angles_rad or {}).items()},
        )

    def __len__(self) -> int:
        return len(self.t_s)

    def slice(self, start: int, stop: int) -> TruthTrajectory:
        """Ticks ``start:stop`` (times kept as they are)."""
        sl = np.s_[start:stop]
        return TruthTrajectory(
            t_s=self.t_s[sl],
            pitch_rad=self.pitch_rad[sl],
            pitch_rate_rad_per_s=self.pitch_rate_rad_per_s[sl],
            height_m=self.height_m[sl],
            vertical_velocity_m_per_s=self.vertical_velocity_m_per_s[sl],
            specific_force_body_m_per_s2=self.specific_force_body_m_per_s2[sl],
            in_flight=self.in_flight[sl],
            joint_angles_rad={k: v[sl] for k, v in self.joint_angles_rad.items()},
        )

    def sensor_truth(self, k: int, geometry: SensorGeometry) -> SensorTruth:
        """What the sensors physically see at tick k."""
        ranges = geometry.ranges_m(float(self.pitch_rad[k]), float(self.height_m[k]))
        return SensorTruth(
            t_s=float(self.t_s[k]),
            gyro_true_rad_per_s=np.array([0.0, float(self.pitch_rate_rad_per_s[k]), 0.0]),
            specific_force_true_m_per_s2=np.asarray(self.specific_force_body_m_per_s2[k], dtype=float),
            ir_range_true_m={name: float(r) for name, r in zip(geometry.names, ranges)},
            joint_angles_rad={j: float(v[k]) for j, v in self.joint_angles_rad.items()},
        )


@dataclass(frozen=True)
class HoppingConfig:
    """A synthetic hopping run: stand, launch, then periodic stance/flight strides.

    Attributes:
        tick_s: output grid [s] (the 2 ms control tick).
        stand_s: standing still at the start [s] (the baselines calibrate their gyro bias here).
        run_s: hopping duration after the launch [s].
        launch_s: duration of the launch push from standing [s].
        stance_s, flight_s: stance and flight durations [s] (0.14 s / 0.2 s).
        liftoff_height_m: IMU height at touchdown and lift-off [m] (apex is g flight^2 / 8 higher).
        stand_height_m: IMU height while standing [m].
        forward_accel_amplitude_m_per_s2: amplitude of the stance's brake-then-push horizontal specific force.
        impact_peak_m_per_s2: peak of the touchdown impact spike in vertical specific force [m/s^2].
        impact_rise_s: time to the spike's peak [s].
        impact_horizontal_ratio: horizontal (braking) part of the spike, as a fraction of the vertical.
        pitch_mean_rad, pitch_amplitude_rad, pitch_second_harmonic_rad: pitch = mean + A sin(w t) + A2 sin(2 w t
            + 1) at the stride frequency (ramped in over the first stride).
        gravity_m_per_s2: [m/s^2] (the project's world, as the plant and the EKF's default).
    """

    tick_s: float = 0.002
    stand_s: float = 1.0
    run_s: float = 3.0
    launch_s: float = 0.3
    stance_s: float = 0.14
    flight_s: float = 0.20
    liftoff_height_m: float = 0.19
    stand_height_m: float = 0.18
    forward_accel_amplitude_m_per_s2: float = 4.0
    impact_peak_m_per_s2: float = 5.0 * STANDARD_GRAVITY
    impact_rise_s: float = 0.004
    impact_horizontal_ratio: float = 0.3
    pitch_mean_rad: float = 2.0 * _DEG
    pitch_amplitude_rad: float = 3.0 * _DEG
    pitch_second_harmonic_rad: float = 1.0 * _DEG
    gravity_m_per_s2: float = GRAVITY_M_PER_S2

    def __post_init__(self) -> None:
        check_range("tick_s", self.tick_s, 1e-4, 0.1, "s")
        for name in ("stand_s", "run_s"):
            check_range(name, getattr(self, name), 0.0, 3600.0, "s")
        for name in ("launch_s", "stance_s", "flight_s", "impact_rise_s"):
            check_range(name, getattr(self, name), 1e-3, 10.0, "s")
        check_range("liftoff_height_m", self.liftoff_height_m, 0.0, 2.0, "m", low_open=True)
        check_range("stand_height_m", self.stand_height_m, 0.0, 2.0, "m", low_open=True)


def _alpha_spike(tau: np.ndarray, peak: float, rise: float) -> np.ndarray:
    return peak * (tau / rise) * np.exp(1.0 - tau / rise)


def hopping_trajectory(cfg: HoppingConfig | None = None) -> TruthTrajectory:
    """The synthetic hopping run of ``cfg`` (defaults: 1 s stand, 0.3 s launch, 3 s at 0.14 s stance / 0.2 s
    flight, touchdown impacts peaking at 5 g, free fall in flight, pitch 2 +/- 3 deg).

    Built on a grid ten times finer than the tick and integrated there (trapezoid), then sampled on the ticks,
    so height and velocity are consistent with the specific force the IMU sees.
    """
    cfg = cfg or HoppingConfig()
    g = cfg.gravity_m_per_s2
    sub = 10
    dtf = cfg.tick_s / sub
    t_total = cfg.stand_s + cfg.launch_s + cfg.run_s
    nf = int(round(t_total / dtf)) + 1
    tf = np.arange(nf) * dtf
    fz_w = np.full(nf, g)  # world vertical specific force [m/s^2]
    fx_w = np.zeros(nf)
    flight = np.zeros(nf, bool)
    v_lo = 0.5 * g * cfg.flight_s  # lift-off vertical speed of a symmetric flight [m/s]

    # launch: quintic height from rest at stand height to lift-off height/speed with a = -g at the end
    t0 = cfg.stand_s
    T = cfg.launch_s
    h0, h1 = cfg.stand_height_m, cfg.liftoff_height_m
    M = np.array([[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]])
    c3, c4, c5 = np.linalg.solve(M, [h1 - h0, v_lo, -g])
    m = (tf >= t0) & (tf < t0 + T)
    tau = tf[m] - t0
    fz_w[m] = g + 6 * c3 * tau + 12 * c4 * tau**2 + 20 * c5 * tau**3

    # periodic strides: flight, then stance with impact; amplitudes solved so that each stance returns the body
    # to the lift-off height with the lift-off speed (periodic hopping)
    Ts = cfg.stance_s
    ns = int(round(Ts / dtf))
    taus = np.arange(ns) * dtf
    spike = _alpha_spike(taus, cfg.impact_peak_m_per_s2, cfg.impact_rise_s)
    s1 = np.sin(np.pi * taus / Ts)
    s2 = np.sin(2 * np.pi * taus / Ts)
    w_int = np.full(ns, dtf)  # rectangle weights on the fine grid
    w_pos = (Ts - taus) * dtf  # weights for the displacement integral
    A = np.array([[w_int @ s1, w_int @ s2], [w_pos @ s1, w_pos @ s2]])
    rhs = np.array([2 * v_lo - w_int @ (spike - g), v_lo * Ts - w_pos @ (spike - g)])
    F, G = np.linalg.solve(A, rhs)
    fz_stance = F * s1 + G * s2 + spike
    hspike = cfg.impact_horizontal_ratio * spike
    C = (w_int @ hspike) / (w_int @ s1)
    fx_stance = -cfg.forward_accel_amplitude_m_per_s2 * s2 - hspike + C * s1

    t_run0 = t0 + T
    stride = cfg.flight_s + Ts
    tr = tf - t_run0
    run = tr >= 0
    phase_t = np.where(run, np.mod(tr, stride), -1.0)
    in_fl = run & (phase_t < cfg.flight_s)
    in_st = run & (phase_t >= cfg.flight_s)
    fz_w[in_fl] = 0.0
    flight[in_fl] = True
    k = np.clip(np.round((phase_t[in_st] - cfg.flight_s) / dtf).astype(int), 0, ns - 1)
    fz_w[in_st] = fz_stance[k]
    fx_w[in_st] = fx_stance[k]

    # integrate the vertical channel on the fine grid (trapezoid)
    acc = fz_w - g
    v = np.concatenate([[0.0], np.cumsum(0.5 * (acc[1:] + acc[:-1]) * dtf)])
    h = h0 + np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dtf)])

    # pitch: mean + harmonics at the stride frequency, ramped in over the first stride
    w = 2 * np.pi / stride
    ramp = np.clip(tr / stride, 0.0, 1.0)
    ramp = ramp * ramp * (3 - 2 * ramp)
    theta = cfg.pitch_mean_rad + ramp * (
        cfg.pitch_amplitude_rad * np.sin(w * tr) + cfg.pitch_second_harmonic_rad * np.sin(2 * w * tr + 1.0)
    )
    theta_dot = np.gradient(theta, dtf)

    s, c = np.sin(theta), np.cos(theta)
    f_body = np.stack([c * fx_w - s * fz_w, np.zeros(nf), s * fx_w + c * fz_w], axis=1)
    idx = np.arange(0, nf, sub)
    return TruthTrajectory(
        t_s=tf[idx],
        pitch_rad=theta[idx],
        pitch_rate_rad_per_s=theta_dot[idx],
        height_m=h[idx],
        vertical_velocity_m_per_s=v[idx],
        specific_force_body_m_per_s2=f_body[idx],
        in_flight=flight[idx],
    )


@dataclass
class SimulatedRun:
    """A trajectory passed through the sensor models, with the sensor truth kept for evaluation.

    Attributes:
        trajectory: the truth.
        samples: one SensorSample per tick.
        gyro_bias_y_rad_per_s, accel_bias_z_m_per_s2: the biases in each tick's IMU reading (N,).
        geometry: IR sensor placement used.
    """

    trajectory: TruthTrajectory
    samples: list[SensorSample]
    gyro_bias_y_rad_per_s: np.ndarray
    accel_bias_z_m_per_s2: np.ndarray
    geometry: SensorGeometry

    def truth_states(self) -> np.ndarray:
        """(N, 5) true state in the EKF's order [pitch, gyro bias y, height, vertical velocity, accel bias z]."""
        tr = self.trajectory
        return np.stack(
            [
                tr.pitch_rad,
                self.gyro_bias_y_rad_per_s,
                tr.height_m,
                tr.vertical_velocity_m_per_s,
                self.accel_bias_z_m_per_s2,
            ],
            axis=1,
        )


def simulate_sensors(
    trajectory: TruthTrajectory,
    sensors: SensorSpecs | None = None,
    rng: np.random.Generator | None = None,
    geometry: SensorGeometry | None = None,
) -> SimulatedRun:
    """Pass ``trajectory`` through a fresh :class:`SensorSuite` (one ``sample`` call per tick); plain
    :class:`SensorSpecs` are simulated without faults."""
    sensors = sensors or SensorSuiteConfig()
    rng = rng if rng is not None else np.random.default_rng(0)
    geometry = geometry or sensor_geometry_from_model()
    suite = SensorSuite(sensors, rng)
    n = len(trajectory)
    samples = []
    bg = np.empty(n)
    ba = np.empty(n)
    for k in range(n):
        samples.append(suite.sample(trajectory.sensor_truth(k, geometry)))
        bg[k] = suite.gyro_bias_rad_per_s[1]
        ba[k] = suite.accel_bias_m_per_s2[2]
    return SimulatedRun(
        trajectory=trajectory, samples=samples, gyro_bias_y_rad_per_s=bg, accel_bias_z_m_per_s2=ba, geometry=geometry
    )
