"""Benchmark the pitch EKF: microseconds per predict+update at 500 Hz, and the accuracy table against the
complementary and Madgwick baselines on the same simulated hopping data.

Writes benchmarks/results/estimation.json and prints it. Target (issue 6): at most 50 us per tick on this
machine (the robot's tick is 2 ms). Timings are wall-clock on a shared 2-core machine: the load average at the
time of the run is recorded with them.

    python benchmarks/bench_estimation.py [--seeds 5]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import time
from pathlib import Path

import numpy as np

from kangaroo_pin.estimation import (
    ComplementaryFilter,
    MadgwickFilter,
    PitchEkf,
    PitchEkfConfig,
    pitch_errors,
    run_estimator,
)
from kangaroo_pin.estimation_study import nees_monte_carlo
from kangaroo_pin.robot.sensor_geometry import sensor_geometry_from_model
from kangaroo_pin.sim.sensors import FaultConfig, SensorSuiteConfig
from kangaroo_pin.sim.synthetic_hop import (
    HoppingConfig,
    hopping_trajectory,
    simulate_sensors,
)

OUT = Path(__file__).resolve().parent / "results" / "estimation.json"
DEG = math.pi / 180


def time_ekf(samples, geometry, repeats: int = 3) -> dict:
    """Per-call wall time of PitchEkf.update over a whole run, best of ``repeats`` runs (per-call median/p99/max
    from the best run)."""
    best = None
    for _ in range(repeats):
        ekf = PitchEkf(PitchEkfConfig(), model=geometry)
        dts = np.empty(len(samples))
        clock = time.perf_counter_ns
        for k, s in enumerate(samples):
            t0 = clock()
            ekf.update(s)
            dts[k] = clock() - t0
        if best is None or dts.sum() < best.sum():
            best = dts
    us = best / 1e3
    ir = np.array([s.ir_front is not None or s.ir_rear is not None for s in samples])
    return {
        "ticks": int(len(us)),
        "mean_us": float(us.mean()),
        "median_us": float(np.median(us)),
        "p99_us": float(np.percentile(us, 99)),
        "max_us": float(us.max()),
        "mean_us_ticks_with_ir": float(us[ir].mean()),
        "mean_us_ticks_without_ir": float(us[~ir].mean()),
        "fraction_of_2ms_tick": float(us.mean() / 2000.0),
    }


def time_update_paths(samples, geometry, n: int = 3000) -> dict:
    """What a tick is made of: how many predictions it runs (the delayed-IR replay re-runs them) and the cost of
    one prediction and of one measurement update through filterpy versus the same Joseph form in plain numpy."""
    f = PitchEkf(PitchEkfConfig(), model=geometry)
    calls = {"predict": 0, "update": 0}
    predict, joseph = f._predict, f._joseph

    def counting_predict(*a):
        calls["predict"] += 1
        return predict(*a)

    def counting_joseph(*a):
        calls["update"] += 1
        return joseph(*a)

    f._predict, f._joseph = counting_predict, counting_joseph
    for s in samples:
        f.update(s)
    x = np.array([0.02, 0.0, 0.15, 0.0, 0.0])
    P = np.eye(5) * 1e-3
    g = PitchEkf(PitchEkfConfig(), model=geometry)
    t0 = time.perf_counter()
    for _ in range(n):
        g._predict(x, P, 0.002, 0.01, 0.0, 9.81, 0.0, 0.0)
    t_pred = (time.perf_counter() - t0) / n * 1e6
    pred, H = g._ir_model(x, 0)
    t0 = time.perf_counter()
    for _ in range(n):
        g._joseph(x, P, H, 1e-3, 4e-6)
    t_fp = (time.perf_counter() - t0) / n * 1e6
    eye = np.eye(5)

    def numpy_joseph(x, P, H, y, r):
        PH = P @ H
        S = float(H @ PH) + r
        K = PH / S
        IKH = eye - np.outer(K, H)
        Pn = IKH @ P @ IKH.T + r * np.outer(K, K)
        return x + K * y, 0.5 * (Pn + Pn.T)

    t0 = time.perf_counter()
    for _ in range(n):
        numpy_joseph(x, P, H, 1e-3, 4e-6)
    t_np = (time.perf_counter() - t0) / n * 1e6
    return {
        "predictions_per_tick": calls["predict"] / len(samples),
        "measurement_updates_per_tick": calls["update"] / len(samples),
        "one_prediction_us": t_pred,
        "one_update_filterpy_us": t_fp,
        "one_update_plain_numpy_joseph_us": t_np,
    }


def accuracy(seeds: list[int], geometry, faults=(), hop_cfg: HoppingConfig | None = None) -> dict:
    hop_cfg = hop_cfg or HoppingConfig()
    hop = hopping_trajectory(hop_cfg)
    mask = hop.t_s >= hop_cfg.stand_s + hop_cfg.launch_s
    rows: dict[str, list[dict]] = {"ekf": [], "complementary": [], "madgwick": []}
    for seed in seeds:
        run = simulate_sensors(
            hop, SensorSuiteConfig(faults=tuple(faults)), rng=np.random.default_rng(seed), geometry=geometry
        )
        for name, est in (
            ("ekf", PitchEkf(PitchEkfConfig(), model=geometry)),
            ("complementary", ComplementaryFilter()),
            ("madgwick", MadgwickFilter()),
        ):
            log = run_estimator(est, run.samples, keep_covariance=False)
            e = pitch_errors(log, hop.pitch_rad, mask)
            fl = pitch_errors(log, hop.pitch_rad, mask & hop.in_flight)
            st = pitch_errors(log, hop.pitch_rad, mask & ~hop.in_flight)
            rows[name].append(
                {
                    "rmse_deg": e["rmse_deg"],
                    "max_deg": e["max_deg"],
                    "flight_rmse_deg": fl["rmse_deg"],
                    "stance_rmse_deg": st["rmse_deg"],
                }
            )
    out = {}
    for name, rs in rows.items():
        out[name] = {k: float(np.mean([r[k] for r in rs])) for k in rs[0]}
        out[name]["rmse_deg_worst_seed"] = float(np.max([r["rmse_deg"] for r in rs]))
        out[name]["max_deg_worst_seed"] = float(np.max([r["max_deg"] for r in rs]))
    out["ratio_complementary_over_ekf"] = out["complementary"]["rmse_deg"] / out["ekf"]["rmse_deg"]
    out["ratio_madgwick_over_ekf"] = out["madgwick"]["rmse_deg"] / out["ekf"]["rmse_deg"]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5, help="sensor-noise seeds for the accuracy table")
    args = ap.parse_args()
    geometry = sensor_geometry_from_model()
    hop_cfg = HoppingConfig()
    hop = hopping_trajectory(hop_cfg)
    run = simulate_sensors(hop, SensorSuiteConfig(), rng=np.random.default_rng(0), geometry=geometry)
    load_before = os.getloadavg()
    timing = time_ekf(run.samples, geometry)
    timing["breakdown"] = time_update_paths(run.samples, geometry)
    timing["load_average_1min_before_after"] = [load_before[0], os.getloadavg()[0]]
    seeds = list(range(args.seeds))
    acc = accuracy(seeds, geometry)
    t0 = 2.5
    fault_cases = {
        "ir_dropout_200ms": (
            FaultConfig("ir_front", "dropout", t0, t0 + 0.2),
            FaultConfig("ir_rear", "dropout", t0, t0 + 0.2),
        ),
        "ir_outlier_spikes_10pct_0.4V": (
            FaultConfig("ir_front", "spike", 1.5, magnitude=0.4, probability=0.1),
            FaultConfig("ir_rear", "spike", 1.5, magnitude=0.4, probability=0.1),
        ),
        "gyro_bias_step_2deg_per_s": (FaultConfig("gyro", "bias_step", t0, magnitude=2 * DEG, axis=1),),
    }
    faults = {name: accuracy(seeds[:3], geometry, f)["ekf"] for name, f in fault_cases.items()}
    nees_traj = hopping_trajectory(HoppingConfig(stand_s=0.0, run_s=3.0))
    res = nees_monte_carlo(nees_traj, runs=50, run_ticks=300, seed=0, geometry=geometry)
    result = {
        "machine": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpus": os.cpu_count(),
            "platform": platform.platform(),
        },
        "data": {
            "trajectory": dataclasses.asdict(hop_cfg),
            "scored": "hopping part only (after stand + launch)",
            "seeds": seeds,
        },
        "timing_us_per_update": timing,
        "target_us": 50.0,
        "accuracy_pitch": acc,
        "faults_ekf_pitch": faults,
        "nees_monte_carlo": {
            "runs": 50,
            "ticks_per_run": 300,
            "mean_anees": res.mean_anees,
            "bounds_95": list(res.bounds),
            "fraction_of_ticks_inside": res.fraction_inside,
            "per_state_e2_over_P": res.per_state.tolist(),
            "states": 5,
        },
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=2) + "\n")
    t = timing
    print(
        f"EKF update: mean {t['mean_us']:.1f} us, median {t['median_us']:.1f} us, p99 {t['p99_us']:.1f} us, "
        f"max {t['max_us']:.1f} us per 500 Hz tick (target 50 us; {100 * t['fraction_of_2ms_tick']:.1f} % of "
        f"the 2 ms tick); ticks with an IR reading {t['mean_us_ticks_with_ir']:.1f} us, without "
        f"{t['mean_us_ticks_without_ir']:.1f} us; load avg {t['load_average_1min_before_after']}"
    )
    b = t["breakdown"]
    print(
        f"per tick: {b['predictions_per_tick']:.2f} predictions (replay of delayed IR) and "
        f"{b['measurement_updates_per_tick']:.2f} updates; one prediction {b['one_prediction_us']:.1f} us, one "
        f"update via filterpy {b['one_update_filterpy_us']:.1f} us (plain numpy Joseph "
        f"{b['one_update_plain_numpy_joseph_us']:.1f} us)"
    )
    print(f"\npitch while hopping, mean over {len(seeds)} seeds (worst seed):")
    print(f"{'estimator':<15}{'RMSE deg':>18}{'max deg':>18}{'flight RMSE':>13}{'stance RMSE':>13}")
    for name in ("ekf", "complementary", "madgwick"):
        a = acc[name]
        print(
            f"{name:<15}{a['rmse_deg']:>10.3f} ({a['rmse_deg_worst_seed']:.3f}){a['max_deg']:>10.3f} "
            f"({a['max_deg_worst_seed']:.3f}){a['flight_rmse_deg']:>13.3f}{a['stance_rmse_deg']:>13.3f}"
        )
    print(
        f"baseline / EKF RMSE: complementary {acc['ratio_complementary_over_ekf']:.1f}x, "
        f"madgwick {acc['ratio_madgwick_over_ekf']:.1f}x"
    )
    for name, a in faults.items():
        print(f"EKF with {name}: RMSE {a['rmse_deg']:.3f} deg, max {a['max_deg']:.3f} deg")
    print(
        f"NEES (50 runs x 0.6 s, 5 states): mean ANEES {res.mean_anees:.2f}, 95 % bounds "
        f"[{res.bounds[0]:.2f}, {res.bounds[1]:.2f}], {100 * res.fraction_inside:.0f} % of ticks inside; "
        f"per-state e^2/P {np.round(res.per_state, 2).tolist()}"
    )
    print(f"\nwrote {OUT}")


if __name__ == "__main__":
    main()
