"""Benchmark the 3-D attitude EKF (issue 20): roll and pitch RMS while hopping with roll and turning, the yaw drift
per minute against its bound from the gyro's figures, NEES over Monte Carlo runs, the agreement with the sagittal
EKF's pitch in the sagittal case, and the per-update cost as a ratio against the sagittal EKF timed in the same run.

Every figure is on seeds from 10,000 up (the tests and the tuning used seeds below 1,000). Writes
benchmarks/results/estimation_3d.json and prints it. Timings are wall clock on a shared machine: the load average
is recorded with them, and the ratio (both filters on the same samples, interleaved, best of three) is the figure
that travels.

    python benchmarks/estimation_3d.py
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
from _results import parse_cli, write_results

from kangaroo_pin.attitude_study import (
    attitude_errors_deg,
    nees_monte_carlo_3d,
    run_attitude_ekf,
    stand_gyro_bias_std_rad_per_s,
    wrap_angle_rad,
    yaw_std_bound_rad,
)
from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
from kangaroo_pin.estimation.attitude_ekf import AttitudeEkf, AttitudeEkfConfig
from kangaroo_pin.sim.synthetic_hop import HoppingConfig, hopping_trajectory, simulate_sensors
from kangaroo_pin.sim.synthetic_hop3d import Hopping3dConfig, hopping_trajectory_3d, simulate_sensors_3d

DEG = math.pi / 180.0
SEED0 = 10_000


def accuracy(seeds: range) -> dict:
    """Roll, pitch, yaw errors while hopping (3 s, roll 3 deg, turn 20 deg/s) per seed: mean and worst."""
    cfg = Hopping3dConfig()
    truth = hopping_trajectory_3d(cfg)
    hop = truth.t_s >= cfg.base.stand_s + cfg.base.launch_s
    rows = []
    for s in seeds:
        run = simulate_sensors_3d(truth, rng=np.random.default_rng(s))
        rows.append(attitude_errors_deg(run_attitude_ekf(run), run, hop))
    out: dict = {"seeds": [seeds.start, seeds.stop - 1], "run": "1 s stand, 0.3 s launch, 3 s hopping"}
    for key in rows[0]:
        vals = [r[key] for r in rows]
        out[key] = {"mean": float(np.mean(vals)), "worst": float(np.max(vals))}
    return out


def yaw_drift(seeds: range, run_s: float = 60.0) -> dict:
    """Yaw error after ``run_s`` of hopping and turning, RMS over the seeds, per minute, against the bound."""
    cfg = Hopping3dConfig(base=HoppingConfig(run_s=run_s))
    truth = hopping_trajectory_3d(cfg)
    acfg = AttitudeEkfConfig()
    t_since = truth.t_s[-1] - cfg.base.stand_s
    errs = []
    for s in seeds:
        run = simulate_sensors_3d(truth, rng=np.random.default_rng(s))
        est = run_attitude_ekf(run, acfg)
        errs.append(math.degrees(float(wrap_angle_rad(est[-1].yaw_rad - truth.rpy_rad[-1, 2]))))
    sb0 = stand_gyro_bias_std_rad_per_s(cfg.base.stand_s, acfg)
    sigma = math.degrees(float(yaw_std_bound_rad(t_since, sb0, acfg.base.sensors.imu)))
    rms = float(np.sqrt(np.mean(np.square(errs))))
    return {
        "seeds": [seeds.start, seeds.stop - 1], "hopping_s": run_s, "since_standstill_s": t_since,
        "yaw_error_deg": errs, "yaw_error_rms_deg": rms, "yaw_drift_rms_deg_per_min": rms * 60.0 / t_since,
        "bound_sigma_deg": sigma, "bound_sigma_deg_per_min": sigma * 60.0 / t_since,
        "stand_bias_std_deg_per_s": math.degrees(sb0),
        "datasheet_floor_deg_per_min": 0.007 * 60.0,
    }  # fmt: skip


def consistency(runs: int, seed: int) -> dict:
    # a consistency check runs the filter matched to the data: the synthetic floor is flat, so no ground term
    # (the default 8 mm adds a variance this data does not have, and the NEES falls below its band)
    base = PitchEkfConfig(gyro_bias_random_walk_rad_per_s_rts=0.007 * DEG, ir_ground_std_m=0.0)
    cfg = AttitudeEkfConfig(base=base, gyro_bias_random_walk_xz_rad_per_s_rts=0.007 * DEG)
    res = nees_monte_carlo_3d(runs, seed, Hopping3dConfig(base=HoppingConfig(run_s=1.0)), cfg)
    return {
        "runs": runs, "seeds": [seed, seed + runs - 1], "dof": 11, "mean_anees": res.mean_anees,
        "band_95": list(res.bounds), "fraction_of_ticks_inside": res.fraction_inside,
        "per_state_e2_over_P": [float(v) for v in res.per_state],
        "filter": "gyro bias walks 0.007 deg/s/sqrt(s) on all axes, equal to the simulated ones",
    }  # fmt: skip


def cost_and_agreement(seed: int, repeats: int = 3) -> dict:
    """Both filters on the same sagittal samples, interleaved, best of ``repeats``: us per update and their ratio;
    and the pitch difference while hopping."""
    truth = hopping_trajectory(HoppingConfig())
    run = simulate_sensors(truth, rng=np.random.default_rng(seed))
    best = {"sagittal": math.inf, "attitude_3d": math.inf}
    pitch = {}
    for _ in range(repeats):
        for name, make in (("sagittal", PitchEkf), ("attitude_3d", AttitudeEkf)):
            ekf = make()
            t0 = time.perf_counter()
            est = [ekf.update(s) for s in run.samples]
            best[name] = min(best[name], (time.perf_counter() - t0) / len(run.samples))
            pitch[name] = np.array([e.pitch_rad for e in est])
    hop = truth.t_s >= 1.3
    diff = np.degrees(pitch["attitude_3d"] - pitch["sagittal"])[hop]
    return {
        "seed": seed, "us_per_update_sagittal": best["sagittal"] * 1e6,
        "us_per_update_attitude_3d": best["attitude_3d"] * 1e6,
        "cost_ratio_3d_over_sagittal": best["attitude_3d"] / best["sagittal"],
        "sagittal_case_pitch_difference_rms_deg": float(np.sqrt(np.mean(diff**2))),
        "sagittal_case_pitch_difference_max_deg": float(np.max(np.abs(diff))),
        "load_average_1min": os.getloadavg()[0],
    }  # fmt: skip


def main() -> dict:
    parse_cli(__doc__)
    result = {
        "accuracy_hopping_roll_turn": accuracy(range(SEED0, SEED0 + 10)),
        "cost_and_sagittal_agreement": cost_and_agreement(SEED0 + 300),
        "nees": consistency(50, SEED0 + 200),
        "yaw_drift": yaw_drift(range(SEED0 + 100, SEED0 + 110)),
    }
    return write_results("estimation_3d", result)


if __name__ == "__main__":
    main()
