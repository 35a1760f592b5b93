"""Run an estimator over recorded samples and score it against the truth (RMSE, max error, NEES)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kangaroo_pin.estimation.ekf import PitchEstimate
from kangaroo_pin.robot.samples import SensorSample


@dataclass(frozen=True)
class EstimateLog:
    """Per-tick estimates as arrays (N,) and, for the EKF, states (N, 5) and covariances (N, 5, 5)."""

    t_s: np.ndarray
    pitch_rad: np.ndarray
    states: np.ndarray | None
    covariances: np.ndarray | None
    estimates: list[PitchEstimate]


def run_estimator(estimator, samples: list[SensorSample], keep_covariance: bool = True) -> EstimateLog:
    """Feed every sample to ``estimator.update`` (anything with the PitchEkf interface) and collect the output."""
    ests = [estimator.update(s) for s in samples]
    t = np.array([e.t_s for e in ests])
    pitch = np.array([e.pitch_rad for e in ests])
    if keep_covariance and ests and ests[0].covariance is not None:
        states = np.array([e.state for e in ests])
        covs = np.array([e.covariance for e in ests])
    else:
        states, covs = None, None
    return EstimateLog(t_s=t, pitch_rad=pitch, states=states, covariances=covs, estimates=ests)


def pitch_errors(log: EstimateLog, true_pitch_rad: np.ndarray, mask: np.ndarray | None = None) -> dict[str, float]:
    """RMSE and max |error| of pitch [rad] (and in degrees) over ``mask`` (default: all ticks)."""
    err = log.pitch_rad - true_pitch_rad
    if mask is not None:
        err = err[mask]
    rmse = float(np.sqrt(np.mean(err**2)))
    mx = float(np.max(np.abs(err)))
    return {"rmse_rad": rmse, "max_rad": mx, "rmse_deg": float(np.degrees(rmse)), "max_deg": float(np.degrees(mx))}


def nees(states: np.ndarray, covariances: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Normalised estimation error squared per tick: e^T P^-1 e (Cholesky solve), shape (N,)."""
    e = states - truth
    out = np.empty(len(e))
    for k in range(len(e)):
        L = np.linalg.cholesky(covariances[k])
        z = np.linalg.solve(L, e[k])
        out[k] = z @ z
    return out


@dataclass(frozen=True)
class NeesResult:
    """Monte Carlo consistency check.

    Attributes:
        nees: (runs, ticks) NEES of every run and tick.
        anees: (ticks,) average over the runs.
        bounds: two-sided 95 % chi-square bounds of the per-tick average over ``runs`` runs of an n-state filter.
        per_state: (5,) mean of e_i^2 / P_ii over runs and ticks (1 for a consistent filter).
    """

    nees: np.ndarray
    anees: np.ndarray
    bounds: tuple[float, float]
    per_state: np.ndarray

    @property
    def mean_anees(self) -> float:
        return float(np.mean(self.anees))

    @property
    def fraction_inside(self) -> float:
        lo, hi = self.bounds
        return float(np.mean((self.anees >= lo) & (self.anees <= hi)))
