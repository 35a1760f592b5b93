"""The EKF on a synthetic hopping run passed through the sensor models: accuracy against the baselines,
consistency (Monte Carlo NEES), faults (IR dropout, outlier spikes, gyro bias step) and the phase flag.

The run: 1 s standing, a 0.3 s launch, then 3 s of hopping at 0.14 s stance / 0.2 s flight, IMU height
0.115-0.24 m, pitch 2 +/- 3 deg (+1 deg second harmonic), touchdown impacts peaking at 5 g (the accelerometer
saturates), free fall in flight. Scores are taken over the hopping part only.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kangaroo_pin.estimation import (
    ComplementaryFilter,
    MadgwickFilter,
    PitchEkf,
    PitchEkfConfig,
    nees,
    pitch_errors,
    run_estimator,
)
from kangaroo_pin.estimation_study import nees_monte_carlo
from kangaroo_pin.robot.conventions import STANDARD_GRAVITY_M_PER_S2 as STANDARD_GRAVITY
from kangaroo_pin.robot.sensor_geometry import sensor_geometry_from_model
from kangaroo_pin.sim.sensors import FaultConfig, SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop import (
    HoppingConfig,
    TruthTrajectory,
    hopping_trajectory,
    simulate_sensors,
)

DEG = math.pi / 180


@pytest.fixture(scope="module")
def geometry():
    return sensor_geometry_from_model()


@pytest.fixture(scope="module")
def hop():
    return hopping_trajectory(HoppingConfig())


@pytest.fixture(scope="module")
def running_mask(hop):
    cfg = HoppingConfig()
    return hop.t_s >= cfg.stand_s + cfg.launch_s


def run_ekf(hop, geometry, sensors=None, seed=0, config=None):
    run = simulate_sensors(hop, sensors or SensorSuiteConfig(), rng=np.random.default_rng(seed), geometry=geometry)
    ekf = PitchEkf(config or PitchEkfConfig(), model=geometry)
    return run, ekf, run_estimator(ekf, run.samples)


# ---------------------------------------------------------------------------------------------- the truth itself
def test_hopping_truth_is_consistent(hop):
    cfg = HoppingConfig()
    t = hop.t_s
    assert 0.11 <= hop.height_m.min() and hop.height_m.max() <= 0.25
    # height' = vertical velocity
    assert np.gradient(hop.height_m, t)[5:-5] == pytest.approx(hop.vertical_velocity_m_per_s[5:-5], abs=0.02)
    # free fall in flight: specific force ~ 0; impacts of several g at touchdown
    fl = hop.in_flight
    assert np.max(np.linalg.norm(hop.specific_force_body_m_per_s2[fl], axis=1)) < 1e-9
    assert np.max(hop.specific_force_body_m_per_s2[:, 2]) > 4.5 * STANDARD_GRAVITY
    # strides: 0.14 s stance / 0.2 s flight
    edges = np.flatnonzero(np.diff(fl.astype(int)) == 1)
    assert np.diff(t[edges]) == pytest.approx(cfg.stance_s + cfg.flight_s, abs=0.003)
    assert np.degrees(np.ptp(hop.pitch_rad)) == pytest.approx(8.0, abs=2.0)


def test_a_plant_log_can_be_fed_in(hop, geometry):
    log = TruthTrajectory.from_arrays(
        hop.t_s,
        hop.pitch_rad,
        hop.pitch_rate_rad_per_s,
        hop.height_m,
        hop.vertical_velocity_m_per_s,
        hop.specific_force_body_m_per_s2,
    )
    run = simulate_sensors(log.slice(0, 200), rng=np.random.default_rng(0), geometry=geometry)
    assert len(run.samples) == 200 and run.truth_states().shape == (200, 5)


# ---------------------------------------------------------------------------------------------- accuracy
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_running_pitch_rmse_and_baselines(hop, geometry, running_mask, seed):
    run, ekf, log = run_ekf(hop, geometry, seed=seed)
    e = pitch_errors(log, hop.pitch_rad, running_mask)
    assert e["rmse_deg"] <= 0.5
    for baseline in (ComplementaryFilter(), MadgwickFilter()):
        b = pitch_errors(run_estimator(baseline, run.samples), hop.pitch_rad, running_mask)
        assert b["rmse_deg"] >= 3.0 * e["rmse_deg"], type(baseline).__name__
    # height is estimated too (IMU origin above the ground)
    h_err = log.states[running_mask, 2] - hop.height_m[running_mask]
    assert np.sqrt(np.mean(h_err**2)) < 0.003


def test_phase_flag_follows_flight(hop, geometry, running_mask):
    _, _, log = run_ekf(hop, geometry)
    flight_flag = np.array([e.phase == "flight" for e in log.estimates])
    agree = np.mean(flight_flag[running_mask] == hop.in_flight[running_mask])
    assert agree > 0.95
    used = [e.used for e in log.estimates]
    assert not any("accel_gravity" in u for u, m in zip(used, running_mask) if m)  # never while hopping
    assert any("accel_gravity" in u for u in used[:400])  # but while standing


# ---------------------------------------------------------------------------------------------- consistency
def test_nees_monte_carlo_is_consistent(geometry):
    traj = hopping_trajectory(HoppingConfig(stand_s=0.0, run_s=3.0))
    res = nees_monte_carlo(traj, runs=50, run_ticks=300, seed=0, geometry=geometry)
    lo, hi = res.bounds
    assert lo <= res.mean_anees <= hi, (res.mean_anees, res.bounds)
    assert np.all((res.per_state > 0.5) & (res.per_state < 2.0)), res.per_state
    # the per-tick averages are correlated in time, so their spread is wider than chi-square's; most are inside
    assert res.fraction_inside > 0.5


def test_an_overconfident_filter_fails_the_nees_check(geometry):
    """The check can fail: a filter that believes the IR is 5x less noisy than it is scores far outside."""
    traj = hopping_trajectory(HoppingConfig(stand_s=0.0, run_s=3.0))
    base = PitchEkfConfig().sensors
    believed = dataclasses.replace(base, ir=dataclasses.replace(base.ir, noise_v=0.002))
    matched = _nees_with_mismatch(traj, geometry, filter_sensors=base, true_sensors=base)
    over = _nees_with_mismatch(traj, geometry, filter_sensors=believed, true_sensors=base)
    assert matched < 7.0
    assert over > 2.0 * matched


def _nees_with_mismatch(traj, geometry, filter_sensors, true_sensors, runs=10):
    vals = []
    for r in range(runs):
        sub = traj.slice(100 + 37 * r, 400 + 37 * r)
        run = simulate_sensors(sub, true_sensors, rng=np.random.default_rng(r), geometry=geometry)
        x0 = run.truth_states()[0]
        cfg = dataclasses.replace(
            PitchEkfConfig(),
            sensors=filter_sensors,
            ir_sigma_floor_m=0.0,
            ir_ground_std_m=0.0,  # the synthetic hop's flat floor
            initial_pitch_rad=float(x0[0]),
            initial_height_m=float(x0[2]),
            initial_vertical_velocity_m_per_s=float(x0[3]),
            initial_gyro_bias_rad_per_s=float(x0[1]),
        )
        log = run_estimator(PitchEkf(cfg, model=geometry), run.samples)
        vals.append(np.mean(nees(log.states[50:], log.covariances[50:], run.truth_states()[50:])))
    return float(np.mean(vals))


# ---------------------------------------------------------------------------------------------- faults
def test_200ms_ir_dropout_is_survived(hop, geometry, running_mask):
    t0 = 2.5
    faults = (FaultConfig("ir_front", "dropout", t0, t0 + 0.2), FaultConfig("ir_rear", "dropout", t0, t0 + 0.2))
    run, ekf, log = run_ekf(hop, geometry, SensorSuiteConfig(faults=faults), seed=3)
    err = np.abs(log.pitch_rad - hop.pitch_rad)
    t = hop.t_s
    during = (t >= t0) & (t < t0 + 0.2)
    assert not any(e.used for e, m in zip(log.estimates, during) if m and e.used and "ir" in e.used[0])
    assert np.max(err[running_mask]) < 1.0 * DEG
    sd = np.sqrt(log.covariances[:, 0, 0])
    assert sd[np.flatnonzero(during)[-1]] > sd[np.flatnonzero(during)[0]]  # uncertainty grows without IR
    after = t >= t0 + 0.4
    assert np.sqrt(np.mean(err[after] ** 2)) < 0.5 * DEG
    h_err = np.abs(log.states[:, 2] - hop.height_m)
    assert np.max(h_err[running_mask]) < 0.02


def test_outlier_spikes_are_gated(hop, geometry, running_mask):
    faults = (
        FaultConfig("ir_front", "spike", 1.5, magnitude=0.4, probability=0.1),
        FaultConfig("ir_rear", "spike", 1.5, magnitude=0.4, probability=0.1),
        FaultConfig("gyro", "spike", 1.5, magnitude=2.0, axis=1, probability=0.01),
        FaultConfig("accel", "spike", 1.5, magnitude=30.0, probability=0.02),
    )
    run, ekf, log = run_ekf(hop, geometry, SensorSuiteConfig(faults=faults), seed=4)
    e = pitch_errors(log, hop.pitch_rad, running_mask)
    assert e["rmse_deg"] <= 0.5 and e["max_deg"] < 1.5
    assert ekf.rejection_counts.get("ir_gated", 0) + ekf.rejection_counts.get("ir_out_of_sensor_range", 0) > 20


@pytest.mark.parametrize(("ground_std_m", "within_s"), [(0.0, 1.0), (0.008, 1.5)])
def test_gyro_bias_step_is_tracked_within_a_second(hop, geometry, running_mask, ground_std_m, within_s):
    """A 2 deg/s step of the gyro's bias is re-learned within a second by the filter matched to the synthetic hop's
    flat floor (the default); with the IR model's 8 mm ground term (which trusts each IR reading less) it takes about
    half as long again."""
    t0, step = 2.5, 2.0 * DEG
    faults = (FaultConfig("gyro", "bias_step", t0, magnitude=step, axis=1),)
    cfg = PitchEkfConfig(ir_ground_std_m=ground_std_m)
    for seed in (5, 6):
        run, ekf, log = run_ekf(hop, geometry, SensorSuiteConfig(faults=faults), seed=seed, config=cfg)
        truth = run.truth_states()
        t = hop.t_s
        b_err = log.states[:, 1] - truth[:, 1]
        assert abs(np.mean(b_err[(t >= t0 - 0.5) & (t < t0)])) < 0.25 * step  # tracked before
        settled = (t >= t0 + within_s) & (t < t0 + within_s + 0.3)
        assert abs(np.mean(b_err[settled])) < 0.25 * step  # and again within the time
        err = np.abs(log.pitch_rad - hop.pitch_rad)
        assert np.max(err[t >= t0]) < 1.5 * DEG  # no divergence
        assert np.sqrt(np.mean(err[t >= t0 + within_s] ** 2)) < 0.5 * DEG
