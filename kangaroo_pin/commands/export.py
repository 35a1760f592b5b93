"""``kangaroo export RUN --mcap OUT.mcap``: a run log as an MCAP file (Foxglove, PlotJuggler), one topic per signal.

The topics and their schemas: kangaroo_pin.export_mcap (docs/runlog.md, "MCAP export"). Needs the ``mcap`` package
(``pip install 'kangaroo-pin[logs]'``).
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from kangaroo_pin.commands._common import CommandFailed, add_json_flag, check_writable_dir, print_json, print_table
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.runlog import read_run_log

SCHEMA: str = "kangaroo.export/2"
"""The ``schema`` key of ``kangaroo export --json``."""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="export a run log to another format (MCAP, for Foxglove and PlotJuggler)",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="example:\n  kangaroo export runs/NAME --mcap runs/NAME/run.mcap\n",
    )
    p.add_argument("run", metavar="RUN", help="a run directory or its log.h5")
    p.add_argument("--mcap", required=True, metavar="OUT.mcap", help="the MCAP file to write")
    p.add_argument("--overwrite", action="store_true", help="replace OUT.mcap if it exists")
    add_json_flag(p)
    p.set_defaults(func=_export)


def _export(args: argparse.Namespace) -> int:
    try:
        # imported when the command runs: mcap is optional (the logs extra), and the exporter loads the estimator's
        # config (Pinocchio, about 1 s) while cli.py imports every command module to build its parser
        from kangaroo_pin.export_mcap import export_mcap
    except ModuleNotFoundError as exc:
        if exc.name != "mcap":
            raise
        raise CommandFailed("kangaroo export --mcap needs the mcap package: pip install 'kangaroo-pin[logs]'") from None
    out = Path(args.mcap)
    if out.suffix != ".mcap":
        raise KangarooError(f"--mcap {out}: the file name must end in .mcap")
    if out.exists() and not args.overwrite:
        raise KangarooError(f"{out} exists already; pass --overwrite to replace it")
    check_writable_dir(out.parent if str(out.parent) else Path("."), "the MCAP file's folder")
    run = read_run_log(args.run)
    tmp = out.with_name(f".{out.name}.tmp")
    try:
        counts = export_mcap(run, tmp)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    result: dict[str, Any] = {
        "schema": SCHEMA,
        "log_path": str(run.path),
        "mcap_path": str(out),
        "n_messages": sum(counts.values()),
        "n_messages_by_topic": counts,
        "size_bytes": out.stat().st_size,
    }
    if args.json:
        print_json(result)
        return 0
    size_mb = result["size_bytes"] / 1e6
    print(f"{out}: {result['n_messages']} messages on {len(counts)} topics ({size_mb:.2f} MB) from {run.path}")
    print_table([{"topic": t, "messages": n} for t, n in counts.items()])
    return 0
