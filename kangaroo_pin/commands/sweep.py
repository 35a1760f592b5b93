"""``kangaroo sweep TASK [--param NAME=VALUES ...] [--seeds N] [--scheduler local|tcp://...|slurm]``: Monte Carlo
and parameter sweeps through one executor (local processes, or a Dask cluster), resumable, with a summary table;
``kangaroo sweep export STORE --csv|--parquet [FILE]``: a store as one table.

VALUES is a comma list (``alpha_deg=20,30,40``) or ``start:stop:num`` (``speed_m_per_s=1:2:5``, both ends
included; integers when the ends and the step are). Parameters not given take the task's default values. The
``run`` task takes any experiment field by its dotted name (``--param controller.qp.w_tail=1,2``), or by its last
part(s) when only one field ends so (``--param body_mass_scale=0.9:1.1:3``); a field ``NAME_rad`` is also given in
degrees as ``NAME_deg`` (``--param controller.alpha_deg=40,44``). ``kangaroo sweep --list`` lists the tasks.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

from kangaroo_pin.commands._common import add_json_flag, bounded, print_json, print_table
from kangaroo_pin.errors import KangarooError

MAX_FAILURES_SHOWN: int = 20
EXPORT: str = "export"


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


def _range(spec: str, parts: list[str]) -> list[Any]:
    """``START:STOP:NUM`` -> NUM values from START to STOP, both included (ints when the ends and step are)."""
    from kangaroo_pin.sweep import SweepError

    try:
        a, b, n = _value(parts[0]), _value(parts[1]), int(parts[2])
    except ValueError:
        raise SweepError(f"--param {spec!r}: START:STOP:NUM needs two numbers and a count") from None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (a, b)):
        raise SweepError(f"--param {spec!r}: START:STOP:NUM needs two numbers and a count")
    if n < 1:
        raise SweepError(f"--param {spec!r}: NUM must be >= 1")
    if n == 1:
        return [a]
    integral = isinstance(a, int) and isinstance(b, int) and (b - a) % (n - 1) == 0
    if integral:
        return [a + (b - a) // (n - 1) * i for i in range(n)]
    return [a + (b - a) * i / (n - 1) for i in range(n)]


def parse_param(spec: str) -> tuple[str, list[Any]]:
    """``name=a,b,c`` or ``name=start:stop:num`` -> (name, values)."""
    from kangaroo_pin.sweep import SweepError

    name, sep, values = spec.partition("=")
    name = name.strip()
    if not sep or not name or not values.strip():
        raise SweepError(f"--param {spec!r}: write NAME=V1,V2,... or NAME=START:STOP:NUM")
    parts = values.split(":")
    if len(parts) == 3 and "," not in values:
        return name, _range(spec, parts)
    return name, [_value(v) for v in values.split(",") if v.strip()]


def resolve_param(spec: Any, name: str, values: list[Any]) -> tuple[str, list[Any]]:
    """The task's full name of parameter ``name`` and its values; ``X_deg`` of a config field ``X_rad`` converted
    to radians."""
    from kangaroo_pin.sweep import SweepError

    try:
        return spec.resolve_parameter(name), values
    except SweepError:
        if not name.endswith("_deg"):
            raise
        try:
            full = spec.resolve_parameter(name[: -len("_deg")] + "_rad")
        except SweepError:
            raise SweepError(
                f"task {spec.name!r} has no parameter {name!r} (nor a field {name[:-4]}_rad to give in degrees)"
            ) from None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        raise SweepError(f"--param {name}: degrees must be numbers, got {values}")
    return full, [math.radians(v) for v in values]


def _build_grid(spec: Any, params: list[str], seeds: int | None, randomize: bool = False) -> list[dict[str, Any]]:
    from kangaroo_pin.sweep import SweepError, grid

    axes: dict[str, list[Any]] = {k: list(v) for k, v in spec.defaults.items()}
    for p in params:
        name, values = resolve_param(spec, *parse_param(p))
        axes[name] = values
    if randomize:
        try:
            spec.resolve_parameter("randomize")
        except SweepError:
            raise SweepError(
                f"task {spec.name!r} has no randomized variant (--randomize is for the run task)"
            ) from None
        axes["randomize"] = [True]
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


def _executor(args: argparse.Namespace) -> str:
    if args.scheduler_file:
        return f"Dask ({args.scheduler_file})"
    if args.scheduler:
        return f"Dask ({args.scheduler})"
    return "in-process" if args.workers == 0 else f"local processes ({args.workers or 'all CPUs'})"


def _sweep(args: argparse.Namespace) -> int:
    from kangaroo_pin.sweep import RESULTS_FILE, SweepError, get_task, load_results, run_sweep, summarize

    if args.list:
        return _list_tasks()
    if args.print_job_script:
        return _print_job_script(args)
    if args.task is None:
        raise SweepError("name a task (kangaroo sweep --list shows them)")
    if args.task == EXPORT:
        return _export(args)
    if args.store_arg is not None:
        raise SweepError(f"unexpected argument {args.store_arg!r} (the store is given by --store)")
    spec = get_task(args.task)
    params_list = _build_grid(spec, args.param, args.seeds, args.randomize)
    store = args.store or f"sweeps/{spec.name}"
    t0 = time.perf_counter()
    try:
        records = run_sweep(
            spec.func,
            params_list,
            store=store,
            scheduler=args.scheduler,
            scheduler_file=args.scheduler_file,
            workers=args.workers,
            jobs=args.jobs,
            progress=not args.no_progress,
            retry_failed=args.retry_failed,
            reuse_stale=args.reuse_stale,
            logs=args.logs,
            task_name=spec.name,
            announce=lambda message: print(message, file=sys.stderr, flush=True),
        )
    except KeyboardInterrupt:
        n = len(load_results(store))
        print(
            f"kangaroo: sweep interrupted; {n} items are stored in {store}/{RESULTS_FILE}; run the same command "
            f"again to resume",
            file=sys.stderr,
        )
        raise
    summary = {
        "task": spec.name,
        "store": store,
        "executor": _executor(args),
        **summarize(records),
        "wall_time_s": time.perf_counter() - t0,
    }
    if args.json:
        fields = ("key", "params", "status", "result", "error", "cached", "stale", "log")
        print_json({"summary": json_summary(summary), "results": [{k: r.get(k) for k in fields} for r in records]})
    else:
        _print_records(spec, params_list, records, summary, args.rows)
    _report(summary)
    return _exit_status(summary)


JSON_SUMMARY_KEYS: dict[str, str] = {
    "store": "store_dir",
    "items": "n_items",
    "ok": "n_ok",
    "failed": "n_failed",
    "skipped_cached": "n_skipped_cached",
    "ran_now": "n_ran_now",
    "stale_rerun": "n_stale_rerun",
    "stale_reused": "n_stale_reused",
    "errors": "n_items_by_error",
    "stale_reasons": "n_stale_by_reason",
}
"""The sweep summary's keys as ``sweep run --json`` names them (the CLI's JSON convention, docs/cli.md)."""


def json_summary(summary: dict[str, Any]) -> dict[str, Any]:
    """The sweep's summary for ``--json``: counts ``n_*``, the store ``store_dir`` (:data:`JSON_SUMMARY_KEYS`)."""
    return {JSON_SUMMARY_KEYS.get(k, k): str(v) if k == "store" else v for k, v in summary.items()}


def _print_records(
    spec: Any, params_list: list[dict[str, Any]], records: list[dict[str, Any]], summary: dict[str, Any], n_rows: int
) -> None:
    """The results table (the parameters that vary, the status, the task's columns), then the summary."""
    names = list(params_list[0]) if params_list else []
    varying = [k for k in names if len({repr(p.get(k)) for p in params_list}) > 1]
    fixed = {k: params_list[0][k] for k in names if k not in varying}
    if fixed:
        print("fixed: " + ", ".join(f"{k}={v}" for k, v in fixed.items()))
    columns = [c for c in spec.columns if c not in names]
    rows = []
    for r in records[:n_rows]:
        row = {k: r["params"].get(k) for k in varying}
        row["status"] = r["status"] + (" (stored, stale)" if r.get("stale") else " (stored)" if r.get("cached") else "")
        res = r["result"] if isinstance(r.get("result"), dict) else {}
        row.update({c: res.get(c, "") for c in columns})
        if r["status"] != "ok":
            row["error"] = str(r.get("error"))[:60]
        rows.append(row)
    cols = varying + ["status"] + columns + (["error"] if any("error" in x for x in rows) else [])
    print_table(rows, columns=cols)
    if len(records) > n_rows:
        print(f"... {len(records) - n_rows} more rows in {summary['store']}/results.jsonl (--rows to show more)")
    print()
    hidden = ("errors", "failures", "stale_reasons")
    print_table([{"figure": k, "value": v} for k, v in summary.items() if k not in hidden])


def _report(summary: dict[str, Any]) -> None:
    """Failed items and stale records, on stderr."""
    for f in summary["failures"][:MAX_FAILURES_SHOWN]:
        print(f"failed: {f['params']}: {f['error']}", file=sys.stderr)
    if len(summary["failures"]) > MAX_FAILURES_SHOWN:
        print(
            f"... {len(summary['failures']) - MAX_FAILURES_SHOWN} more failed items (--json lists all)", file=sys.stderr
        )
    for why, n in summary["stale_reasons"].items():
        done = "kept (--reuse-stale)" if summary["stale_reused"] else "run again (--reuse-stale keeps such records)"
        print(f"stale: {n} stored item(s) {why}: {done}", file=sys.stderr)


def _exit_status(summary: dict[str, Any]) -> int:
    """1 if every item failed (nothing was measured), else 0 (failed items are listed and stored)."""
    return 1 if summary["items"] and summary["ok"] == 0 else 0


def _export(args: argparse.Namespace) -> int:
    """``kangaroo sweep export STORE --csv [FILE] --parquet [FILE]``."""
    from kangaroo_pin.sweep import export_store

    if args.store_arg is None:
        raise KangarooError("kangaroo sweep export STORE --csv [FILE] | --parquet [FILE]: name the store")
    store = Path(args.store_arg)
    asked = [(fmt, out) for fmt, out in (("csv", args.csv), ("parquet", args.parquet)) if out is not None]
    if not asked:
        raise KangarooError("say what to write: --csv [FILE] and/or --parquet [FILE]")
    written = []
    for fmt, out in asked:
        path = Path(out) if out else store / f"results.{fmt}"
        written.append({"format": fmt, "file_path": str(path), "n_rows": export_store(store, path, fmt)})
    if args.json:
        print_json({"store_dir": str(store), "written": written})
    else:
        for w in written:
            print(f"{w['file_path']}: {w['n_rows']} rows ({w['format']})")
    return 0


def _print_job_script(args: argparse.Namespace) -> int:
    """``--print-job-script``: the batch script of one job of ``--scheduler KIND`` (nothing is submitted)."""
    from kangaroo_pin.sweep import JOBQUEUE_KINDS, SweepError, job_script

    if args.scheduler not in JOBQUEUE_KINDS:
        raise SweepError(f"--print-job-script needs --scheduler one of {', '.join(JOBQUEUE_KINDS)}")
    print(job_script(args.scheduler))
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="Monte Carlo / parameter sweeps on local processes or a Dask cluster; export a store",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  kangaroo sweep --list\n"
        "  kangaroo sweep rslip.stride --param speed_m_per_s=1:2:3 --param alpha_deg=20,30\n"
        "  kangaroo sweep run --seeds 5 --param strides=30 --param controller.qp.w_tail=1,2\n"
        "  kangaroo sweep run --seeds 100 --randomize --scheduler local --workers 2\n"
        "  kangaroo sweep model.com --seeds 20 --scheduler tcp://10.0.0.5:8786\n"
        "  kangaroo sweep run --seeds 1000 --scheduler slurm --jobs 8    # ~/.config/dask/jobqueue.yaml\n"
        "  kangaroo sweep export sweeps/run --csv --parquet\n",
    )
    p.add_argument("task", nargs="?", default=None, help="registered task name (see --list), or 'export'")
    p.add_argument("store_arg", nargs="?", default=None, metavar="STORE", help="export: the store to export")
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="NAME=VALUES",
        help="values of one parameter: V1,V2,... or START:STOP:NUM (repeatable)",
    )
    p.add_argument(
        "--seeds", type=bounded(int, 1, 1_000_000), default=None, help="Monte Carlo: run seeds 0..N-1 per grid point"
    )
    p.add_argument("--randomize", action="store_true", help="run: a randomized plant drawn from each seed")
    _add_executor_flags(p)
    p.add_argument(
        "--store", default=None, help="results directory (default: sweeps/TASK); reruns skip what is stored there"
    )
    p.add_argument("--retry-failed", action="store_true", help="rerun items stored as failed")
    p.add_argument(
        "--reuse-stale", action="store_true", help="keep stored records of other code or config instead of rerunning"
    )
    p.add_argument("--logs", action="store_true", help="each item writes its run log to STORE/logs/KEY/ (run)")
    p.add_argument(
        "--rows", type=bounded(int, 0, 10_000_000), default=20, help="rows of the results table to print (default 20)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--list", action="store_true", help="list the registered tasks and exit")
    p.add_argument("--csv", nargs="?", const="", default=None, metavar="FILE", help="export: CSV (STORE/results.csv)")
    p.add_argument(
        "--parquet", nargs="?", const="", default=None, metavar="FILE", help="export: Parquet (STORE/results.parquet)"
    )
    add_json_flag(p)
    p.set_defaults(func=_sweep)


def _add_executor_flags(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="local|tcp://HOST:PORT|slurm|pbs|...",
        help="run on Dask: 'local' (a LocalCluster of --workers processes), a scheduler's address, or a batch "
        "system through dask-jobqueue (--jobs jobs; see docs/sweep.md) (default: local processes)",
    )
    p.add_argument("--scheduler-file", default=None, metavar="FILE", help="join the Dask scheduler that wrote FILE")
    p.add_argument(
        "--workers",
        type=bounded(int, 0, 1024),
        default=None,
        help="local worker processes or LocalCluster workers (default: CPU count; 0: in this process)",
    )
    p.add_argument("--jobs", type=bounded(int, 1, 100_000), default=None, help="batch jobs to submit (default 1)")
    p.add_argument(
        "--print-job-script", action="store_true", help="print one batch job's script for --scheduler KIND and exit"
    )
