"""A push in flight, from the accelerometer: the velocity step of the readings no joint of the robot can make.

In flight the only external force on the robot is gravity, so the specific force at the COM is zero and the COM's
velocity is ballistic: what the specific force adds up to over a flight is a push. The IMU is not the COM,
though: the legs and the tail swing against the body, the springs ring after the lift-off, and the body point
moves by their reaction, by up to 0.7 g (measured: 4 m/s^2 for ~10 ms after a lift-off, 7 m/s^2 late in a short
flight's leg swing); integrated, that is a drift of +-0.05 m/s over a flight, as large as the step to be seen, and
the belief model does not know the springs' motion in flight to take it out. A push is an impulse: a 0.5 N s push
on the 5.4 kg robot is a 0.093 m/s step within one 2 ms tick, 46 m/s^2. So only the readings whose world-frame
specific force exceeds ``impulse_level_m_per_s2`` (well above the joints' 0.7 g, well below a push's) are
integrated: with the estimated pitch p (about +y, nose-down positive) and the EKF's z bias b_z,

    a_x =  cos(p) f_x + sin(p) (f_z - b_z),   a_z = -sin(p) f_x + cos(p) (f_z - b_z)      (no gravity: in flight
                                                                                            the specific force)

Saturation: the accelerometer reads at most its range per axis (+-5 g). A 1 N s push is a 0.19 m/s step, about
95 m/s^2 over the tick: the reading stops at 49 m/s^2, so the integral carries about half of it. The integral is
then a lower bound on the step (a clipped reading has the push's sign and at most its size);
:attr:`FlightVelocityChange.saturated_samples` counts the readings at the range so that a consumer knows the figure
is a bound, not an estimate. A push spread over many ticks below the level (a slow shove) is not seen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from kangaroo_pin.errors import check_range


@dataclass(frozen=True)
class FlightVelocityChange:
    """The velocity steps seen since the start [m/s] (world horizontal, forward positive; world vertical, up
    positive), how many readings they integrate and how many of those read at the accelerometer's range on either
    axis (each such one carries at most its share)."""

    dvx_m_per_s: float = 0.0
    dvz_m_per_s: float = 0.0
    samples: int = 0
    saturated_samples: int = 0

    @property
    def magnitude_m_per_s(self) -> float:
        """The norm of the step [m/s]."""
        return math.hypot(self.dvx_m_per_s, self.dvz_m_per_s)


class FlightVelocityIntegrator:
    """Integrates the flight's readings above the impulse level (module docstring). Mutable.

    Args:
        control_period_s: the time between samples [s] (each reading is the mean over one period).
        accel_range_m_per_s2: the accelerometer's range per axis [m/s^2]: a reading within ``1e-6`` relative of it
            counts as saturated.
        impulse_level_m_per_s2: a reading is a push's when the norm of its world-frame specific force is at least
            this [m/s^2].
    """

    def __init__(self, control_period_s: float, accel_range_m_per_s2: float, impulse_level_m_per_s2: float) -> None:
        check_range("control_period_s", control_period_s, 0.0, 0.1, "s", low_open=True)
        check_range("accel_range_m_per_s2", accel_range_m_per_s2, 0.0, 1e4, "m/s^2", low_open=True)
        check_range("impulse_level_m_per_s2", impulse_level_m_per_s2, 0.0, accel_range_m_per_s2, "m/s^2")
        self._dt = control_period_s
        self._range = accel_range_m_per_s2 * (1.0 - 1e-6)
        self._level = impulse_level_m_per_s2
        self.start()

    def start(self) -> None:
        """Start over (a flight begins, or a step was acted on): nothing seen."""
        self._dvx = self._dvz = 0.0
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
        c, s = math.cos(pitch_rad), math.sin(pitch_rad)
        fz = accel_z_m_per_s2 - bz
        ax, az = c * accel_x_m_per_s2 + s * fz, -s * accel_x_m_per_s2 + c * fz
        if math.hypot(ax, az) < self._level:
            return
        self._dvx += self._dt * ax
        self._dvz += self._dt * az
        self._n += 1
        if abs(accel_x_m_per_s2) >= self._range or abs(accel_z_m_per_s2) >= self._range:
            self._saturated += 1

    @property
    def change(self) -> FlightVelocityChange:
        """The steps seen so far (:class:`FlightVelocityChange`)."""
        return FlightVelocityChange(self._dvx, self._dvz, self._n, self._saturated)
