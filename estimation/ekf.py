"""The pitch EKF: gyro-driven pitch, IMU-driven vertical channel, two delayed IR ranges, gated gravity updates.

State ``x = [pitch, gyro_bias_y, height, vertical_velocity, accel_bias_z]`` (units: rad, rad/s, m, m/s, m/s^2);
``height`` is the IMU frame origin's height above the (locally flat) ground, pitch is about +y (REP 103, positive
nose-down).

Prediction (every IMU reading, dt from the timestamps)::

    pitch'  = pitch + (gyro_y - b_g) dt
    a_z     = -sin(pitch) f_x + cos(pitch) (f_z - b_a) - g         # vertical acceleration of the IMU point
    height' = height + v dt + a_z dt^2 / 2
    v'      = v + a_z dt

IR measurement of sensor i (lever arm r_i, beam u_i from the URDF, ground flat)::

    range_i = (height - sin(pitch) r_ix + cos(pitch) r_iz) / (sin(pitch) u_ix - cos(pitch) u_iz)
            = height_i / cos(pitch)                                   for a beam straight down

Each IR reading describes the range ``latency_s`` before its timestamp: the filter keeps a short history of its
states, inputs and applied updates, applies the reading at the state of that time and re-runs the prediction (and
the updates applied since) up to now. That is exact for the linearised filter, not an approximation.

Measurement updates are filterpy's ``ExtendedKalmanFilter.update`` (Joseph form
``P = (I - K H) P (I - K H)^T + K R K^T``), one scalar reading at a time, with the filter's own H and innovation,
as :func:`kangaroo_pin.estimation.kernels.joseph_scalar_update` (the same arithmetic without the wrapper's per-call
work, bit-identical to it), run as its compiled :func:`~kangaroo_pin.estimation.kernels.joseph_symmetric` (equal to
it within 1e-12 relative; docs/speed.md's equivalence criterion).
The prediction is this module's: filterpy's EKF predicts the state linearly (``x = F x``), while this model is
nonlinear in pitch, and a delayed reading re-runs about ten predictions, so it is written for speed (see
benchmarks/results/estimation.json for the cost of each).
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from kangaroo_pin.errors import EstimationError
from kangaroo_pin.estimation.clock import Clock, ClockDecision
from kangaroo_pin.estimation.config import N_STATES, STATE_NAMES, PitchEkfConfig
from kangaroo_pin.estimation.health import HEALTH_DEGRADED, Health, HealthMonitor
from kangaroo_pin.estimation.imu_input import (
    FLAG_ACCEL_SATURATED,
    FLAG_GYRO_SATURATED,
    FLAG_IMU_MISSING,
    IMU_BAD_SHAPE,
    IMU_BEYOND_FULL_SCALE,
    IMU_FROZEN,
    IMU_NOT_FINITE,
    IMU_TIME_MISMATCH,
    ImuInput,
    ImuReading,
)
from kangaroo_pin.estimation.ir_pair import solve_pitch_height
from kangaroo_pin.estimation.ir_supervisor import IrSupervisor
from kangaroo_pin.estimation.kernels import (
    frozen_record,
    joseph_scalar_update,
    joseph_symmetric,
    predict,
    propagate_covariance,
    state_usable,
)
from kangaroo_pin.kernel_entry import entry_point
from kangaroo_pin.robot.ir_sensor import (
    ADC_MAX_CODE,
    ir_distance_from_code,
    ir_valid_code_range,
)
from kangaroo_pin.robot.samples import IrSample, SensorSample
from kangaroo_pin.robot.sensor_geometry import (
    SensorGeometry,
    sensor_geometry_from_model,
)

__all__ = [
    "PitchEkf",
    "PitchEstimate",
    "Rejection",
    # reasons and flags defined with the IMU input, re-exported here with the filter's own
    "IMU_BAD_SHAPE",
    "IMU_BEYOND_FULL_SCALE",
    "IMU_FROZEN",
    "IMU_NOT_FINITE",
    "IMU_TIME_MISMATCH",
    "FLAG_ACCEL_SATURATED",
    "FLAG_GYRO_SATURATED",
    "FLAG_IMU_MISSING",
]

# Rejection reasons (stable strings; counted in PitchEkf.rejection_counts).
TIME_NOT_FINITE = "time_not_finite"
DUPLICATE_SAMPLE = "duplicate_sample"
TIME_GLITCH = "time_glitch"
IR_FROZEN = "ir_frozen"
IR_INCONSISTENT = "ir_inconsistent"
NUMERICAL_FAILURE = "numerical_failure"
IR_UNKNOWN_SENSOR = "ir_unknown_sensor"
IR_CODE_NOT_INTEGER = "ir_code_not_integer"
IR_CODE_OUT_OF_ADC_RANGE = "ir_code_out_of_adc_range"
IR_OUT_OF_SENSOR_RANGE = "ir_out_of_sensor_range"
IR_TIME_INVALID = "ir_time_invalid"
IR_TOO_OLD = "ir_too_old"
IR_GATED = "ir_gated"
ACCEL_GATED = "accel_gated"

# Flags (conditions, not rejections).
FLAG_QUASI_STATIC = "quasi_static"
FLAG_REACQUIRE = "reacquire"
FLAG_BIAS_FAULT = "bias_fault_suspected"
FLAG_TIME_GAP = "time_gap"
FLAG_SAMPLE_REJECTED = "sample_rejected"
FLAG_CLOCK_SUSPECT = "clock_suspect"
FLAG_CLOCK_RESYNC = "clock_resync"
FLAG_REINIT = "reinitialised"

PHASE_FLIGHT = "flight"
PHASE_CONTACT = "contact"
PHASE_UNKNOWN = "unknown"


@dataclass(frozen=True)
class Rejection:
    """A reading the filter refused: which input, why, and when."""

    source: str
    reason: str
    t_s: float
    detail: str = ""


@dataclass(frozen=True)
class PitchEstimate:
    """The filter's answer for one tick.

    Attributes:
        t_s: time of the estimate [s].
        pitch_rad: body pitch about +y [rad] (positive nose-down).
        pitch_rate_rad_per_s: bias-corrected gyro pitch rate [rad/s].
        gyro_bias_rad_per_s: estimated gyro y bias [rad/s].
        height_m: IMU origin above the ground [m].
        vertical_velocity_m_per_s: of the IMU origin [m/s] (up positive).
        accel_bias_z_m_per_s2: estimated accelerometer z bias [m/s^2].
        covariance: (5, 5) state covariance in STATE_NAMES order, or None (baselines).
        phase: ``"flight"``, ``"contact"`` or ``"unknown"`` (from the accelerometer).
        used: measurements applied this tick (e.g. ``("ir_front", "accel_gravity")``).
        rejections: readings refused this tick, each with its reason.
        flags: conditions this tick (``imu_missing``, ``accel_saturated``, ``reacquire``, ...).
        health: the estimator's health (:class:`~kangaroo_pin.estimation.health.Health`: ok / degraded / lost and
            the active reasons).
    """

    t_s: float
    pitch_rad: float
    pitch_rate_rad_per_s: float
    gyro_bias_rad_per_s: float = math.nan
    height_m: float = math.nan
    vertical_velocity_m_per_s: float = math.nan
    accel_bias_z_m_per_s2: float = math.nan
    covariance: np.ndarray | None = None
    phase: str = PHASE_UNKNOWN
    used: tuple[str, ...] = ()
    rejections: tuple[Rejection, ...] = ()
    flags: frozenset[str] = frozenset()
    health: Health = field(default_factory=Health)

    @property
    def state(self) -> np.ndarray:
        """State vector (5,) in STATE_NAMES order."""
        return np.array(
            [
                self.pitch_rad,
                self.gyro_bias_rad_per_s,
                self.height_m,
                self.vertical_velocity_m_per_s,
                self.accel_bias_z_m_per_s2,
            ]
        )

    @property
    def pitch_std_rad(self) -> float:
        return math.sqrt(self.covariance[0, 0]) if self.covariance is not None else math.nan

    @property
    def ok(self) -> bool:
        """True when the tick's sample was accepted (possibly with some readings rejected)."""
        return FLAG_SAMPLE_REJECTED not in self.flags


@dataclass
class _Entry:
    """One tick of history: the inputs that predicted to it, the updates applied at it, and the posterior."""

    t: float
    dt: float
    omega: float
    fx: float
    fz: float
    gyro_var_extra: float
    accel_var_extra: float
    x: np.ndarray
    P: np.ndarray
    updates: list = field(default_factory=list)


class PitchEkf:
    """Pitch / height EKF for the kangaroo robot. One :meth:`update` call per control tick.

    Args:
        config: the complete configuration (see :class:`PitchEkfConfig`).
        model: the robot model the IR lever arms are read from (default: the shipped URDF), or a
            :class:`SensorGeometry` directly.
    """

    def __init__(self, config: PitchEkfConfig | None = None, model=None) -> None:
        self.config = cfg = config if config is not None else PitchEkfConfig()
        if not isinstance(cfg, PitchEkfConfig):
            raise EstimationError(f"PitchEkf needs a PitchEkfConfig; got {type(cfg).__name__}")
        self.geometry = model if isinstance(model, SensorGeometry) else sensor_geometry_from_model(model)
        imu = cfg.sensors.imu
        self._g = cfg.gravity_m_per_s2
        self._gyro_var = imu.gyro_sigma_rad_per_s**2
        self._accel_var = imu.accel_sigma_m_per_s2**2 + cfg.vertical_accel_extra_std_m_per_s2**2
        self._qbg = cfg.gyro_bias_random_walk_rad_per_s_rts**2
        self._qba = cfg.accel_bias_random_walk_m_per_s2_rts**2
        self._gate = cfg.gate_nis
        self._bias_fault_z = cfg.bias_fault_z
        self._ir_codes = ir_valid_code_range(cfg.sensors.ir, cfg.sensors.adc)
        self._lx = [float(v) for v in self.geometry.lever_arm_x_m]
        self._lz = [float(v) for v in self.geometry.lever_arm_z_m]
        self._ux = [float(v) for v in self.geometry.beam_x]
        self._uz = [float(v) for v in self.geometry.beam_z]
        self._eye = np.eye(N_STATES)
        self._F = np.eye(N_STATES)
        propagate_covariance(self._F, self._F, self._F, np.empty((N_STATES, N_STATES)))  # load the compiled
        # kernels now (the first call in a process takes milliseconds), not on the first tick
        # the kernels' entry points for the filter's own float64 arrays (kangaroo_pin.kernel_entry)
        x5, P5 = np.zeros(N_STATES), np.eye(N_STATES)
        self._predict_kernel = entry_point(predict, x5, P5, P5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, x5, P5)
        self._joseph_kernel = entry_point(joseph_symmetric, x5, P5, x5, 0.0, 0.0)
        self._state_usable = entry_point(state_usable, x5, P5)
        self._x0 = np.array(
            [
                cfg.initial_pitch_rad,
                cfg.initial_gyro_bias_rad_per_s,
                cfg.initial_height_m,
                cfg.initial_vertical_velocity_m_per_s,
                cfg.initial_accel_bias_z_m_per_s2,
            ]
        )
        self._P0 = np.diag(
            np.square(
                [
                    cfg.initial_pitch_std_rad,
                    imu.gyro_initial_bias_std_rad_per_s,
                    cfg.initial_height_std_m,
                    cfg.initial_vertical_velocity_std_m_per_s,
                    imu.accel_initial_bias_std_m_per_s2,
                ]
            )
        )
        self._x = self._x0.copy()
        self._P = self._P0.copy()
        self._t: float | None = None
        n_hist = int(math.ceil(cfg.history_s / cfg.tick_s)) + 2
        self._history: deque[_Entry] = deque(maxlen=n_hist)
        self._imu = ImuInput(cfg)
        # the previous tick's IMU input, for the trapezoid (only when that tick's reading was good)
        self._prev_good = False
        self._prev_omega = 0.0
        self._prev_f = (0.0, 0.0)
        self._clock = Clock(cfg.tick_s, cfg.max_dt_s, cfg.clock_tolerance_fraction * cfg.tick_s)
        self._ir = IrSupervisor(cfg, self.geometry.names)
        self._health = HealthMonitor(cfg.health_hold_s)
        self._converged = False
        self._degraded_var = cfg.degraded_pitch_std_rad**2
        self._static_n = max(2, int(round(cfg.static_window_s / cfg.tick_s)))
        # quasi-static window: (|f| within tolerance of g, gyro y, f_x, f_z) per reading, and how many are not
        self._window: deque[tuple[bool, float, float, float]] = deque(maxlen=self._static_n)
        self._window_bad = 0
        self._q_cache: dict[float, np.ndarray] = {}
        self._q_dt, self._q_last = -1.0, np.zeros((N_STATES, N_STATES))
        self._t_last_accel_update = -math.inf
        self._low_f_count = 0
        self._phase = PHASE_UNKNOWN
        # the bias-step detector's window: each IR innovation's clipped pitch term and its variance, as two float
        # deques (``sum`` over each adds the same floats in the same order as over a deque of pairs, without a
        # generator's per-item frame)
        self._innov_terms: deque[float] = deque(maxlen=cfg.bias_fault_window)
        self._innov_vars: deque[float] = deque(maxlen=cfg.bias_fault_window)
        self._last_estimate: PitchEstimate | None = None
        self._pending_flags: set[str] = set()
        self._conditions: set[str] = set()
        self.rejection_counts: dict[str, int] = {}
        self.flag_counts: dict[str, int] = {}
        self.update_counts: dict[str, int] = {}
        self.reinit_times_s: list[float] = []

    # ------------------------------------------------------------------ public read-only state
    @property
    def x(self) -> np.ndarray:
        """Current state (copy) in STATE_NAMES order."""
        return self._x.copy()

    @property
    def P(self) -> np.ndarray:
        """Current covariance (copy)."""
        return self._P.copy()

    @property
    def t_s(self) -> float | None:
        """Internal time of the last accepted sample [s] (the stamps' time unless the clock was resynchronised)."""
        return self._t

    @property
    def health(self) -> Health:
        """The health reported with the last estimate."""
        return self._health.last

    @property
    def health_counts(self) -> dict[str, int]:
        """Ticks on which each health reason was active."""
        return dict(self._health.counts)

    @property
    def health_transitions(self) -> list[tuple[float, str]]:
        """(t_s, level) of every change of health level."""
        return list(self._health.transitions)

    @property
    def last_health_change_s(self) -> float | None:
        """Internal time [s] of the last change of health level (None before any)."""
        tr = self._health.transitions
        return tr[-1][0] if tr else None

    state_names = STATE_NAMES

    # ------------------------------------------------------------------ the per-tick call
    def update(self, sample: SensorSample) -> PitchEstimate:
        """Predict to ``sample.t_s`` with the gyro/accelerometer, then apply whatever measurements arrived.

        Bad inputs never enter the state, and nothing raises: a sample whose time is not finite, or that repeats the
        last one's stamp (a duplicate), is refused as a whole (the previous estimate is returned, flagged
        ``sample_rejected``); a stamp off the clock is arbitrated (:mod:`kangaroo_pin.estimation.clock`); a bad,
        impossible or frozen IMU reading is replaced by the missing-IMU model; a bad, frozen or inconsistent IR
        reading is dropped. Every refusal is listed in the returned estimate's ``rejections`` and counted in
        :attr:`rejection_counts`; the estimate's ``health`` says what it is worth. Should the arithmetic still fail
        (it should not), the filter restores its last good state, opens its covariance and reports
        ``numerical_failure``.
        """
        try:
            return self._update(sample)
        except Exception as exc:  # noqa: BLE001 - the 500 Hz loop must never see an exception from the filter
            return self._numerical_failure(sample, f"{type(exc).__name__}: {exc}")

    def _update(self, sample: SensorSample) -> PitchEstimate:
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
            self._predict_gap(dec.dt_s - self.config.tick_s)
        dt = t - self._t if self._t is not None else 0.0
        x_pitch, _, _, _, x_ba = self._x.tolist()
        reading, reason, imu_flags = self._imu.reading(sample.imu, stamp, dt, x_pitch, x_ba)
        if imu_flags:
            flags |= imu_flags
        if reason is not None:
            rej.append(Rejection("imu", reason, stamp))
            cond.add(reason if reason in (IMU_FROZEN, IMU_BEYOND_FULL_SCALE) else "imu_missing")
        if not reading.good:
            cond.add("imu_missing")
        entry = self._predict_to(t, reading, flags)
        if reading.good:
            self._accel_update(t, entry, rej, flags, used)
        shift = t - stamp  # a reading's stamp on this sample's clock -> internal time
        for ir in (sample.ir_front, sample.ir_rear):
            if ir is None:
                continue
            out = self._ir_reading(ir, t, shift)
            if isinstance(out, Rejection):
                rej.append(out)
            else:
                used.append(out)
        if self._pending_flags:
            flags |= self._pending_flags
            self._pending_flags.clear()
        # one sum is finite only if every element is (an overflow to inf counts as a failure too)
        if not self._state_usable(self._x, self._P):
            return self._numerical_failure(sample, "state or covariance not finite / not positive")
        return self._finish(t, reading.omega, rej, flags, used)

    # ------------------------------------------------------------------ the tick's steps
    def _clock_flags(self, dec: ClockDecision, stamp: float, rej: list[Rejection], flags: set[str]) -> float:
        """Record what the clock made of the stamp (flags, health conditions, a confirmed glitch); the internal
        time of the sample [s]."""
        if dec.glitch_confirmed:
            rej.append(
                Rejection("sample", TIME_GLITCH, stamp, "the previous sample's stamp was off the clock (used on it)")
            )
        if dec.kind == "suspect":
            flags.add(FLAG_CLOCK_SUSPECT)
            self._conditions.add("clock_suspect")
        elif dec.kind in ("resync_forward", "resync_back"):
            flags.add(FLAG_CLOCK_RESYNC)
            self._conditions.add("clock_resync")
        if dec.kind == "gap" or dec.kind == "resync_forward":
            flags.add(FLAG_TIME_GAP)
        return dec.t_internal_s

    def _predict_gap(self, gap_s: float) -> None:
        """A stretch of ``gap_s`` [s] without data (the clock resynchronised forward): predict across it with the
        missing-IMU model and forget the quasi-static window and the last reading."""
        if gap_s <= 0.0 or self._t is None:
            return
        reading, _, _ = self._imu.reading(None, self._t, gap_s, float(self._x[0]), float(self._x[4]))
        self._x, self._P = self._predict(
            self._x,
            self._P,
            gap_s,
            reading.omega,
            reading.fx,
            reading.fz,
            reading.gyro_var_extra,
            reading.accel_var_extra,
        )
        self._t += gap_s
        self._history.append(
            _Entry(
                self._t,
                gap_s,
                reading.omega,
                reading.fx,
                reading.fz,
                reading.gyro_var_extra,
                reading.accel_var_extra,
                self._x,
                self._P,
            )
        )
        self._window.clear()
        self._window_bad = 0

    def _predict_to(self, t: float, reading: ImuReading, flags: set[str]) -> _Entry:
        """Predict the state to t with the IMU inputs (trapezoidal between two good readings); record the tick."""
        dt = 0.0 if self._t is None else t - self._t
        prev_good = self._prev_good
        if reading.good and prev_good:  # the mean of the previous and the current reading over the interval
            w_in = 0.5 * (reading.omega + self._prev_omega)
            fx_in = 0.5 * (reading.fx + self._prev_f[0])
            fz_in = 0.5 * (reading.fz + self._prev_f[1])
        else:
            w_in, fx_in, fz_in = reading.omega, reading.fx, reading.fz
        gyro_extra, accel_extra = reading.gyro_var_extra, reading.accel_var_extra
        if dt > 0.0:
            self._x, self._P = self._predict(self._x, self._P, dt, w_in, fx_in, fz_in, gyro_extra, accel_extra)
        self._t = t
        entry = _Entry(t, dt, w_in, fx_in, fz_in, gyro_extra, accel_extra, self._x, self._P)
        self._history.append(entry)
        self._prev_good = reading.good
        if reading.good:
            self._prev_omega, self._prev_f = reading.omega, (reading.fx, reading.fz)
            self._track_phase_and_static(reading.omega, reading.fx, reading.fz)
        else:
            self._window.clear()
            self._window_bad = 0
        return entry

    def _accel_update(self, t: float, entry: _Entry, rej: list[Rejection], flags: set[str], used: list[str]) -> None:
        """The accelerometer's gravity-direction pitch update, only while quasi-static and at most once a period."""
        if not self._quasi_static():
            return
        flags.add(FLAG_QUASI_STATIC)
        if t - self._t_last_accel_update < self.config.accel_update_period_s:
            return
        self._t_last_accel_update = t
        n_w = len(self._window)
        mfx = sum(v[2] for v in self._window) / n_w
        mfz = sum(v[3] for v in self._window) / n_w
        mw = sum(v[1] for v in self._window) / n_w
        # the window mean describes its middle: advance by the (small) residual rate to now
        z = math.atan2(-mfx, mfz - self._x[4]) + (mw - self._x[1]) * 0.5 * (n_w - 1) * self.config.tick_s
        r = self.config.accel_pitch_std_rad**2
        y = z - self._x[0]
        s = self._P[0, 0] + r
        if y * y / s > self._gate:
            rej.append(Rejection("accel", ACCEL_GATED, t, f"NIS {y * y / s:.1f}"))
            return
        self._x, self._P = self._apply(self._x, self._P, ("acc", z, r))
        entry.updates.append(("acc", z, r))
        entry.x, entry.P = self._x, self._P
        used.append("accel_gravity")

    # ------------------------------------------------------------------ refusals and failures
    def _refuse(self, r: Rejection) -> PitchEstimate:
        """The whole sample is refused: the previous estimate again, flagged, with this rejection."""
        self._count(self.rejection_counts, r.reason)
        self._count(self.flag_counts, FLAG_SAMPLE_REJECTED)
        last = self._last_estimate
        if last is None:
            x, P = self._x, self._P
            return PitchEstimate(
                t_s=r.t_s if math.isfinite(r.t_s) else 0.0,
                pitch_rad=float(x[0]),
                pitch_rate_rad_per_s=math.nan,
                gyro_bias_rad_per_s=float(x[1]),
                height_m=float(x[2]),
                vertical_velocity_m_per_s=float(x[3]),
                accel_bias_z_m_per_s2=float(x[4]),
                covariance=P.copy(),
                phase=self._phase,
                rejections=(r,),
                flags=frozenset({FLAG_SAMPLE_REJECTED}),
                health=Health(HEALTH_DEGRADED, ("initialising",)),
            )
        return dataclasses.replace(last, rejections=(r,), flags=frozenset({FLAG_SAMPLE_REJECTED}))

    def _numerical_failure(self, sample: SensorSample, detail: str) -> PitchEstimate:
        """The arithmetic failed: restore the last good state with the initial covariance's uncertainty, drop the
        history, and report it (health lost until the IR sensors re-initialise the filter)."""
        last = self._last_estimate
        if last is not None and np.isfinite(last.state).all():
            self._x = last.state
        else:
            self._x = self._x0.copy()
        self._P = self._P0.copy()
        self._history.clear()
        t = self._t if self._t is not None else 0.0
        self._history.append(_Entry(t, 0.0, 0.0, 0.0, self._g, 0.0, 0.0, self._x, self._P))
        self._imu.reset_missing()
        self._prev_good = False
        self._converged = False
        self._conditions = {"numerical_failure"}
        r = Rejection("filter", NUMERICAL_FAILURE, t, detail)
        self._count(self.rejection_counts, NUMERICAL_FAILURE)
        return self._finish(t, 0.0, [r], {FLAG_SAMPLE_REJECTED}, [])

    @staticmethod
    def _count(d: dict[str, int], key: str) -> None:
        d[key] = d.get(key, 0) + 1

    # ------------------------------------------------------------------ phase and quasi-static detection
    def _track_phase_and_static(self, omega: float, fx: float, fz: float) -> None:
        fn = math.hypot(fx, fz)
        if fn < self.config.flight_accel_threshold_m_per_s2:
            self._low_f_count += 1
        else:
            self._low_f_count = 0
        self._phase = PHASE_FLIGHT if self._low_f_count >= self.config.flight_min_samples else PHASE_CONTACT
        ok = abs(fn - self._g) <= self.config.static_accel_tolerance_m_per_s2
        w = self._window
        if len(w) == w.maxlen and not w[0][0]:
            self._window_bad -= 1
        w.append((ok, omega, fx, fz))
        if not ok:
            self._window_bad += 1

    def _quasi_static(self) -> bool:
        w = self._window
        if len(w) < self._static_n or self._window_bad > 0 or self._phase != PHASE_CONTACT:
            return False
        n = len(w)
        m = sum(v[1] for v in w) / n
        var = sum((v[1] - m) ** 2 for v in w) / (n - 1)
        if var >= self.config.static_gyro_std_rad_per_s**2:
            return False
        # not turning: the bias-corrected mean rate is small (allowing for the bias still being uncertain)
        return abs(m - self._x[1]) < self.config.static_rate_max_rad_per_s + 3.0 * math.sqrt(self._P[1, 1])

    # ------------------------------------------------------------------ filter maths
    def _process_noise(self, dt: float) -> np.ndarray:
        """Q for a step of dt [s] with the nominal noises (cached: dt is nearly always the tick)."""
        if abs(dt - self._q_dt) < 1e-12:
            return self._q_last
        key = round(dt, 12)
        Q = self._q_cache.get(key)
        if Q is None:
            Q = np.zeros((N_STATES, N_STATES))
            h2 = 0.5 * dt * dt
            qa = self._accel_var
            Q[0, 0] = self._gyro_var * dt * dt
            Q[1, 1] = self._qbg * dt
            Q[2, 2] = qa * h2 * h2
            Q[2, 3] = Q[3, 2] = qa * h2 * dt
            Q[3, 3] = qa * dt * dt
            Q[4, 4] = self._qba * dt
            if len(self._q_cache) > 64:
                self._q_cache.clear()
            self._q_cache[key] = Q
        self._q_dt, self._q_last = dt, Q
        return Q

    def _predict(
        self,
        x: np.ndarray,
        P: np.ndarray,
        dt: float,
        omega: float,
        fx: float,
        fz: float,
        gyro_extra: float,
        accel_extra: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(x, P) predicted over ``dt`` [s] with the inputs (:func:`kangaroo_pin.estimation.kernels.predict`,
        bit-identical to :meth:`_predict_reference`)."""
        xn = np.empty(N_STATES)
        Pn = np.empty((N_STATES, N_STATES))
        self._predict_kernel(x, P, self._process_noise(dt), dt, omega, fx, fz, gyro_extra, accel_extra, self._g, xn, Pn)
        return xn, Pn

    def _predict_reference(
        self,
        x: np.ndarray,
        P: np.ndarray,
        dt: float,
        omega: float,
        fx: float,
        fz: float,
        gyro_extra: float,
        accel_extra: float,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The prediction in plain Python and numpy: the readable reference of :meth:`_predict`'s kernel."""
        th, bg, h, v, ba = x.tolist()
        s, c = math.sin(th), math.cos(th)
        fzc = fz - ba
        a = -s * fx + c * fzc - self._g  # vertical acceleration of the IMU point [m/s^2]
        half_dt2 = 0.5 * dt * dt
        xn = np.array((th + (omega - bg) * dt, bg, h + v * dt + a * half_dt2, v + a * dt, ba))
        a_th = -c * fx - s * fzc
        F = self._F
        F[0, 1] = -dt
        F[2, 0] = a_th * half_dt2
        F[2, 3] = dt
        F[2, 4] = -c * half_dt2
        F[3, 0] = a_th * dt
        F[3, 4] = -c * dt
        Pn = np.empty((N_STATES, N_STATES))
        propagate_covariance(F, P, self._process_noise(dt), Pn)  # (F P) F^T + Q
        if gyro_extra:
            Pn[0, 0] += gyro_extra * dt * dt
        if accel_extra:
            Pn[2, 2] += accel_extra * half_dt2 * half_dt2
            Pn[2, 3] += accel_extra * half_dt2 * dt
            Pn[3, 2] += accel_extra * half_dt2 * dt
            Pn[3, 3] += accel_extra * dt * dt
        return xn, Pn

    def _ir_model(self, x: np.ndarray, i: int) -> tuple[float, np.ndarray]:
        """Predicted range of IR sensor i [m] and its Jacobian (5,)."""
        th, _, h, _, _ = x.tolist()
        s, c = math.sin(th), math.cos(th)
        lx, lz, ux, uz = self._lx[i], self._lz[i], self._ux[i], self._uz[i]
        A = h - s * lx + c * lz  # height of the sensor [m]
        B = s * ux - c * uz  # cosine of the beam's angle to the downward vertical
        dA = -c * lx - s * lz
        dB = c * ux + s * uz
        r = A / B
        H = np.zeros(N_STATES)
        H[0] = (dA * B - A * dB) / (B * B)
        H[2] = 1.0 / B
        return r, H

    def _joseph(self, x: np.ndarray, P: np.ndarray, H: np.ndarray, y: float, r: float) -> tuple[np.ndarray, np.ndarray]:
        """Scalar measurement update with innovation ``y`` and variance ``r``, filterpy's
        ExtendedKalmanFilter.update (Joseph form), then symmetrised: the compiled
        :func:`kangaroo_pin.estimation.kernels.joseph_symmetric`, equal to :meth:`_joseph_reference` to rounding."""
        return self._joseph_kernel(x, P, H, y, r)

    def _joseph_reference(
        self, x: np.ndarray, P: np.ndarray, H: np.ndarray, y: float, r: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`_joseph` through :func:`joseph_scalar_update` (filterpy's arithmetic, bit for bit): the readable
        reference."""
        xn, Pn = joseph_scalar_update(x, P, H.reshape(1, N_STATES), y, r, self._eye)
        return xn, 0.5 * (Pn + Pn.T)

    def _apply(self, x: np.ndarray, P: np.ndarray, upd: tuple) -> tuple[np.ndarray, np.ndarray]:
        """Apply a stored update (re-linearised at x)."""
        if upd[0] == "ir":
            _, i, z, r = upd
            pred, H = self._ir_model(x, i)
            return self._joseph(x, P, H, z - pred, r)
        if upd[0] == "inflate":
            return x, P + np.diag(upd[1])
        if upd[0] == "reset":
            return self._reset_state(x, P, upd[1], upd[2])
        _, z, r = upd
        H = np.zeros(N_STATES)
        H[0] = 1.0
        return self._joseph(x, P, H, z - x[0], r)

    # ------------------------------------------------------------------ IR readings
    def _ir_reading(self, ir: IrSample, t: float, shift: float) -> str | Rejection:
        """Apply one IR reading at its measurement time (latency back in the history) and replay the history after
        it; the sensor's name, or the Rejection that says why the reading was not used. ``shift`` maps the
        reading's stamp onto the internal clock [s]."""
        cfg = self.config
        checked = self._checked_ir(ir, t, shift)
        if isinstance(checked, Rejection):
            return checked
        name, code, t_ir = checked
        sup = self._ir
        if sup.is_frozen(name, code):
            return self._reject(Rejection(name, IR_FROZEN, t, f"adc_code={code} repeats beyond the sensor's noise"))
        z = ir_distance_from_code(code, cfg.sensors.ir, cfg.sensors.adc)
        t_meas = t_ir - cfg.sensors.ir.latency_s
        sup.record_range(name, t_meas, z)
        hist = self._history
        if t_meas < hist[0].t - 0.5 * cfg.tick_s:
            return self._reject(
                Rejection(name, IR_TOO_OLD, t, f"measured at {t_meas:.4f} s, history starts {hist[0].t:.4f} s")
            )
        j = len(hist) - 1  # index of the history entry nearest the measurement time
        while j > 0 and hist[j].t - t_meas > 0.5 * cfg.tick_s:
            j -= 1
        i = self.geometry.index(name)
        x, P = self._prior_at(j)
        pred, H = self._ir_model(x, i)
        r = cfg.ir_variance_m2(pred)
        y = z - pred
        S = float(H @ P @ H) + r
        nis = y * y / S
        passed = nis <= self._gate
        was_inconsistent = sup.inconsistent[name]
        sup.gate_result(name, passed, t)
        if sup.retest_due(name, t):
            self._recover(t)  # the blame might be wrong: re-initialise from the pair and see who agrees
            return self._reject(Rejection(name, IR_INCONSISTENT, t, "re-testing the blame: the filter re-initialised"))
        if not passed:
            self._bias_fault_check(H[0] / S, y, S)
            if sup.filter_lost():
                self._recover(t)
            return self._reject(
                Rejection(
                    name, IR_GATED, t, f"NIS {nis:.1f} > {self._gate:.1f} (range {z:.4f} m, predicted {pred:.4f} m)"
                )
            )
        if was_inconsistent and sup.inconsistent[name]:
            return self._reject(Rejection(name, IR_INCONSISTENT, t, "passed the gate; not used until it passes again"))
        Hp0 = H[0]
        e = hist[j]
        x, P = self._joseph(x, P, H, y, r)
        e.updates.append(("ir", i, z, r))
        e.x, e.P = x, P
        self._x, self._P = self._replay_after(j, x, P)
        self._bias_fault_check(Hp0 / S, y, S)
        self._count(self.update_counts, name)
        return name

    def _checked_ir(self, ir: IrSample, t: float, shift: float) -> tuple[str, int, float] | Rejection:
        """(sensor name, ADC code, internal time [s]) of a plausible IR sample, or its Rejection (already counted)."""
        cfg = self.config
        name = getattr(ir, "sensor", None)
        if name not in self.geometry.names:
            return self._reject(Rejection(str(name), IR_UNKNOWN_SENSOR, t, f"valid: {self.geometry.names}"))
        code = ir.adc_code
        if isinstance(code, (bool, np.bool_)) or not isinstance(code, (int, np.integer)):
            return self._reject(Rejection(name, IR_CODE_NOT_INTEGER, t, f"adc_code={code!r}"))
        code = int(code)
        if not 0 <= code <= ADC_MAX_CODE:
            return self._reject(
                Rejection(name, IR_CODE_OUT_OF_ADC_RANGE, t, f"adc_code={code} outside 0..{ADC_MAX_CODE}")
            )
        lo, hi = self._ir_codes
        if not lo <= code <= hi:
            return self._reject(
                Rejection(
                    name,
                    IR_OUT_OF_SENSOR_RANGE,
                    t,
                    f"adc_code={code} outside the sensor's valid {lo}..{hi} "
                    f"({cfg.sensors.ir.range_min_m}-{cfg.sensors.ir.range_max_m} m)",
                )
            )
        t_ir = _as_time(ir.t_s) + shift
        if not math.isfinite(t_ir) or t_ir > t + 1e-9:
            return self._reject(Rejection(name, IR_TIME_INVALID, t, f"t_s={ir.t_s!r}, tick {t!r}"))
        return name, code, t_ir

    def _prior_at(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """The state and covariance before history entry ``j``'s IR updates: the posterior of ``j - 1`` predicted
        with ``j``'s inputs, then ``j``'s earlier updates."""
        hist = self._history
        e = hist[j]
        if j == 0:
            return e.x, e.P
        p = hist[j - 1]
        x, P = (
            self._predict(p.x, p.P, e.dt, e.omega, e.fx, e.fz, e.gyro_var_extra, e.accel_var_extra)
            if e.dt > 0.0
            else (p.x, p.P)
        )
        for u in e.updates:
            x, P = self._apply(x, P, u)
        return x, P

    def _replay_after(self, j: int, x: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Re-run the history after entry ``j`` from its new posterior (x, P); returns the newest posterior."""
        hist = self._history
        kernel, noise, g = self._predict_kernel, self._process_noise, self._g
        for k in range(j + 1, len(hist)):
            ek = hist[k]
            dt = ek.dt
            if dt > 0.0:  # self._predict(x, P, dt, ...) inlined: the same kernel on the same arguments
                xn, Pn = np.empty(N_STATES), np.empty((N_STATES, N_STATES))
                kernel(x, P, noise(dt), dt, ek.omega, ek.fx, ek.fz, ek.gyro_var_extra, ek.accel_var_extra, g, xn, Pn)
                x, P = xn, Pn
            if ek.updates:
                for u in ek.updates:
                    x, P = self._apply(x, P, u)
            ek.x, ek.P = x, P
        return x, P

    def _bias_fault_check(self, a: float, y: float, S: float) -> None:
        """Bias-step detector on the pitch direction of the IR innovations.

        A consistent filter's innovations are white, so over the last ``bias_fault_window`` IR readings the
        pitch-weighted sum ``z = sum(a_i y_i) / sqrt(sum(a_i^2 S_i))`` (``a_i = H_i[pitch] / S_i``, the pitch
        information in reading i; each term clipped at 4 sigma against outliers) is N(0, 1). A gyro bias step
        makes the pitch error ramp and the front and rear innovations lean the same pitch way, so ``|z|`` grows:
        above its two-sided ``bias_fault_probability`` bound the bias (and pitch) variances are opened up.
        """
        sd = abs(a) * math.sqrt(S)
        if sd <= 0.0:
            return
        term = max(-4.0 * sd, min(4.0 * sd, a * y))
        terms, variances = self._innov_terms, self._innov_vars
        terms.append(term)
        variances.append(sd * sd)
        if len(terms) < self.config.bias_fault_window:
            return
        num = sum(terms)
        den = sum(variances)
        if abs(num) / math.sqrt(den) > self._bias_fault_z:
            terms.clear()
            variances.clear()
            self._pending_flags.add(FLAG_BIAS_FAULT)
            self._count(self.flag_counts, FLAG_BIAS_FAULT)
            d = np.zeros(N_STATES)
            d[0] = self.config.bias_fault_pitch_inflation_std_rad**2
            d[1] = self.config.bias_fault_inflation_std_rad_per_s**2
            self._inflate(d)

    def _reject(self, r: Rejection) -> Rejection:
        self._count(self.rejection_counts, r.reason)
        return r

    def _recover(self, t: float) -> None:
        """Both IR sensors keep failing the gate: the filter, not both sensors, is wrong. Re-initialise pitch and
        height from the two sensors' latest ranges (at the newer one's measurement time, then replayed to now) with
        the ``reacquire_*`` standard deviations; without a recent pair, open the covariance by them."""
        cfg = self.config
        pair = self._ir.fresh_pair(t)
        solved = None
        if pair is not None:
            solved = solve_pitch_height(pair[1], self._lx, self._lz, self._ux, self._uz)
        self._ir.after_reinit()
        self._count(self.flag_counts, FLAG_REACQUIRE)
        self._pending_flags.add(FLAG_REACQUIRE)
        self._conditions.add("recovering")
        if solved is None or pair is None:
            d = np.zeros(N_STATES)
            d[0] = cfg.reacquire_pitch_std_rad**2
            d[2] = cfg.reacquire_height_std_m**2
            d[3] = cfg.reacquire_velocity_std_m_per_s**2
            self._inflate(d)
            return
        hist = self._history
        j = len(hist) - 1
        while j > 0 and hist[j].t - pair[0] > 0.5 * cfg.tick_s:
            j -= 1
        upd = ("reset", solved[0], solved[1])
        x, P = self._apply(hist[j].x, hist[j].P, upd)
        hist[j].updates.append(upd)
        hist[j].x, hist[j].P = x, P
        self._x, self._P = self._replay_after(j, x, P)
        self._pending_flags.add(FLAG_REINIT)
        self._count(self.flag_counts, FLAG_REINIT)
        self.reinit_times_s.append(t)

    def _reset_state(self, x: np.ndarray, P: np.ndarray, pitch: float, height: float) -> tuple[np.ndarray, np.ndarray]:
        """x with pitch and height replaced (vertical velocity kept if plausible, else 0), and a covariance with the
        ``reacquire_*`` standard deviations on them and the biases' variances kept (no cross terms)."""
        cfg = self.config
        v = float(x[3]) if math.isfinite(x[3]) and abs(x[3]) < 5.0 else 0.0
        bg = float(x[1]) if math.isfinite(x[1]) else 0.0
        ba = float(x[4]) if math.isfinite(x[4]) else 0.0
        xn = np.array((pitch, bg, height, v, ba))
        var_bg = P[1, 1] if math.isfinite(P[1, 1]) and P[1, 1] > 0 else self._P0[1, 1]
        var_ba = P[4, 4] if math.isfinite(P[4, 4]) and P[4, 4] > 0 else self._P0[4, 4]
        Pn = np.diag(
            (
                cfg.reacquire_pitch_std_rad**2,
                var_bg,
                cfg.reacquire_height_std_m**2,
                cfg.reacquire_velocity_std_m_per_s**2,
                var_ba,
            )
        )
        return xn, Pn

    def _inflate(self, d: np.ndarray) -> None:
        """Add diag(d) to the newest covariance, recorded in the history so that replays keep it."""
        upd = ("inflate", d)
        e = self._history[-1]
        self._x, self._P = self._apply(self._x, self._P, upd)
        e.updates.append(upd)
        e.x, e.P = self._x, self._P

    # ------------------------------------------------------------------ output
    def _finish(self, t: float, omega: float, rej: list[Rejection], flags: set[str], used: list[str]) -> PitchEstimate:
        counts = self.flag_counts  # self._count inlined (every tick)
        for f in flags:
            counts[f] = counts.get(f, 0) + 1
        for r in rej:
            if r.source in ("imu", "accel", "sample"):
                self._count(self.rejection_counts, r.reason)
        health = self._assess(t)
        x0, x1, x2, x3, x4 = self._x.tolist()
        rate = float(omega - x1) if FLAG_IMU_MISSING not in flags else self._history_pitch_rate()
        est = frozen_record(  # PitchEstimate(...) without its per-field __init__ (kernels.frozen_record)
            PitchEstimate,
            {
                "t_s": t,
                "pitch_rad": x0,
                "pitch_rate_rad_per_s": rate,
                "gyro_bias_rad_per_s": x1,
                "height_m": x2,
                "vertical_velocity_m_per_s": x3,
                "accel_bias_z_m_per_s2": x4,
                "covariance": self._P.copy(),
                "phase": self._phase,
                "used": tuple(used),
                "rejections": tuple(rej),
                "flags": frozenset(flags),
                "health": health,
            },
        )
        self._last_estimate = est
        return est

    def _history_pitch_rate(self) -> float:
        """Without a gyro reading: the pitch rate as the least-squares slope of the posterior pitch over the last
        ``missing_rate_window_s`` of history [rad/s] (the IR updates' information about the rate, lagged by half the
        window; the bias-corrected gyro's rate otherwise)."""
        hist = self._history
        t_end = hist[-1].t
        ts, ps = [], []
        for e in reversed(hist):
            if t_end - e.t > self.config.missing_rate_window_s:
                break
            ts.append(e.t)
            ps.append(float(e.x[0]))
        n = len(ts)
        if n < 3:
            return 0.0
        tm, pm = sum(ts) / n, sum(ps) / n
        den = sum((a - tm) ** 2 for a in ts)
        return sum((a - tm) * (b - pm) for a, b in zip(ts, ps, strict=True)) / den if den > 0 else 0.0

    def _assess(self, t: float) -> Health:
        """This tick's health from its conditions, the IR sensors' marks and the pitch uncertainty."""
        cfg = self.config
        if not self._conditions and self._converged and self._health.idle and self._P[0, 0] <= self._degraded_var:
            if not self._ir.reasons():
                return self._health.update_ok(t)
        ir_reasons = self._ir.reasons()
        cond = self._conditions | ir_reasons if ir_reasons else self._conditions
        std = math.sqrt(self._P[0, 0])
        if std <= cfg.degraded_pitch_std_rad:
            self._converged = True
        if not self._converged:
            cond.add("initialising")
        elif std > cfg.lost_pitch_std_rad:
            cond.add("pitch_lost")
        elif std > cfg.degraded_pitch_std_rad:
            cond.add("pitch_uncertain")
        return self._health.update(t, cond)


def _as_time(value) -> float:
    """A stamp as a float [s] (NaN when it is not a real number)."""
    if type(value) is float:  # the usual case, first
        return value
    if isinstance(value, (int, float, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_)):
        try:
            return float(value)
        except OverflowError:
            return math.nan
    return math.nan
