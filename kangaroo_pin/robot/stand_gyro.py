"""The gyro's readings with the robot held still on its stand, across the wire: for the 3-D controller's
calibration of the gyro's bias before a run.

In process the simulated backend gives them itself (:meth:`kangaroo_pin.sim.backend_sim.SimBackend.gyro_at_rest`).
A board has no such call: the robot stands on its stand (the reset's ``stand`` flag, the episode homing uses) and
streams its sensor packets as in any episode while the stack sends 0 V; the gyro's readings of those packets are
the bias plus the noise (the body is held: its true rate is zero). :func:`gyro_at_rest_on_stand` runs that episode
and returns the readings; the run's :class:`~kangaroo_pin.robot.network_backend.NetworkBackend` then hands them to
the runner's calibration (``NetworkBackend.gyro_rest_readings``). On ``kangaroo robot-sim`` the stand episode draws
the same turn-on bias from the seed as the run's episode, and the bias walks over the stand's length as on a robot.
"""

from __future__ import annotations

import math

import numpy as np

from kangaroo_pin.errors import LinkError, ParameterError
from kangaroo_pin.robot.network_backend import NetworkBackend, parse_udp_url
from kangaroo_pin.robot.samples import MotorCommand

__all__ = ["gyro_at_rest_on_stand"]


def gyro_at_rest_on_stand(
    url: str, seed: int, duration_s: float, *, config_json: str = "", control_period_s: float = 0.002
) -> np.ndarray:
    """The gyro's readings (n, 3) [rad/s] over ``duration_s`` [s] of a stand episode of the board at ``url``
    (``udp://HOST:PORT``) reset with ``seed`` and ``config_json`` (the experiment, read by a simulated board); one
    reading per new IMU sample (a sample lost on the link is simply missing). LinkError if the board does not
    answer or gives fewer than two readings."""
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ParameterError(f"the stand's duration must be a positive time [s]; got {duration_s!r}")
    host, port = parse_udp_url(url)
    backend = NetworkBackend(
        host, port, control_period_s=control_period_s, config_json=config_json, stand=True, step_timeout_s=0.5
    )
    readings: list[np.ndarray] = []
    try:
        sample = backend.reset(seed)
        t_end, t_last = sample.t_s + duration_s, -math.inf
        while sample.t_s < t_end:
            sample = backend.step(MotorCommand())
            imu = sample.imu
            if imu is not None and imu.t_s > t_last:
                readings.append(np.asarray(imu.gyro_rad_per_s, dtype=float))
                t_last = imu.t_s
    finally:
        backend.close()
    if len(readings) < 2:
        raise LinkError(f"the stand at {url} gave {len(readings)} gyro readings in {duration_s:g} s; at least 2 needed")
    return np.array(readings)
