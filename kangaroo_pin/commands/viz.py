"""``kangaroo replay RUN --html OUT`` and ``kangaroo plot RUN [--out DIR]``: see and plot a saved run.

RUN is a run directory holding ``log.h5`` (``runs/NAME``) or the ``.h5`` log itself.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kangaroo_pin.commands._common import (
    add_json_flag,
    bounded,
    check_writable_dir,
    finite_float,
    print_json,
    print_table,
)
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.runlog import LOG_FILE_NAME, RunLogError, read_run_log, resolve_log_path

MAX_FRAMES: int = 6000
"""The most frames ``kangaroo replay`` puts in a page (kangaroo_pin.viz.replay.MAX_FRAMES, not imported: it loads
meshcat when the command runs, not to build the parser)."""
MAX_FPS: float = 240.0
"""The highest replay frame rate the CLI takes [1/s] (a browser shows 60)."""
MAX_DEMO_DURATION_S: float = 600.0


def _default_html(run: str) -> Path:
    p = Path(run)
    if p.is_dir() or p.suffix != ".h5":
        return p / "replay.html"
    return p.with_name("replay.html") if p.name == "log.h5" else p.with_name(p.stem + "_replay.html")


def _refuse_real_log(log: Path) -> None:
    """KangarooError if ``log`` exists and is not a synthetic demo log (``--demo`` replaces only those)."""
    if not log.exists():
        return
    try:
        config = read_run_log(log, channels=False).config
    except RunLogError:
        config = {}
    if config.get("kind") != "synthetic":
        raise KangarooError(
            f"{log} holds a real run's log; --demo writes its synthetic run only to a new directory or over an "
            f"earlier demo: give another RUN (default runs/demo)"
        )


def _replay(args: argparse.Namespace) -> int:
    from kangaroo_pin.viz import write_replay_html

    if args.demo:
        from kangaroo_pin.viz.synthetic import write_synthetic_log

        if args.run is None:
            args.run = "runs/demo"
        log = Path(args.run) / LOG_FILE_NAME
        _refuse_real_log(log)
        write_synthetic_log(log, duration_s=args.demo_duration, overwrite=True)
    if args.run is None:
        from kangaroo_pin.viz import ReplayError

        raise ReplayError("give a run to replay (runs/NAME or a .h5 log), or --demo for a synthetic one")
    resolve_log_path(args.run)  # a missing log is the error, before any folder for the page is made
    out = Path(args.html) if args.html else _default_html(args.run)
    check_writable_dir(out.parent, "replay page")
    page = write_replay_html(
        args.run,
        out,
        fps=args.fps,
        camera=args.camera,
        autoplay=not args.no_autoplay,
        start_s=args.start,
        end_s=args.end,
        max_frames=args.max_frames,
    )
    fig = {
        "html_path": str(page.path),
        "size_bytes": page.path.stat().st_size,
        "n_frames": page.n_frames,
        "fps": page.fps,
        "duration_s": page.duration_s,
        "start_time_s": page.start_time_s,
        "terrain": page.terrain,
        "camera": page.camera,
        "camera_distance_m": page.camera_distance_m,
        "note": page.note,
    }
    if args.json:
        print_json(fig)
    else:
        print_table([{"figure": k, "value": v} for k, v in fig.items()])
        if page.note:
            print(f"note: {page.note}")
        print(f"open {page.path} in a browser (works offline); append #t=SECONDS to open it paused at a moment")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from kangaroo_pin.plots import plot_run

    log = resolve_log_path(args.run)
    out = (
        Path(args.out)
        if args.out
        else (log.parent / "figures" if log.name == "log.h5" else log.with_name(log.stem + "_figures"))
    )
    check_writable_dir(out, "figures")
    notes: list[str] = []
    paths = plot_run(log, out, notes=notes, dpi=args.dpi)
    if args.json:
        print_json({"figure_paths": [str(p) for p in paths], "notes": notes})
    else:
        for n in notes:
            print(f"note: {n}")
        print_table([{"figure": p.name, "path": str(p)} for p in paths])
    return 0 if paths else 1


def register(sub: argparse._SubParsersAction) -> None:
    r = sub.add_parser(
        "replay",
        help="write a saved run's replay as a self-contained HTML page (plays offline)",
        description="Replay a saved run (runs/NAME or a .h5 log) in meshcat, written as one HTML "
        "page with everything inlined: side-on camera (or --camera top), ground, contact points.",
    )
    r.add_argument("run", nargs="?", default=None, help="run directory (holding log.h5) or .h5 run log")
    r.add_argument("--html", default=None, help="page to write (default: RUN/replay.html)")
    r.add_argument(
        "--fps",
        type=bounded(float, 0.0, MAX_FPS, "1/s", low_open=True),
        default=50.0,
        help=f"animation frame rate [1/s] (default 50, up to {MAX_FPS:.0f})",
    )
    r.add_argument(
        "--camera",
        choices=("auto", "fixed", "follow", "top"),
        default="auto",
        help="fixed: whole run in view; follow: track the base; auto: follow long runs (default); top: from above, "
        "the whole path in the plane (the 3-D robot's turns)",
    )
    r.add_argument("--no-autoplay", action="store_true", help="do not start playing when the page opens")
    r.add_argument("--start", type=finite_float, default=None, metavar="T_S", help="replay from this time [s]")
    r.add_argument("--end", type=finite_float, default=None, metavar="T_S", help="replay up to this time [s]")
    r.add_argument(
        "--max-frames",
        type=bounded(int, 2, MAX_FRAMES),
        default=MAX_FRAMES,
        help=f"the most frames the page holds, about 6 kB each (default {MAX_FRAMES}); a longer window plays at a "
        "lower frame rate",
    )
    r.add_argument(
        "--demo",
        action="store_true",
        help="first write a synthetic hopping run (kinematic, no physics) to RUN (default runs/demo)",
    )
    r.add_argument(
        "--demo-duration",
        type=bounded(float, 0.0, MAX_DEMO_DURATION_S, "s", low_open=True),
        default=2.0,
        help=f"length of the --demo run [s] (default 2, up to {MAX_DEMO_DURATION_S:.0f})",
    )
    add_json_flag(r)
    r.set_defaults(func=_replay)

    p = sub.add_parser(
        "plot",
        help="draw a saved run's standard figures to PNG",
        description="Pitch true vs. estimated, tail and leg angles, COM path (Fig. 10), with stance "
        "phases shaded. Figures whose channels are missing are skipped with a note.",
    )
    p.add_argument("run", help="run directory (holding log.h5) or .h5 run log")
    p.add_argument("--out", default=None, help="output directory (default: RUN/figures)")
    p.add_argument("--dpi", type=bounded(int, 10, 600), default=120, help="resolution (default 120; 10..600)")
    add_json_flag(p)
    p.set_defaults(func=_plot)
