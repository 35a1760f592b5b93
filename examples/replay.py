"""Replay a run as an offline HTML page and draw its figures, headless.

Without ``--run`` it first writes a synthetic hopping run (the real model moved kinematically; no physics)
so the tools can be tried before any closed-loop run exists.

    python examples/replay.py --duration 2 --out /tmp/demo          # synthetic run -> replay.html + figures/
    python examples/replay.py --run runs/NAME --out /tmp/NAME        # a saved run
"""

from __future__ import annotations

import argparse
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", default=None, help="run directory (log.h5) or .h5 log; default: synthetic")
    parser.add_argument("--duration", type=float, default=2.0, help="length of the synthetic run [s]")
    parser.add_argument("--fps", type=float, default=50.0, help="replay frame rate [1/s]")
    parser.add_argument("--out", default="runs/demo-replay", help="output directory (runs/ is git-ignored)")
    args = parser.parse_args()

    from kangaroo_pin.plots import plot_run
    from kangaroo_pin.viz import write_replay_html
    from kangaroo_pin.viz.synthetic import write_synthetic_log

    out = Path(args.out)
    run = args.run
    if run is None:
        run = write_synthetic_log(out / "log.h5", duration_s=args.duration, overwrite=True)
        print(f"wrote a synthetic run: {run}")
    page = write_replay_html(run, out / "replay.html", fps=args.fps)
    print(
        f"wrote {page.path} ({page.n_frames} frames, {page.duration_s:.2f} s, camera {page.camera}); "
        f"open it in a browser, offline; #t=SECONDS opens it paused at a moment"
    )
    for p in plot_run(run, out / "figures"):
        print(f"wrote {p}")


if __name__ == "__main__":
    main()
