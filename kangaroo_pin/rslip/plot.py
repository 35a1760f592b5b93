"""Fig. 3 of the paper as a PNG: fixed points over (alpha, beta), one colour per touchdown speed,
filled markers = stable, hollow = unstable. Uses matplotlib's Agg backend (headless)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

from kangaroo_pin.rslip.analysis import FixedPoint

__all__ = ["plot_fixed_point_map"]


def plot_fixed_point_map(points: Sequence[FixedPoint], out_path: str | Path, *, title: str | None = None) -> Path:
    """Draw the fixed points (alpha on x, beta on y, in degrees) and write a PNG; returns the path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_path)
    speeds = sorted({p.speed_m_per_s for p in points})
    fig, ax = plt.subplots(figsize=(6.4, 4.8), dpi=120)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, v in enumerate(speeds):
        c = colours[i % len(colours)]
        pts = [p for p in points if p.speed_m_per_s == v]
        st = [p for p in pts if p.stable]
        un = [p for p in pts if not p.stable]
        ax.plot(
            [math.degrees(p.alpha_rad) for p in st],
            [math.degrees(p.beta_rad) for p in st],
            "o",
            color=c,
            markersize=4,
            label=f"{v:g} m/s stable",
        )
        ax.plot(
            [math.degrees(p.alpha_rad) for p in un],
            [math.degrees(p.beta_rad) for p in un],
            "o",
            color=c,
            markerfacecolor="none",
            markersize=4,
            label=f"{v:g} m/s unstable",
        )
    ax.set_xlabel("touchdown velocity angle alpha [deg]")
    ax.set_ylabel("landing angle beta [deg]")
    ax.set_xlim(0, 90)
    ax.set_title(title or "R-SLIP fixed points (filled: stable, hollow: unstable)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
