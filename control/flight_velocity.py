"""The change of the horizontal velocity over one flight, from the accelerometer.

In flight the only external force on the robot is gravity, so the accelerometer's specific force at the COM is
zero and its horizontal velocity constant: what the specific force integrates to over a flight is a push (or an
error). The IMU is not the COM: the legs and the tail swing against the body, and the body point moves by their
reaction. The IMU's horizontal acceleration in the world, with the estimated pitch p (about +y, nose-down
positive) and the EKF's z bias b_z,

    a_x = cos(p) f_x + sin(p) (f_z - b_z)            (gravity has no horizontal part)

integrates to the IMU's horizontal velocity change since the flight's start; the COM's is that plus the change of
the COM's velocity relative to the IMU (from the joint and pitch rates,
:meth:`~kangaroo_pin.control.belief.BeliefModel.com_forward_speed`), which the caller adds.

Saturation: the accelerometer reads at most its range per axis (+-5 g). A 1 N s push on the 5.4 kg robot is a
0.19 m/s step, delivered within one 2 ms tick, about 95 m/s^2: the reading stops at 49 m/s^2, so the integral
carries about half of that step. The integral is then a lower bound on the push's magnitude (the clipped reading
has the push's sign and at most its size); :attr:`FlightVelocityChange.saturated_samples` counts the readings at
the range so that a consumer knows the figure is a bound, not an estimate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import check_range


@dataclass(frozen=True)
class FlightVelocityChange:
    """The IMU's horizontal velocity change since the flight began [m/s], the samples it integrates and how many of
    them read at the accelerometer's range on either axis (each such one carries at most its share)."""

    imu_dvx_m_per_s: float
    samples: int
    saturated_samples: int


class FlightVelocityIntegrator:
    """Integrates the world-horizontal specific force of the IMU over one flight (module docstring). Mutable.

    Args:
        control_period_s: the time between samples [s] (each reading is the mean over one period).
        accel_range_m_per_s2: the accelerometer's range per axis [m/s^2]: a reading within ``1e-6`` relative of it
            counts as saturated.
    """

    def __init__(self, control_period_s: float, accel_range_m_per_s2: float) -> None:
        check_range("control_period_s", control_period_s, 0.0, 0.1, "s", low_open=True)
        check_range("accel_range_m_per_s2", accel_range_m_per_s2, 0.0, 1e4, "m/s^2", low_open=True)
        self._dt = control_period_s
        self._range = accel_range_m_per_s2 * (1.0 - 1e-6)
        self.start()

    def start(self) -> None:
        """A flight begins: the change is zero."""
        self._dvx = 0.0
        self._n = 0
        self._saturated = 0

    def add(
        self, pitch_rad: float, accel_x_m_per_s2: float, accel_z_m_per_s2: float, accel_bias_z_m_per_s2: float = 0.0
    ) -> None:
        """One flight tick: the estimated pitch [rad] and the accelerometer's specific force in the IMU frame
        (x forward, z up) [m/s^2] with the EKF's z bias (ignored when not finite); a non-finite pitch or reading
        is skipped."""
        if not (math.isfinite(pitch_rad) and math.isfinite(accel_x_m_per_s2) and math.isfinite(accel_z_m_per_s2)):
            return
        bz = accel_bias_z_m_per_s2 if math.isfinite(accel_bias_z_m_per_s2) else 0.0
        self._dvx += self._dt * (math.cos(pitch_rad) * accel_x_m_per_s2 + math.sin(pitch_rad) * (accel_z_m_per_s2 - bz))
        self._n += 1
        if abs(accel_x_m_per_s2) >= self._range or abs(accel_z_m_per_s2) >= self._range:
            self._saturated += 1

    @property
    def change(self) -> FlightVelocityChange:
        """The integral so far (:class:`FlightVelocityChange`)."""
        return FlightVelocityChange(self._dvx, self._n, self._saturated)
