"""Figures of the gait database: the paper's Fig. 4 (leg over a stride) and Fig. 6 (tail over the flight).

Drawn on matplotlib's object API (``Figure``, no pyplot): no GUI backend is chosen or needed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from kangaroo_pin.control.database import GaitEntry


def _save(fig: Figure, out: str | Path) -> Path:
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    return out


def stride_series(entry: GaitEntry, samples: int = 400) -> dict[str, np.ndarray]:
    """Hip and tail angles over one stride (stance then flight) from an entry [s, rad]."""
    ts = np.linspace(0.0, entry.stance_time_s, samples // 2)
    tf = np.linspace(0.0, entry.flight_time_s, samples // 2)
    leg_st, _, _ = entry.leg_stance.evaluate(ts)
    leg_fl, _, _ = entry.leg_flight().evaluate(tf)
    tail_st, _, _ = entry.tail_stance().evaluate(ts)
    tail_fl, _, _ = entry.tail_flight.evaluate(tf)
    return {
        "t_stance_s": ts,
        "t_flight_s": tf + entry.stance_time_s,
        "hip_stance_rad": leg_st,
        "hip_flight_rad": leg_fl,
        "tail_stance_rad": tail_st,
        "tail_flight_rad": tail_fl,
    }


def plot_leg_stride(
    entry: GaitEntry,
    out: str | Path,
    *,
    rslip_theta: tuple[np.ndarray, np.ndarray] | None = None,
    zeta_rad: float = math.radians(72.0),
) -> Path:
    """Fig. 4: hip angle (relative to the body) over a stride; optionally the R-SLIP solution it was fitted to."""
    s = stride_series(entry)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.axvspan(0, entry.stance_time_s, color="0.9", label="stance")
    ax.plot(s["t_stance_s"], np.degrees(s["hip_stance_rad"]), "C0", lw=2, label="stance quintic a0..a5")
    ax.plot(s["t_flight_s"], np.degrees(s["hip_flight_rad"]), "C1", lw=2, label="flight profile")
    if rslip_theta is not None:
        t, theta = rslip_theta
        ax.plot(t, np.degrees(0.5 * zeta_rad - theta), "k:", lw=1.5, label="R-SLIP (zeta/2 - theta)")
    for tb in entry.leg_flight().boundaries_s[:-1]:
        ax.axvline(entry.stance_time_s + tb, color="C1", ls="--", lw=0.6)
    ax.set_xlabel("time from touchdown [s]")
    ax.set_ylabel("hip angle relative to body [deg]\n(+ = foot backwards)")
    ax.set_title(
        f"Leg trajectory over a stride: V = {entry.speed_m_per_s:.2f} m/s, "
        f"alpha = {math.degrees(entry.alpha_rad):.1f} deg, beta = {math.degrees(entry.beta_rad):.1f} deg",
        fontsize=9,
    )
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, out)


def plot_tail_flight(
    entry: GaitEntry,
    out: str | Path,
    *,
    law_samples: tuple[np.ndarray, np.ndarray] | None = None,
    stops_rad: tuple[float, float] = (0.0, 0.5 * math.pi),
) -> Path:
    """Fig. 6: tail angle over the flight (quintic b0..b5), its stance return, and the stops."""
    s = stride_series(entry)
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.axvspan(0, entry.stance_time_s, color="0.9", label="stance")
    ax.plot(s["t_flight_s"], np.degrees(s["tail_flight_rad"]), "C2", lw=2, label="flight quintic b0..b5")
    ax.plot(s["t_stance_s"], np.degrees(s["tail_stance_rad"]), "C2", lw=1, ls="--", label="stance return (cosine)")
    if law_samples is not None:
        t, tail = law_samples
        ax.plot(t + entry.stance_time_s, np.degrees(tail), "k:", lw=1.5, label="tail law (Pinocchio A_G)")
    for stop in stops_rad:
        ax.axhline(math.degrees(stop), color="r", lw=0.8)
    ax.set_xlabel("time from touchdown [s]")
    ax.set_ylabel("tail angle relative to body [deg]\n(0 = horizontal back, 90 = up)")
    ax.set_title(
        f"Tail trajectory: flight time {entry.flight_time_s * 1e3:.0f} ms, "
        f"landing {math.degrees(entry.beta_rad):.0f} "
        f"deg, lift-off {math.degrees(entry.liftoff_angle_rad):.1f} deg, lift-off pitch 0 deg",
        fontsize=9,
    )
    ax.legend(loc="best", fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, out)
