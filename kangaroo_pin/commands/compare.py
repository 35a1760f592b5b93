"""``kangaroo compare RUN_A RUN_B ...``: runs side by side: their summaries, the config fields they differ in, and an
overlay figure (pitch, estimate error, COM height; per stride, speed and pitch at touchdown)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from kangaroo_pin.commands._common import add_json_flag, bounded, check_writable_dir, print_json, print_table


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="compare runs: a table of their summaries, their config differences, an overlay figure",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  kangaroo compare runs/closed-loop-A runs/closed-loop-B --out compare.png\n",
    )
    p.add_argument("runs", nargs="+", metavar="RUN", help="two or more run directories or log.h5 files")
    p.add_argument("--out", default="compare.png", metavar="FILE.png", help="the overlay figure (default compare.png)")
    p.add_argument("--no-plot", action="store_true", help="only the table")
    p.add_argument("--dpi", type=bounded(int, 30, 600), default=120)
    add_json_flag(p)
    p.set_defaults(func=_compare)


def _compare(args: argparse.Namespace) -> int:
    # imported when the command runs: matplotlib and the model (about 1 s) are not needed to build the parser
    from kangaroo_pin.compare import compare_runs, plot_compare

    cmp = compare_runs(args.runs)
    figure = None
    if not args.no_plot:
        out = Path(args.out)
        check_writable_dir(out.parent if str(out.parent) else Path("."), "comparison figure")
        figure = str(plot_compare(cmp, out, dpi=args.dpi))
    result: dict[str, Any] = {
        "log_paths": [str(r.path) for r in cmp.runs],
        "summaries": cmp.rows,
        "config_differences": cmp.config_differences,
        "figure_path": figure,
    }
    if args.json:
        print_json(result)
        return 0
    print_table(cmp.rows)
    if cmp.config_differences:
        print("config fields that differ:")
        print_table([{"field": k} | dict(zip(cmp.names, v)) for k, v in cmp.config_differences.items()])
    else:
        print("the runs have the same config")
    if figure:
        print(f"figure: {figure}")
    return 0
