"""The pitch EKF run offline on a run log's sensor samples, scored against the log's truth as the run scored it.

The estimator sees nothing but the samples (:meth:`~kangaroo_pin.estimation.PitchEkf.update`), so the log's
``sensors`` channel gives it exactly its inputs in the run: with the run's own EKF config the estimates are the
run's, bit for bit, and so is the summary's ``estimate_rms_error_deg``; with another config the same data give that
config's figures, without the simulator (and without the controller, whose commands did not depend on the new
estimates: an open-loop comparison).

The score pairs the estimate made from tick k's sample with the truth row logged after tick k's step, as the
experiment's judge does (:class:`~kangaroo_pin.experiment.judge.Judge`), and keeps the controller's rule for a
refused sample (the tick holds the last estimate it used).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kangaroo_pin.estimation import PitchEkf, PitchEkfConfig
from kangaroo_pin.estimation.ekf import FLAG_SAMPLE_REJECTED, PitchEstimate
from kangaroo_pin.experiment.rebuild import logged_config, logged_urdf
from kangaroo_pin.experiment.sensor_record import SENSORS_CHANNEL, sensor_samples
from kangaroo_pin.model import load_robot
from kangaroo_pin.runlog import RunLog, RunLogError

__all__ = ["Reestimate", "reestimate"]


@dataclass
class Reestimate:
    """The EKF's figures on a log.

    Attributes:
        n_ticks: samples fed.
        n_scored_ticks: ticks with a truth row to score against.
        estimate_rms_error_deg, estimate_max_error_deg: |estimate - true pitch| over the scored ticks [deg].
        n_ticks_by_health: ticks per health reason (the EKF's own counts); n_refusals_by_reason: refused readings
        per reason; n_reinitialisations: how often the filter started over.
        t_s, pitch_rad, pitch_std_rad: per tick, the estimate's time [s], pitch [rad] and its 1-sigma [rad].
        error_rad: per scored tick, estimate - truth [rad].
    """

    n_ticks: int
    n_scored_ticks: int
    estimate_rms_error_deg: float
    estimate_max_error_deg: float
    n_ticks_by_health: dict[str, int]
    n_refusals_by_reason: dict[str, int]
    n_reinitialisations: int
    t_s: np.ndarray = field(repr=False)
    pitch_rad: np.ndarray = field(repr=False)
    pitch_std_rad: np.ndarray = field(repr=False)
    error_rad: np.ndarray = field(repr=False)

    def figures(self) -> dict[str, object]:
        """The scalar figures as a JSON-ready dict."""
        return {
            "n_ticks": self.n_ticks,
            "n_scored_ticks": self.n_scored_ticks,
            "estimate_rms_error_deg": self.estimate_rms_error_deg,
            "estimate_max_error_deg": self.estimate_max_error_deg,
            "n_ticks_by_health": self.n_ticks_by_health,
            "n_refusals_by_reason": self.n_refusals_by_reason,
            "n_reinitialisations": self.n_reinitialisations,
        }


def _held_pitches(estimates: list[PitchEstimate]) -> list[float]:
    """The pitch the controller used per tick: a refused sample's tick keeps the last tick's (Controller.step)."""
    used: list[float] = []
    for est in estimates:
        if used and FLAG_SAMPLE_REJECTED in est.flags:
            used.append(used[-1])
        else:
            used.append(float(est.pitch_rad))
    return used


def reestimate(run: RunLog, ekf_config: PitchEkfConfig | None = None, urdf: str | Path | None = None) -> Reestimate:
    """Run the EKF (``ekf_config``, default the run's own) over the log's sensors and score it against its truth.

    ``urdf``: the controller's robot description (default: the run's, :func:`logged_urdf`).

    Raises:
        RunLogError: the log has no sensors channel (before format 3) or no truth channel.
    """
    if not run.has(SENSORS_CHANNEL):
        raise RunLogError(
            f"{run.path}: no sensors channel (logs have it from format 3; this one is format {run.format_version}); "
            f"run the experiment again with this version to re-estimate it"
        )
    if not run.has("truth", "pitch_rad"):
        raise RunLogError(f"{run.path}: no truth/pitch_rad to score the estimates against")
    config = ekf_config if ekf_config is not None else logged_config(run).controller.ekf
    robot = load_robot(urdf_path=urdf if urdf is not None else logged_urdf(run))
    ekf = PitchEkf(config, robot)
    estimates = [ekf.update(s) for s in sensor_samples(run.channel(SENSORS_CHANNEL))]
    used = np.array(_held_pitches(estimates))
    truth = run.channel("truth")
    n = len(estimates)
    if len(truth["t_s"]) in (n, n - 1):  # one truth row per tick (a diverged run's last tick has none)
        scored = len(truth["t_s"])
        err = list(used[:scored] - truth["pitch_rad"])
    else:  # every k-th tick logged: pair each truth row with the tick that ended at its time
        tick_t = np.asarray(run.channel(SENSORS_CHANNEL)["t_s"])
        idx = np.searchsorted(tick_t, truth["t_s"] - 0.5 * float(np.median(np.diff(tick_t))), side="left") - 1
        keep = (idx >= 0) & (idx < n)
        scored = int(np.count_nonzero(keep))
        err = list(used[idx[keep]] - truth["pitch_rad"][keep])
    # the same operations as the run's summary (result_from_judge) on the same floats: the same figure to the bit
    rms = math.degrees(float(np.sqrt(np.mean(np.square(err))))) if err else math.nan
    return Reestimate(
        n_ticks=n,
        n_scored_ticks=scored,
        estimate_rms_error_deg=rms,
        estimate_max_error_deg=math.degrees(float(np.max(np.abs(err)))) if err else math.nan,
        n_ticks_by_health=dict(ekf.health_counts),
        n_refusals_by_reason=dict(ekf.rejection_counts),
        n_reinitialisations=len(ekf.reinit_times_s),
        t_s=np.array([e.t_s for e in estimates]),
        pitch_rad=np.array([e.pitch_rad for e in estimates]),
        pitch_std_rad=np.array([e.pitch_std_rad for e in estimates]),
        error_rad=np.array(err),
    )
