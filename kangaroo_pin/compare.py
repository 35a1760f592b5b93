"""Runs side by side: a table of their summaries, the config fields they differ in, and one overlay figure.

>>> from kangaroo_pin.compare import compare_runs, plot_compare
>>> cmp = compare_runs(["runs/a", "runs/b"])
>>> cmp.rows[0]["pitch_rms_deg"], cmp.config_differences     # {"controller.qp.w_tail": [1.0, 2.0], ...}
>>> plot_compare(cmp, "compare.png")

The figure (``compare.png``): true pitch and the estimate's error against time [deg], the COM height [m], and per
stride the forward speed [m/s] and the pitch at touchdown [deg], one colour per run.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from kangaroo_pin.errors import KangarooError
from kangaroo_pin.plots import MAX_PLOT_ROWS, new_figure, save_png
from kangaroo_pin.runlog import RunLog, read_run_log

__all__ = ["Comparison", "compare_runs", "plot_compare", "SUMMARY_COLUMNS", "COMPARE_FIELDS"]

SUMMARY_COLUMNS: tuple[str, ...] = (
    "controller",
    "seed",
    "strides_completed",
    "failure_cause",
    "pitch_rms_deg",
    "pitch_max_deg",
    "estimate_rms_error_deg",
    "forward_speed_m_per_s",
    "forward_speed_error_percent",
    "qp_failures",
    "sim_time_s",
)
"""The summary figures the table shows, one row per run."""
COMPARE_FIELDS: dict[str, tuple[str, ...]] = {
    "truth": ("pitch_rad", "com_m"),
    "estimate": ("pitch_rad",),
    "events": ("kind", "detail"),
}
"""What the figure reads of each log (at most :data:`~kangaroo_pin.plots.MAX_PLOT_ROWS` rows per channel)."""


@dataclass
class Comparison:
    """Runs compared.

    Attributes:
        names: a short name per run (its directory, or the file's name).
        runs: the logs as read (:data:`COMPARE_FIELDS`).
        rows: per run, its name and the :data:`SUMMARY_COLUMNS` figures (None where its summary lacks one).
        config_differences: dotted config field -> the value in each run, for the fields that differ.
    """

    names: list[str]
    runs: list[RunLog]
    rows: list[dict[str, Any]]
    config_differences: dict[str, list[Any]]


def _flatten(config: Any, prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted name -> value."""
    if not isinstance(config, dict):
        return {prefix: config}
    out: dict[str, Any] = {}
    for key, value in config.items():
        out.update(_flatten(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def _name(run: RunLog) -> str:
    return run.path.parent.name if run.path.name == "log.h5" else run.path.name


def compare_runs(paths: Sequence[str | Path]) -> Comparison:
    """Read the runs (directories or ``.h5`` logs) and tabulate them.

    Raises:
        KangarooError: fewer than two runs. RunLogError: a log cannot be read.
    """
    if len(paths) < 2:
        raise KangarooError(f"compare needs at least two runs; got {len(paths)}")
    runs = [read_run_log(p, fields=COMPARE_FIELDS, max_rows=MAX_PLOT_ROWS) for p in paths]
    names = [_name(r) for r in runs]
    if len(set(names)) < len(names):
        names = [str(r.path) for r in runs]
    rows = []
    for name, run in zip(names, runs):
        s = run.summary or {}
        rows.append({"run": name} | {k: s.get(k) for k in SUMMARY_COLUMNS})
    flat = [_flatten(r.config) for r in runs]
    keys = sorted(set().union(*flat))
    diffs = {k: [f.get(k) for f in flat] for k in keys if any(f.get(k) != flat[0].get(k) for f in flat[1:])}
    return Comparison(names=names, runs=runs, rows=rows, config_differences=diffs)


def _time_panels(axes: Any, cmp: Comparison, colours: list[Any]) -> None:
    """True pitch, the estimate's error [deg] and the COM height [m] against time, one line per run."""
    ax_p, ax_e, ax_z = axes
    for name, run, colour in zip(cmp.names, cmp.runs, colours):
        truth, est = run.channels.get("truth", {}), run.channels.get("estimate", {})
        if "pitch_rad" in truth:
            ax_p.plot(truth["t_s"], np.degrees(truth["pitch_rad"]), color=colour, lw=1.0, label=name)
            if "pitch_rad" in est and len(est["t_s"]):
                true_at = np.interp(est["t_s"], truth["t_s"], truth["pitch_rad"])
                ax_e.plot(est["t_s"], np.degrees(est["pitch_rad"] - true_at), color=colour, lw=0.8)
        if "com_m" in truth:
            ax_z.plot(truth["t_s"], truth["com_m"][:, 2], color=colour, lw=1.0)
    ax_p.set_ylabel("true pitch [deg]")
    ax_e.set_ylabel("estimate - true [deg]")
    ax_z.set_ylabel("COM height [m]")
    ax_z.set_xlabel("time [s]")
    ax_p.legend(loc="best", fontsize=7)


def _stride_panels(axes: Any, cmp: Comparison, colours: list[Any]) -> None:
    """Per stride: the forward speed [m/s] and the pitch at touchdown [deg], one line per run."""
    ax_v, ax_td = axes
    for run, colour in zip(cmp.runs, colours):
        rows = (run.summary or {}).get("per_stride") or []
        if not rows:
            continue
        idx = [r["index"] for r in rows]
        ax_v.plot(idx, [r["forward_speed_m_per_s"] for r in rows], "o-", color=colour, ms=3, lw=1.0)
        ax_td.plot(idx, [r["pitch_at_touchdown_deg"] for r in rows], "o-", color=colour, ms=3, lw=1.0)
    ax_v.set_ylabel("forward speed [m/s]")
    ax_td.set_ylabel("pitch at touchdown [deg]")
    ax_td.set_xlabel("stride")


def plot_compare(cmp: Comparison, out: str | Path, *, dpi: int = 120) -> Path:
    """Draw the overlay figure to ``out`` (a PNG); returns its path."""
    fig = new_figure((11, 7.5))
    grid = fig.add_gridspec(3, 2, width_ratios=(2.2, 1.0))
    time_axes = [fig.add_subplot(grid[0, 0])]
    time_axes += [fig.add_subplot(grid[i, 0], sharex=time_axes[0]) for i in (1, 2)]
    stride_axes = [fig.add_subplot(grid[0, 1])]
    stride_axes.append(fig.add_subplot(grid[1, 1], sharex=stride_axes[0]))
    colours = [f"C{i % 10}" for i in range(len(cmp.runs))]
    _time_panels(time_axes, cmp, colours)
    _stride_panels(stride_axes, cmp, colours)
    for ax in time_axes + stride_axes:
        ax.grid(alpha=0.3)
    table_ax = fig.add_subplot(grid[2, 1])
    table_ax.axis("off")
    lines = [
        f"{r['run']}: {r['strides_completed']} strides, pitch RMS {_fmt(r['pitch_rms_deg'])} deg" for r in cmp.rows
    ]
    table_ax.text(0.0, 1.0, "\n".join(lines), va="top", fontsize=7, family="monospace", transform=table_ax.transAxes)
    fig.suptitle(f"{len(cmp.runs)} runs compared")
    fig.tight_layout()
    return save_png(fig, Path(out), dpi)


def _fmt(x: Any) -> str:
    return f"{x:.2f}" if isinstance(x, float) else str(x)
