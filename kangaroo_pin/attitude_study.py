"""Scoring the 3-D attitude EKF on the synthetic 3-D hopping runs: attitude errors, NEES over Monte Carlo runs,
and the yaw drift bound from the gyro's figures (a study on top of the estimator and the simulation, as
:mod:`kangaroo_pin.estimation_study` is for the sagittal filter; the onboard estimator never imports it).

**Yaw drift bound.** Nothing observes the heading, so the yaw error after the last standstill is the integral of
the gyro z error: the residual bias ``b0`` left by the zero-rate updates (std ``sigma_b0``), the white rate noise
(angle random walk ``N``, per reading ``sigma_g`` at period ``T``: ``N^2 = sigma_g^2 T``) and the bias random walk
``K``::

    sigma_yaw(t)^2 = sigma_b0^2 t^2 + N^2 t + K^2 t^3 / 3

The zero-rate update averages the gyro over disjoint quasi-static windows of ``n`` readings with variance
``sigma_g^2 / n + sigma_s^2`` each (``sigma_s`` the standing robot's allowed rate), so a stand of ``m`` full windows
leaves ``sigma_b0^2 = (sigma_g^2 / n + sigma_s^2) / m`` (the 3 deg/s turn-on prior is negligible against it). With
the shipped figures (0.8 deg/s per reading at 500 Hz, windows of 0.1 s, ``sigma_s`` 0.05 deg/s, the datasheet's
0.0007 deg/s/sqrt(s)) a 1 s stand gives ``sigma_b0`` = 0.041 deg/s and ``sigma_yaw`` = 2.5 deg after a minute; the
datasheet's in-run bias stability, 0.007 deg/s, is the floor a perfect calibration would leave (0.42 deg/min).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.stats import chi2

from kangaroo_pin.estimation.attitude_ekf import AttitudeEkf, AttitudeEkfConfig, AttitudeEstimate
from kangaroo_pin.estimation.attitude_model import N_ERROR, state_error
from kangaroo_pin.estimation.evaluation import NeesResult
from kangaroo_pin.robot.sensor_specs import ImuConfig
from kangaroo_pin.sim.sensors import SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop3d import Hopping3dConfig, SimulatedRun3d, hopping_trajectory_3d, simulate_sensors_3d

__all__ = [
    "run_attitude_ekf",
    "attitude_errors_deg",
    "attitude_nees",
    "yaw_std_bound_rad",
    "stand_gyro_bias_std_rad_per_s",
    "nees_monte_carlo_3d",
    "wrap_angle_rad",
]


def wrap_angle_rad(a):
    """``a`` [rad] wrapped to [-pi, pi) (the estimate's yaw is wrapped, the truth's is not)."""
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def run_attitude_ekf(run: SimulatedRun3d, config: AttitudeEkfConfig | None = None) -> list[AttitudeEstimate]:
    """One estimate per tick of ``run`` from a fresh :class:`AttitudeEkf`."""
    ekf = AttitudeEkf(config)
    return [ekf.update(s) for s in run.samples]


def attitude_errors_deg(
    estimates: list[AttitudeEstimate], run: SimulatedRun3d, mask: np.ndarray | None = None
) -> dict[str, float]:
    """RMS and max |error| of roll, pitch, yaw [deg] over ``mask`` (default all ticks); yaw wrapped to +/-180."""
    est = np.array([(e.roll_rad, e.pitch_rad, e.yaw_rad) for e in estimates])
    err = est - run.truth.rpy_rad
    err[:, 2] = wrap_angle_rad(err[:, 2])
    if mask is not None:
        err = err[mask]
    out: dict[str, float] = {}
    for i, name in enumerate(("roll", "pitch", "yaw")):
        out[f"{name}_rms_deg"] = float(np.degrees(np.sqrt(np.mean(err[:, i] ** 2))))
        out[f"{name}_max_deg"] = float(np.degrees(np.max(np.abs(err[:, i]))))
    return out


def attitude_nees(estimates: list[AttitudeEstimate], run: SimulatedRun3d) -> tuple[np.ndarray, np.ndarray]:
    """(NEES per tick (N,), per-state e_i^2 / P_ii (N, 11)) of the error state against the truth."""
    n = len(estimates)
    out, ratio = np.empty(n), np.empty((n, N_ERROR))
    for k, e in enumerate(estimates):
        err = state_error(run.truth_nominal(k), e.nominal)
        L = np.linalg.cholesky(e.covariance)
        z = np.linalg.solve(L, err)
        out[k] = z @ z
        ratio[k] = err**2 / np.diag(e.covariance)
    return out, ratio


def yaw_std_bound_rad(t_s, bias_std_rad_per_s: float, imu: ImuConfig) -> np.ndarray:
    """The yaw error std [rad] ``t_s`` [s] after the last standstill (module docstring) for a residual gyro z bias
    std ``bias_std_rad_per_s`` and the IMU's noise and bias random walk."""
    t = np.asarray(t_s, float)
    arw2 = imu.gyro_sigma_rad_per_s**2 * imu.sample_period_s
    k2 = imu.gyro_bias_random_walk_rad_per_s_rts**2
    return np.sqrt(bias_std_rad_per_s**2 * t**2 + arw2 * t + k2 * t**3 / 3.0)


def stand_gyro_bias_std_rad_per_s(stand_s: float, config: AttitudeEkfConfig) -> float:
    """The gyro bias std the zero-rate updates leave after standing still for ``stand_s`` [s] (module docstring;
    the first window fills before the first update)."""
    base = config.base
    n = max(2, int(round(base.static_window_s / base.tick_s)))
    m = max(1, int(math.floor(stand_s / base.static_window_s + 1e-9)) - 1)
    var = base.sensors.imu.gyro_sigma_rad_per_s**2 / n + config.zero_rate_std_rad_per_s**2
    return math.sqrt(var / m)


@dataclass(frozen=True)
class _Draw:
    roll: float
    pitch: float
    yaw: float
    height: float
    velocity: float


def nees_monte_carlo_3d(
    runs: int, seed: int, truth_config: Hopping3dConfig, config: AttitudeEkfConfig, initial_std: _Draw | None = None
) -> NeesResult:
    """NEES over ``runs`` runs of the 3-D truth, each with fresh sensor noise and biases (seeds ``seed`` ...) and
    the filter started from the truth plus a draw from its initial covariance; the simulated gyro and accelerometer
    bias random walks are set to the filter's (a NEES test checks the filter against the noise it assumes).

    ``config``'s gyro bias walks must be equal on the three axes (the simulation's is isotropic)."""
    base = config.base
    if not math.isclose(base.gyro_bias_random_walk_rad_per_s_rts, config.gyro_bias_random_walk_xz_rad_per_s_rts):
        raise ValueError("nees_monte_carlo_3d needs the filter's gyro bias walks equal on all three axes")
    imu = replace(
        base.sensors.imu,
        gyro_bias_random_walk_rad_per_s_rts=base.gyro_bias_random_walk_rad_per_s_rts,
        accel_bias_random_walk_m_per_s2_rts=base.accel_bias_random_walk_m_per_s2_rts,
    )
    sensors = SensorSuiteConfig.from_specs(replace(base.sensors, imu=imu))
    truth = hopping_trajectory_3d(truth_config)
    std = initial_std or _Draw(2.0 * math.pi / 180.0, 2.0 * math.pi / 180.0, 0.5 * math.pi / 180.0, 0.01, 0.05)
    r0, p0, y0 = truth.rpy_rad[0]
    all_nees, ratios = [], []
    for i in range(runs):
        rng = np.random.default_rng(seed + i)
        d = rng.normal(size=5) * np.array([std.roll, std.pitch, std.yaw, std.height, std.velocity])
        cfg = replace(
            config,
            base=replace(
                base, initial_pitch_rad=p0 + d[1], initial_pitch_std_rad=std.pitch,
                initial_height_m=truth.height_m[0] + d[3], initial_height_std_m=std.height,
                initial_vertical_velocity_m_per_s=truth.vertical_velocity_m_per_s[0] + d[4],
                initial_vertical_velocity_std_m_per_s=std.velocity,
            ),
            initial_roll_rad=r0 + d[0], initial_roll_std_rad=std.roll, initial_yaw_rad=y0 + d[2],
            initial_yaw_std_rad=std.yaw,
        )  # fmt: skip
        run = simulate_sensors_3d(truth, sensors, rng)
        nees_k, ratio = attitude_nees(run_attitude_ekf(run, cfg), run)
        all_nees.append(nees_k)
        ratios.append(ratio)
    arr = np.array(all_nees)
    lo, hi = chi2.ppf([0.025, 0.975], N_ERROR * runs) / runs
    return NeesResult(nees=arr, anees=arr.mean(axis=0), bounds=(float(lo), float(hi)),
                      per_state=np.mean(np.concatenate(ratios), axis=0))  # fmt: skip
