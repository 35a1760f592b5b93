"""Configuration of the pitch EKF: what it believes about the sensors, its tuning, and when it trusts what.

Everything is fixed at construction (frozen dataclass, validated in ``__post_init__``); the filter is built
complete from it in one call: ``PitchEkf(PitchEkfConfig(...))``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.robot.conventions import GRAVITY_M_PER_S2
from kangaroo_pin.robot.conventions import STANDARD_GRAVITY_M_PER_S2 as STANDARD_GRAVITY
from kangaroo_pin.robot.ir_sensor import ir_range_sigma_m
from kangaroo_pin.robot.sensor_specs import SensorSpecs

_DEG = math.pi / 180.0

#: scipy.stats' quantiles at the default probabilities, to the last bit (tests/test_estimation_ekf.py holds them to
#: scipy): a process that keeps the defaults never imports scipy.stats (1-3 s of start-up); the stdlib's
#: ``statistics.NormalDist`` differs from scipy in the last digits, so it is no replacement.
SCIPY_QUANTILES: dict[tuple[str, float], float] = {
    ("chi2_1dof", 0.99999): 19.511420964666268,  # chi2.ppf(0.99999, 1)
    ("normal_two_sided", 0.9999): 3.8905918864131204,  # norm.ppf(0.5 + 0.5 * 0.9999)
}

#: State order of the EKF.
STATE_NAMES: tuple[str, ...] = (
    "pitch_rad",
    "gyro_bias_rad_per_s",
    "height_m",
    "vertical_velocity_m_per_s",
    "accel_bias_z_m_per_s2",
)
N_STATES: int = len(STATE_NAMES)


@dataclass(frozen=True)
class PitchEkfConfig:
    """Pitch EKF configuration. Units in the names; every default is documented in docs/estimation.md.

    Sensor knowledge:
        sensors: the sensors' specifications the filter reads (datasheet figures: noise, ranges, IR curve, ADC,
            latency).
        gravity_m_per_s2: the gravity the IMU lives in (default the project's world, 9.81, as the plant and the
            R-SLIP template; set the local value on hardware). The datasheets' unit ``g`` (9.80665) is a different
            constant: it only scales the IMU's ranges and noise.

    Initial estimate (mean and 1-sigma):
        initial_pitch_rad / initial_pitch_std_rad, initial_height_m / initial_height_std_m (IMU origin above the
        ground), initial_vertical_velocity_m_per_s / initial_vertical_velocity_std_m_per_s,
        initial_gyro_bias_rad_per_s (std: the IMU's turn-on bias spread), initial_accel_bias_z_m_per_s2 (std: the
        accelerometer's turn-on spread).

    Process noise (tuning):
        gyro_bias_random_walk_rad_per_s_rts: the filter's gyro bias random walk [rad/s/sqrt(s)]. Deliberately far
            above the datasheet's in-run stability (0.0007 deg/s/sqrt(s)) so that bias changes the datasheet does
            not cover (temperature, shocks at touchdown, g-sensitivity) are tracked in about a second.
        accel_bias_random_walk_m_per_s2_rts: the filter's accelerometer z bias random walk [m/s^2/sqrt(s)].
        vertical_accel_extra_std_m_per_s2: extra white acceleration noise on the vertical channel [m/s^2]: the
            500 Hz readings sample a touchdown spike that rises in a few ms, so integrating them misses part of it
            (also body flex, the IMU not exactly at the rigid body's point).

    Measurements:
        gate_probability: chi-square gate; an innovation with NIS above chi2.ppf(gate_probability, 1) is rejected.
        history_s: how far back a delayed measurement may reach [s] (must exceed the IR latency).
        ir_sigma_floor_m: floor on an IR reading's std [m] (curve/reflectance mismatch not in the noise model).
        ir_ground_std_m: the ground's height under a beam's spot off the flat ground the IR model assumes, as a
            std [m], added to each reading's variance (:meth:`ir_variance_m2`). The pair's pitch is measured
            against the ground between the two spots (0.36 m apart), so on uneven ground a reading carries the
            ground's shape as well as the body's pitch; 0 models a flat floor. The default, 8 mm, was chosen on
            tuning seeds (4, 8 and 12 mm tried) for ground of up to 10 mm amplitude (docs/control.md, "The IR pair
            on uneven ground").

    Accelerometer (gravity direction) update: only when quasi-static, i.e. over the last ``static_window_s``
    every |f| is within ``static_accel_tolerance_m_per_s2`` of g, the gyro's spread (std) stays under
    ``static_gyro_std_rad_per_s`` and its bias-corrected mean under ``static_rate_max_rad_per_s`` (plus three
    sigma of the bias estimate); then at most every ``accel_update_period_s`` the window-mean specific force gives
    pitch = atan2(-f_x, f_z) with std ``accel_pitch_std_rad``.

    Phase flag (from the accelerometer): flight when |f| < ``flight_accel_threshold_m_per_s2`` for
    ``flight_min_samples`` readings in a row, contact otherwise; an axis within ``saturation_fraction`` of the
    range marks the reading saturated and adds ``saturation_accel_std_m_per_s2`` to the vertical channel's noise.

    Plausibility (estimation/plausibility.py):
        full_scale_margin: a reading more than this fraction beyond the IMU's datasheet range is impossible for the
            part (it clips at its range) and is refused.
        frozen_false_alarm_probability: a sensor whose exact repeats are less likely than this for a working one is
            frozen (0 switches the detection off, e.g. for noise-free synthetic inputs).

    Faults:
        missing_gyro_std_rad_per_s, missing_rate_correlation_s: while the IMU is missing (absent, refused, frozen) the
            pitch rate is modelled as a Gauss-Markov process of this stationary std and correlation time started at
            the last good reading: the rate input decays from it as exp(-t/tau) and the pitch variance grows as the
            integrated process's, 2 sigma^2 tau (1 - exp(-t/tau))^2 per second (a dropout of one tick costs almost
            nothing, a long one opens the pitch up honestly). The same figure is the extra gyro noise of a
            saturated reading.
        missing_accel_std_m_per_s2, missing_accel_correlation_s: the same model for the vertical acceleration
            (decaying towards "no acceleration": the stride's mean).
        missing_rate_window_s: while the IMU is missing, the reported pitch rate is the slope of the pitch estimate
            (the IR sensors' information) over this window [s].
        reacquire_after_rejections: when both IR sensors' readings fail the gate this many times in a row each, the
            filter (not both sensors) is wrong: it re-initialises pitch and height from the two sensors' latest
            ranges with the ``reacquire_*`` standard deviations (or, without a recent pair, opens its covariance by
            them).
        ir_inconsistent_after / ir_consistent_after: one IR sensor failing the gate this many times in a row while
            the other passes is marked inconsistent (not used), and used again after passing this many in a row.
        ir_inconsistent_retest_s: a sensor inconsistent this long [s] (and not frozen) makes the filter re-initialise
            from the pair, in case the filter and not the sensor was wrong (doubling after each re-test that the
            sensor fails again).
        ir_pair_max_age_s: the two sensors' readings used for a re-initialisation are at most this old [s].
        bias_fault_window: number of IR innovations in the bias-step detector's window: when the pitch-weighted
            sum of their normalised innovations leaves its two-sided ``bias_fault_probability`` bound (a bias step
            makes the pitch error ramp, so the innovations lean one way), the gyro bias and pitch variances get
            ``bias_fault_inflation_std_rad_per_s`` and ``bias_fault_pitch_inflation_std_rad`` squared added.
        max_dt_s: the longest step between sample stamps taken without suspicion (a few lost samples) [s]; a
            longer one, a backward one or an equal one goes to the clock's arbitration (estimation/clock.py): a
            duplicate is refused, a suspect stamp is used at the old clock's next tick until the next sample says
            whether it was a glitch or a real gap.
        clock_tolerance_fraction: how far from the period (as a fraction of it) a step may be and continue a clock.

    Health (estimation/health.py):
        degraded_pitch_std_rad / lost_pitch_std_rad: pitch standard deviation above which the estimate is degraded
            / lost; health_hold_s: how long a reason stays active after its condition was last met [s].
    """

    sensors: SensorSpecs = field(default_factory=SensorSpecs)
    gravity_m_per_s2: float = GRAVITY_M_PER_S2

    initial_pitch_rad: float = 0.0
    initial_pitch_std_rad: float = 10.0 * _DEG
    initial_height_m: float = 0.15
    initial_height_std_m: float = 0.10
    initial_vertical_velocity_m_per_s: float = 0.0
    initial_vertical_velocity_std_m_per_s: float = 0.5
    initial_gyro_bias_rad_per_s: float = 0.0
    initial_accel_bias_z_m_per_s2: float = 0.0

    gyro_bias_random_walk_rad_per_s_rts: float = 0.5 * _DEG
    accel_bias_random_walk_m_per_s2_rts: float = 0.01
    vertical_accel_extra_std_m_per_s2: float = 0.1

    gate_probability: float = 0.99999
    history_s: float = 0.06
    ir_sigma_floor_m: float = 0.0005
    ir_ground_std_m: float = 0.008

    static_window_s: float = 0.1
    static_accel_tolerance_m_per_s2: float = 0.3
    static_gyro_std_rad_per_s: float = 0.05
    static_rate_max_rad_per_s: float = 0.03
    accel_update_period_s: float = 0.04
    accel_pitch_std_rad: float = 0.01

    flight_accel_threshold_m_per_s2: float = 0.35 * STANDARD_GRAVITY
    flight_min_samples: int = 3
    saturation_fraction: float = 0.98
    saturation_accel_std_m_per_s2: float = 3.0 * STANDARD_GRAVITY

    full_scale_margin: float = 0.1
    frozen_false_alarm_probability: float = 1e-9

    missing_gyro_std_rad_per_s: float = 1.0
    missing_rate_correlation_s: float = 0.05
    missing_accel_std_m_per_s2: float = 2.0 * STANDARD_GRAVITY
    missing_accel_correlation_s: float = 0.05
    missing_rate_window_s: float = 0.04
    reacquire_after_rejections: int = 6
    ir_inconsistent_after: int = 5
    ir_consistent_after: int = 3
    ir_inconsistent_retest_s: float = 0.2
    ir_pair_max_age_s: float = 0.04
    reacquire_pitch_std_rad: float = 3.0 * _DEG
    reacquire_height_std_m: float = 0.03
    reacquire_velocity_std_m_per_s: float = 0.3
    bias_fault_window: int = 24
    bias_fault_probability: float = 0.9999
    bias_fault_inflation_std_rad_per_s: float = 2.0 * _DEG
    bias_fault_pitch_inflation_std_rad: float = 0.5 * _DEG
    max_dt_s: float = 0.02
    clock_tolerance_fraction: float = 0.25

    degraded_pitch_std_rad: float = 2.0 * _DEG
    lost_pitch_std_rad: float = 10.0 * _DEG
    health_hold_s: float = 0.1

    def __post_init__(self) -> None:
        if not isinstance(self.sensors, SensorSpecs):
            raise ParameterError(f"PitchEkfConfig.sensors must be a SensorSpecs; got {type(self.sensors)}")
        # the filter knows the sensors' specifications only (a simulated suite's fault schedule is not its business)
        object.__setattr__(self, "sensors", self.sensors.specs())
        check_range("gravity_m_per_s2", self.gravity_m_per_s2, 0.0, 100.0, "m/s^2", low_open=True)
        check_range(
            "initial_pitch_rad", self.initial_pitch_rad, -math.pi / 2, math.pi / 2, "rad", low_open=True, high_open=True
        )
        check_range("initial_height_m", self.initial_height_m, 0.0, 10.0, "m")
        check_range("initial_vertical_velocity_m_per_s", self.initial_vertical_velocity_m_per_s, -20, 20, "m/s")
        check_range("initial_gyro_bias_rad_per_s", self.initial_gyro_bias_rad_per_s, -1.0, 1.0, "rad/s")
        check_range("initial_accel_bias_z_m_per_s2", self.initial_accel_bias_z_m_per_s2, -5.0, 5.0, "m/s^2")
        for name in ("initial_pitch_std_rad", "initial_height_std_m", "initial_vertical_velocity_std_m_per_s"):
            check_range(name, getattr(self, name), 0.0, 100.0, low_open=True)
        for name in (
            "gyro_bias_random_walk_rad_per_s_rts",
            "accel_bias_random_walk_m_per_s2_rts",
            "vertical_accel_extra_std_m_per_s2",
            "ir_sigma_floor_m",
            "ir_ground_std_m",
            "missing_gyro_std_rad_per_s",
            "missing_accel_std_m_per_s2",
            "saturation_accel_std_m_per_s2",
            "reacquire_pitch_std_rad",
            "reacquire_height_std_m",
            "reacquire_velocity_std_m_per_s",
            "bias_fault_inflation_std_rad_per_s",
            "bias_fault_pitch_inflation_std_rad",
        ):
            check_range(name, getattr(self, name), 0.0, 1e3)
        check_range("gate_probability", self.gate_probability, 0.5, 1.0, high_open=True)
        check_range("bias_fault_probability", self.bias_fault_probability, 0.5, 1.0, high_open=True)
        check_range(
            "history_s", self.history_s, self.sensors.ir.latency_s + 2 * self.sensors.imu.sample_period_s, 5.0, "s"
        )
        check_range("static_window_s", self.static_window_s, 0.0, 10.0, "s", low_open=True)
        check_range("static_accel_tolerance_m_per_s2", self.static_accel_tolerance_m_per_s2, 0.0, 100.0)
        check_range("static_gyro_std_rad_per_s", self.static_gyro_std_rad_per_s, 0.0, 10.0)
        check_range("static_rate_max_rad_per_s", self.static_rate_max_rad_per_s, 0.0, 10.0)
        check_range("accel_update_period_s", self.accel_update_period_s, 0.0, 10.0, "s")
        check_range("accel_pitch_std_rad", self.accel_pitch_std_rad, 0.0, 1.0, "rad", low_open=True)
        check_range("flight_accel_threshold_m_per_s2", self.flight_accel_threshold_m_per_s2, 0.0, 100.0)
        check_range("flight_min_samples", self.flight_min_samples, 1, 1000)
        check_range("saturation_fraction", self.saturation_fraction, 0.5, 1.0)
        check_range("reacquire_after_rejections", self.reacquire_after_rejections, 1, 10_000)
        check_range("bias_fault_window", self.bias_fault_window, 2, 10_000)
        check_range("max_dt_s", self.max_dt_s, 2 * self.tick_s, 10.0, "s")
        check_range("clock_tolerance_fraction", self.clock_tolerance_fraction, 0.0, 0.5, high_open=True)
        check_range("full_scale_margin", self.full_scale_margin, 0.0, 10.0)
        check_range("frozen_false_alarm_probability", self.frozen_false_alarm_probability, 0.0, 0.1)
        for name in (
            "missing_rate_correlation_s",
            "missing_accel_correlation_s",
            "missing_rate_window_s",
            "ir_inconsistent_retest_s",
            "ir_pair_max_age_s",
        ):
            check_range(name, getattr(self, name), 0.0, 10.0, "s", low_open=True)
        check_range("ir_inconsistent_after", self.ir_inconsistent_after, 1, 10_000)
        check_range("ir_consistent_after", self.ir_consistent_after, 1, 10_000)
        check_range("degraded_pitch_std_rad", self.degraded_pitch_std_rad, 0.0, 1.0, "rad", low_open=True)
        check_range("lost_pitch_std_rad", self.lost_pitch_std_rad, self.degraded_pitch_std_rad, 3.0, "rad")
        check_range("health_hold_s", self.health_hold_s, 0.0, 10.0, "s")

    # ------------------------------------------------------------------ derived figures
    @property
    def gate_nis(self) -> float:
        """NIS threshold of the one-dimensional chi-square gate (scipy's ``chi2.ppf(gate_probability, 1)``)."""
        known = SCIPY_QUANTILES.get(("chi2_1dof", self.gate_probability))
        if known is not None:
            return known
        from scipy.stats import chi2  # here, not at the top: scipy.stats is 1-3 s of a process's start-up

        return float(chi2.ppf(self.gate_probability, 1))

    @property
    def bias_fault_z(self) -> float:
        """Two-sided normal bound of the bias-step detector's statistic (``norm.ppf(0.5 + p / 2)``)."""
        known = SCIPY_QUANTILES.get(("normal_two_sided", self.bias_fault_probability))
        if known is not None:
            return known
        from scipy.stats import norm  # here, not at the top: see gate_nis

        return float(norm.ppf(0.5 + 0.5 * self.bias_fault_probability))

    @property
    def tick_s(self) -> float:
        """Nominal sample period [s] (the IMU's read period)."""
        return self.sensors.imu.sample_period_s

    def ir_variance_m2(self, predicted_range_m: float) -> float:
        """The variance [m^2] of an IR reading whose predicted range is ``predicted_range_m`` [m]: the sensor's
        (output noise and ADC quantisation at that range, :func:`~kangaroo_pin.robot.ir_sensor.ir_range_sigma_m`,
        floored at ``ir_sigma_floor_m``) plus the ground's unevenness (``ir_ground_std_m``)."""
        sensor_std = max(
            ir_range_sigma_m(max(predicted_range_m, 1e-3), self.sensors.ir, self.sensors.adc), self.ir_sigma_floor_m
        )
        return sensor_std * sensor_std + self.ir_ground_std_m * self.ir_ground_std_m

    @classmethod
    def matched_to(cls, sensors: SensorSpecs, **overrides) -> PitchEkfConfig:
        """A config whose sensor knowledge is ``sensors`` (e.g. the simulation's), other fields default or as
        given."""
        return cls(sensors=sensors, **overrides)
