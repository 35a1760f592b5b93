"""The standard figure set of a run, to PNG (matplotlib, Agg backend): ``kangaroo plot runs/NAME``.

>>> from kangaroo_pin.plots import plot_run
>>> paths = plot_run("runs/demo", "runs/demo/figures")

Drawn on matplotlib's Agg canvas without pyplot, so it runs headless and leaves pyplot's state alone.

Figures (each skipped, with a note, when the log lacks what it needs):

* ``pitch.png``: body pitch, true (``truth/pitch_rad``, or q's pitch) vs estimated (``estimate/pitch_rad``), and
  the estimation error, in degrees (its scale set by the bulk of the run: the first IR update's jump is counted, not
  drawn to scale).
* ``joints.png``: tail angle and leg angles (hips, spring deflections) from ``truth/q``, with the commanded
  references (``command/*_ref_rad``) dashed when logged, in degrees.
* ``com_path.png``: the centre-of-mass path in the sagittal x-z plane as in the paper's Fig. 10, stance
  portions drawn heavier, touchdowns and lift-offs marked, over the ground (the terrain the log records, else flat).
  Uses ``truth/com_m`` or computes the COM from q.

The detail figures of an experiment's log (``estimator.png``, ``actuators.png``, ``strides.png``, ``biases.png``: the
estimator against the truth with its 2-sigma band, the drives and the QP, the per-stride trends, the IMU biases) are
drawn by :mod:`kangaroo_pin.plots_detail` when the log has their channels.

Phase bands: stance intervals (first touchdown -> next lift-off from the ``events`` channel, else from
``truth/in_stance``) are shaded on the time plots; ``failure`` events are red dash-dotted lines. Degrees appear
only here, at the edge, as the design notes ask.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from kangaroo_pin.model import KangarooModel, load_robot
from kangaroo_pin.plots_base import PlotError, new_figure, save_png
from kangaroo_pin.plots_detail import DETAIL_FIELDS, DETAIL_FIGURES, Detail, plot_details, robust_limit
from kangaroo_pin.runlog import RunLog, read_run_log
from kangaroo_pin.terrain_io import terrain_from_definition

__all__ = [
    "plot_run",
    "stance_intervals",
    "ground_line",
    "FIGURES",
    "DETAIL_FIGURES",
    "PlotError",
    "MAX_PLOT_ROWS",
    "new_figure",
    "save_png",
]

FIGURES: tuple[str, ...] = ("pitch.png", "joints.png", "com_path.png")
MAX_PLOT_ROWS: int = 20_000
"""A log is read with at most this many rows per channel (every k-th row of a longer run; the events whole): a
figure 1,000 pixels wide shows no more, and memory stays bounded however long the run."""
PLOT_FIELDS: dict[str, tuple[str, ...]] = {
    "truth": ("q", "pitch_rad", "in_stance", "com_m", *DETAIL_FIELDS["truth"]),
    "estimate": ("pitch_rad", *DETAIL_FIELDS["estimate"]),
    "command": ("tail_ref_rad", "hip_ref_rad", "hip_left_ref_rad", "hip_right_ref_rad", *DETAIL_FIELDS["command"]),
    "qp": DETAIL_FIELDS["qp"],
    "sensors": DETAIL_FIELDS["sensors"],
    "events": ("kind", "detail"),
}
"""What the figures draw from: the only channels and fields plot_run reads."""


_STANCE_COLOUR = "#f4c27a"


def stance_intervals(run: Any) -> list[tuple[float, float]]:
    """Stance intervals [s] of a run: from touchdown/liftoff events, else from truth/in_stance; else []."""
    ev = run.events()
    if any(k in ("touchdown", "liftoff") for _, k, _ in ev):
        out, start = [], None
        for t, kind, _ in ev:
            if kind == "touchdown" and start is None:
                start = t
            elif kind == "liftoff" and start is not None:
                out.append((start, t))
                start = None
        if start is not None:
            t_end = max((float(ch["t_s"][-1]) for ch in run.channels.values() if len(ch.get("t_s", []))), default=start)
            out.append((start, t_end))
        return out
    tr = run.channels.get("truth", {})
    if "in_stance" in tr and len(tr["in_stance"]):
        s = np.asarray(tr["in_stance"], dtype=bool)
        t = np.asarray(tr["t_s"], dtype=float)
        edges = np.flatnonzero(np.diff(np.concatenate([[False], s, [False]]).astype(int)))
        return [(float(t[a]), float(t[min(b, len(t) - 1)])) for a, b in zip(edges[::2], edges[1::2])]
    return []


def ground_line(
    provenance: dict[str, Any], x_lo_m: float, x_hi_m: float, n: int = 400
) -> tuple[np.ndarray, np.ndarray]:
    """The ground's surface height [m] at ``n`` points over x in [x_lo_m, x_hi_m] [m]: the terrain the log's
    provenance defines (uneven ground, an incline), else flat at z = 0."""
    x = np.linspace(x_lo_m, x_hi_m, n) if np.isfinite([x_lo_m, x_hi_m]).all() else np.zeros(2)
    ground = terrain_from_definition(provenance.get("terrain"))
    return x, (np.array([ground.height_m(float(xi)) for xi in x]) if ground is not None else np.zeros(len(x)))


def _shade(ax: Any, intervals: list[tuple[float, float]], failures: list[float] | None = None) -> None:
    for i, (a, b) in enumerate(intervals):
        ax.axvspan(a, b, color=_STANCE_COLOUR, alpha=0.35, lw=0, label="stance" if i == 0 else None)
    for i, t in enumerate(failures or []):
        ax.axvline(t, color="red", lw=1.2, ls="-.", label="failure" if i == 0 else None)


def _robot_for(run: Any, nq: int, robot: Any) -> Any:
    if robot is not None:
        return robot if robot.nq == nq else None
    for root in ("sagittal", "free-flyer"):
        r = load_robot(root)
        if r.nq == nq:
            return r
    return None


@dataclass(frozen=True)
class _Run:
    """What the figures of one run draw from: its channels as read, the phase bands, and where to write."""

    out: Path
    title: str
    stance: list[tuple[float, float]]
    failures: list[float]
    truth: dict[str, Any]
    est: dict[str, Any]
    cmd: dict[str, Any]
    t_truth: np.ndarray
    q: np.ndarray | None
    rb: KangarooModel | None
    note: Callable[[str], None]
    dpi: int
    provenance: dict[str, Any] = field(default_factory=dict)


def plot_run(
    log: Any, out_dir: str | Path, *, robot: Any = None, notes: list[str] | None = None, dpi: int = 120
) -> list[Path]:
    """Draw the standard figures of a run to PNG files in ``out_dir``; returns the paths written.

    Args:
        log: a RunLog, a run directory (holding ``log.h5``) or a ``.h5`` run log.
        out_dir: where the PNGs go (created).
        robot: the KangarooModel the run used (default: the shipped model whose nq fits ``truth/q``).
        notes: a list that receives one line per figure skipped or degraded (default: printed on stderr).
        dpi: resolution.
    """
    run = log if isinstance(log, RunLog) else read_run_log(log, fields=PLOT_FIELDS, max_rows=MAX_PLOT_ROWS)
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlotError(f"cannot write the figures to {out}: {exc.strerror or exc}") from None
    said: list[str] = [] if notes is None else notes

    def note(msg: str) -> None:
        said.append(msg)
        if notes is None:
            print(f"kangaroo plot: {msg}", file=sys.stderr)

    stance = stance_intervals(run)
    failures = [t for t, kind, _ in run.events() if kind == "failure"]
    if not stance:
        note("no touchdown/liftoff events nor truth/in_stance: no phase bands")
    truth = run.channels.get("truth", {})
    est = run.channels.get("estimate", {})
    cmd = run.channels.get("command", {})
    t_truth = np.asarray(truth.get("t_s", []), dtype=float)
    q = np.asarray(truth["q"], dtype=float) if "q" in truth else None
    rb = _robot_for(run, q.shape[1], robot) if q is not None and q.ndim == 2 else None
    if q is not None and rb is None:
        note(
            f"truth/q has {q.shape[1] if q.ndim == 2 else q.shape} columns, which fits no robot model: "
            f"joint angles and COM from q skipped"
        )
    title = f"{run.path.parent.name}/{run.path.name}" if run.path.name == "log.h5" else run.path.name

    r = _Run(out, title, stance, failures, truth, est, cmd, t_truth, q, rb, note, dpi, run.provenance)
    drawn = (_plot_pitch(r), _plot_joints(r), _plot_com_path(r), *plot_details(Detail(run, rb, out, title, dpi)))
    for name, path in zip(FIGURES + DETAIL_FIGURES, drawn):
        stale = out / name
        if path is None and stale.is_file():  # an earlier figure of this name would pass for this run's
            stale.unlink()
            note(f"{name}: removed the earlier file of that name (it did not show this log)")
    # the standard figures are noted when skipped; the detail figures (DETAIL_FIGURES) are drawn for the logs that
    # have their channels (an experiment's) and left out silently for the others
    return [path for path in drawn if path is not None]


def _plot_pitch(r: _Run) -> Path | None:
    """pitch.png: true vs estimated pitch and the estimation error [deg]."""
    deg = np.degrees
    pitch_true = None
    if "pitch_rad" in r.truth:
        pitch_true = np.asarray(r.truth["pitch_rad"], dtype=float)
    elif r.q is not None and r.rb is not None and r.rb.root == "sagittal":
        pitch_true = r.q[:, r.rb.pitch_q_index]
    has_est = "pitch_rad" in r.est and len(r.est["pitch_rad"]) > 0
    if pitch_true is None and not has_est:
        r.note("pitch.png skipped: neither truth/pitch_rad (or a sagittal truth/q) nor estimate/pitch_rad")
    else:
        fig = new_figure((8, 5.5))
        axes = fig.subplots(2 if (pitch_true is not None and has_est) else 1, 1, sharex=True, squeeze=False)
        ax = axes[0, 0]
        _shade(ax, r.stance, r.failures)
        if pitch_true is not None:
            ax.plot(r.t_truth, deg(pitch_true), color="k", lw=1.4, label="true")
        if has_est:
            ax.plot(r.est["t_s"], deg(r.est["pitch_rad"]), color="tab:red", lw=1.0, ls="--", label="estimated")
        else:
            r.note("pitch.png: no estimate/pitch_rad; true pitch only")
        ax.set_ylabel("pitch [deg] (+ nose down)")
        ax.set_title(f"Body pitch: {r.title}")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        if pitch_true is not None and has_est:
            ax2 = axes[1, 0]
            _shade(ax2, r.stance, r.failures)
            err = deg(np.asarray(r.est["pitch_rad"]) - np.interp(r.est["t_s"], r.t_truth, pitch_true))
            ax2.plot(r.est["t_s"], err, color="tab:purple", lw=1.0)
            ax2.axhline(0.0, color="k", lw=0.5)
            lim = robust_limit(err, 0.1)  # the bulk of the run sets the scale, not the first IR update's jump
            ax2.set_ylim(-lim, lim)
            clipped = int(np.count_nonzero(np.abs(err) > lim))
            ax2.set_ylabel("estimate - true [deg]" + (f"\n({clipped} ticks beyond)" if clipped else ""))
            ax2.grid(alpha=0.3)
        axes[-1, 0].set_xlabel("time [s]")
        fig.tight_layout()
        return save_png(fig, r.out / "pitch.png", r.dpi)
    return None


def _plot_joints(r: _Run) -> Path | None:
    """joints.png: tail and leg angles with their references [deg]."""
    deg = np.degrees
    if r.q is None or r.rb is None or len(r.t_truth) == 0:
        r.note("joints.png skipped: no usable truth/q")
    else:
        fig = new_figure((8, 6))
        ax_t, ax_l = fig.subplots(2, 1, sharex=True)
        _shade(ax_t, r.stance, r.failures)
        _shade(ax_l, r.stance, r.failures)
        ax_t.plot(r.t_truth, deg(r.q[:, r.rb.q_index("tail")]), color="tab:green", lw=1.4, label="tail")
        if "tail_ref_rad" in r.cmd:
            ax_t.plot(r.cmd["t_s"], deg(r.cmd["tail_ref_rad"]), color="tab:green", lw=1.0, ls="--", label="tail ref")
        ax_t.set_ylabel("tail angle [deg]")
        ax_t.set_title(f"Tail and legs: {r.title}")
        ax_t.legend(loc="best", fontsize=8)
        ax_t.grid(alpha=0.3)
        for leg, colour in (("left", "tab:orange"), ("right", "tab:brown")):
            ax_l.plot(r.t_truth, deg(r.q[:, r.rb.q_index(f"hip_{leg}")]), color=colour, lw=1.4, label=f"hip {leg}")
            ax_l.plot(
                r.t_truth,
                deg(r.q[:, r.rb.q_index(f"spring_{leg}")]),
                color=colour,
                lw=1.0,
                ls=":",
                label=f"spring {leg}",
            )
            ref_name = f"hip_{leg}_ref_rad" if f"hip_{leg}_ref_rad" in r.cmd else "hip_ref_rad"  # one for both
            if ref_name in r.cmd and np.ndim(r.cmd[ref_name]) == 1:
                ax_l.plot(
                    r.cmd["t_s"],
                    deg(r.cmd[ref_name]),
                    color=colour,
                    lw=1.0,
                    ls="--",
                    label=f"hip {leg} ref",
                )
        ax_l.set_ylabel("leg angle [deg]")
        ax_l.set_xlabel("time [s]")
        ax_l.legend(loc="best", fontsize=7, ncol=3)
        ax_l.grid(alpha=0.3)
        fig.tight_layout()
        return save_png(fig, r.out / "joints.png", r.dpi)
    return None


def _plot_com_path(r: _Run) -> Path | None:
    """com_path.png: the COM path in the sagittal plane (the paper's Fig. 10)."""
    com = None
    if "com_m" in r.truth and len(r.truth["com_m"]):
        com = np.asarray(r.truth["com_m"], dtype=float)
    elif r.q is not None and r.rb is not None and len(r.q):
        data = r.rb.create_data()
        com = np.array([r.rb.com(qi, data) for qi in r.q])
    if com is None:
        r.note("com_path.png skipped: neither truth/com_m nor a usable truth/q")
    else:
        fig = new_figure((9, 3.8))
        ax = fig.subplots()
        ax.plot(com[:, 0], com[:, 2], color="0.5", lw=1.0, label="COM (flight)")
        in_st = np.zeros(len(r.t_truth), dtype=bool)
        for a, b in r.stance:
            in_st |= (r.t_truth >= a) & (r.t_truth <= b)
        if in_st.any():
            seg = np.where(in_st, com[:, 2], np.nan)
            ax.plot(com[:, 0], seg, color="tab:orange", lw=2.5, label="COM (stance)")
        for i, (a, b) in enumerate(r.stance):
            ia = min(int(np.searchsorted(r.t_truth, a)), len(r.t_truth) - 1)
            ib = min(int(np.searchsorted(r.t_truth, b)), len(r.t_truth) - 1)
            ax.plot(com[ia, 0], com[ia, 2], "v", color="tab:blue", ms=6, label="touchdown" if i == 0 else None)
            ax.plot(com[ib, 0], com[ib, 2], "^", color="tab:red", ms=6, label="lift-off" if i == 0 else None)
        gx, gz = ground_line(r.provenance, float(np.nanmin(com[:, 0])), float(np.nanmax(com[:, 0])))
        ax.plot(gx, gz, color="k", lw=0.8, label="ground" if np.ptp(gz) > 0 else None)
        # not to scale: over a run of metres the hop's 10 cm would be a flat line at equal aspect
        ax.set_xlabel("x [m] (forward)")
        ax.set_ylabel("z [m] (up)")
        ax.set_title(f"COM path in the sagittal plane (height exaggerated): {r.title}")
        ax.legend(loc="best", fontsize=8)
        ax.grid(alpha=0.3)
        fig.tight_layout()
        return save_png(fig, r.out / "com_path.png", r.dpi)
    return None
