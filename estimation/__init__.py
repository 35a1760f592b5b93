"""Pitch estimation for the kangaroo robot (installed as kangaroo_pin.estimation).

>>> from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
>>> ekf = PitchEkf(PitchEkfConfig())          # complete from its config; IR lever arms from the URDF
>>> est = ekf.update(sample)                  # once per 2 ms tick: predict with the IMU, apply what arrived
>>> est.pitch_rad, est.height_m, est.covariance, est.rejections
"""

from kangaroo_pin.estimation.baselines import (
    ComplementaryConfig,
    ComplementaryFilter,
    MadgwickConfig,
    MadgwickFilter,
)
from kangaroo_pin.estimation.config import N_STATES, STATE_NAMES, PitchEkfConfig
from kangaroo_pin.estimation.ekf import PitchEkf, PitchEstimate, Rejection
from kangaroo_pin.estimation.evaluation import (
    EstimateLog,
    NeesResult,
    nees,
    pitch_errors,
    run_estimator,
)

__all__ = [
    "PitchEkf",
    "PitchEkfConfig",
    "PitchEstimate",
    "Rejection",
    "STATE_NAMES",
    "N_STATES",
    "ComplementaryFilter",
    "ComplementaryConfig",
    "MadgwickFilter",
    "MadgwickConfig",
    "EstimateLog",
    "run_estimator",
    "pitch_errors",
    "nees",
    "NeesResult",
]
