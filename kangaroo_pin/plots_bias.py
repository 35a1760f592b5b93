"""``biases.png``: the EKF's sensor-bias estimates with their 2-sigma bands against the biases in the logged readings.

The log holds each raw reading (``sensors``) and the true motion (``truth``), so the bias a reading carried is the
reading less what a perfect sensor would have read, averaged over :data:`BIAS_WINDOW_S` to take the white noise out:

* gyro y: ``sensors/gyro_rad_per_s[:, 1]`` less the true pitch rate (``truth/v``'s pitch column; the IMU's y axis is
  the body's, the rate the same at every point of the body);
* accelerometer z: ``sensors/accel_m_per_s2[:, 2]`` less the true specific force along the IMU's z, from the truth's
  q, v and its acceleration (v differenced along the log) through the model's ``imu`` frame (Pinocchio).

The estimates are ``estimate/gyro_bias_rad_per_s`` and ``estimate/accel_bias_z_m_per_s2`` with their 1-sigma
``*_std_*`` (logged since the bias fields were added; older logs get no figure).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from kangaroo_pin.model import KangarooModel
from kangaroo_pin.plots_base import new_figure, save_png

if TYPE_CHECKING:
    from kangaroo_pin.plots_detail import Detail

__all__ = ["BIAS_FIELDS", "BIAS_WINDOW_S", "reading_biases", "plot_biases"]

BIAS_WINDOW_S: float = 0.2
"""The moving-average window over which a reading's bias is taken from its residuals [s]."""
BIAS_FIELDS: dict[str, tuple[str, ...]] = {
    "estimate": (
        "gyro_bias_rad_per_s",
        "gyro_bias_std_rad_per_s",
        "accel_bias_z_m_per_s2",
        "accel_bias_z_std_m_per_s2",
    ),
    "sensors": ("gyro_rad_per_s", "accel_m_per_s2", "stamps_s", "present"),
}
"""The fields the figure reads (besides the truth's q, v)."""


def _moving_mean(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """The mean of ``x`` over the ``window_s`` centred on each ``t`` (NaNs left out)."""
    ok = np.isfinite(x)
    c = np.concatenate([[0.0], np.cumsum(np.where(ok, x, 0.0))])
    n = np.concatenate([[0], np.cumsum(ok)])
    lo = np.searchsorted(t, t - window_s / 2.0, side="left")
    hi = np.searchsorted(t, t + window_s / 2.0, side="right")
    count = n[hi] - n[lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, (c[hi] - c[lo]) / np.maximum(count, 1), np.nan)


def _specific_force_z(robot: KangarooModel, t: np.ndarray, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The true specific force along the IMU frame's z at each truth row [m/s^2]: the acceleration over the interval
    that ends at the row (v differenced backwards: what the reading stamped at the row's time measured; a central
    difference, half a tick later, leaves stride-periodic residuals of about 0.1 m/s^2 in a 0.2 s mean)."""
    model, data, fid = robot.model, robot.create_data(), robot.frame_id("imu")
    a = np.empty_like(v)
    a[1:] = np.diff(v, axis=0) / np.diff(t)[:, None]
    a[0] = a[1]
    g = np.array([0.0, 0.0, -9.81])
    out = np.empty(len(t))
    for k in range(len(t)):
        pin.forwardKinematics(model, data, q[k], v[k], a[k])
        placement = pin.updateFramePlacement(model, data, fid)
        acc = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL).linear
        out[k] = float(acc[2] - placement.rotation.T.dot(g)[2])
    return out


def reading_biases(robot: KangarooModel | None, run: Any) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """The biases the logged IMU readings carried: ``{"gyro_y": (t [s], bias [rad/s]), "accel_z": (t, [m/s^2])}``
    (a key is missing when the log or the model cannot give it)."""
    tr, s = run.channels.get("truth", {}), run.channels.get("sensors", {})
    if "gyro_rad_per_s" not in s or "v" not in tr or not len(tr.get("t_s", [])) or not len(s.get("t_s", [])):
        return {}
    t_true, v = tr["t_s"], tr["v"]
    imu = np.asarray(s["present"][:, 0], dtype=bool) & np.isfinite(s["stamps_s"][:, 1])
    imu &= s["stamps_s"][:, 1] >= t_true[min(1, len(t_true) - 1)]  # readings the truth covers (and its first interval)
    t_r = s["stamps_s"][imu, 1]  # each reading at its own stamp
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    if robot is not None and v.shape[1] == robot.nv and robot.root == "sagittal":
        rate = np.interp(t_r, t_true, v[:, 2])  # (vx, vz, pitch rate, joints...)
        out["gyro_y"] = (t_r, _moving_mean(t_r, s["gyro_rad_per_s"][imu, 1] - rate, BIAS_WINDOW_S))
        if len(t_true) > 2 and np.all(np.diff(t_true) > 0):
            f_z = np.interp(t_r, t_true, _specific_force_z(robot, t_true, tr["q"], v))
            out["accel_z"] = (t_r, _moving_mean(t_r, s["accel_m_per_s2"][imu, 2] - f_z, BIAS_WINDOW_S))
    return out


def _panel(ax: Any, t: np.ndarray, est: np.ndarray, std: np.ndarray, truth: Any, scale: float, unit: str) -> None:
    ax.fill_between(t, scale * (est - 2 * std), scale * (est + 2 * std), color="tab:red", alpha=0.15, lw=0)
    ax.plot(t, scale * est, color="tab:red", lw=0.9, ls="--", label="estimated (2 sigma: the filter's)")
    if truth is not None:
        ax.plot(truth[0], scale * truth[1], color="k", lw=1.0, label=f"in the readings ({BIAS_WINDOW_S:g} s mean)")
    ax.set_ylabel(unit)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize=7)


def plot_biases(d: Detail) -> Path | None:
    """biases.png (None when the log has no bias estimates)."""
    est = d.run.channels.get("estimate", {})
    if "gyro_bias_rad_per_s" not in est or not len(est.get("t_s", [])):
        return None
    truth = reading_biases(d.robot, d.run)
    fig = new_figure((8, 5.5))
    ax_g, ax_a = fig.subplots(2, 1, sharex=True)
    t = est["t_s"]
    _panel(ax_g, t, est["gyro_bias_rad_per_s"], est["gyro_bias_std_rad_per_s"], truth.get("gyro_y"), 180 / np.pi,
           "gyro y bias [deg/s]")  # fmt: skip
    _panel(ax_a, t, est["accel_bias_z_m_per_s2"], est["accel_bias_z_std_m_per_s2"], truth.get("accel_z"), 1.0,
           "accel z bias [m/s^2]")  # fmt: skip
    ax_g.set_title(f"IMU biases: {d.title}")
    ax_a.set_xlabel("time [s]")
    fig.tight_layout()
    return save_png(fig, d.out / "biases.png", d.dpi)
