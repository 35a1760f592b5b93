"""The robot's sensors as the sbRIO sees them: a 6-axis IMU, two downward IR range sensors through a 12-bit ADC,
and the joint encoders, each with its own rate, noise, bias, latency and scheduled faults.

The plant builds one :class:`SensorSuite` per episode and calls :meth:`SensorSuite.sample` once per 2 ms control
tick with the true physical quantities (:class:`~kangaroo_pin.sim.sensor_truth.SensorTruth`); it returns the
:class:`~kangaroo_pin.robot.samples.SensorSample` the controller gets (``None`` where a sensor has no new reading).

The sensors' figures (ranges, resolution, noise densities, bias spreads, rates) are their specifications in
:mod:`kangaroo_pin.robot.sensor_specs` (IMU, encoders) and :mod:`kangaroo_pin.robot.ir_sensor` (IR curve, ADC), with
their sources there and in docs/estimation.md: the estimator reads the same figures.

Modelled: white noise per reading (density times sqrt(bandwidth)), random-walk biases with a random turn-on value,
quantisation to the LSB, saturation at the range, IR nonlinearity/latency/update period/fold-back, ADC quantisation.
Not modelled: scale-factor and cross-axis errors (the ADIS parts are factory calibrated), gyro g-sensitivity,
temperature drift, IR dependence on surface reflectance and beam footprint, ADC INL.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.kernel_entry import entry_point
from kangaroo_pin.robot.conventions import ACTUATED_JOINTS, IR_SENSORS
from kangaroo_pin.robot.ir_sensor import (
    adc_code_from_voltage,
    ir_voltage_from_distance,
)
from kangaroo_pin.robot.samples import EncoderSample, ImuSample, IrSample, SensorSample
from kangaroo_pin.robot.sensor_specs import SensorSpecs
from kangaroo_pin.sim.homing_sensors import HomingSensors, HomingSensorsConfig
from kangaroo_pin.sim.sensor_kernels import imu_reading
from kangaroo_pin.sim.sensor_truth import SensorTruth

__all__ = ["FaultConfig", "SensorSuiteConfig", "SensorSuite"]


FaultTarget = Literal["imu", "gyro", "accel", "ir_front", "ir_rear", "encoders"]
FaultKind = Literal["dropout", "stuck", "spike", "bias_step"]
_FAULT_TARGETS = ("imu", "gyro", "accel", "ir_front", "ir_rear", "encoders")
_FAULT_KINDS = ("dropout", "stuck", "spike", "bias_step")


@dataclass(frozen=True)
class FaultConfig:
    """One scheduled sensor fault, active for ``t_start_s <= t < t_end_s``.

    Attributes:
        target: ``"imu"`` (both gyro and accel), ``"gyro"``, ``"accel"``, ``"ir_front"``, ``"ir_rear"`` or
            ``"encoders"``.
        kind: ``"dropout"`` (no reading: the field is None; imu/ir/encoders only), ``"stuck"`` (repeats the last
            reading before the fault), ``"spike"`` (each reading, with ``probability``, gets +/- ``magnitude``
            added, random sign), ``"bias_step"`` (``magnitude`` added to every reading).
        t_start_s, t_end_s: active window [s] (``t_end_s`` may be ``inf``).
        magnitude: in the reading's unit: rad/s (gyro), m/s^2 (accel), V at the sensor output (IR), rad (encoders).
        axis: IMU axis 0/1/2 or joint index (order of ACTUATED_JOINTS) the fault acts on; None = all.
        probability: per-reading probability of a spike (``"spike"`` only).
    """

    target: FaultTarget
    kind: FaultKind
    t_start_s: float
    t_end_s: float = math.inf
    magnitude: float = 0.0
    axis: int | None = None
    probability: float = 1.0

    def __post_init__(self) -> None:
        if self.target not in _FAULT_TARGETS:
            raise ParameterError(f"FaultConfig.target={self.target!r}; valid targets are {_FAULT_TARGETS}")
        if self.kind not in _FAULT_KINDS:
            raise ParameterError(f"FaultConfig.kind={self.kind!r}; valid kinds are {_FAULT_KINDS}")
        if self.kind == "dropout" and self.target in ("gyro", "accel"):
            raise ParameterError(f"a dropout acts on the whole IMU reading: use target='imu', not {self.target!r}")
        if not (math.isfinite(self.t_start_s) and self.t_end_s > self.t_start_s):
            raise ParameterError(
                f"FaultConfig window [{self.t_start_s}, {self.t_end_s}) s is empty or not finite "
                "at its start; need finite t_start_s < t_end_s"
            )
        if not math.isfinite(self.magnitude):
            raise ParameterError(f"FaultConfig.magnitude={self.magnitude!r} must be finite")
        if self.axis is not None and self.axis not in (0, 1, 2):
            raise ParameterError(f"FaultConfig.axis={self.axis!r}; valid: None, 0, 1, 2")
        check_range("FaultConfig.probability", self.probability, 0.0, 1.0)

    def active(self, t_s: float) -> bool:
        return self.t_start_s <= t_s < self.t_end_s

    def acts_on(self, target: str) -> bool:
        return self.target == target or (self.target == "imu" and target in ("gyro", "accel"))


@dataclass(frozen=True)
class SensorSuiteConfig(SensorSpecs):
    """The robot's sensors as simulated: their specifications plus the fault schedule.

    Attributes:
        imu, ir, adc, encoders: the sensors' specifications (:class:`~kangaroo_pin.robot.sensor_specs.SensorSpecs`).
        faults: scheduled faults (any number, any order).
        homing: the homing switches and the encoders' power-up offsets (:mod:`kangaroo_pin.sim.homing_sensors`);
            None (default): encoders read the true angles, no switches are reported.
    """

    faults: tuple[FaultConfig, ...] = ()
    homing: HomingSensorsConfig | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        object.__setattr__(self, "faults", tuple(self.faults))
        for f in self.faults:
            if not isinstance(f, FaultConfig):
                raise ParameterError(f"SensorSuiteConfig.faults must hold FaultConfig entries; got {type(f)}")

    @classmethod
    def from_specs(cls, specs: SensorSpecs, faults: tuple[FaultConfig, ...] = ()) -> SensorSuiteConfig:
        """The sensors of ``specs``, simulated with the fault schedule ``faults``."""
        return cls(imu=specs.imu, ir=specs.ir, adc=specs.adc, encoders=specs.encoders, faults=faults)


class SensorSuite:
    """Turns true physical quantities into sensor readings, one call per control tick.

    Construct one per episode: ``SensorSuite(config, rng)`` draws the turn-on biases and the IR sensors' cycle
    phases from ``rng``; every later random number also comes from ``rng``, so a seed reproduces the episode.

    Timing: the IMU and encoders produce a reading every ``sample_period_s``; each IR sensor produces one per
    ``update_period_s`` (free-running, random phase), and the reading emitted at tick time ``t`` holds the range
    at ``t - latency_s`` (interpolated in the truth history).

    Truth about the sensors themselves (current biases) is exposed for logs and tests:
    :attr:`gyro_bias_rad_per_s`, :attr:`accel_bias_m_per_s2` (including active bias-step faults).

    Without faults, the IMU and encoder readings of a tick take a fast path (the IMU's in one compiled call on one
    draw of the tick's twelve normals instead of four numpy draws, :mod:`kangaroo_pin.sim.sensor_kernels`; the
    encoders' in Python floats, quantised by ``round``) with the same IEEE operations in the same order as the
    readable numpy code (:meth:`_sample_imu_reference`, :meth:`_sample_encoders_reference`),
    which runs with faults, on a tick without an IMU reading, or when ``use_fast_path`` is False: bit for bit the
    same readings, biases and random stream (``tests/test_sim_sensors_fast.py``).
    """

    #: take the fault-free fast path where it applies (the readable numpy reference otherwise)
    use_fast_path: bool = True

    def __init__(self, config: SensorSpecs, rng: np.random.Generator) -> None:
        if isinstance(config, SensorSpecs) and not isinstance(config, SensorSuiteConfig):
            config = SensorSuiteConfig.from_specs(config)  # the specifications alone: simulated without faults
        if not isinstance(config, SensorSuiteConfig):
            raise ParameterError(f"SensorSuite needs a SensorSuiteConfig or SensorSpecs; got {type(config).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise ParameterError(f"SensorSuite needs a numpy.random.Generator; got {type(rng).__name__}")
        self.config: SensorSuiteConfig = config
        self._rng = rng
        imu = config.imu
        gyro_bias = rng.normal(0.0, imu.gyro_initial_bias_std_rad_per_s, 3)
        accel_bias = rng.normal(0.0, imu.accel_initial_bias_std_m_per_s2, 3)
        self._biases = np.stack([gyro_bias, accel_bias])  # the fast path's kernel walks both rows in place
        self._gyro_bias, self._accel_bias = self._biases[0], self._biases[1]  # views of its rows
        self._ir_next: dict[str, float | None] = {name: None for name in IR_SENSORS}
        self._ir_phase = {name: float(rng.uniform(0.0, config.ir.update_period_s)) for name in IR_SENSORS}
        self._history: deque[tuple[float, dict[str, float]]] = deque()
        self._t_last: float | None = None
        self._imu_next: float | None = None
        self._enc_next: float | None = None
        self._last_out: dict[str, object] = {}
        self._stuck: dict[int, Any] = {}
        self._gyro_fault_bias = np.zeros(3)
        self._accel_fault_bias = np.zeros(3)
        # no fault scheduled: the fault terms are zeros and the stuck/dropout checks pass everything through, so
        # the per-reading fault look-ups are skipped (adding the zero terms is kept as "+ 0.0": it turns a -0.0
        # reading into +0.0, as the full path does)
        self._no_faults = not config.faults
        # the figures the fault-free fast path reads each tick (ImuConfig's sigmas are computed properties)
        self._imu_period_s = imu.sample_period_s
        self._walk_gyro, self._walk_accel = (
            imu.gyro_bias_random_walk_rad_per_s_rts,
            imu.accel_bias_random_walk_m_per_s2_rts,
        )
        self._imu_figures = np.array(
            [
                *(imu.gyro_sigma_rad_per_s, imu.gyro_lsb_rad_per_s, imu.gyro_range_rad_per_s),
                *(imu.accel_sigma_m_per_s2, imu.accel_lsb_m_per_s2, imu.accel_range_m_per_s2),
            ]
        )
        self._enc_period_s, self._enc_resolution_rad = config.encoders.sample_period_s, config.encoders.resolution_rad
        # the fast path's kernel as its entry point for these buffers and 3-vectors (kangaroo_pin.kernel_entry)
        v3 = np.zeros(3)
        self._imu_reading = entry_point(
            imu_reading, np.zeros(12), v3, v3, self._biases, 0.0, 0.0, self._imu_figures, np.empty((2, 3))
        )
        self._homing = HomingSensors(config.homing, rng) if config.homing is not None else None

    # ------------------------------------------------------------------ truth about the sensors
    @property
    def gyro_bias_rad_per_s(self) -> np.ndarray:
        """Bias in the last gyro reading (random walk + active bias-step faults) (3,) [rad/s]."""
        return self._gyro_bias + self._gyro_fault_bias

    @property
    def accel_bias_m_per_s2(self) -> np.ndarray:
        """Bias in the last accelerometer reading (3,) [m/s^2]."""
        return self._accel_bias + self._accel_fault_bias

    # ------------------------------------------------------------------ the per-tick call
    def sample(self, truth: SensorTruth) -> SensorSample:
        """Readings for one control tick at ``truth.t_s`` [s] (strictly increasing between calls)."""
        t = float(truth.t_s)
        if not math.isfinite(t) or (self._t_last is not None and t <= self._t_last):
            raise ParameterError(
                f"SensorSuite.sample: truth.t_s = {truth.t_s!r} must be finite and later than the "
                f"previous call ({self._t_last!r} s)"
            )
        dt = 0.0 if self._t_last is None else t - self._t_last
        self._t_last = t
        self._record_history(t, truth.ir_range_true_m)
        imu = self._sample_imu(t, dt, truth)
        ir = {name: self._sample_ir(t, name) for name in IR_SENSORS}
        enc = self._sample_encoders(t, truth)
        if self._homing is not None:
            enc, switches = self._homing.apply(t, truth.joint_angles_rad, enc)
            return SensorSample(t, imu, ir["ir_front"], ir["ir_rear"], enc, switches)
        return SensorSample(t_s=t, imu=imu, ir_front=ir["ir_front"], ir_rear=ir["ir_rear"], encoders=enc)

    # ------------------------------------------------------------------ the gyro at rest
    def gyro_at_rest(self, n_readings: int) -> np.ndarray:
        """``n_readings`` gyro readings (n, 3) [rad/s] of the IMU held still (the robot on its stand before the
        episode's first sample): the turn-on bias plus each reading's white noise, quantised and saturated as every
        reading. The bias does not walk over them (the stand is taken to end at the episode's start); faults do
        not apply. Draws from the episode's generator."""
        if not isinstance(n_readings, int) or n_readings < 1:
            raise ParameterError(f"gyro_at_rest needs a positive number of readings; got {n_readings!r}")
        cfg = self.config.imu
        gyro = self._gyro_bias + self._rng.normal(0.0, cfg.gyro_sigma_rad_per_s, (n_readings, 3))
        lsb, top = cfg.gyro_lsb_rad_per_s, cfg.gyro_range_rad_per_s
        return np.minimum(np.maximum(np.round(gyro / lsb) * lsb, -top), top)

    # ------------------------------------------------------------------ IMU
    def _due(self, t: float, nxt: float | None, period: float) -> tuple[bool, float]:
        if nxt is None:
            return True, t + period
        if t + 1e-9 >= nxt:
            while nxt <= t + 1e-9:
                nxt += period
            return True, nxt
        return False, nxt

    def _sample_imu(self, t: float, dt: float, truth: SensorTruth) -> ImuSample | None:
        if self._no_faults and dt > 0.0 and self.use_fast_path:
            due, nxt = self._due(t, self._imu_next, self._imu_period_s)
            if due:
                self._imu_next = nxt
                return self._sample_imu_fast(t, dt, truth)
        return self._sample_imu_reference(t, dt, truth)

    def _sample_imu_fast(self, t: float, dt: float, truth: SensorTruth) -> ImuSample:
        """:meth:`_sample_imu_reference` without faults on a tick with a reading, in one compiled call
        (:func:`kangaroo_pin.sim.sensor_kernels.imu_reading`) on one draw of the tick's twelve normals: the same
        draws (``normal(0, s, 3)`` is ``0 + s * standard_normal``) and operations, so the same bits."""
        z = self._rng.standard_normal(12)  # bias walks (gyro, accel), then reading noises (gyro, accel)
        rt = math.sqrt(dt)
        out = np.empty((2, 3))
        self._imu_reading(
            z,
            _float_vector(truth.gyro_true_rad_per_s),
            _float_vector(truth.specific_force_true_m_per_s2),
            self._biases,
            self._walk_gyro * rt,
            self._walk_accel * rt,
            self._imu_figures,
            out,
        )
        return ImuSample(t_s=t, gyro_rad_per_s=out[0], accel_m_per_s2=out[1])

    def _sample_imu_reference(self, t: float, dt: float, truth: SensorTruth) -> ImuSample | None:
        cfg = self.config.imu
        rng = self._rng
        if dt > 0.0:  # biases walk whether or not a reading is taken
            self._gyro_bias += rng.normal(0.0, cfg.gyro_bias_random_walk_rad_per_s_rts * math.sqrt(dt), 3)
            self._accel_bias += rng.normal(0.0, cfg.accel_bias_random_walk_m_per_s2_rts * math.sqrt(dt), 3)
        due, self._imu_next = self._due(t, self._imu_next, cfg.sample_period_s)
        if not due:
            return None
        gyro = (
            np.asarray(truth.gyro_true_rad_per_s, dtype=float)
            + self._gyro_bias
            + rng.normal(0.0, cfg.gyro_sigma_rad_per_s, 3)
        )
        accel = (
            np.asarray(truth.specific_force_true_m_per_s2, dtype=float)
            + self._accel_bias
            + rng.normal(0.0, cfg.accel_sigma_m_per_s2, 3)
        )
        if self._no_faults:
            gyro += 0.0
            accel += 0.0
        else:
            self._gyro_fault_bias = self._fault_bias("gyro", t, 3)
            self._accel_fault_bias = self._fault_bias("accel", t, 3)
            gyro = gyro + self._gyro_fault_bias + self._fault_spikes("gyro", t, 3)
            accel = accel + self._accel_fault_bias + self._fault_spikes("accel", t, 3)
        # quantise to the LSB, saturate at the range (np.minimum/np.maximum: np.clip's values, less overhead)
        gyro = np.minimum(
            np.maximum(np.round(gyro / cfg.gyro_lsb_rad_per_s) * cfg.gyro_lsb_rad_per_s, -cfg.gyro_range_rad_per_s),
            cfg.gyro_range_rad_per_s,
        )
        accel = np.minimum(
            np.maximum(np.round(accel / cfg.accel_lsb_m_per_s2) * cfg.accel_lsb_m_per_s2, -cfg.accel_range_m_per_s2),
            cfg.accel_range_m_per_s2,
        )
        if not self._no_faults:
            gyro = self._fault_stuck("gyro", t, gyro)
            accel = self._fault_stuck("accel", t, accel)
        self._last_out["gyro"], self._last_out["accel"] = gyro, accel
        if not self._no_faults and self._dropped("imu", t):
            return None
        return ImuSample(t_s=t, gyro_rad_per_s=gyro, accel_m_per_s2=accel)

    # ------------------------------------------------------------------ IR
    def _record_history(self, t: float, ranges: dict[str, float]) -> None:
        self._history.append((t, {n: float(ranges.get(n, math.inf)) for n in IR_SENSORS}))
        keep = self.config.ir.latency_s + 0.05
        while len(self._history) > 2 and self._history[1][0] < t - keep:
            self._history.popleft()

    def _range_at(self, name: str, t_query: float) -> float:
        """True range of sensor ``name`` at ``t_query`` [m], linear between recorded ticks (held at the ends)."""
        h = self._history
        if t_query <= h[0][0]:
            return h[0][1][name]
        for i in range(len(h) - 1, 0, -1):
            t0, r0 = h[i - 1]
            t1, r1 = h[i]
            if t0 <= t_query <= t1:
                a, b = r0[name], r1[name]
                if not (math.isfinite(a) and math.isfinite(b)):
                    return b if t_query - t0 > t1 - t_query else a
                w = (t_query - t0) / (t1 - t0) if t1 > t0 else 1.0
                return a + w * (b - a)
        return h[-1][1][name]

    def _sample_ir(self, t: float, name: str) -> IrSample | None:
        cfg, adc = self.config.ir, self.config.adc
        nxt = self._ir_next[name]
        if nxt is None:  # first output after power-up: one cycle plus the random phase
            nxt = t + self._ir_phase[name]
        if t + 1e-9 < nxt:
            self._ir_next[name] = nxt
            return None
        while nxt <= t + 1e-9:
            nxt += cfg.update_period_s
        self._ir_next[name] = nxt
        d = self._range_at(name, t - cfg.latency_s)
        v = ir_voltage_from_distance(d, cfg) + self._rng.normal(0.0, cfg.noise_v)
        if self._no_faults:
            v += 0.0
            code = int(adc_code_from_voltage(v, adc))
        else:
            v += float(self._fault_bias(name, t, 1)[0] + self._fault_spikes(name, t, 1)[0])
            code = adc_code_from_voltage(v, adc)
            code = int(self._fault_stuck(name, t, code))
        self._last_out[name] = code
        if not self._no_faults and self._dropped(name, t):
            return None
        return IrSample(t_s=t, adc_code=code, sensor=name)

    # ------------------------------------------------------------------ encoders
    def _sample_encoders(self, t: float, truth: SensorTruth) -> EncoderSample | None:
        if self._no_faults and self.use_fast_path:
            due, self._enc_next = self._due(t, self._enc_next, self._enc_period_s)
            if not due:
                return None
            res, angles = self._enc_resolution_rad, truth.joint_angles_rad
            q_l, q_r, q_t = (_quantised(float(angles.get(j, 0.0)) + 0.0, res, math.inf) for j in ACTUATED_JOINTS)
            return EncoderSample(t_s=t, hip_left_rad=q_l, hip_right_rad=q_r, tail_rad=q_t)
        return self._sample_encoders_reference(t, truth)

    def _sample_encoders_reference(self, t: float, truth: SensorTruth) -> EncoderSample | None:
        cfg = self.config.encoders
        due, self._enc_next = self._due(t, self._enc_next, cfg.sample_period_s)
        if not due:
            return None
        q = np.array([float(truth.joint_angles_rad.get(j, 0.0)) for j in ACTUATED_JOINTS])
        if self._no_faults:
            q += 0.0
        else:
            q = q + self._fault_bias("encoders", t, 3) + self._fault_spikes("encoders", t, 3)
        q = np.round(q / cfg.resolution_rad) * cfg.resolution_rad
        if not self._no_faults:
            q = self._fault_stuck("encoders", t, q)
        self._last_out["encoders"] = q
        if not self._no_faults and self._dropped("encoders", t):
            return None
        q_l, q_r, q_t = q.tolist()
        return EncoderSample(t_s=t, hip_left_rad=q_l, hip_right_rad=q_r, tail_rad=q_t)

    # ------------------------------------------------------------------ faults
    def _faults(self, target: str, kind: str, t: float):
        for i, f in enumerate(self.config.faults):
            if f.kind == kind and f.acts_on(target) and f.active(t):
                yield i, f

    @staticmethod
    def _mask(f: FaultConfig, n: int) -> np.ndarray:
        m = np.zeros(n)
        if f.axis is None:
            m[:] = 1.0
        elif f.axis < n:
            m[f.axis] = 1.0
        return m

    def _fault_bias(self, target: str, t: float, n: int) -> np.ndarray:
        out = np.zeros(n)
        for _, f in self._faults(target, "bias_step", t):
            out += f.magnitude * self._mask(f, n)
        return out

    def _fault_spikes(self, target: str, t: float, n: int) -> np.ndarray:
        out = np.zeros(n)
        for _, f in self._faults(target, "spike", t):
            if self._rng.uniform() < f.probability:
                out += f.magnitude * (1.0 if self._rng.uniform() < 0.5 else -1.0) * self._mask(f, n)
        return out

    def _fault_stuck(self, target: str, t: float, value):
        for i, f in self._faults(target, "stuck", t):
            if i not in self._stuck:
                self._stuck[i] = self._last_out.get(target, value)
            held = self._stuck[i]
            if np.ndim(value) == 0:
                value = held
            else:
                value = np.where(self._mask(f, len(value)) > 0, held, value)
        return value

    def _dropped(self, target: str, t: float) -> bool:
        return any(True for _ in self._faults(target, "dropout", t))


def _float_vector(values: Any) -> np.ndarray:
    """A 3-vector as a contiguous float64 array of shape (3,) (a float64 array's values unchanged, not copied)."""
    if type(values) is np.ndarray and values.dtype == np.float64 and values.flags.c_contiguous and values.ndim == 1:
        return values
    return np.ascontiguousarray(values, dtype=np.float64).reshape(3)


def _quantised(value: float, lsb: float, limit: float) -> float:
    """``value`` to the nearest multiple of ``lsb`` (ties to even), within +-``limit``: the value of
    ``np.minimum(np.maximum(np.round(value / lsb) * lsb, -limit), limit)``, the sign of a zero included."""
    r = value / lsb
    if not math.isfinite(r):
        return float(np.minimum(np.maximum(np.round(r) * lsb, -limit), limit))
    n = round(r)
    q = n * lsb if n else math.copysign(0.0, r) * lsb
    return min(max(q, -limit), limit)
