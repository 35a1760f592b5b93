"""One executor for Monte Carlo runs and parameter sweeps: local processes, or a Dask cluster.

>>> from kangaroo_pin.sweep import run_sweep, grid
>>> results = run_sweep(task, grid(speed_m_per_s=[1.0, 1.5], alpha_deg=[20, 30]), store="sweeps/demo")
>>> results = run_sweep(task, params, store="sweeps/demo", scheduler="tcp://10.0.0.5:8786")   # Dask

* ``task(**params)`` is called once per params dict; it returns something JSON-serialisable (a dict of figures,
  ideally). It must be picklable (a module-level function) for processes and Dask workers.
* Results are stored as they arrive: one JSON line per finished item in ``store/results.jsonl``, keyed by a
  stable hash of (task name, params), numbers compared by value (``x=1`` and ``x=1.0`` are one item). A sweep that
  is stopped (Ctrl-C, kill, crash) and restarted skips every item already stored by this software version (records
  carry ``software_version``; those of another version are run again); ``retry_failed=True`` reruns the failed
  ones. One sweep at a time holds a store (a lock file, ``store/.lock``): a second sweep on it is refused.
* Local worker processes watch the sweep's process: if it dies (even by ``kill -9``) they exit within a second.
* One item's exception is caught on the worker and stored with its message and traceback; the sweep goes on.
  A worker that dies (segfault, OOM kill) fails only its items, which are *not* stored, so a restart retries them.
* ``workers=0`` runs the items in this process, one after another (debugging, profiling).

Tasks for ``kangaroo sweep <task>`` are registered by name with ``register_task`` (``TASKS``); the built-in ones
are registered at the end of this module. A task built on a config dataclass (``run``: one experiment) takes any
field of that config by its dotted name (``controller.qp.w_tail``, ``plant.body_mass_scale``).
"""

from __future__ import annotations

import datetime as _dt
import errno
import fcntl
import hashlib
import importlib
import inspect
import itertools
import json
import math
import os
import socket
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from kangaroo_pin import __version__
from kangaroo_pin.config_io import field_paths
from kangaroo_pin.errors import KangarooError

__all__ = [
    "SweepError",
    "TaskSpec",
    "TASKS",
    "register_task",
    "get_task",
    "run_sweep",
    "grid",
    "params_key",
    "load_results",
    "summarize",
    "RESULTS_FILE",
    "experiment_run_task",
]

RESULTS_FILE: str = "results.jsonl"
LOCK_FILE: str = ".lock"
PARENT_POLL_S: float = 0.5
"""How often a local worker checks that the sweep's process is alive [s]."""


from kangaroo_pin.jsonutil import jsonable  # noqa: E402


class SweepError(KangarooError):
    """A sweep cannot be run as asked (unknown task, bad parameters, unusable store or scheduler)."""


# ---------------------------------------------------------------------------------------------------- helpers
def _task_name(task: Callable[..., Any]) -> str:
    for name, spec in TASKS.items():
        if spec.func is task:
            return name
    return f"{getattr(task, '__module__', '?')}.{getattr(task, '__qualname__', repr(task))}"


def _canonical(value: Any) -> Any:
    """``value`` with every number as a float (booleans kept), lists and dicts recursively: equal values, one key."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return float(value)
    if isinstance(value, dict):
        return {str(k): _canonical(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v) for v in value]
    return value


def params_key(params: dict[str, Any], task_name: str = "") -> str:
    """Stable 16-hex-digit key of (task_name, params): same params (any key order; ``1`` and ``1.0`` alike) give the
    same key."""
    blob = json.dumps(
        {"task": task_name, "params": _canonical(jsonable(params))}, sort_keys=True, separators=(",", ":")
    )
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]


def grid(**axes: Iterable[Any]) -> list[dict[str, Any]]:
    """Cartesian product of parameter values: ``grid(a=[1, 2], b=[0.1])`` -> [{a: 1, b: 0.1}, {a: 2, b: 0.1}]."""
    names = list(axes)
    values = [list(v) for v in axes.values()]
    for n, v in zip(names, values):
        if not v:
            raise SweepError(f"parameter {n!r} has no values")
    return [dict(zip(names, combo)) for combo in itertools.product(*values)]


def _run_one(task: Callable[..., Any], params: dict[str, Any], key: str, task_name: str) -> dict[str, Any]:
    """Run one item on a worker; never raises for the task's own exceptions."""
    t0 = time.perf_counter()
    rec: dict[str, Any] = {
        "key": key,
        "task": task_name,
        "params": jsonable(params),
        "software_version": __version__,
    }
    try:
        rec["result"] = jsonable(task(**params))
        rec["status"] = "ok"
        rec["error"] = None
    except Exception as exc:  # recorded, the sweep goes on
        rec["result"] = None
        rec["status"] = "failed"
        rec["error"] = f"{type(exc).__name__}: {exc}"
        rec["traceback"] = traceback.format_exc(limit=20)
    rec["elapsed_s"] = time.perf_counter() - t0
    rec["host"] = socket.gethostname()
    rec["pid"] = os.getpid()
    rec["finished_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return rec


def _describe(params: dict[str, Any]) -> str:
    """``seed=3, x=1.0``: an item's parameters, for messages."""
    return ", ".join(f"{k}={v}" for k, v in params.items()) or "(none)"


def _watch_parent(parent_pid: int) -> None:
    """A local worker's initializer: a daemon thread that ends the worker once ``parent_pid`` is gone."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(PARENT_POLL_S)
        os._exit(1)

    threading.Thread(target=watch, name="kangaroo-parent-watch", daemon=True).start()


def load_results(store: str | Path) -> dict[str, dict[str, Any]]:
    """The records stored so far, by key (the last record of a key wins; a torn last line is ignored)."""
    path = Path(store) / RESULTS_FILE
    out: dict[str, dict[str, Any]] = {}
    if not path.is_file():
        return out
    with path.open("r", encoding="utf-8") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                rec = json.loads(line)
            except json.JSONDecodeError:  # a line cut by a crash mid-write
                continue
            if isinstance(rec, dict) and "key" in rec:
                out[rec["key"]] = rec
    return out


class _Store:
    def __init__(self, store: str | Path) -> None:
        self.dir = Path(store)
        try:
            self.dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepError(f"cannot create the sweep store {self.dir}: {exc}") from exc
        if not self.dir.is_dir():
            raise SweepError(f"the sweep store {self.dir} is not a directory")
        self._lock = self._take_lock()
        self.path = self.dir / RESULTS_FILE
        self.done = load_results(self.dir)
        # a torn last line (killed mid-write) must not glue onto the next record
        if self.path.is_file() and self.path.stat().st_size > 0:
            with self.path.open("rb") as f:
                f.seek(-1, os.SEEK_END)
                torn = f.read(1) != b"\n"
            if torn:
                with self.path.open("a", encoding="utf-8") as f:
                    f.write("\n")
        self._f = self.path.open("a", encoding="utf-8")

    def _take_lock(self) -> Any:
        """The store's lock file, locked (flock, released when this process ends however it ends)."""
        lock = (self.dir / LOCK_FILE).open("a+", encoding="utf-8")
        try:
            fcntl.flock(lock.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            lock.seek(0)
            holder = lock.read().strip() or "another process"
            lock.close()
            if exc.errno in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                raise SweepError(
                    f"another sweep ({holder}) is running on the store {self.dir}; wait for it to end, or pass "
                    f"another store (--store)"
                ) from None
            raise SweepError(f"cannot lock the sweep store {self.dir}: {exc}") from exc
        lock.seek(0)
        lock.truncate()
        lock.write(f"pid {os.getpid()} on {socket.gethostname()}\n")
        lock.flush()
        return lock

    def write(self, rec: dict[str, Any]) -> None:
        self._f.write(json.dumps(rec, allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())
        self.done[rec["key"]] = rec

    def close(self) -> None:
        self._f.close()
        self._lock.close()


# ---------------------------------------------------------------------------------------------------- executor
def run_sweep(
    task: Callable[..., Any],
    params_list: list[dict[str, Any]],
    *,
    store: str | Path,
    scheduler: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    retry_failed: bool = False,
    task_name: str | None = None,
    connect_timeout_s: float = 20.0,
) -> list[dict[str, Any]]:
    """Run ``task(**params)`` for every params dict; store each result as it arrives; return all records.

    Args:
        task: a picklable callable; its return value is stored as JSON (numpy values, dataclasses and objects
            with a ``figures()`` method are converted).
        params_list: one dict of keyword arguments per item.
        store: directory holding ``results.jsonl`` (created). Items already there are skipped.
        scheduler: a Dask scheduler address (``tcp://host:8786``) to run on that cluster; None: local processes.
        workers: local worker processes (default: CPU count); 0 runs in this process. Ignored with a scheduler.
        progress: a tqdm progress bar on stderr.
        retry_failed: rerun items whose stored record failed.
        task_name: the name keys are made from (default: the registered name, else module.qualname).
        connect_timeout_s: how long to try reaching the Dask scheduler [s].
    Returns:
        One record per params dict, in ``params_list`` order: ``key``, ``task``, ``params``, ``status``
        (``ok`` / ``failed``), ``result``, ``error``, ``elapsed_s``, ``host``, ``pid``, ``finished_utc``, and
        ``cached`` (True if it came from the store).
    """
    if not callable(task):
        raise SweepError(f"task must be callable, got {task!r}")
    if not isinstance(params_list, (list, tuple)) or not all(isinstance(p, dict) for p in params_list):
        raise SweepError("params_list must be a list of dicts of keyword arguments")
    if workers is not None and workers < 0:
        raise SweepError(f"workers must be >= 0, got {workers}")
    name = task_name or _task_name(task)
    keys = [params_key(p, name) for p in params_list]
    st = _Store(store)
    records: dict[str, dict[str, Any]] = {}
    todo: list[tuple[str, dict[str, Any]]] = []
    seen: set[str] = set()
    for k, p in zip(keys, params_list):
        if k in seen:
            continue
        seen.add(k)
        old = st.done.get(k)
        if old is not None and old.get("software_version") != __version__:
            old = None  # a result of other code: run it again
        if old is not None and (old.get("status") == "ok" or not retry_failed):
            records[k] = {**old, "cached": True}
        else:
            todo.append((k, p))
    bar = None
    if progress:
        bar = tqdm(
            total=len(seen),
            initial=len(seen) - len(todo),
            desc=f"sweep {name}",
            file=sys.stderr,
            dynamic_ncols=True,
            leave=False,
            unit="item",
        )

    def arrived(rec: dict[str, Any], store_it: bool = True) -> None:
        if store_it:
            st.write(rec)
        records[rec["key"]] = {**rec, "cached": False}
        if bar is not None:
            bar.update(1)
            n_failed = sum(1 for r in records.values() if r.get("status") != "ok")
            bar.set_postfix(failed=n_failed, refresh=False)

    try:
        if not todo:
            pass
        elif scheduler is not None:
            _run_dask(task, todo, name, scheduler, arrived, connect_timeout_s)
        elif workers == 0:
            for k, p in todo:
                arrived(_run_one(task, p, k, name))
        else:
            _run_processes(task, todo, name, workers, arrived)
    finally:
        st.close()
        if bar is not None:
            bar.close()
    return [records[k] for k in keys]


def _lost(key: str, params: dict[str, Any], name: str, why: str) -> dict[str, Any]:
    return {
        "key": key,
        "task": name,
        "params": jsonable(params),
        "status": "failed",
        "result": None,
        "error": why,
        "software_version": __version__,
        "elapsed_s": None,
        "host": None,
        "pid": None,
        "finished_utc": None,
    }


def _run_processes(
    task: Callable[..., Any],
    todo: list[tuple[str, dict[str, Any]]],
    name: str,
    workers: int | None,
    arrived: Callable[..., None],
) -> None:
    n = min(workers or os.cpu_count() or 1, len(todo))
    pool = ProcessPoolExecutor(max_workers=n, initializer=_watch_parent, initargs=(os.getpid(),))
    try:
        futures = {pool.submit(_run_one, task, p, k, name): (k, p) for k, p in todo}
        for fut in as_completed(futures):
            k, p = futures[fut]
            try:
                arrived(fut.result())
            except BrokenProcessPool as exc:  # a worker died: not the item's fault; not stored, retried later
                arrived(
                    _lost(k, p, name, f"worker process died ({exc}); not stored, rerun the sweep to retry"),
                    store_it=False,
                )
            except Exception as exc:  # e.g. the task or its result could not be pickled
                arrived(_lost(k, p, name, f"{type(exc).__name__}: {exc}"))
    except BaseException:  # Ctrl-C, SIGTERM: stop the workers now (their items are not stored; a rerun retries them)
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        pool.shutdown(wait=True)


def _run_dask(
    task: Callable[..., Any],
    todo: list[tuple[str, dict[str, Any]]],
    name: str,
    scheduler: str,
    arrived: Callable[..., None],
    connect_timeout_s: float,
) -> None:
    try:
        from distributed import Client, as_completed  # the optional sweep extra
    except ImportError as exc:
        raise SweepError(
            "a Dask scheduler was given but dask.distributed is not installed (pip install 'kangaroo-pin[sweep]')"
        ) from exc
    try:
        client = Client(scheduler, timeout=f"{connect_timeout_s}s")
    except Exception as exc:  # OSError / TimeoutError from the connection attempt
        raise SweepError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from exc
    try:
        futures = {client.submit(_run_one, task, p, k, name, pure=False): (k, p) for k, p in todo}
        for fut in as_completed(list(futures)):
            k, p = futures[fut]
            try:
                arrived(fut.result())
            except Exception as exc:  # KilledWorker, lost connection...: not stored, retried on restart
                arrived(
                    _lost(k, p, name, f"{type(exc).__name__} on the Dask cluster: {exc}; not stored"), store_it=False
                )
    except BaseException:
        for fut in futures:
            fut.cancel()
        raise
    finally:
        client.close()


# ---------------------------------------------------------------------------------------------------- summary
def summarize(records: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and timing of a sweep's records: items, ok, failed, cached (skipped), run now, total and mean
    elapsed time [s], the distinct errors with their counts, and each failed item (``failures``: its params, as
    ``seed=3, x=1.0``, and its error)."""
    errors: dict[str, int] = {}
    failures: list[dict[str, str]] = []
    for r in records:
        if r.get("status") != "ok":
            e = str(r.get("error"))
            errors[e] = errors.get(e, 0) + 1
            failures.append({"params": _describe(r.get("params") or {}), "error": e})
    elapsed = [r["elapsed_s"] for r in records if r.get("elapsed_s") is not None and not r.get("cached")]
    return {
        "items": len(records),
        "ok": sum(1 for r in records if r.get("status") == "ok"),
        "failed": sum(1 for r in records if r.get("status") != "ok"),
        "skipped_cached": sum(1 for r in records if r.get("cached")),
        "ran_now": sum(1 for r in records if not r.get("cached")),
        "task_time_total_s": float(sum(elapsed)),
        "task_time_mean_s": float(sum(elapsed) / len(elapsed)) if elapsed else None,
        "errors": errors,
        "failures": failures,
    }


# ---------------------------------------------------------------------------------------------------- registry
@dataclass(frozen=True)
class TaskSpec:
    """A task ``kangaroo sweep`` can run by name.

    Attributes:
        name: the CLI name (e.g. ``rslip.stride``).
        func: module-level callable ``func(**params)``.
        description: one line for ``kangaroo sweep --list``.
        defaults: the default grid (parameter -> list of values) when the CLI gives none for a parameter.
        seeded: the task takes a ``seed`` argument (``--seeds N`` sweeps seed = 0..N-1).
        columns: result fields shown in the CLI's summary table.
        config: ``"module:Class"`` of a config dataclass whose dotted field names the task takes as parameters
            (through ``**fields``), or "".
    """

    name: str
    func: Callable[..., Any]
    description: str = ""
    defaults: dict[str, list[Any]] = field(default_factory=dict)
    seeded: bool = False
    columns: tuple[str, ...] = ()
    config: str = ""

    @property
    def parameters(self) -> list[str]:
        """The task's named parameters (a config task's dotted fields are checked by :meth:`check_parameter`)."""
        return [n for n, p in inspect.signature(self.func).parameters.items() if p.kind is not p.VAR_KEYWORD]

    def check_parameter(self, name: str) -> None:
        """SweepError unless the task takes ``name`` (a named parameter, or a dotted field of its config)."""
        if name in self.parameters:
            return
        if self.config:
            module, _, cls = self.config.partition(":")
            valid = field_paths(getattr(importlib.import_module(module), cls))
            if name in valid:
                return
            close = [v for v in valid if v.endswith("." + name.rsplit(".", 1)[-1]) or v.startswith(name + ".")]
            raise SweepError(
                f"task {self.name!r} has no parameter {name!r}; it takes any field of {cls} by its "
                f"dotted name" + (f", e.g. {', '.join(close[:8])}" if close else f" ({', '.join(valid[:12])}, ...)")
            )
        raise SweepError(f"task {self.name!r} has no parameter {name!r}; its parameters: {', '.join(self.parameters)}")


TASKS: dict[str, TaskSpec] = {}


def register_task(
    name: str,
    func: Callable[..., Any],
    *,
    description: str = "",
    defaults: dict[str, list[Any]] | None = None,
    seeded: bool | None = None,
    columns: tuple[str, ...] = (),
    config: str = "",
    replace: bool = False,
) -> TaskSpec:
    """Register ``func`` as the sweep task ``name`` (``replace=True`` to redefine one); ``config`` as in
    :class:`TaskSpec`."""
    if name in TASKS and not replace:
        raise SweepError(f"a sweep task named {name!r} is registered already (pass replace=True)")
    if seeded is None:
        seeded = "seed" in inspect.signature(func).parameters
    spec = TaskSpec(
        name=name,
        func=func,
        description=description,
        defaults=dict(defaults or {}),
        seeded=seeded,
        columns=tuple(columns),
        config=config,
    )
    TASKS[name] = spec
    return spec


def get_task(name: str) -> TaskSpec:
    """The registered task ``name``; SweepError lists the registered names otherwise."""
    try:
        return TASKS[name]
    except KeyError:
        raise SweepError(
            f"no sweep task named {name!r}; registered tasks: {', '.join(sorted(TASKS)) or '(none)'}"
        ) from None


# ---------------------------------------------------------------------------------------------------- built-in tasks
def check_task(x: float, fail: bool = False, sleep_s: float = 0.0, wait_for: str = "") -> dict[str, float]:
    """A trivial task to check an executor or a cluster: returns x and x**2; raises ValueError if ``fail``. It first
    sleeps ``sleep_s`` [s] and, if ``wait_for`` names a file, waits until that file exists (tests hold items so)."""
    if sleep_s > 0:
        time.sleep(sleep_s)
    while wait_for and not os.path.exists(wait_for):
        time.sleep(0.02)
    if fail:
        raise ValueError(f"asked to fail (x={x})")
    return {"x": float(x), "x_squared": float(x) ** 2}


def model_com_task(seed: int, n_samples: int = 200) -> dict[str, float]:
    """Monte Carlo over configurations: the whole-robot COM for ``n_samples`` joint configurations drawn
    uniformly within the joint limits (base at the origin, springs within +-0.5 rad) from
    ``numpy.random.default_rng(seed)``. Returns the mean and spread of the COM relative to the base [m]."""
    from kangaroo_pin.model import load_robot

    robot = load_robot()
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    lo, hi = robot.model.lowerPositionLimit.copy(), robot.model.upperPositionLimit.copy()
    for j in ("spring_left", "spring_right"):
        i = robot.q_index(j)
        lo[i], hi[i] = -0.5, 0.5
    coms = np.empty((n_samples, 3))
    for k in range(n_samples):
        q = robot.neutral()
        for j in robot.joint_names:
            i = robot.q_index(j)
            q[i] = rng.uniform(lo[i], hi[i])
        coms[k] = robot.com(q, data)
    return {
        "seed": int(seed),
        "n_samples": int(n_samples),
        "com_x_mean_m": float(coms[:, 0].mean()),
        "com_z_mean_m": float(coms[:, 2].mean()),
        "com_x_std_m": float(coms[:, 0].std()),
        "com_z_std_m": float(coms[:, 2].std()),
    }


def rslip_stride_task(speed_m_per_s: float, alpha_deg: float, beta_deg: float) -> dict[str, Any]:
    """One R-SLIP stride (``kangaroo_pin.rslip.stride``) at a touchdown condition given in degrees; returns
    its figures (ok, failure_cause, stance_time_s, ...). An invalid condition raises (recorded as failed)."""
    from kangaroo_pin.rslip.stride import stride

    res = stride(float(speed_m_per_s), math.radians(alpha_deg), math.radians(beta_deg), history=False)
    return jsonable(res.figures())


_DB_CONTEXT: dict[str, Any] = {}


def database_condition_task(speed_m_per_s: float, alpha_deg: float, beta_deg: float) -> dict[str, Any]:
    """One gait-database condition (``kangaroo_pin.control.database.build_condition``) with the default robot,
    R-SLIP parameters and build settings; angles in degrees. Returns the stored record plus ``status_name``.
    (``kangaroo database build`` remains the way to write a database file.)"""
    from kangaroo_pin.control import database as db

    if not _DB_CONTEXT:  # once per worker process
        from kangaroo_pin.model import load_robot
        from kangaroo_pin.params import RobotParams

        rp = RobotParams()
        _DB_CONTEXT.update(robot=load_robot(params=rp), rslip=rp.rslip(), settings=db.BuildSettings())
    rec = db.build_condition(
        float(speed_m_per_s),
        math.radians(alpha_deg),
        math.radians(beta_deg),
        _DB_CONTEXT["robot"],
        _DB_CONTEXT["rslip"],
        _DB_CONTEXT["settings"],
    )
    out = jsonable(rec)
    out["status_name"] = db.Status.NAMES.get(int(rec["status"]), str(rec["status"]))
    return out


def experiment_run_task(**fields: Any) -> dict[str, Any]:
    """One scripted experiment (``kangaroo run``) with the given ExperimentConfig fields by dotted name
    (``seed``, ``strides``, ``controller.mode``, ``controller.qp.w_tail``, ``plant.body_mass_scale``, ...; the
    others at their defaults); returns its main figures (no log)."""
    # imported here: the experiment runner loads the controller, the plant and their compiled kernels, which
    # `kangaroo sweep` of any other task does not need
    from kangaroo_pin.config_io import apply_overrides
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    s = run_experiment(apply_overrides(ExperimentConfig(), fields), None, progress=False).summary()
    return {
        k: s[k]
        for k in (
            "controller",
            "seed",
            "strides_completed",
            "completed",
            "failure_cause",
            "pitch_rms_deg",
            "pitch_max_deg",
            "forward_speed_m_per_s",
            "forward_speed_error_percent",
        )
    }


def _module_exists(name: str) -> bool:
    import importlib.util

    try:
        return importlib.util.find_spec(name) is not None
    except (ImportError, ValueError):  # a parent package is missing
        return False


register_task(
    "check",
    check_task,
    description="trivial x -> x**2 (fail=True raises): check an executor/cluster",
    defaults={"x": [0.0, 1.0, 2.0, 3.0]},
    columns=("x_squared",),
)
register_task(
    "model.com",
    model_com_task,
    description="Monte Carlo: robot COM over random joint configurations (one item per seed)",
    defaults={"n_samples": [200]},
    columns=("com_x_mean_m", "com_z_mean_m", "com_z_std_m"),
)
if _module_exists("kangaroo_pin.rslip.stride"):  # the R-SLIP template may not be installed yet
    register_task(
        "rslip.stride",
        rslip_stride_task,
        description="R-SLIP strides over touchdown speed, alpha and beta (degrees)",
        defaults={"speed_m_per_s": [1.0, 1.5], "alpha_deg": [20.0, 25.0, 30.0], "beta_deg": [55.0, 60.0, 65.0]},
        columns=("ok", "failure_cause", "stance_time_s", "flight_time_s", "next_alpha_deg"),
    )
if _module_exists("kangaroo_pin.control.database"):
    register_task(
        "database.condition",
        database_condition_task,
        description="gait-database conditions (leg/tail quintics, status) over speed, alpha, beta (deg)",
        defaults={"speed_m_per_s": [1.5], "alpha_deg": [40.0, 44.0, 48.0], "beta_deg": [54.0, 58.0]},
        columns=("status_name", "stance_time_s", "flight_time_s", "tail_max_rad"),
    )
register_task(
    "run",
    experiment_run_task,
    description="one scripted experiment (kangaroo run) per seed / set of ExperimentConfig fields (dotted)",
    defaults={"controller.mode": ["closed-loop"], "strides": [20]},
    seeded=True,
    config="kangaroo_pin.experiment.config:ExperimentConfig",
    columns=("controller", "seed", "strides_completed", "failure_cause", "pitch_rms_deg", "forward_speed_m_per_s"),
)
