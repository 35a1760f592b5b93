"""The detail figures of an experiment's log: the estimator against the truth, the drives and the QP, the strides.

Drawn by :func:`kangaroo_pin.plots.plot_run` beside the standard figures, each only when the log has the channel it
needs (an experiment's log has them; a synthetic or hand-written log does not, and gets no note for them):

* ``estimator.png``: the pitch error with the filter's own 2-sigma band (``estimate/pitch_std_rad``), on a scale set
  by the bulk of the run (the first IR update's jump would set it otherwise; clipped points are counted in the
  title); the IMU's height above the ground and its vertical velocity, estimated against the truth (from ``truth/q``
  and ``truth/v`` through the model's ``imu`` frame, Pinocchio, and the logged terrain); the estimate's health.
* ``actuators.png``: the three drives' voltages with the supply limits and the share of ticks at the limit, their
  currents (the drive model's, from the logged voltage and the true joint rate) with the driver's current limit and
  the share of ticks at it, the hip and tail torques, and the pitch QP's solve times (failed solves in red).
* ``strides.png``: per stride, the stance and flight times, the pitch at touchdown, the apex height, the forward
  speed against the R-SLIP's, and the delay from each true touchdown to the controller's detection of it.
* ``biases.png``: the EKF's gyro and accelerometer bias estimates with their 2-sigma bands against the biases the
  logged readings carried (:mod:`kangaroo_pin.plots_bias`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from kangaroo_pin.model import KangarooModel
from kangaroo_pin.plots_base import new_figure, save_png
from kangaroo_pin.plots_bias import BIAS_FIELDS, plot_biases
from kangaroo_pin.robot.drives import HIP_MOTOR, TAIL_MOTOR, MotorParams
from kangaroo_pin.runlog import RunLog
from kangaroo_pin.terrain_io import terrain_from_definition

__all__ = ["DETAIL_FIGURES", "DETAIL_FIELDS", "plot_details", "imu_truth", "robust_limit", "drive_currents_a"]

DETAIL_FIGURES: tuple[str, ...] = ("estimator.png", "actuators.png", "strides.png", "biases.png")
DETAIL_FIELDS: dict[str, tuple[str, ...]] = {
    "truth": ("q", "v", "pitch_rad"),
    "estimate": (
        "pitch_rad",
        "pitch_std_rad",
        "height_m",
        "vertical_velocity_m_per_s",
        "health",
        *BIAS_FIELDS["estimate"],
    ),
    "sensors": BIAS_FIELDS["sensors"],
    "command": ("volts", "hip_torque_nm", "tail_torque_nm"),
    "qp": ("solved", "solve_time_s"),
}
"""The fields the detail figures read (besides the standard figures' own)."""
_DETECT_WINDOW_S = 0.1


@dataclass(frozen=True)
class Detail:
    """What the detail figures draw from: the log as read, the model, where to write, the title and resolution."""

    run: RunLog
    robot: KangarooModel | None
    out: Path
    title: str
    dpi: int


def robust_limit(values: np.ndarray, floor: float, quantile: float = 99.0) -> float:
    """An axis half-range that shows the bulk of ``values``: 1.3 x their ``quantile`` percentile of |value|, at
    least ``floor``."""
    finite = np.abs(values[np.isfinite(values)])
    return max(floor, 1.3 * float(np.percentile(finite, quantile))) if finite.size else floor


def imu_truth(robot: KangarooModel, q: np.ndarray, v: np.ndarray, run: RunLog) -> tuple[np.ndarray, np.ndarray]:
    """The IMU origin's true height above the ground [m] and vertical velocity [m/s] per row of ``q``, ``v``
    (the ground: the log's terrain definition, else flat at z = 0)."""
    model, data, fid = robot.model, robot.create_data(), robot.frame_id("imu")
    ground = terrain_from_definition(run.provenance.get("terrain"))
    height, vz = np.empty(len(q)), np.empty(len(q))
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k], v[k])
        placement = pin.updateFramePlacement(model, data, fid)
        x, z = float(placement.translation[0]), float(placement.translation[2])
        height[k] = z - (ground.height_m(x) if ground is not None else 0.0)
        vz[k] = float(pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED).linear[2])
    return height, vz


_DRIVES: tuple[tuple[str, str, MotorParams, str], ...] = (
    ("hip left", "hip_left", HIP_MOTOR, "tab:orange"),
    ("hip right", "hip_right", HIP_MOTOR, "tab:brown"),
    ("tail", "tail", TAIL_MOTOR, "tab:green"),
)


def drive_currents_a(volts: np.ndarray, rates_rad_per_s: np.ndarray, motors: tuple[MotorParams, ...]) -> np.ndarray:
    """(n, 3) drive currents [A]: the drive model (``MotorParams.torque_nm``: the voltage clipped at the supply, the
    current at the driver's limit) for the commanded voltages (n, 3) [V] at the joints' rates (n, 3) [rad/s]."""
    out = np.empty_like(np.asarray(volts, dtype=float))
    for j, motor in enumerate(motors):
        for k in range(len(out)):
            out[k, j] = motor.torque_nm(float(volts[k, j]), float(rates_rad_per_s[k, j]))[1]
    return out


def _current_panel(ax: Any, d: Detail, t: np.ndarray, volts: np.ndarray) -> None:
    """The drives' currents against the driver's limit (needs the truth's joint rates and the model)."""
    tr = d.run.channels.get("truth", {})
    if d.robot is None or "v" not in tr or not len(tr.get("t_s", [])) or tr["v"].shape[1] != d.robot.model.nv:
        ax.text(0.5, 0.5, "no truth/v to compute the currents from", ha="center", transform=ax.transAxes)
        return
    idx = np.clip(np.searchsorted(tr["t_s"], t, side="right") - 1, 0, len(tr["t_s"]) - 1)
    rates = np.stack([tr["v"][idx, d.robot.v_index(joint)] for _, joint, _, _ in _DRIVES], axis=1)
    currents = drive_currents_a(volts, rates, tuple(m for _, _, m, _ in _DRIVES))
    for j, (name, _, motor, colour) in enumerate(_DRIVES):
        at_limit = 100.0 * float(np.mean(np.abs(currents[:, j]) >= motor.current_limit_a - 1e-9))
        ax.plot(t, currents[:, j], color=colour, lw=0.9, label=f"{name} ({at_limit:.1f} % at the limit)")
    for limit in {m.current_limit_a for _, _, m, _ in _DRIVES}:
        ax.axhline(limit, color="red", lw=0.8, ls="--")
        ax.axhline(-limit, color="red", lw=0.8, ls="--")
    ax.legend(loc="upper right", fontsize=7)


def _estimator(d: Detail) -> Path | None:
    tr, est = d.run.channels.get("truth", {}), d.run.channels.get("estimate", {})
    if "pitch_std_rad" not in est or "pitch_rad" not in tr or not len(est.get("t_s", [])):
        return None
    fig = new_figure((8, 8))
    ax_p, ax_h, ax_v, ax_s = fig.subplots(4, 1, sharex=True)
    t = est["t_s"]
    err = np.degrees(est["pitch_rad"] - np.interp(t, tr["t_s"], tr["pitch_rad"]))
    band = 2.0 * np.degrees(est["pitch_std_rad"])
    lim = robust_limit(err, float(np.nanmedian(band)) * 1.3 if np.isfinite(band).any() else 0.5)
    ax_p.fill_between(t, -band, band, color="tab:purple", alpha=0.15, lw=0, label="2 sigma (the filter's)")
    ax_p.plot(t, err, color="tab:purple", lw=0.9, label="estimate - true")
    ax_p.set_ylim(-lim, lim)
    clipped = int(np.count_nonzero(np.abs(err) > lim))
    ax_p.set_ylabel("pitch error [deg]")
    ax_p.set_title(f"Estimator: {d.title}" + (f" ({clipped} ticks beyond the scale)" if clipped else ""))
    ax_p.legend(loc="upper right", fontsize=7)
    if d.robot is not None and "q" in tr and "v" in tr and tr["q"].shape[1] == d.robot.nq:
        h_true, vz_true = imu_truth(d.robot, tr["q"], tr["v"], d.run)
        ax_h.plot(tr["t_s"], h_true, color="k", lw=1.2, label="true")
        ax_v.plot(tr["t_s"], vz_true, color="k", lw=1.2, label="true")
    ax_h.plot(t, est["height_m"], color="tab:red", lw=0.9, ls="--", label="estimated")
    ax_v.plot(t, est["vertical_velocity_m_per_s"], color="tab:red", lw=0.9, ls="--", label="estimated")
    ax_h.set_ylabel("IMU height [m]")
    ax_v.set_ylabel("IMU vertical\nvelocity [m/s]")
    ax_h.legend(loc="upper right", fontsize=7)
    ax_s.step(t, est["health"], where="post", color="tab:gray")
    ax_s.set_yticks([0, 1, 2], ["ok", "degraded", "lost"])
    ax_s.set_xlabel("time [s]")
    for ax in (ax_p, ax_h, ax_v, ax_s):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, d.out / "estimator.png", d.dpi)


def _actuators(d: Detail) -> Path | None:
    cmd, qp = d.run.channels.get("command", {}), d.run.channels.get("qp", {})
    if "volts" not in cmd or not len(cmd.get("t_s", [])):
        return None
    fig = new_figure((8, 9))
    ax_v, ax_i, ax_t, ax_q = fig.subplots(4, 1, sharex=True)
    t, volts = cmd["t_s"], cmd["volts"]
    for i, (name, _, motor, colour) in enumerate(_DRIVES):
        at_limit = 100.0 * float(np.mean(np.abs(volts[:, i]) >= motor.supply_voltage_v - 1e-9))
        ax_v.plot(t, volts[:, i], color=colour, lw=0.9, label=f"{name} ({at_limit:.1f} % at the limit)")
    for limit in {HIP_MOTOR.supply_voltage_v, TAIL_MOTOR.supply_voltage_v}:
        ax_v.axhline(limit, color="red", lw=0.8, ls="--")
        ax_v.axhline(-limit, color="red", lw=0.8, ls="--")
    ax_v.set_ylabel("voltage [V]")
    ax_v.set_title(f"Drives and QP: {d.title}")
    ax_v.legend(loc="upper right", fontsize=7)
    _current_panel(ax_i, d, t, volts)
    ax_i.set_ylabel("current [A]\n(drive model)")
    ax_t.plot(t, cmd["hip_torque_nm"], color="tab:orange", lw=0.9, label="hips (mean)")
    ax_t.plot(t, cmd["tail_torque_nm"], color="tab:green", lw=0.9, label="tail")
    ax_t.set_ylabel("torque [N m]")
    ax_t.legend(loc="upper right", fontsize=7)
    if "solve_time_s" in qp and len(qp["t_s"]):
        ok = np.asarray(qp["solved"], dtype=bool)
        ax_q.plot(qp["t_s"][ok], 1e3 * qp["solve_time_s"][ok], ".", ms=1.5, color="tab:blue", label="solved")
        failed = f"failed ({int((~ok).sum())})"
        ax_q.plot(qp["t_s"][~ok], 1e3 * qp["solve_time_s"][~ok], "x", ms=4, color="red", label=failed)
        ax_q.legend(loc="upper right", fontsize=7)
    ax_q.set_ylabel("QP solve time [ms]")
    ax_q.set_xlabel("time [s]")
    for ax in (ax_v, ax_i, ax_t, ax_q):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, d.out / "actuators.png", d.dpi)


def touchdown_delays_s(events: list[tuple[float, str, str]]) -> np.ndarray:
    """Per true touchdown, the time to the controller's next detected touchdown within 0.1 s [s] (NaN if none)."""
    detected = np.array([t for t, kind, _ in events if kind == "detected_touchdown"])
    out = []
    for t, kind, _ in events:
        if kind != "touchdown":
            continue
        later = detected[(detected >= t - _DETECT_WINDOW_S) & (detected <= t + _DETECT_WINDOW_S)]
        out.append(float(later[np.argmin(np.abs(later - t))] - t) if later.size else np.nan)
    return np.array(out)


def _strides(d: Detail) -> Path | None:
    summary = d.run.summary or {}
    rows = summary.get("per_stride") or []
    if not rows:
        return None
    idx = np.array([r["index"] for r in rows])
    fig = new_figure((8, 8))
    axes = fig.subplots(5, 1, sharex=False)
    axes[0].plot(idx, [1e3 * r["stance_time_s"] for r in rows], "o-", ms=3, label="stance")
    axes[0].plot(idx, [1e3 * r["flight_time_s"] for r in rows], "s-", ms=3, label="flight")
    axes[0].set_ylabel("time [ms]")
    axes[0].legend(loc="best", fontsize=7)
    axes[0].set_title(f"Strides: {d.title}")
    axes[1].plot(idx, [r["pitch_at_touchdown_deg"] for r in rows], "o-", ms=3, color="k")
    axes[1].set_ylabel("pitch at\ntouchdown [deg]")
    axes[2].plot(idx, [r["apex_height_m"] for r in rows], "o-", ms=3, color="tab:blue")
    axes[2].set_ylabel("apex [m]")
    axes[3].plot(idx, [r["forward_speed_m_per_s"] for r in rows], "o-", ms=3, color="tab:green")
    if summary.get("rslip_forward_speed_m_per_s"):
        axes[3].axhline(summary["rslip_forward_speed_m_per_s"], color="k", ls="--", lw=0.8, label="R-SLIP")
        axes[3].legend(loc="best", fontsize=7)
    axes[3].set_ylabel("speed [m/s]")
    axes[3].set_xlabel("stride")
    delays = touchdown_delays_s(d.run.events())
    axes[4].plot(np.arange(1, len(delays) + 1), 1e3 * delays, "o-", ms=3, color="tab:red")
    axes[4].set_ylabel("detection\ndelay [ms]")
    axes[4].set_xlabel("true touchdown")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_png(fig, d.out / "strides.png", d.dpi)


def plot_details(d: Detail) -> list[Path | None]:
    """The detail figures of :data:`DETAIL_FIGURES`, in that order (None where the log lacks their channel)."""
    return [_estimator(d), _actuators(d), _strides(d), plot_biases(d)]
