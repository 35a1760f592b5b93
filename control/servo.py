"""Joint servo: PD feedback plus feedforward torque, turned into a motor voltage through the drive's model.

The controller knows each drive from its datasheet (:class:`~kangaroo_pin.robot.drives.MotorParams`, the same
type the plant uses, but the controller's own copy: a mismatch is possible and tested). Voltage for a torque:

    i = tau / (eta N k_t),   V = R i + k_e N qdot   (k_e = k_t in SI),   clipped to the supply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kangaroo_pin.errors import check_range
from kangaroo_pin.robot.drives import MotorParams


@dataclass(frozen=True)
class ServoGains:
    """PD gains of one joint: torque per angle error [N m/rad] and per rate error [N m s/rad]."""

    kp_nm_per_rad: float
    kd_nms_per_rad: float

    def __post_init__(self) -> None:
        check_range("kp_nm_per_rad", self.kp_nm_per_rad, 0.0, 1e4)
        check_range("kd_nms_per_rad", self.kd_nms_per_rad, 0.0, 1e3)


def voltage_for_torque(motor: MotorParams, torque_nm: float, joint_rate_rad_per_s: float) -> float:
    """Terminal voltage that makes the drive deliver ``torque_nm`` at ``joint_rate_rad_per_s`` [V] (clipped)."""
    n_kt = motor.gear_ratio * motor.torque_constant_nm_per_a
    i = torque_nm / (motor.gear_efficiency * n_kt)
    i = min(max(i, -motor.current_limit_a), motor.current_limit_a)
    v = motor.terminal_resistance_ohm * i + n_kt * joint_rate_rad_per_s
    return min(max(v, -motor.supply_voltage_v), motor.supply_voltage_v)


def torque_limits(motor: MotorParams, joint_rate_rad_per_s: float) -> tuple[float, float]:
    """(min, max) joint torque the drive can deliver now [N m]: supply voltage and current limit."""
    n_kt = motor.gear_ratio * motor.torque_constant_nm_per_a
    k = motor.gear_efficiency * n_kt
    i_hi = (motor.supply_voltage_v - n_kt * joint_rate_rad_per_s) / motor.terminal_resistance_ohm
    i_lo = (-motor.supply_voltage_v - n_kt * joint_rate_rad_per_s) / motor.terminal_resistance_ohm
    i_hi = min(i_hi, motor.current_limit_a)
    i_lo = max(i_lo, -motor.current_limit_a)
    return k * i_lo, k * i_hi


class RateEstimator:
    """Joint rates from encoder angles: the difference over the tick, unfiltered [rad/s].

    (A low-pass on it was measured worse, docs/control.md: with the drives' back-EMF every rad/s of rate error is
    0.84 N m of torque error, so a lagging rate acts as hidden damping.)

    ``rate`` is the array of the last rates, ``rate_values`` the same as a tuple of floats (the controller's
    arithmetic on plain floats: the same IEEE operations as numpy's element-wise ones).
    """

    def __init__(self, n: int) -> None:
        self._prev: tuple[float, ...] | None = None
        self._t: float | None = None
        self.rate = np.zeros(n)
        self.rate_values: tuple[float, ...] = (0.0,) * n

    def update(self, t_s: float, angles_rad: np.ndarray | tuple[float, ...]) -> np.ndarray:
        """The rates after encoder angles ``angles_rad`` [rad] read at ``t_s`` [s] (unchanged on the first sample
        or a non-increasing time)."""
        return self.update_values(t_s, tuple(np.asarray(angles_rad, dtype=float).ravel().tolist()))

    def update_values(self, t_s: float, angles_rad: tuple[float, ...]) -> np.ndarray:
        """:meth:`update` on a tuple of floats [rad] (no conversion)."""
        prev, t_prev = self._prev, self._t
        if prev is not None and t_prev is not None and t_s > t_prev:
            dt = t_s - t_prev
            self.rate_values = tuple([(a - p) / dt for a, p in zip(angles_rad, prev, strict=True)])
            self.rate = np.array(self.rate_values)
        self._prev = angles_rad
        self._t = t_s
        return self.rate
