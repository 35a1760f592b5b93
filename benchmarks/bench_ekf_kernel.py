"""Benchmark the pitch EKF's covariance prediction P' = F P F^T + Q (5 x 5) three ways, in one run:

* ``numpy``: ``F @ P @ F.T + Q`` (two OpenBLAS dgemm calls);
* ``numba_plain``: the plain triple loop compiled by numba (``kangaroo_pin.estimation.kernels``, what the EKF runs);
* ``numba_fma``: the same loop with every multiply-add as LLVM's fused ``llvm.fma`` intrinsic, the former kernel
  that reproduced OpenBLAS's rounding bit for bit (kept here only for this comparison).

and the scalar Joseph-form measurement update two ways: filterpy's ``ExtendedKalmanFilter.update`` (the
reference) and ``kernels.joseph_scalar_update`` (its arithmetic without the wrapper's per-call work, what the EKF
runs; bit-identical).

Each is timed per call alone and inside the EKF's prediction in Python (``PitchEkf._predict_reference`` with that
product), beside the whole prediction compiled (``compiled_predict``: ``kernels.predict``, what the EKF runs), the
variants in turn over several rounds, best round each; the result gives microseconds and ratios to the fastest,
and how closely each compiled variant agrees with numpy. Timings are wall-clock on a shared
machine (the load average is recorded). Writes benchmarks/results/ekf_kernel.json and prints it.

    python benchmarks/bench_ekf_kernel.py
"""

from __future__ import annotations

import math
import os
import platform
import time
from collections.abc import Callable

import numba
import numpy as np
from _results import parse_cli, write_results
from filterpy.kalman import ExtendedKalmanFilter
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from kangaroo_pin.estimation import ekf as ekf_module
from kangaroo_pin.estimation import kernels
from kangaroo_pin.estimation.config import N_STATES
from kangaroo_pin.estimation.ekf import PitchEkf


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c with one rounding (LLVM's llvm.fma.f64)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True)
def propagate_covariance_fma(F: np.ndarray, P: np.ndarray, Q: np.ndarray, out: np.ndarray) -> None:
    """out = (F P) F^T + Q, each element a chain of fused multiply-adds from +0.0 (OpenBLAS's order)."""
    n = F.shape[0]
    FP = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc = _fma(F[i, k], P[k, j], acc)
            FP[i, j] = acc
    for i in range(n):
        for j in range(n):
            acc = 0.0
            for k in range(n):
                acc = _fma(FP[i, k], F[j, k], acc)
            out[i, j] = acc + Q[i, j]


def propagate_covariance_numpy(F: np.ndarray, P: np.ndarray, Q: np.ndarray, out: np.ndarray) -> None:
    out[:] = F @ P @ F.T + Q


VARIANTS: dict[str, Callable] = {
    "numpy": propagate_covariance_numpy,
    "numba_plain": kernels.propagate_covariance,
    "numba_fma": propagate_covariance_fma,
}


def _us_per_call(fn: Callable[[], object], n: int) -> float:
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def _best_interleaved_us(calls: dict[str, Callable[[], object]], n: int = 20000, rounds: int = 15) -> dict:
    """Best microseconds per call of each function, the functions timed in turn in every round (so a change of
    the machine's load during the run hits all of them alike)."""
    best = {name: math.inf for name in calls}
    for _ in range(rounds):
        for name, fn in calls.items():
            best[name] = min(best[name], _us_per_call(fn, n))
    return best


def _predict_with(fn: Callable, ekf: PitchEkf, x: np.ndarray, P: np.ndarray) -> Callable[[], object]:
    """One EKF prediction (a 2 ms tick) in Python (``PitchEkf._predict_reference``) with ``fn`` as the covariance
    product."""

    def call() -> object:
        ekf_module.propagate_covariance = fn  # the EKF module's name for the product
        return ekf._predict_reference(x, P, 0.002, 0.3, 0.5, 9.7, 0.0, 0.0)

    return call


def _random_case(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    F = np.eye(N_STATES) + 1e-3 * rng.standard_normal((N_STATES, N_STATES))
    A = rng.standard_normal((N_STATES, N_STATES))
    return F, A @ A.T, np.diag(rng.uniform(1e-8, 1e-4, N_STATES))


def _agreement(rng: np.random.Generator, n: int = 10000) -> dict:
    """Largest relative difference of each compiled variant from numpy, and how often it is bit-identical."""
    worst = {name: 0.0 for name in ("numba_plain", "numba_fma")}
    same = {name: 0 for name in worst}
    out = np.empty((N_STATES, N_STATES))
    for _ in range(n):
        F, P, Q = _random_case(rng)
        ref = F @ P @ F.T + Q
        for name in worst:
            VARIANTS[name](F, P, Q, out)
            worst[name] = max(worst[name], float(np.max(np.abs(out - ref) / np.abs(ref).max())))
            same[name] += bool(np.array_equal(out, ref))
    return {name: {"max_rel_diff_vs_numpy": worst[name], "bit_identical_fraction": same[name] / n} for name in worst}


def _joseph_us(P: np.ndarray, x: np.ndarray) -> dict:
    """Microseconds per scalar Joseph update: filterpy's wrapper (as the EKF called it) against the kernel."""
    H = np.zeros((1, N_STATES))
    H[0, 0], H[0, 2] = 0.1, 1.05
    y, r, eye = 0.003, 1e-5, np.eye(N_STATES)
    fp = ExtendedKalmanFilter(dim_x=N_STATES, dim_z=1)
    z0, h0, R = np.zeros(1), np.zeros(1), np.array(((r,),))

    def with_filterpy() -> object:
        fp.x, fp.P = x, P
        fp.update(z0, HJacobian=lambda _x: H, Hx=lambda _x: h0 - y, R=R)
        return fp.P

    return _best_interleaved_us(
        {"filterpy": with_filterpy, "kernel": lambda: kernels.joseph_scalar_update(x, P, H, y, r, eye)}, n=5000
    )


def main() -> dict:
    rng = np.random.default_rng(0)
    F, P, Q = _random_case(rng)
    out = np.empty((N_STATES, N_STATES))
    ekf = PitchEkf()
    x = np.array([0.05, 0.001, 0.3, -0.2, 0.01])
    for fn in VARIANTS.values():
        fn(F, P, Q, out)  # compile / warm up
    product_us = _best_interleaved_us({name: (lambda fn=fn: fn(F, P, Q, out)) for name, fn in VARIANTS.items()})
    try:
        calls = {name: _predict_with(fn, ekf, x, P) for name, fn in VARIANTS.items()}
        calls["compiled_predict"] = lambda: ekf._predict(x, P, 0.002, 0.3, 0.5, 9.7, 0.0, 0.0)  # what the EKF runs
        predict_us = _best_interleaved_us(calls)
    finally:
        ekf_module.propagate_covariance = kernels.propagate_covariance
    joseph_us = _joseph_us(P, x)
    fastest_product = min(product_us.values())
    fastest_predict = min(predict_us.values())
    return write_results(
        "ekf_kernel",
        {
            "benchmark": "EKF covariance prediction F P F^T + Q (5 x 5): numpy vs plain numba vs FMA numba; "
            "scalar Joseph update: filterpy vs the kernel",
            "machine": {
                "platform": platform.platform(),
                "numpy": np.__version__,
                "numba": numba.__version__,
                "load_average_1min": os.getloadavg()[0],
            },
            "product_us": product_us,
            "product_ratio_to_fastest": {k: v / fastest_product for k, v in product_us.items()},
            "predict_us": predict_us,
            "predict_ratio_to_fastest": {k: v / fastest_predict for k, v in predict_us.items()},
            "agreement_with_numpy": _agreement(rng),
            "kept": "numba_plain, inside the compiled prediction (compiled_predict)",
            "joseph_update_us": joseph_us,
            "joseph_update_ratio_filterpy_over_kernel": joseph_us["filterpy"] / joseph_us["kernel"],
        },
    )


if __name__ == "__main__":
    parse_cli(__doc__)
    main()
