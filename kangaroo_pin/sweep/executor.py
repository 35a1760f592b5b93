"""Run a sweep's items: in this process, on local worker processes, or on a Dask cluster; store each record as it
arrives; skip what the store holds from this code; run again what is stale."""

from __future__ import annotations

import datetime as _dt
import inspect
import os
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tqdm import tqdm

from kangaroo_pin.jsonutil import jsonable
from kangaroo_pin.sweep.clusters import check_executor, is_dask, open_client
from kangaroo_pin.sweep.keys import SweepError, params_key
from kangaroo_pin.sweep.provenance import check_workers, code_identity, identity_mismatch
from kangaroo_pin.sweep.store import LOGS_DIR, Store, stale_reason
from kangaroo_pin.sweep.tasks import LOG_DIR_ARG, TASKS, config_hash, spec_of

__all__ = ["run_sweep", "PARENT_POLL_S"]

PARENT_POLL_S: float = 0.5
"""How often a local worker checks that the sweep's process is alive [s]."""


@dataclass(frozen=True)
class _Item:
    """One item to run: its key, parameters, config hash and (when asked for) its run log's directory."""

    key: str
    params: dict[str, Any]
    config_hash: str
    log_dir: str = ""


def _task_name(task: Callable[..., Any]) -> str:
    spec = spec_of(task)
    if spec is not None:
        return spec.name
    return f"{getattr(task, '__module__', '?')}.{getattr(task, '__qualname__', repr(task))}"


def _run_one(task: Callable[..., Any], item: _Item, task_name: str) -> dict[str, Any]:
    """Run one item on a worker; never raises for the task's own exceptions. The record carries the worker's
    code identity (the client checks it)."""
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "key": item.key,
        "task": task_name,
        "params": jsonable(item.params),
        **code_identity(),
        "config_hash": item.config_hash,
    }
    try:
        extra = {LOG_DIR_ARG: item.log_dir} if item.log_dir else {}
        rec["result"] = jsonable(task(**item.params, **extra))
        rec["status"] = "ok"
        rec["error"] = None
    except Exception as exc:  # recorded, the sweep goes on
        rec["result"] = None
        rec["status"] = "failed"
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=20)
    rec["log"] = f"{LOGS_DIR}/{item.key}" if item.log_dir else None
    rec["elapsed_s"] = time.perf_counter() - t0
    rec["host"] = socket.gethostname()
    rec["pid"] = os.getpid()
    rec["finished_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return rec


def _lost(item: _Item, name: str, why: str) -> dict[str, Any]:
    """The record of an item whose worker gave no record (died, lost, other code)."""
    return {
        "key": item.key,
        "task": name,
        "params": jsonable(item.params),
        **code_identity(),
        "config_hash": item.config_hash,
        "status": "failed",
        "result": None,
        "error": why,
        "log": None,
        "elapsed_s": None,
        "host": None,
        "pid": None,
        "finished_utc": None,
    }


def _watch_parent(parent_pid: int) -> None:
    """A local worker's initializer: a daemon thread that ends the worker once ``parent_pid`` is gone."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="kangaroo-parent-watch", daemon=True).start()


def _stderr(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def run_sweep(
    task: Callable[..., Any],
    params_list: list[dict[str, Any]],
    *,
    store: str | Path,
    scheduler: str | None = None,
    scheduler_file: str | Path | None = None,
    workers: int | None = None,
    jobs: int | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    reuse_stale: bool = False,
    logs: bool = False,
    task_name: str | None = None,
    connect_timeout_s: float = 20.0,
    announce: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Run ``task(**params)`` for every params dict; store each result as it arrives; return all records.

    Args:
        task: a picklable callable; its return value is stored as JSON (numpy values, dataclasses and objects
            with a ``figures()`` method are converted).
        params_list: one dict of keyword arguments per item.
        store: directory holding ``results.jsonl`` (created). Items stored by this code are skipped.
        scheduler: None: local processes; ``"local"``: a Dask LocalCluster of ``workers`` processes; a batch
            system (``"slurm"``, ``"pbs"``, ...: dask-jobqueue, ``jobs`` jobs); or a Dask scheduler's address
            (``tcp://host:8786``).
        scheduler_file: a running Dask scheduler's file (instead of ``scheduler``).
        workers: local worker processes (default: CPU count; 0 runs in this process); LocalCluster workers.
        jobs: batch jobs to submit with a batch-system scheduler (default 1).
        progress: a tqdm progress bar on stderr.
        retry_failed: rerun items whose stored record failed.
        reuse_stale: keep stored records of other code or config (marked ``stale``) instead of running them again.
        logs: each item writes its run log to ``store/logs/KEY/`` (tasks that take ``log_dir``; on a cluster the
            store must be on a file system the workers share).
        task_name: the name keys are made from (default: the registered name, else module.qualname).
        connect_timeout_s: how long to try reaching the Dask scheduler (and wait for a worker) [s].
        announce: receives one-line notices (the Dask dashboard's URL); default: stderr when ``progress``.
    Returns:
        One record per params dict, in ``params_list`` order: ``key``, ``task``, ``params``, ``software_version``,
        ``code_hash``, ``git_commit``, ``config_hash``, ``status`` (``ok`` / ``failed``), ``result``, ``error``,
        ``log``, ``elapsed_s``, ``host``, ``pid``, ``finished_utc``, ``cached`` (True if it came from the store),
        ``stale`` (why a reused record is stale, else "") and ``replaced_stale`` (why the stored record this run
        replaced was stale, else "").
    """
    _check_arguments(task, params_list, workers, logs)
    check_executor(scheduler, scheduler_file)
    name = task_name or _task_name(task)
    identity = code_identity()
    keys = [params_key(p, name) for p in params_list]
    st = Store(store)
    try:
        records, todo = _plan(st, task, params_list, keys, identity, retry_failed, reuse_stale, logs)
        replaced = {it.key: stale_reason(st.done[it.key], identity, it.config_hash) for it in todo if it.key in st.done}
        bar = _progress_bar(name, len(records) + len(todo), len(records)) if progress else None
        try:
            arrived = _arrival(st, records, replaced, bar)
            if not todo:
                pass
            elif is_dask(scheduler, scheduler_file):
                with open_client(
                    scheduler,
                    scheduler_file,
                    workers=workers,
                    jobs=jobs,
                    connect_timeout_s=connect_timeout_s,
                    announce=announce or (_stderr if progress else _quiet),
                ) as client:
                    check_workers(client, identity)
                    _run_dask(client, task, todo, name, identity, arrived)
            elif workers == 0:
                for it in todo:
                    arrived(_run_one(task, it, name))
            else:
                _run_processes(task, todo, name, workers, arrived)
        finally:
            if bar is not None:
                bar.close()
    finally:
        st.close()
    return [records[k] for k in keys]


def _progress_bar(name: str, total: int, done: int) -> Any:
    return tqdm(
        total=total,
        initial=done,
        desc=f"sweep {name}",
        file=sys.stderr,
        dynamic_ncols=True,
        leave=False,
        unit="item",
    )


def _arrival(st: Store, records: dict[str, dict[str, Any]], replaced: dict[str, str], bar: Any) -> Callable[..., None]:
    """What to do with each record as it arrives: store it (unless ``store_it`` is False), keep it, count it."""

    def arrived(rec: dict[str, Any], store_it: bool = True) -> None:
        if store_it:
            st.write(rec)
        records[rec["key"]] = {**rec, "cached": False, "stale": "", "replaced_stale": replaced.get(rec["key"], "")}
        if bar is not None:
            bar.update(1)
            bar.set_postfix(failed=sum(1 for r in records.values() if r.get("status") != "ok"), refresh=False)

    return arrived


def _quiet(message: str) -> None:
    """An ``announce`` that says nothing."""


def _check_arguments(task: Callable[..., Any], params_list: Any, workers: int | None, logs: bool) -> None:
    if not callable(task):
        raise SweepError(f"task must be callable, got {task!r}")
    if not isinstance(params_list, (list, tuple)) or not all(isinstance(p, dict) for p in params_list):
        raise SweepError("params_list must be a list of dicts of keyword arguments")
    if workers is not None and workers < 0:
        raise SweepError(f"workers must be >= 0, got {workers}")
    spec = spec_of(task)
    if logs and not (spec.writes_logs if spec is not None else LOG_DIR_ARG in inspect.signature(task).parameters):
        takers = [s.name for s in TASKS.values() if s.writes_logs]
        raise SweepError(f"the task writes no run log; tasks that do: {', '.join(takers) or '(none)'}")


def _plan(
    st: Store,
    task: Callable[..., Any],
    params_list: list[dict[str, Any]],
    keys: list[str],
    identity: dict[str, Any],
    retry_failed: bool,
    reuse_stale: bool,
    logs: bool,
) -> tuple[dict[str, dict[str, Any]], list[_Item]]:
    """The stored records to reuse (by key) and the items to run."""
    records: dict[str, dict[str, Any]] = {}
    todo: list[_Item] = []
    seen: set[str] = set()
    for k, p in zip(keys, params_list):
        if k in seen:
            continue
        seen.add(k)
        log_dir = str(st.log_dir(k).resolve()) if logs else ""  # absolute: a worker's working directory may differ
        item = _Item(k, p, config_hash(task, p), log_dir)
        old = st.done.get(k)
        why = stale_reason(old, identity, item.config_hash) if old is not None else ""
        reuse = old is not None and (not why or reuse_stale) and (old.get("status") == "ok" or not retry_failed)
        if reuse and old is not None:
            records[k] = {**old, "cached": True, "stale": why, "replaced_stale": ""}
        else:
            todo.append(item)
    return records, todo


def _run_processes(
    task: Callable[..., Any],
    todo: list[_Item],
    name: str,
    workers: int | None,
    arrived: Callable[..., None],
) -> None:
    n = min(workers or os.cpu_count() or 1, len(todo))
    pool = ProcessPoolExecutor(max_workers=n, initializer=_watch_parent, initargs=(os.getpid(),))
    try:
        futures = {pool.submit(_run_one, task, it, name): it for it in todo}
        for fut in as_completed(futures):
            it = futures[fut]
            try:
                arrived(fut.result())
            except BrokenProcessPool as exc:  # a worker died: not the item's fault; not stored, retried later
                arrived(_lost(it, name, f"worker process died ({exc}); not stored, rerun the sweep to retry"), False)
            except Exception as exc:  # e.g. the task or its result could not be pickled
                arrived(_lost(it, name, f"{type(exc).__name__}: {exc}"))
    except BaseException:  # Ctrl-C, SIGTERM: stop the workers now (their items are not stored; a rerun retries them)
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)


def _run_dask(
    client: Any,
    task: Callable[..., Any],
    todo: list[_Item],
    name: str,
    identity: dict[str, Any],
    arrived: Callable[..., None],
) -> None:
    """Submit every item to the cluster; a record from a worker running other code (one that joined after the
    check) is not stored."""
    from distributed import as_completed as dask_as_completed  # the optional sweep extra; open_client checked it

    futures = {client.submit(_run_one, task, it, name, pure=False): it for it in todo}
    try:
        for fut in dask_as_completed(list(futures)):
            it = futures[fut]
            try:
                rec = fut.result()
            except Exception as exc:  # KilledWorker, lost connection...: not stored, retried on restart
                arrived(_lost(it, name, f"{type(exc).__name__} on the Dask cluster: {exc}; not stored"), False)
                continue
            other = identity_mismatch(rec, identity)
            if other:
                arrived(_lost(it, name, f"the worker on {rec.get('host')} ran {other}; not stored"), False)
            else:
                arrived(rec)
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
