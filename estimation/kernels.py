"""Compiled (numba) kernels of the pitch EKF's hot path.

:func:`propagate_covariance` is the prediction's ``P' = F P F^T + Q`` (5 x 5). numpy hands each of the two products
to OpenBLAS's dgemm, which costs about 1 us of call overhead per product for 125 multiply-adds. The kernel does the
same arithmetic in one call: each element is the chain of fused multiply-adds over k = 0..n-1 starting from +0.0,
which is how OpenBLAS's dgemm kernel accumulates a product this small, so the result is bit-identical to
``(F @ P) @ F.T + Q`` on this project's machine (checked on 1e5 random covariances and on replayed EKF runs,
covariances compared byte for byte). On a machine whose BLAS accumulates differently the two agree to rounding.
"""

from __future__ import annotations

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic


@intrinsic
def _fma(typingctx, a, b, c):
    """a * b + c with one rounding (LLVM's llvm.fma.f64; a hardware FMA on x86-64 with FMA3)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True)
def propagate_covariance(F: np.ndarray, P: np.ndarray, Q: np.ndarray, out: np.ndarray) -> None:
    """out = (F P) F^T + Q for square float64 matrices (the covariance's units; F dimensionless per step).

    Every product element is accumulated as fma(a_k, b_k, acc) over k in order from acc = +0.0 (see the module
    docstring); ``out`` must not alias F, P or Q.
    """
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
