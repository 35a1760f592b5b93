"""The sensors' specifications as the onboard software needs them: ranges, resolution, noise figures, rates.

These are datasheet figures (calibration), used by the estimator to weigh and gate readings and by the simulation
to generate them; the noise *simulation* (random draws, biases, faults) lives in :mod:`kangaroo_pin.sim.sensors`.

* IMU, Analog Devices ADIS16364-like (ADIS1636x/1640x family): gyro +/-300 deg/s, 0.05 deg/s/LSB, rate noise
  density 0.044 deg/s/sqrt(Hz) over a 330 Hz bandwidth (0.8 deg/s rms per reading), initial bias error 3 deg/s (1
  sigma), in-run bias stability 0.007 deg/s; accelerometer +/-5 g, 1 mg/LSB, noise density 0.27 mg/sqrt(Hz)
  (about 5 mg rms per reading), in-run bias stability 0.1 mg. The family figures for the gyro (0.05 deg/s/sqrt(Hz),
  330 Hz, 3 deg/s, 0.007 deg/s) are quoted from the ADIS16405 datasheet in an Analog Devices EngineerZone thread
  (ez.analog.com thread 13821); the ADIS16364 figures (0.044, +/-5 g, 0.27 mg/sqrt(Hz), 8 mg initial accel bias) are
  from its datasheet as recalled, not re-checked against the document here. The robot reads it at 500 Hz.
* IR range sensors and their ADC: :mod:`kangaroo_pin.robot.ir_sensor`.
* Encoders: ``counts_per_rev`` at the joint (default 66 000: a 500-line quadrature encoder on the motor, x4, behind
  the drives' 33:1 gearhead, :mod:`kangaroo_pin.robot.drives`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from kangaroo_pin.errors import ParameterError, check_range
from kangaroo_pin.robot.conventions import STANDARD_GRAVITY_M_PER_S2
from kangaroo_pin.robot.ir_sensor import AdcConfig, IrConfig

ENCODER_LINES = 500  # the motors' encoder, lines per motor revolution (quadrature: 4 counts a line)
GEARHEAD_RATIO = 33  # the drives' GP 32 C gearhead (DriveConfig.gear_ratio), motor turns per joint turn

_DEG = math.pi / 180.0
_MG = 1e-3 * STANDARD_GRAVITY_M_PER_S2


@dataclass(frozen=True)
class ImuConfig:
    """ADIS16364-like 6-axis IMU. Per-reading noise std = noise density * sqrt(bandwidth).

    Attributes:
        sample_period_s: period at which the robot reads it [s] (500 Hz; the part samples internally at 819.2 Hz).
        bandwidth_hz: sensor noise bandwidth [Hz] (330 Hz).
        gyro_range_rad_per_s: saturation [rad/s] (+/-300 deg/s).
        gyro_noise_density_rad_per_s_rthz: rate noise density [rad/s/sqrt(Hz)] (0.044 deg/s/sqrt(Hz)).
        gyro_lsb_rad_per_s: output resolution [rad/s] (0.05 deg/s).
        gyro_initial_bias_std_rad_per_s: turn-on bias spread, 1 sigma [rad/s] (3 deg/s).
        gyro_bias_random_walk_rad_per_s_rts: bias random walk [rad/s/sqrt(s)]; derived from the in-run bias
            stability 0.007 deg/s reached over ~100 s: 0.0007 deg/s/sqrt(s).
        accel_range_m_per_s2: saturation [m/s^2] (+/-5 g).
        accel_noise_density_m_per_s2_rthz: [m/s^2/sqrt(Hz)] (0.27 mg/sqrt(Hz)).
        accel_lsb_m_per_s2: output resolution [m/s^2] (1 mg).
        accel_initial_bias_std_m_per_s2: turn-on bias spread, 1 sigma [m/s^2] (8 mg).
        accel_bias_random_walk_m_per_s2_rts: [m/s^2/sqrt(s)]; from the 0.1 mg in-run stability over ~100 s.
    """

    sample_period_s: float = 0.002
    bandwidth_hz: float = 330.0
    gyro_range_rad_per_s: float = 300.0 * _DEG
    gyro_noise_density_rad_per_s_rthz: float = 0.044 * _DEG
    gyro_lsb_rad_per_s: float = 0.05 * _DEG
    gyro_initial_bias_std_rad_per_s: float = 3.0 * _DEG
    gyro_bias_random_walk_rad_per_s_rts: float = 0.0007 * _DEG
    accel_range_m_per_s2: float = 5.0 * STANDARD_GRAVITY_M_PER_S2
    accel_noise_density_m_per_s2_rthz: float = 0.27 * _MG
    accel_lsb_m_per_s2: float = 1.0 * _MG
    accel_initial_bias_std_m_per_s2: float = 8.0 * _MG
    accel_bias_random_walk_m_per_s2_rts: float = 0.01 * _MG

    def __post_init__(self) -> None:
        check_range("ImuConfig.sample_period_s", self.sample_period_s, 1e-5, 1.0, "s")
        check_range("ImuConfig.bandwidth_hz", self.bandwidth_hz, 0.0, 1e5, "Hz", low_open=True)
        for name in ("gyro_range_rad_per_s", "accel_range_m_per_s2"):
            check_range(f"ImuConfig.{name}", getattr(self, name), 0.0, 1e4, low_open=True)
        for name in (
            "gyro_noise_density_rad_per_s_rthz",
            "gyro_lsb_rad_per_s",
            "gyro_initial_bias_std_rad_per_s",
            "gyro_bias_random_walk_rad_per_s_rts",
            "accel_noise_density_m_per_s2_rthz",
            "accel_lsb_m_per_s2",
            "accel_initial_bias_std_m_per_s2",
            "accel_bias_random_walk_m_per_s2_rts",
        ):
            check_range(f"ImuConfig.{name}", getattr(self, name), 0.0, 100.0)

    @property
    def gyro_sigma_rad_per_s(self) -> float:
        """Noise std of one gyro reading [rad/s] (density * sqrt(bandwidth))."""
        return self.gyro_noise_density_rad_per_s_rthz * math.sqrt(self.bandwidth_hz)

    @property
    def accel_sigma_m_per_s2(self) -> float:
        """Noise std of one accelerometer reading [m/s^2]."""
        return self.accel_noise_density_m_per_s2_rthz * math.sqrt(self.bandwidth_hz)


@dataclass(frozen=True)
class EncoderConfig:
    """Incremental joint encoders (hips and tail), read every tick.

    Attributes:
        counts_per_rev: counts per joint revolution (quadrature counts times gear ratio).
        sample_period_s: read period [s].
    """

    counts_per_rev: int = ENCODER_LINES * 4 * GEARHEAD_RATIO
    sample_period_s: float = 0.002

    def __post_init__(self) -> None:
        check_range("EncoderConfig.counts_per_rev", self.counts_per_rev, 1, 1e9)
        check_range("EncoderConfig.sample_period_s", self.sample_period_s, 1e-5, 1.0, "s")

    @property
    def resolution_rad(self) -> float:
        return 2.0 * math.pi / self.counts_per_rev


@dataclass(frozen=True)
class SensorSpecs:
    """Every sensor of the robot as the onboard software knows it (both IR sensors share ``ir``).

    Attributes:
        imu, ir, adc, encoders: the sensors' specifications.
    """

    imu: ImuConfig = field(default_factory=ImuConfig)
    ir: IrConfig = field(default_factory=IrConfig)
    adc: AdcConfig = field(default_factory=AdcConfig)
    encoders: EncoderConfig = field(default_factory=EncoderConfig)

    def __post_init__(self) -> None:
        for name, kind in (("imu", ImuConfig), ("ir", IrConfig), ("adc", AdcConfig), ("encoders", EncoderConfig)):
            if not isinstance(getattr(self, name), kind):
                raise ParameterError(f"SensorSpecs.{name} must be a {kind.__name__}; got {type(getattr(self, name))}")

    def specs(self) -> SensorSpecs:
        """The plain specifications (a subclass that adds simulation settings returns only these)."""
        return SensorSpecs(self.imu, self.ir, self.adc, self.encoders)
