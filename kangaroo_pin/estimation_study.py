"""Monte-Carlo consistency of the pitch EKF on synthetic hopping data (a study on top of the estimator and the
simulation's sensor models; the onboard estimator itself never imports the simulation)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.stats import chi2

from kangaroo_pin.errors import EstimationError
from kangaroo_pin.estimation.config import N_STATES, PitchEkfConfig
from kangaroo_pin.estimation.ekf import PitchEkf
from kangaroo_pin.estimation.evaluation import NeesResult, nees, run_estimator
from kangaroo_pin.robot.sensor_geometry import (
    SensorGeometry,
    sensor_geometry_from_model,
)
from kangaroo_pin.sim.sensors import SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop import TruthTrajectory, simulate_sensors


def nees_monte_carlo(
    trajectory: TruthTrajectory,
    runs: int = 50,
    run_ticks: int = 300,
    seed: int = 0,
    config: PitchEkfConfig | None = None,
    initial_std: np.ndarray | None = None,
    geometry: SensorGeometry | None = None,
) -> NeesResult:
    """NEES over ``runs`` short runs, each starting at a random tick of ``trajectory``.

    Each run draws fresh sensor noise and biases, and starts the filter from the truth plus a draw from its own
    initial covariance (so the filter's initial uncertainty is true). The sensors' bias random walks are set to the
    filter's (a NEES test checks the filter against the noise model it assumes; with the datasheet's much smaller
    walks the filter is, deliberately, conservative on the biases).

    Args:
        trajectory: a TruthTrajectory (e.g. hopping_trajectory(HoppingConfig(stand_s=0))).
        config: the filter config to test (default ``PitchEkfConfig(ir_ground_std_m=0)``: the defaults with the
            IR model's ground term off, matched to the synthetic hop's flat floor).
        initial_std: (5,) initial 1-sigma errors (default: 2 deg, the IMU's bias spread, 2 cm, 0.2 m/s, the
            accelerometer's spread).
    """
    base = config or PitchEkfConfig(ir_ground_std_m=0.0)
    geometry = geometry or sensor_geometry_from_model()
    imu = dataclasses.replace(
        base.sensors.imu,
        gyro_bias_random_walk_rad_per_s_rts=base.gyro_bias_random_walk_rad_per_s_rts,
        accel_bias_random_walk_m_per_s2_rts=base.accel_bias_random_walk_m_per_s2_rts,
    )
    sensors = SensorSuiteConfig.from_specs(dataclasses.replace(base.sensors, imu=imu))
    sd = np.asarray(
        initial_std
        if initial_std is not None
        else [math.radians(2.0), imu.gyro_initial_bias_std_rad_per_s, 0.02, 0.2, imu.accel_initial_bias_std_m_per_s2],
        dtype=float,
    )
    rng = np.random.default_rng(seed)
    starts = rng.integers(0, len(trajectory) - run_ticks, runs)
    all_nees, ratios = [], []
    for r in range(runs):
        sub = trajectory.slice(int(starts[r]), int(starts[r]) + run_ticks)
        run = simulate_sensors(sub, sensors, rng=np.random.default_rng(seed * 100_003 + r + 1), geometry=geometry)
        truth = run.truth_states()
        x0 = truth[0] + rng.normal(0.0, sd)
        cfg = dataclasses.replace(
            base,
            sensors=sensors,
            initial_pitch_rad=float(x0[0]),
            initial_pitch_std_rad=float(sd[0]),
            initial_gyro_bias_rad_per_s=float(x0[1]),
            initial_height_m=float(x0[2]),
            initial_height_std_m=float(sd[2]),
            initial_vertical_velocity_m_per_s=float(x0[3]),
            initial_vertical_velocity_std_m_per_s=float(sd[3]),
            initial_accel_bias_z_m_per_s2=float(x0[4]),
        )
        log = run_estimator(PitchEkf(cfg, model=geometry), run.samples)
        if log.states is None or log.covariances is None:  # the EKF always reports both
            raise EstimationError("the EKF returned no states or covariances to score")
        all_nees.append(nees(log.states, log.covariances, truth))
        d = log.covariances[:, range(N_STATES), range(N_STATES)]
        ratios.append(np.mean((log.states - truth) ** 2 / d, axis=0))
    arr = np.array(all_nees)
    lo, hi = chi2.ppf([0.025, 0.975], N_STATES * runs) / runs
    return NeesResult(
        nees=arr, anees=arr.mean(axis=0), bounds=(float(lo), float(hi)), per_state=np.mean(ratios, axis=0)
    )
