"""Compiled (numba) kernel of the sensor suite's fault-free IMU reading, next to its readable reference
(:meth:`kangaroo_pin.sim.sensors.SensorSuite._sample_imu_reference`, numpy on 3-vectors).

The kernel does the reference's IEEE operations in the same order on the same random draws: the biases' random
walk ``b + (0 + w z)`` (numpy's ``normal(0, w)`` is ``0 + w * standard_normal``), the reading
``(truth + b) + (0 + s z) + 0``, the quantisation ``rint(x / lsb) * lsb`` (numpy's ``round`` to 0 decimals is
``rint``) and the saturation of ``np.maximum`` / ``np.minimum`` (NaN kept). numba neither fuses nor reorders them,
so the readings are the reference's bit for bit (``tests/test_sim_sensors_fast.py``).
"""

from __future__ import annotations

import numba
import numpy as np

from kangaroo_pin import compile_notice

compile_notice.install()


@numba.njit(cache=True)
def _quantise(x: float, lsb: float, limit: float) -> float:
    q = np.rint(x / lsb) * lsb
    if q < -limit:  # np.maximum(q, -limit) and np.minimum(., limit), a NaN passed through
        q = -limit
    if q > limit:
        q = limit
    return q


@numba.njit(cache=True)
def imu_reading(
    z: np.ndarray,
    truth_gyro: np.ndarray,
    truth_accel: np.ndarray,
    bias: np.ndarray,
    walk_gyro: float,
    walk_accel: float,
    figures: np.ndarray,
    out: np.ndarray,
) -> None:
    """One IMU reading without faults.

    Args:
        z: (12,) standard normals: the gyro's and the accelerometer's bias walks, then their reading noises.
        truth_gyro, truth_accel: (3,) true rates [rad/s] and specific force [m/s^2], float64.
        bias: (2, 3) the gyro's and the accelerometer's biases, walked in place.
        walk_gyro, walk_accel: the walks' standard deviations over this tick [rad/s, m/s^2].
        figures: (6,) noise sigma, quantum and saturation of the gyro, then of the accelerometer.
        out: (2, 3) the gyro and accelerometer readings.
    """
    for s in range(2):
        truth = truth_gyro if s == 0 else truth_accel
        walk = walk_gyro if s == 0 else walk_accel
        sigma, lsb, limit = figures[3 * s], figures[3 * s + 1], figures[3 * s + 2]
        for i in range(3):
            b = bias[s, i] + (0.0 + walk * z[3 * s + i])
            bias[s, i] = b
            x = (truth[i] + b) + (0.0 + sigma * z[6 + 3 * s + i])
            out[s, i] = _quantise(x + 0.0, lsb, limit)
