"""The IR range sensor's analog characteristic and the ADC that reads it (forward model and its inverse).

Sensor: Sharp GP2Y3A001K0F-like triangulating IR range sensor (PSD + IRED + signal processing), analog output,
4-30 cm, read through a 12-bit Microchip MCP3208 SAR ADC (Section IV of the paper).

Figures and where they come from (see docs/estimation.md for the full table):

* Measuring range 4-30 cm, measuring cycle 16.5 ms, output 0.4 V typ at 30 cm and a 2.25 V typ swing from 30 cm to
  4 cm (so about 2.65 V at 4 cm): Sharp GP2Y0A41SK0F datasheet (sheet OP13008EN), the analog 4-30 cm member of the
  family the GP2Y3A001K0F belongs to. The GP2Y3A001K0F datasheet itself was not in the reference corpus searched for
  this project; its range (4-30 cm) and analog output match, so its figures are taken as the same.
* Characteristic ``V = a / (d + b) + c`` with a = 0.1038 V m, b = 0, c = 0.055 V: Sharp's "typical values" fit as
  published by Phidgets for the 4-30 cm sensor, ``distance_cm = 2076 / (value - 11)`` with value = V / 5 V * 1000.
  It reproduces both datasheet points above (2.65 V at 4 cm, 0.40 V at 30 cm).
* Below 4 cm the real characteristic folds back (the output falls again as the target gets closer); modelled as a
  linear fall from V(4 cm) to 0 V at 0 m. Beyond 30 cm it keeps following the curve towards ``c`` (0.055 V at
  infinity), i.e. "no ground" reads as a very long, out-of-range distance.
* MCP3208: 12 bits, ideal transfer ``code = floor(4096 * V / Vref)`` clipped to 0..4095, DNL +/-1 LSB, INL +/-1 LSB
  (-B grade), up to 100 ksps at 5 V (Microchip DS21298). Vref = 5.0 V is an assumption (the paper does not say;
  the Sharp sensors run from 5 V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import ParameterError, check_range

ADC_BITS: int = 12
ADC_MAX_CODE: int = (1 << ADC_BITS) - 1  # 4095


@dataclass(frozen=True)
class AdcConfig:
    """MCP3208-like 12-bit SAR ADC.

    Attributes:
        vref_v: reference voltage [V] (full scale; assumption 5.0 V, MCP3208 accepts up to VDD = 5.5 V).
        inl_lsb: integral nonlinearity bound [LSB] (datasheet, -B grade; documented, not modelled: it is a fixed,
            calibratable curve, far below the sensor's own noise).
    """

    vref_v: float = 5.0
    inl_lsb: float = 1.0

    def __post_init__(self) -> None:
        check_range("AdcConfig.vref_v", self.vref_v, 0.25, 5.5, "V")
        check_range("AdcConfig.inl_lsb", self.inl_lsb, 0.0, 16.0, "LSB")

    @property
    def lsb_v(self) -> float:
        """One code step [V]."""
        return self.vref_v / (ADC_MAX_CODE + 1)


@dataclass(frozen=True)
class IrConfig:
    """GP2Y3A001K0F-like IR range sensor: range, analog curve, timing and noise.

    Attributes:
        range_min_m, range_max_m: the datasheet's measuring range [m] (4-30 cm).
        curve_a_v_m, curve_b_m, curve_c_v: characteristic ``V = a / (d + b) + c`` [V m], [m], [V].
        update_period_s: measuring cycle [s] (16.5 ms; the datasheet gives 16.5 +/- 3.7 ms between units).
        latency_s: time from the optical measurement to the reading the controller gets [s]. The output changes
            once per cycle and holds the previous cycle's measurement, so about one cycle plus settling: 20 ms
            (assumption built on the datasheet timing chart; the estimator uses the same figure).
        noise_v: output noise per reading [V] rms (assumption: the datasheet gives no noise figure; 10 mV is the
            order of the ripple users report; it gives about 2 mm at 15 cm).
    """

    range_min_m: float = 0.04
    range_max_m: float = 0.30
    curve_a_v_m: float = 0.1038
    curve_b_m: float = 0.0
    curve_c_v: float = 0.055
    update_period_s: float = 0.0165
    latency_s: float = 0.020
    noise_v: float = 0.010

    def __post_init__(self) -> None:
        check_range("IrConfig.range_min_m", self.range_min_m, 0.0, 1.0, "m", low_open=True)
        check_range("IrConfig.range_max_m", self.range_max_m, self.range_min_m, 10.0, "m", low_open=True)
        check_range("IrConfig.curve_a_v_m", self.curve_a_v_m, 0.0, 10.0, "V m", low_open=True)
        check_range("IrConfig.curve_b_m", self.curve_b_m, -0.5 * self.range_min_m, 1.0, "m")
        check_range("IrConfig.curve_c_v", self.curve_c_v, -1.0, 1.0, "V")
        check_range("IrConfig.update_period_s", self.update_period_s, 1e-4, 1.0, "s")
        check_range("IrConfig.latency_s", self.latency_s, 0.0, 0.5, "s")
        check_range("IrConfig.noise_v", self.noise_v, 0.0, 1.0, "V")

    @property
    def v_at_range_min(self) -> float:
        """Output at the near end of the range [V] (the curve's maximum)."""
        return self.curve_a_v_m / (self.range_min_m + self.curve_b_m) + self.curve_c_v

    @property
    def v_at_range_max(self) -> float:
        """Output at the far end of the range [V]."""
        return self.curve_a_v_m / (self.range_max_m + self.curve_b_m) + self.curve_c_v


def ir_voltage_from_distance(distance_m: float, cfg: IrConfig) -> float:
    """Noise-free sensor output [V] for a target at ``distance_m`` [m] (``inf``: no target, reads ``c``).

    Inside and beyond the range it follows ``a / (d + b) + c``; below ``range_min_m`` it folds back linearly to 0 V
    at 0 m, as the real sensor does (so a too-close target looks like a far one: the estimator's gate catches it).
    """
    d = float(distance_m)
    if math.isnan(d):
        raise ParameterError("ir_voltage_from_distance: distance is NaN")
    if d == math.inf:
        return cfg.curve_c_v
    if d < cfg.range_min_m:
        return cfg.v_at_range_min * max(d, 0.0) / cfg.range_min_m
    return cfg.curve_a_v_m / (d + cfg.curve_b_m) + cfg.curve_c_v


def ir_distance_from_voltage(voltage_v: float, cfg: IrConfig) -> float:
    """Inverse of the characteristic on its valid branch [m]; ``nan`` if the voltage is outside
    [V(range_max), V(range_min)] (the estimator rejects those readings)."""
    v = float(voltage_v)
    if not (cfg.v_at_range_max <= v <= cfg.v_at_range_min):
        return math.nan
    return cfg.curve_a_v_m / (v - cfg.curve_c_v) - cfg.curve_b_m


def ir_slope_v_per_m(distance_m: float, cfg: IrConfig) -> float:
    """dV/dd of the characteristic at ``distance_m`` [V/m] (negative on the valid branch)."""
    return -cfg.curve_a_v_m / (float(distance_m) + cfg.curve_b_m) ** 2


def adc_code_from_voltage(voltage_v: float, adc: AdcConfig) -> int:
    """Ideal 12-bit transfer: floor(4096 V / Vref), clipped to 0..4095."""
    code = math.floor(float(voltage_v) / adc.lsb_v)
    return int(min(max(code, 0), ADC_MAX_CODE))


def voltage_from_adc_code(code: int, adc: AdcConfig) -> float:
    """Mid-step voltage of a code [V] (the unbiased inverse of the floor transfer)."""
    return (float(code) + 0.5) * adc.lsb_v


def ir_distance_from_code(code: int, cfg: IrConfig, adc: AdcConfig) -> float:
    """Distance [m] a 12-bit code stands for; ``nan`` when the code is outside the sensor's valid range."""
    return ir_distance_from_voltage(voltage_from_adc_code(code, adc), cfg)


def ir_valid_code_range(cfg: IrConfig, adc: AdcConfig) -> tuple[int, int]:
    """Lowest and highest code whose mid-step voltage lies inside the valid branch (inclusive)."""
    lo = math.ceil(cfg.v_at_range_max / adc.lsb_v - 0.5)
    hi = math.floor(cfg.v_at_range_min / adc.lsb_v - 0.5)
    return int(max(lo, 0)), int(min(hi, ADC_MAX_CODE))


def ir_range_sigma_m(distance_m: float, cfg: IrConfig, adc: AdcConfig) -> float:
    """Standard deviation of one reading in distance [m] at ``distance_m``: output noise and ADC quantisation
    (LSB^2 / 12) mapped through the local slope of the characteristic."""
    var_v = cfg.noise_v**2 + adc.lsb_v**2 / 12.0
    return math.sqrt(var_v) / abs(ir_slope_v_per_m(distance_m, cfg))
