"""``kangaroo sweep TASK [--param NAME=VALUES ...] [--seeds N] [--scheduler tcp://...]``: Monte Carlo and
parameter sweeps through one executor (local processes, or a Dask cluster), resumable, with a summary table.

VALUES is a comma list (``alpha_deg=20,30,40``) or ``start:stop:num`` (``speed_m_per_s=1:2:5``, both ends
included). Parameters not given take the task's default values. The ``run`` task takes any experiment field by its
dotted name (``--param controller.qp.w_tail=1,2 --param plant.body_mass_scale=0.9:1.1:3``).
``kangaroo sweep --list`` lists the tasks.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from kangaroo_pin.commands._common import add_json_flag, bounded, print_json, print_table

MAX_FAILURES_SHOWN: int = 20


def _value(text: str) -> Any:
    t = text.strip()
    if t.lower() in ("true", "false"):
        return t.lower() == "true"
    for conv in (int, float):
        try:
            return conv(t)
        except ValueError:
            pass
    return t


def parse_param(spec: str) -> tuple[str, list[Any]]:
    """``name=a,b,c`` or ``name=start:stop:num`` -> (name, values)."""
    from kangaroo_pin.sweep import SweepError

    name, sep, values = spec.partition("=")
    name = name.strip()
    if not sep or not name or not values.strip():
        raise SweepError(f"--param {spec!r}: write NAME=V1,V2,... or NAME=START:STOP:NUM")
    parts = values.split(":")
    if len(parts) == 3 and "," not in values:
        try:
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise SweepError(f"--param {spec!r}: START:STOP:NUM needs two numbers and a count") from None
        if n < 1:
            raise SweepError(f"--param {spec!r}: NUM must be >= 1")
        return name, [a + (b - a) * i / (n - 1) for i in range(n)] if n > 1 else [a]
    return name, [_value(v) for v in values.split(",") if v.strip()]


def _build_grid(spec: Any, params: list[str], seeds: int | None) -> list[dict[str, Any]]:
    from kangaroo_pin.sweep import SweepError, grid

    axes: dict[str, list[Any]] = {k: list(v) for k, v in spec.defaults.items()}
    for p in params:
        name, values = parse_param(p)
        spec.check_parameter(name)
        axes[name] = values
    if seeds is not None:
        if not spec.seeded:
            raise SweepError(f"task {spec.name!r} takes no seed; --seeds is for Monte Carlo tasks")
        if seeds < 1:
            raise SweepError(f"--seeds must be >= 1, got {seeds}")
        axes["seed"] = list(range(seeds))
    elif spec.seeded and "seed" not in axes:
        axes["seed"] = [0]
    return grid(**axes) if axes else [{}]


def _list_tasks() -> int:
    from kangaroo_pin.sweep import TASKS

    print_table(
        [
            {
                "task": s.name,
                "parameters": ", ".join(s.parameters) or f"any {s.config.rpartition(':')[2]} field (dotted)",
                "description": s.description,
            }
            for s in TASKS.values()
        ]
    )
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from kangaroo_pin.sweep import RESULTS_FILE, SweepError, get_task, load_results, run_sweep, summarize

    if args.list:
        return _list_tasks()
    if args.task is None:
        raise SweepError("name a task (kangaroo sweep --list shows them)")
    spec = get_task(args.task)
    params_list = _build_grid(spec, args.param, args.seeds)
    store = args.store or f"sweeps/{spec.name}"
    t0 = time.perf_counter()
    try:
        records = run_sweep(
            spec.func,
            params_list,
            store=store,
            scheduler=args.scheduler,
            workers=args.workers,
            progress=not args.no_progress,
            retry_failed=args.retry_failed,
            task_name=spec.name,
        )
    except KeyboardInterrupt:
        n = len(load_results(store))
        print(
            f"kangaroo: sweep interrupted; {n} items are stored in {store}/{RESULTS_FILE}; run the same command "
            f"again to resume",
            file=sys.stderr,
        )
        raise
    wall = time.perf_counter() - t0
    summary = {
        "task": spec.name,
        "store": store,
        "executor": args.scheduler
        or ("in-process" if args.workers == 0 else f"local processes ({args.workers or 'all CPUs'})"),
        **summarize(records),
        "wall_time_s": wall,
    }
    if args.json:
        print_json(
            {
                "summary": summary,
                "results": [
                    {k: r.get(k) for k in ("key", "params", "status", "result", "error", "cached")} for r in records
                ],
            }
        )
        return _exit_status(summary)
    axes = [k for k in params_list[0]] if params_list else []
    rows = []
    for r in records[: args.rows]:
        row = {k: r["params"].get(k) for k in axes}
        row["status"] = r["status"] + (" (stored)" if r.get("cached") else "")
        res = r["result"] if isinstance(r.get("result"), dict) else {}
        for c in spec.columns:
            row[c] = res.get(c, "")
        if r["status"] != "ok":
            row["error"] = str(r.get("error"))[:60]
        rows.append(row)
    cols = axes + ["status"] + list(spec.columns) + (["error"] if any("error" in x for x in rows) else [])
    print_table(rows, columns=cols)
    if len(records) > args.rows:
        print(f"... {len(records) - args.rows} more rows in {store}/results.jsonl (--rows to show more)")
    print()
    print_table([{"figure": k, "value": v} for k, v in summary.items() if k not in ("errors", "failures")])
    for f in summary["failures"][:MAX_FAILURES_SHOWN]:
        print(f"failed: {f['params']}: {f['error']}", file=sys.stderr)
    if len(summary["failures"]) > MAX_FAILURES_SHOWN:
        print(
            f"... {len(summary['failures']) - MAX_FAILURES_SHOWN} more failed items (--json lists all)", file=sys.stderr
        )
    return _exit_status(summary)


def _exit_status(summary: dict[str, Any]) -> int:
    """1 if every item failed (nothing was measured), else 0 (failed items are listed and stored)."""
    return 1 if summary["items"] and summary["ok"] == 0 else 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="Monte Carlo / parameter sweeps on local processes or a Dask cluster",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo sweep --list\n"
        "  kangaroo sweep rslip.stride --param speed_m_per_s=1:2:3 --param alpha_deg=20,30\n"
        "  kangaroo sweep model.com --seeds 20 --scheduler tcp://10.0.0.5:8786\n"
        "  kangaroo sweep run --seeds 5 --param strides=30 --param controller.qp.w_tail=1,2\n",
    )
    p.add_argument("task", nargs="?", default=None, help="registered task name (see --list)")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUES",
        help="values of one parameter: V1,V2,... or START:STOP:NUM (repeatable)",
    )
    p.add_argument(
        "--seeds",
        type=bounded(int, 1, 1_000_000),
        default=None,
        help="Monte Carlo: run seeds 0..N-1 for every grid point",
    )
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="tcp://HOST:PORT",
        help="run on this Dask distributed scheduler (default: local processes)",
    )
    p.add_argument(
        "--workers",
        type=bounded(int, 0, 1024),
        default=None,
        help="local worker processes (default: CPU count; 0: in this process)",
    )
    p.add_argument(
        "--store", default=None, help="results directory (default: sweeps/TASK); reruns skip what is stored there"
    )
    p.add_argument("--retry-failed", action="store_true", help="rerun items stored as failed")
    p.add_argument(
        "--rows", type=bounded(int, 0, 10_000_000), default=20, help="rows of the results table to print (default 20)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the registered tasks and exit")
    add_json_flag(p)
    p.set_defaults(func=_sweep)
