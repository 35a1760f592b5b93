"""The 3-D attitude EKF: roll, pitch and yaw from the three-axis IMU, with the two delayed IR ranges fixing pitch
and height, gated gravity and zero-rate updates in quiet phases, and a vertical channel.

An error-state (multiplicative) EKF: the nominal attitude is a rotation matrix propagated by the gyro, the
covariance is over the 11-element error state of :mod:`kangaroo_pin.estimation.attitude_model` (global attitude
error, gyro biases, height, vertical velocity, accelerometer biases), and every correction is injected into the
nominal state and the error reset to zero. The sagittal :class:`~kangaroo_pin.estimation.ekf.PitchEkf` stays the
default estimator; this one is its 3-D counterpart for the free-flyer robot.

What it knows when (docs/estimation.md, section "3-D attitude (issue 20)"):

* pitch and height: the IR pair, at each reading's measurement time (the history is replayed after it, as the
  sagittal filter does);
* roll: only the accelerometer's gravity direction while quasi-static (standing): the IR pair does not observe
  roll on flat ground, and in stance and flight the specific force is not gravity. While hopping roll is the
  integrated gyro x, its error growing with the gyro's residual x bias;
* yaw: nothing but the gyro (no heading reference): it drifts with the residual z bias the zero-rate updates left
  at the last standstill and the gyro's angle random walk.

Bad inputs are refused by the sagittal filter's gates (imported, not copied): the IMU's validation and missing
model (:mod:`kangaroo_pin.estimation.imu_input`, three-axis in :mod:`kangaroo_pin.estimation.imu_input_3d`), the IR
code checks and the IR supervisor (frozen, inconsistent), the clock, the chi-square gate and the health monitor.
Not carried over from the sagittal filter: the bias-step detector and the closed-form re-initialisation from the IR
pair (when both sensors keep failing the gate the covariance is opened instead).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from kangaroo_pin.errors import EstimationError, check_range
from kangaroo_pin.estimation.attitude_kernels import predict_3d
from kangaroo_pin.estimation.attitude_model import (
    N_ERROR,
    N_NOMINAL,
    IrGeometry3d,
    error_transition,
    euler_covariance,
    euler_zyx,
    gravity_and_jacobian,
    inject,
    ir_geometry_3d_from_model,
    ir_range_and_jacobian,
    nominal_state,
    predict_nominal,
    rotation_of,
)
from kangaroo_pin.estimation.clock import Clock, ClockDecision
from kangaroo_pin.estimation.config import PitchEkfConfig
from kangaroo_pin.estimation.ekf import (
    ACCEL_GATED,
    DUPLICATE_SAMPLE,
    FLAG_CLOCK_RESYNC,
    FLAG_CLOCK_SUSPECT,
    FLAG_QUASI_STATIC,
    FLAG_REACQUIRE,
    FLAG_SAMPLE_REJECTED,
    FLAG_TIME_GAP,
    IR_CODE_NOT_INTEGER,
    IR_CODE_OUT_OF_ADC_RANGE,
    IR_FROZEN,
    IR_GATED,
    IR_INCONSISTENT,
    IR_OUT_OF_SENSOR_RANGE,
    IR_TIME_INVALID,
    IR_TOO_OLD,
    IR_UNKNOWN_SENSOR,
    NUMERICAL_FAILURE,
    PHASE_CONTACT,
    PHASE_FLIGHT,
    PHASE_UNKNOWN,
    TIME_GLITCH,
    TIME_NOT_FINITE,
    Rejection,
    _as_time,
)
from kangaroo_pin.estimation.health import HEALTH_DEGRADED, Health, HealthMonitor
from kangaroo_pin.estimation.imu_input import IMU_BEYOND_FULL_SCALE, IMU_FROZEN
from kangaroo_pin.estimation.imu_input_3d import ImuInput3d, ImuReading3d
from kangaroo_pin.estimation.ir_supervisor import IrSupervisor
from kangaroo_pin.estimation.kernels import joseph_scalar_update, propagate_covariance
from kangaroo_pin.robot.ir_sensor import ADC_MAX_CODE, ir_distance_from_code, ir_valid_code_range
from kangaroo_pin.robot.samples import IrSample, SensorSample

__all__ = ["AttitudeEkfConfig", "AttitudeEstimate", "AttitudeEkf", "ZERO_RATE"]

_DEG = math.pi / 180.0
#: name of the zero-rate (gyro bias) update in ``AttitudeEstimate.used``
ZERO_RATE = "zero_rate"
ACCEL_GRAVITY = "accel_gravity"


@dataclass(frozen=True)
class AttitudeEkfConfig:
    """The 3-D EKF's configuration: the sagittal filter's (sensors, gravity, gates, quasi-static and phase
    detection, missing-IMU model, IR supervision, health thresholds) plus what only 3-D needs.

    Attributes:
        base: the sagittal :class:`PitchEkfConfig` the shared settings are read from (its initial pitch, height,
            velocity and their std are this filter's too).
        initial_roll_rad, initial_roll_std_rad: initial roll and its 1-sigma [rad].
        initial_yaw_rad, initial_yaw_std_rad: initial yaw [rad]: there is no heading reference, the heading is the
            one at the start (std ~0).
        gyro_bias_random_walk_xz_rad_per_s_rts: the filter's gyro x and z bias random walk [rad/s/sqrt(s)] (y is
            the sagittal filter's, ``base.gyro_bias_random_walk_rad_per_s_rts``: pitch is observed by the IR pair
            and re-learns a changed bias; roll and yaw are not observed while hopping, so their bias walk is the
            datasheet's 0.0007 deg/s/sqrt(s) times ten).
        zero_rate_std_rad_per_s: what a standing robot may still turn at [rad/s], added to the gyro noise of the
            zero-rate update (quasi-static windows, disjoint, one per ``base.static_window_s``).
        gravity_update_std_rad: std of the quasi-static gravity-direction update, as a tilt [rad] (times g per
            accelerometer axis). The sagittal filter's 0.01 rad (``base.accel_pitch_std_rad``) mostly stands for the
            x accelerometer bias it does not estimate (8 mg = 0.008 rad); this filter has the biases in its state,
            so what is left is the window mean's noise (5 mg / sqrt(50) = 0.0007 rad), its overlap with the next
            window's, and vibration: 0.002 rad.
    """

    base: PitchEkfConfig = field(default_factory=PitchEkfConfig)
    initial_roll_rad: float = 0.0
    initial_roll_std_rad: float = 10.0 * _DEG
    initial_yaw_rad: float = 0.0
    initial_yaw_std_rad: float = 1e-4
    gyro_bias_random_walk_xz_rad_per_s_rts: float = 0.007 * _DEG
    zero_rate_std_rad_per_s: float = 0.05 * _DEG
    gravity_update_std_rad: float = 0.002

    def __post_init__(self) -> None:
        if not isinstance(self.base, PitchEkfConfig):
            raise EstimationError(f"AttitudeEkfConfig.base must be a PitchEkfConfig; got {type(self.base).__name__}")
        check_range("initial_roll_rad", self.initial_roll_rad, -math.pi / 2, math.pi / 2, "rad", low_open=True)
        check_range("initial_yaw_rad", self.initial_yaw_rad, -math.pi, math.pi, "rad")
        for name in ("initial_roll_std_rad", "initial_yaw_std_rad"):
            check_range(name, getattr(self, name), 0.0, 10.0, "rad", low_open=True)
        check_range("gyro_bias_random_walk_xz_rad_per_s_rts", self.gyro_bias_random_walk_xz_rad_per_s_rts, 0.0, 1.0)
        check_range("zero_rate_std_rad_per_s", self.zero_rate_std_rad_per_s, 0.0, 1.0)
        check_range("gravity_update_std_rad", self.gravity_update_std_rad, 0.0, 1.0, "rad", low_open=True)


@dataclass(frozen=True)
class AttitudeEstimate:
    """The 3-D filter's answer for one tick.

    Attributes:
        t_s: time [s]. roll_rad, pitch_rad, yaw_rad: ZYX Euler angles of ``rotation`` [rad] (pitch nose-down
            positive; yaw relative to the heading at the start).
        rotation: (3, 3) body-to-world rotation.
        body_rate_rad_per_s: (3,) bias-corrected gyro [rad/s]. gyro_bias_rad_per_s: (3,) [rad/s].
        height_m, vertical_velocity_m_per_s: of the IMU origin above the ground [m], [m/s].
        accel_bias_m_per_s2: (3,) [m/s^2].
        covariance: (11, 11) error-state covariance (``ERROR_STATE_NAMES`` order).
        phase, used, rejections, flags, health: as :class:`~kangaroo_pin.estimation.ekf.PitchEstimate`.
        nominal: (17,) the nominal state vector (for scoring, :func:`attitude_model.state_error`).
    """

    t_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rotation: np.ndarray
    body_rate_rad_per_s: np.ndarray
    gyro_bias_rad_per_s: np.ndarray
    height_m: float
    vertical_velocity_m_per_s: float
    accel_bias_m_per_s2: np.ndarray
    covariance: np.ndarray
    nominal: np.ndarray
    phase: str = PHASE_UNKNOWN
    used: tuple[str, ...] = ()
    rejections: tuple[Rejection, ...] = ()
    flags: frozenset[str] = frozenset()
    health: Health = field(default_factory=Health)

    @property
    def euler_covariance(self) -> np.ndarray:
        """(3, 3) covariance of (roll, pitch, yaw) [rad^2]."""
        return euler_covariance(self.rotation, self.covariance[0:3, 0:3])

    @property
    def roll_std_rad(self) -> float:
        return math.sqrt(self.euler_covariance[0, 0])

    @property
    def pitch_std_rad(self) -> float:
        return math.sqrt(self.euler_covariance[1, 1])

    @property
    def yaw_std_rad(self) -> float:
        return math.sqrt(self.euler_covariance[2, 2])

    @property
    def ok(self) -> bool:
        """True when the tick's sample was accepted."""
        return FLAG_SAMPLE_REJECTED not in self.flags


@dataclass
class _Entry:
    """One tick of history: the inputs that predicted to it, the updates applied at it, and the posterior."""

    t: float
    dt: float
    omega: np.ndarray
    f: np.ndarray
    gyro_var_extra: float
    accel_var_extra: float
    x: np.ndarray
    P: np.ndarray
    updates: list = field(default_factory=list)


class AttitudeEkf:
    """Error-state EKF of the body's attitude, gyro and accelerometer biases and the IMU's height. One
    :meth:`update` per control tick (module docstring; the equations in
    :mod:`kangaroo_pin.estimation.attitude_model`).

    Args:
        config: :class:`AttitudeEkfConfig` (default: all defaults).
        model: the robot model the IR lever arms are read from (default the shipped URDF), or an
            :class:`IrGeometry3d`.
    """

    def __init__(self, config: AttitudeEkfConfig | None = None, model=None) -> None:
        self.config = cfg = config if config is not None else AttitudeEkfConfig()
        if not isinstance(cfg, AttitudeEkfConfig):
            raise EstimationError(f"AttitudeEkf needs an AttitudeEkfConfig; got {type(cfg).__name__}")
        self.geometry = model if isinstance(model, IrGeometry3d) else ir_geometry_3d_from_model(model)
        base = self.base = cfg.base
        imu = base.sensors.imu
        self._g = base.gravity_m_per_s2
        self._gyro_var = imu.gyro_sigma_rad_per_s**2
        self._accel_var = imu.accel_sigma_m_per_s2**2 + base.vertical_accel_extra_std_m_per_s2**2
        qxz = cfg.gyro_bias_random_walk_xz_rad_per_s_rts**2
        self._qbg = np.array([qxz, base.gyro_bias_random_walk_rad_per_s_rts**2, qxz])
        self._qba = base.accel_bias_random_walk_m_per_s2_rts**2
        self._gate = base.gate_nis
        self._ir_codes = ir_valid_code_range(base.sensors.ir, base.sensors.adc)
        self._eye = np.eye(N_ERROR)
        self._zero = np.zeros(N_ERROR)
        R0 = pin.rpy.rpyToMatrix(cfg.initial_roll_rad, base.initial_pitch_rad, cfg.initial_yaw_rad)
        self._x0 = nominal_state(
            R0, np.full(3, base.initial_gyro_bias_rad_per_s), base.initial_height_m,
            base.initial_vertical_velocity_m_per_s, np.array([0.0, 0.0, base.initial_accel_bias_z_m_per_s2]),
        )  # fmt: skip
        bg0, ba0 = imu.gyro_initial_bias_std_rad_per_s, imu.accel_initial_bias_std_m_per_s2
        stds = [cfg.initial_roll_std_rad, base.initial_pitch_std_rad, cfg.initial_yaw_std_rad, bg0, bg0, bg0]
        stds += [base.initial_height_std_m, base.initial_vertical_velocity_std_m_per_s, ba0, ba0, ba0]
        self._P0 = np.diag(np.square(stds))
        # the initial roll, pitch and yaw std are Euler angles': in the global attitude error they are J_w(rpy)
        # diag(std^2) J_w^T (a roll error at a pitch is partly a heading error: d theta_z = -sin(pitch) d roll)
        J = pin.rpy.computeRpyJacobian(np.array(pin.rpy.matrixToRpy(R0)), pin.WORLD)
        self._P0[0:3, 0:3] = J @ self._P0[0:3, 0:3] @ J.T
        self._x, self._P = self._x0.copy(), self._P0.copy()
        # load the compiled prediction now (the first call in a process takes milliseconds), not on the first tick
        predict_3d(self._x0, self._P0, self._P0, 0.0, np.zeros(3), np.zeros(3), 0.0, 0.0, 0.0,
                   np.empty(N_NOMINAL), np.empty((N_ERROR, N_ERROR)))  # fmt: skip
        self._t: float | None = None
        self._history: deque[_Entry] = deque(maxlen=int(math.ceil(base.history_s / base.tick_s)) + 2)
        self._imu = ImuInput3d(base)
        self._prev: ImuReading3d | None = None  # the previous tick's reading when it was good (trapezoid)
        self._clock = Clock(base.tick_s, base.max_dt_s, base.clock_tolerance_fraction * base.tick_s)
        self._ir = IrSupervisor(base, self.geometry.names)
        self._health = HealthMonitor(base.health_hold_s)
        self._converged = False
        self._static_n = max(2, int(round(base.static_window_s / base.tick_s)))
        self._window: deque[tuple[bool, np.ndarray, np.ndarray]] = deque(maxlen=self._static_n)
        self._window_bad = 0
        self._q_cache: dict[float, np.ndarray] = {}
        self._t_last_gravity = self._t_last_zero_rate = -math.inf
        self._low_f_count = 0
        self._phase = PHASE_UNKNOWN
        self._last_estimate: AttitudeEstimate | None = None
        self._conditions: set[str] = set()
        self._pending_flags: set[str] = set()
        self.rejection_counts: dict[str, int] = {}
        self.flag_counts: dict[str, int] = {}
        self.update_counts: dict[str, int] = {}

    # ------------------------------------------------------------------ public read-only state
    @property
    def x(self) -> np.ndarray:
        """Nominal state (17,) (copy): rotation row-major, gyro bias, height, vertical velocity, accel bias."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """Error-state covariance (11, 11) (copy)."""
        return self._P.copy()

    @property
    def health_counts(self) -> dict[str, int]:
        return dict(self._health.counts)

    # ------------------------------------------------------------------ the per-tick call
    def update(self, sample: SensorSample) -> AttitudeEstimate:
        """Predict to ``sample.t_s`` with the IMU, apply what arrived; never raises (bad inputs are refused with a
        reason, as :meth:`PitchEkf.update <kangaroo_pin.estimation.ekf.PitchEkf.update>` does)."""
        try:
            return self._update(sample)
        except Exception as exc:  # noqa: BLE001 - the 500 Hz loop must never see an exception from the filter
            return self._numerical_failure(f"{type(exc).__name__}: {exc}")

    def _update(self, sample: SensorSample) -> AttitudeEstimate:
        rej: list[Rejection] = []
        flags: set[str] = set()
        used: list[str] = []
        self._conditions = cond = set()
        stamp = _as_time(sample.t_s)
        if not math.isfinite(stamp):
            return self._refuse(Rejection("sample", TIME_NOT_FINITE, stamp, f"t_s={sample.t_s!r}"))
        dec = self._clock.observe(stamp)
        if dec.kind == "duplicate":
            return self._refuse(Rejection("sample", DUPLICATE_SAMPLE, stamp, f"t_s={stamp!r} s was already used"))
        t = self._clock_flags(dec, stamp, rej, flags)
        if dec.kind == "resync_forward":
            self._predict_gap(dec.dt_s - self.base.tick_s)
        dt = t - self._t if self._t is not None else 0.0
        up, ba = rotation_of(self._x)[2], self._x[14:17]
        reading, reason, imu_flags = self._imu.reading_3d(sample.imu, stamp, dt, up, ba)
        flags |= imu_flags
        if reason is not None:
            rej.append(Rejection("imu", reason, stamp))
            self._count(self.rejection_counts, reason)
            cond.add(reason if reason in (IMU_FROZEN, IMU_BEYOND_FULL_SCALE) else "imu_missing")
        if not reading.good:
            cond.add("imu_missing")
        entry = self._predict_to(t, reading)
        if reading.good:
            self._quiet_updates(t, entry, rej, flags, used)
        shift = t - stamp
        for ir in (sample.ir_front, sample.ir_rear):
            if ir is not None:
                out = self._ir_reading(ir, t, shift)
                if isinstance(out, Rejection):
                    rej.append(out)
                else:
                    used.append(out)
        flags |= self._pending_flags
        self._pending_flags.clear()
        if not (np.isfinite(self._x).all() and np.isfinite(self._P).all() and (np.diag(self._P) > 0).all()):
            return self._numerical_failure("state or covariance not finite / not positive")
        for f in flags:
            self._count(self.flag_counts, f)
        return self._finish(t, reading, rej, flags, used)

    # ------------------------------------------------------------------ clock and prediction
    def _clock_flags(self, dec: ClockDecision, stamp: float, rej: list[Rejection], flags: set[str]) -> float:
        """Flags and health conditions of the clock's decision; the sample's internal time [s]."""
        if dec.glitch_confirmed:
            rej.append(Rejection("sample", TIME_GLITCH, stamp, "the previous sample's stamp was off the clock"))
            self._count(self.rejection_counts, TIME_GLITCH)
        if dec.kind == "suspect":
            flags.add(FLAG_CLOCK_SUSPECT)
            self._conditions.add("clock_suspect")
        elif dec.kind in ("resync_forward", "resync_back"):
            flags.add(FLAG_CLOCK_RESYNC)
            self._conditions.add("clock_resync")
        if dec.kind in ("gap", "resync_forward"):
            flags.add(FLAG_TIME_GAP)
        return dec.t_internal_s

    def _predict_gap(self, gap_s: float) -> None:
        """Predict across ``gap_s`` [s] without data with the missing-IMU model (the clock resynchronised)."""
        if gap_s <= 0.0 or self._t is None:
            return
        reading, _, _ = self._imu.reading_3d(None, self._t, gap_s, rotation_of(self._x)[2], self._x[14:17])
        self._x, self._P = self._predict(self._x, self._P, gap_s, reading)
        self._t += gap_s
        self._history.append(_Entry(self._t, gap_s, reading.omega, reading.f, reading.gyro_var_extra,
                                    reading.accel_var_extra, self._x, self._P))  # fmt: skip
        self._window.clear()
        self._window_bad = 0
        self._prev = None

    def _predict_to(self, t: float, reading: ImuReading3d) -> _Entry:
        """Predict to t with the IMU inputs (the mean of two consecutive good readings); record the tick."""
        dt = 0.0 if self._t is None else t - self._t
        prev = self._prev
        if reading.good and prev is not None:
            step = reading._replace(omega=0.5 * (reading.omega + prev.omega), f=0.5 * (reading.f + prev.f))
        else:
            step = reading
        if dt > 0.0:
            self._x, self._P = self._predict(self._x, self._P, dt, step)
        self._t = t
        entry = _Entry(t, dt, step.omega, step.f, step.gyro_var_extra, step.accel_var_extra, self._x, self._P)
        self._history.append(entry)
        self._prev = reading if reading.good else None
        if reading.good:
            self._track_phase_and_static(reading.omega, reading.f)
        else:
            self._window.clear()
            self._window_bad = 0
        return entry

    def _process_noise(self, dt: float) -> np.ndarray:
        """Q for a step of dt [s] with the nominal noises (cached per dt)."""
        key = round(dt, 12)
        Q = self._q_cache.get(key)
        if Q is None:
            Q = np.zeros((N_ERROR, N_ERROR))
            h2 = 0.5 * dt * dt
            qa = self._accel_var
            for k in range(3):
                Q[k, k] = self._gyro_var * dt * dt
                Q[3 + k, 3 + k] = self._qbg[k] * dt
                Q[8 + k, 8 + k] = self._qba * dt
            Q[6, 6], Q[6, 7], Q[7, 6], Q[7, 7] = qa * h2 * h2, qa * h2 * dt, qa * h2 * dt, qa * dt * dt
            if len(self._q_cache) > 64:
                self._q_cache.clear()
            self._q_cache[key] = Q
        return Q

    def _predict(self, x: np.ndarray, P: np.ndarray, dt: float, step) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) after ``dt`` [s] with the step's inputs (an ImuReading3d or a history entry): the compiled
        :func:`~kangaroo_pin.estimation.attitude_kernels.predict_3d`, equal to :meth:`_predict_reference` to
        rounding."""
        xn = np.empty(N_NOMINAL)
        Pn = np.empty((N_ERROR, N_ERROR))
        predict_3d(x, P, self._process_noise(dt), dt, step.omega, step.f, step.gyro_var_extra,
                   step.accel_var_extra, self._g, xn, Pn)  # fmt: skip
        return xn, Pn

    def _predict_reference(self, x: np.ndarray, P: np.ndarray, dt: float, step) -> tuple[np.ndarray, np.ndarray]:
        """The prediction from :mod:`~kangaroo_pin.estimation.attitude_model`'s functions (Pinocchio, numpy)."""
        xn = predict_nominal(x, dt, step.omega, step.f, self._g)
        F = error_transition(x, xn, dt, step.omega, step.f)
        Pn = np.empty((N_ERROR, N_ERROR))
        propagate_covariance(F, P, self._process_noise(dt), Pn)
        if step.gyro_var_extra:
            for k in range(3):
                Pn[k, k] += step.gyro_var_extra * dt * dt
        if step.accel_var_extra:
            h2, ae = 0.5 * dt * dt, step.accel_var_extra
            Pn[6, 6] += ae * h2 * h2
            Pn[6, 7] += ae * h2 * dt
            Pn[7, 6] += ae * h2 * dt
            Pn[7, 7] += ae * dt * dt
        return xn, Pn

    # ------------------------------------------------------------------ measurement updates
    def _scalar(self, x: np.ndarray, P: np.ndarray, H: np.ndarray, y: float, r: float) -> tuple[np.ndarray, np.ndarray]:
        """Joseph-form scalar update of the error state (innovation ``y``, variance ``r``), injected into x."""
        dx, Pn = joseph_scalar_update(self._zero, P, H.reshape(1, N_ERROR), y, r, self._eye)
        return inject(x, dx), 0.5 * (Pn + Pn.T)

    def _apply(self, x: np.ndarray, P: np.ndarray, upd: tuple) -> tuple[np.ndarray, np.ndarray]:
        """Apply a stored update, re-linearised at x."""
        kind = upd[0]
        if kind == "inflate":
            return x, P + np.diag(upd[1])
        _, i, z, r = upd
        if kind == "ir":
            pred, H = ir_range_and_jacobian(x, self.geometry.lever_arm_m[i], self.geometry.beam[i])
        elif kind == "gravity":
            pred, H = gravity_and_jacobian(x, i, self._g)
        else:  # zero rate: the gyro's window mean measures its bias
            pred, H = float(x[9 + i]), self._eye[3 + i]
        return self._scalar(x, P, H, z - pred, r)

    def _gated_apply(self, entry: _Entry, upd: tuple, source: str, t: float, rej: list[Rejection]) -> bool:
        """Apply a current-tick update when its NIS passes the gate; record it in the tick's history entry."""
        kind, i, z, r = upd
        if kind == "gravity":
            pred, H = gravity_and_jacobian(self._x, i, self._g)
        else:
            pred, H = float(self._x[9 + i]), self._eye[3 + i]
        y = z - pred
        S = float(H @ self._P @ H) + r
        if y * y / S > self._gate:
            rej.append(self._reject(Rejection(source, ACCEL_GATED, t, f"axis {i}: NIS {y * y / S:.1f}")))
            return False
        self._x, self._P = self._scalar(self._x, self._P, H, y, r)
        entry.updates.append(upd)
        entry.x, entry.P = self._x, self._P
        return True

    def _quiet_updates(self, t: float, entry: _Entry, rej: list[Rejection], flags: set[str], used: list[str]) -> None:
        """While quasi-static: the gravity direction (accelerometer x, y) every ``accel_update_period_s`` and the
        zero-rate update of the three gyro biases once per disjoint window."""
        if not self._quasi_static():
            return
        flags.add(FLAG_QUASI_STATIC)
        base, n = self.base, len(self._window)
        if t - self._t_last_gravity >= base.accel_update_period_s:
            self._t_last_gravity = t
            mf = np.mean([w[2] for w in self._window], axis=0)
            r = (self.config.gravity_update_std_rad * self._g) ** 2
            if all([self._gated_apply(entry, ("gravity", k, float(mf[k]), r), "accel", t, rej) for k in (0, 1)]):
                used.append(ACCEL_GRAVITY)
        if t - self._t_last_zero_rate >= base.static_window_s - 0.5 * base.tick_s:
            self._t_last_zero_rate = t
            mw = np.mean([w[1] for w in self._window], axis=0)
            r = self._gyro_var / n + self.config.zero_rate_std_rad_per_s**2
            if all([self._gated_apply(entry, ("zero_rate", k, float(mw[k]), r), "gyro", t, rej) for k in range(3)]):
                used.append(ZERO_RATE)

    def _track_phase_and_static(self, omega: np.ndarray, f: np.ndarray) -> None:
        base = self.base
        fn = math.sqrt(float(f[0]) ** 2 + float(f[1]) ** 2 + float(f[2]) ** 2)
        self._low_f_count = self._low_f_count + 1 if fn < base.flight_accel_threshold_m_per_s2 else 0
        self._phase = PHASE_FLIGHT if self._low_f_count >= base.flight_min_samples else PHASE_CONTACT
        ok = abs(fn - self._g) <= base.static_accel_tolerance_m_per_s2
        w = self._window
        if len(w) == w.maxlen and not w[0][0]:
            self._window_bad -= 1
        w.append((ok, omega, f))
        if not ok:
            self._window_bad += 1

    def _quasi_static(self) -> bool:
        """The sagittal filter's test on all three gyro axes: |f| near g over the window, the gyro's spread small
        and its bias-corrected mean rate small (allowing three sigma of the bias)."""
        w, base = self._window, self.base
        if len(w) < self._static_n or self._window_bad > 0 or self._phase != PHASE_CONTACT:
            return False
        rates = np.array([v[1] for v in w])
        if np.any(rates.var(axis=0, ddof=1) >= base.static_gyro_std_rad_per_s**2):
            return False
        resid = float(np.linalg.norm(rates.mean(axis=0) - self._x[9:12]))
        return resid < base.static_rate_max_rad_per_s + 3.0 * math.sqrt(float(np.max(np.diag(self._P)[3:6])))

    # ------------------------------------------------------------------ IR readings
    def _ir_reading(self, ir: IrSample, t: float, shift: float) -> str | Rejection:
        """Apply one IR reading at its measurement time and replay the history after it (as the sagittal EKF)."""
        base = self.base
        checked = self._checked_ir(ir, t, shift)
        if isinstance(checked, Rejection):
            return checked
        name, code, t_ir = checked
        sup = self._ir
        if sup.is_frozen(name, code):
            return self._reject(Rejection(name, IR_FROZEN, t, f"adc_code={code} repeats beyond the sensor's noise"))
        z = ir_distance_from_code(code, base.sensors.ir, base.sensors.adc)
        t_meas = t_ir - base.sensors.ir.latency_s
        sup.record_range(name, t_meas, z)
        hist = self._history
        if t_meas < hist[0].t - 0.5 * base.tick_s:
            return self._reject(Rejection(name, IR_TOO_OLD, t, f"measured at {t_meas:.4f} s"))
        j = len(hist) - 1
        while j > 0 and hist[j].t - t_meas > 0.5 * base.tick_s:
            j -= 1
        i = self.geometry.index(name)
        x, P = self._prior_at(j)
        pred, H = ir_range_and_jacobian(x, self.geometry.lever_arm_m[i], self.geometry.beam[i])
        r = base.ir_variance_m2(pred)
        y = z - pred
        nis = y * y / (float(H @ P @ H) + r)
        passed = nis <= self._gate
        was_inconsistent = sup.inconsistent[name]
        sup.gate_result(name, passed, t)
        if sup.retest_due(name, t):
            self._reacquire()  # the blame might be wrong: open the covariance and see who agrees
            return self._reject(Rejection(name, IR_INCONSISTENT, t, "re-testing the blame: covariance opened"))
        if not passed:
            if sup.filter_lost():
                self._reacquire()
            return self._reject(Rejection(name, IR_GATED, t, f"NIS {nis:.1f} (range {z:.4f} m, predicted {pred:.4f})"))
        if was_inconsistent and sup.inconsistent[name]:
            return self._reject(Rejection(name, IR_INCONSISTENT, t, "passed the gate; not used until it passes again"))
        x, P = self._scalar(x, P, H, y, r)
        e = hist[j]
        e.updates.append(("ir", i, z, r))
        e.x, e.P = x, P
        self._x, self._P = self._replay_after(j, x, P)
        self._count(self.update_counts, name)
        return name

    def _checked_ir(self, ir: IrSample, t: float, shift: float) -> tuple[str, int, float] | Rejection:
        """(sensor name, ADC code, internal time [s]) of a plausible IR sample, or its Rejection (counted)."""
        base = self.base
        name = getattr(ir, "sensor", None)
        if name not in self.geometry.names:
            return self._reject(Rejection(str(name), IR_UNKNOWN_SENSOR, t, f"valid: {self.geometry.names}"))
        code = ir.adc_code
        if isinstance(code, (bool, np.bool_)) or not isinstance(code, (int, np.integer)):
            return self._reject(Rejection(name, IR_CODE_NOT_INTEGER, t, f"adc_code={code!r}"))
        code = int(code)
        if not 0 <= code <= ADC_MAX_CODE:
            return self._reject(Rejection(name, IR_CODE_OUT_OF_ADC_RANGE, t, f"adc_code={code} not in 0..4095"))
        lo, hi = self._ir_codes
        if not lo <= code <= hi:
            return self._reject(
                Rejection(name, IR_OUT_OF_SENSOR_RANGE, t, f"adc_code={code} outside the sensor's {lo}..{hi} "
                          f"({base.sensors.ir.range_min_m}-{base.sensors.ir.range_max_m} m)")
            )  # fmt: skip
        t_ir = _as_time(ir.t_s) + shift
        if not math.isfinite(t_ir) or t_ir > t + 1e-9:
            return self._reject(Rejection(name, IR_TIME_INVALID, t, f"t_s={ir.t_s!r}, tick {t!r}"))
        return name, code, t_ir

    def _prior_at(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """State and covariance before history entry j's updates."""
        hist = self._history
        e = hist[j]
        if j == 0:
            return e.x, e.P
        p = hist[j - 1]
        x, P = self._predict(p.x, p.P, e.dt, e) if e.dt > 0.0 else (p.x, p.P)
        for u in e.updates:
            x, P = self._apply(x, P, u)
        return x, P

    def _replay_after(self, j: int, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Re-run the history after entry j from its new posterior; the newest posterior."""
        hist = self._history
        for k in range(j + 1, len(hist)):
            ek = hist[k]
            if ek.dt > 0.0:
                x, P = self._predict(x, P, ek.dt, ek)
            for u in ek.updates:
                x, P = self._apply(x, P, u)
            ek.x, ek.P = x, P
        return x, P

    def _reacquire(self) -> None:
        """Both IR sensors keep failing the gate (or a blamed sensor is re-tested): open the tilt, height and
        velocity covariance by the ``reacquire_*`` figures so the next readings pull the state in."""
        base = self.base
        self._ir.after_reinit()
        self._count(self.flag_counts, FLAG_REACQUIRE)
        self._pending_flags.add(FLAG_REACQUIRE)
        self._conditions.add("recovering")
        d = np.zeros(N_ERROR)
        d[0] = d[1] = base.reacquire_pitch_std_rad**2
        d[6] = base.reacquire_height_std_m**2
        d[7] = base.reacquire_velocity_std_m_per_s**2
        upd = ("inflate", d)
        e = self._history[-1]
        self._x, self._P = self._apply(self._x, self._P, upd)
        e.updates.append(upd)
        e.x, e.P = self._x, self._P

    # ------------------------------------------------------------------ output, refusals, failures
    def _finish(
        self, t: float, reading: ImuReading3d, rej: list[Rejection], flags: set[str], used: list[str]
    ) -> AttitudeEstimate:
        x = self._x
        R = rotation_of(x).copy()
        roll, pitch, yaw = euler_zyx(R)
        est = AttitudeEstimate(
            t_s=t, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, rotation=R,
            body_rate_rad_per_s=np.asarray(reading.omega) - x[9:12], gyro_bias_rad_per_s=x[9:12].copy(),
            height_m=float(x[12]), vertical_velocity_m_per_s=float(x[13]), accel_bias_m_per_s2=x[14:17].copy(),
            covariance=self._P.copy(), nominal=x.copy(), phase=self._phase, used=tuple(used), rejections=tuple(rej),
            flags=frozenset(flags), health=self._assess(t, R),
        )  # fmt: skip
        self._last_estimate = est
        return est

    def _assess(self, t: float, R: np.ndarray) -> Health:
        """Health from the tick's conditions, the IR marks and the roll and pitch standard deviations."""
        base = self.base
        cond = self._conditions | self._ir.reasons()
        cov = euler_covariance(R, self._P[0:3, 0:3])
        roll_std, pitch_std = math.sqrt(cov[0, 0]), math.sqrt(cov[1, 1])
        if max(roll_std, pitch_std) <= base.degraded_pitch_std_rad:
            self._converged = True
        if not self._converged:
            cond.add("initialising")
        elif pitch_std > base.lost_pitch_std_rad:
            cond.add("pitch_lost")
        elif pitch_std > base.degraded_pitch_std_rad:
            cond.add("pitch_uncertain")
        if self._converged and roll_std > base.degraded_pitch_std_rad:
            cond.add("roll_uncertain")
        return self._health.update(t, cond)

    def _refuse(self, r: Rejection) -> AttitudeEstimate:
        """The whole sample is refused: the previous estimate again, flagged, with this rejection."""
        self._count(self.rejection_counts, r.reason)
        self._count(self.flag_counts, FLAG_SAMPLE_REJECTED)
        last = self._last_estimate
        if last is None:
            t = r.t_s if math.isfinite(r.t_s) else 0.0
            reading = ImuReading3d(np.zeros(3), np.zeros(3), False, 0.0, 0.0)
            last = self._finish(t, reading, [], set(), [])
            last = dataclasses.replace(last, health=Health(HEALTH_DEGRADED, ("initialising",)))
        return dataclasses.replace(last, rejections=(r,), flags=frozenset({FLAG_SAMPLE_REJECTED}))

    def _numerical_failure(self, detail: str) -> AttitudeEstimate:
        """The arithmetic failed: restore the last good nominal state with the initial covariance, drop the
        history; health lost until the covariance comes down again."""
        last = self._last_estimate
        self._x = last.nominal.copy() if last is not None and np.isfinite(last.nominal).all() else self._x0.copy()
        self._P = self._P0.copy()
        self._history.clear()
        t = self._t if self._t is not None else 0.0
        zero = ImuReading3d(np.zeros(3), np.zeros(3), False, 0.0, 0.0)
        self._history.append(_Entry(t, 0.0, zero.omega, zero.f, 0.0, 0.0, self._x, self._P))
        self._imu.reset_missing()
        self._prev = None
        self._converged = False
        self._conditions = {"numerical_failure"}
        self._count(self.rejection_counts, NUMERICAL_FAILURE)
        return self._finish(t, zero, [Rejection("filter", NUMERICAL_FAILURE, t, detail)], {FLAG_SAMPLE_REJECTED}, [])

    def _reject(self, r: Rejection) -> Rejection:
        self._count(self.rejection_counts, r.reason)
        return r

    @staticmethod
    def _count(d: dict[str, int], key: str) -> None:
        d[key] = d.get(key, 0) + 1
