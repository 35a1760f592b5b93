"""``kangaroo replay RUN --html OUT`` and ``kangaroo plot RUN [--out DIR]``: see and plot a saved run.

RUN is a run directory holding ``log.h5`` (``runs/NAME``) or the ``.h5`` log itself.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from kangaroo_pin.commands._common import add_json_flag, print_json, print_table


def _default_html(run: str) -> Path:
    p = Path(run)
    if p.is_dir() or p.suffix != ".h5":
        return p / "replay.html"
    return p.with_name("replay.html") if p.name == "log.h5" else p.with_name(p.stem + "_replay.html")


def _replay(args: argparse.Namespace) -> int:
    from kangaroo_pin.viz import write_replay_html

    if args.demo:
        from kangaroo_pin.viz.synthetic import write_synthetic_log

        if args.run is None:
            args.run = "runs/demo"
        write_synthetic_log(Path(args.run) / "log.h5", duration_s=args.demo_duration, overwrite=True)
    if args.run is None:
        from kangaroo_pin.viz import ReplayError

        raise ReplayError("give a run to replay (runs/NAME or a .h5 log), or --demo for a synthetic one")
    out = Path(args.html) if args.html else _default_html(args.run)
    page = write_replay_html(args.run, out, fps=args.fps, camera=args.camera, autoplay=not args.no_autoplay)
    fig = {
        "html": str(page.path),
        "size_bytes": page.path.stat().st_size,
        "frames": page.n_frames,
        "fps": page.fps,
        "duration_s": page.duration_s,
        "camera": page.camera,
        "camera_distance_m": page.camera_distance_m,
    }
    if args.json:
        print_json(fig)
    else:
        print_table([{"figure": k, "value": v} for k, v in fig.items()])
        print(f"open {page.path} in a browser (works offline); append #t=SECONDS to open it paused at a moment")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from kangaroo_pin.plots import plot_run
    from kangaroo_pin.runlog import resolve_log_path

    log = resolve_log_path(args.run)
    out = (
        Path(args.out)
        if args.out
        else (log.parent / "figures" if log.name == "log.h5" else log.with_name(log.stem + "_figures"))
    )
    notes: list[str] = []
    paths = plot_run(log, out, notes=notes, dpi=args.dpi)
    if args.json:
        print_json({"figures": [str(p) for p in paths], "notes": notes})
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
        "page with everything inlined: side-on camera, ground, contact points.",
    )
    r.add_argument("run", nargs="?", default=None, help="run directory (holding log.h5) or .h5 run log")
    r.add_argument("--html", default=None, help="page to write (default: RUN/replay.html)")
    r.add_argument("--fps", type=float, default=50.0, help="animation frame rate [1/s] (default 50)")
    r.add_argument(
        "--camera",
        choices=("auto", "fixed", "follow"),
        default="auto",
        help="fixed: whole run in view; follow: track the base; auto: follow long runs (default)",
    )
    r.add_argument("--no-autoplay", action="store_true", help="do not start playing when the page opens")
    r.add_argument(
        "--demo",
        action="store_true",
        help="first write a synthetic hopping run (kinematic, no physics) to RUN (default runs/demo)",
    )
    r.add_argument("--demo-duration", type=float, default=2.0, help="length of the --demo run [s]")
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
    p.add_argument("--dpi", type=int, default=120, help="resolution (default 120)")
    add_json_flag(p)
    p.set_defaults(func=_plot)
