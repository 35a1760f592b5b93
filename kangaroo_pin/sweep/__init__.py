"""One executor for Monte Carlo runs and parameter sweeps, from one laptop to a cluster.

>>> from kangaroo_pin.sweep import run_sweep, grid, get_task
>>> task = get_task("run").func
>>> records = run_sweep(task, grid(**{"plant.body_mass_scale": [0.9, 1.1], "seed": [0, 1]}), store="sweeps/demo")
>>> records = run_sweep(task, params, store="sweeps/demo", scheduler="local")             # a Dask LocalCluster
>>> records = run_sweep(task, params, store="sweeps/demo", scheduler="tcp://10.0.0.5:8786")  # an existing cluster
>>> records = run_sweep(task, params, store="sweeps/demo", scheduler="slurm", jobs=8)    # batch jobs (jobqueue)

* ``task(**params)`` is called once per params dict; it returns something JSON-serialisable (a dict of figures,
  ideally). It must be picklable (a module-level function) for processes and Dask workers.
* Results are stored as they arrive: one JSON line per finished item in ``store/results.jsonl``, keyed by a
  stable hash of (task name, params), numbers compared by value (``x=1`` and ``x=1.0`` are one item). Each
  record carries the code that produced it (``software_version``, ``code_hash``, ``git_commit``) and the hash of
  the item's whole resolved config (``config_hash``). A restarted sweep skips every item stored by this code;
  records of other code or config are *stale*: reported and run again (``reuse_stale=True`` keeps them);
  ``retry_failed=True`` reruns the failed ones. One sweep at a time holds a store (``store/.lock``).
* Local worker processes watch the sweep's process: if it dies (even by ``kill -9``) they exit within a second.
* One item's exception is caught on the worker and stored with its message and traceback; the sweep goes on.
  A worker that dies (segfault, OOM kill) fails only its items, which are *not* stored, so a restart retries them.
  Dask workers are checked to run the client's code (version and code hash) before anything is submitted.
* ``workers=0`` runs the items in this process, one after another (debugging, profiling).

The package: :mod:`~kangaroo_pin.sweep.keys` (item keys, grids), :mod:`~kangaroo_pin.sweep.provenance` (which
code), :mod:`~kangaroo_pin.sweep.store` (the results file, its lock, staleness), :mod:`~kangaroo_pin.sweep.tasks`
(the registry and built-in tasks), :mod:`~kangaroo_pin.sweep.clusters` (Dask clusters: local, address, file,
batch), :mod:`~kangaroo_pin.sweep.executor` (``run_sweep``), :mod:`~kangaroo_pin.sweep.summary`,
:mod:`~kangaroo_pin.sweep.export` (CSV / Parquet).
"""

from __future__ import annotations

from kangaroo_pin.sweep.clusters import JOBQUEUE_KINDS, job_script, jobqueue_cluster
from kangaroo_pin.sweep.executor import PARENT_POLL_S, run_sweep
from kangaroo_pin.sweep.export import export_rows, export_store
from kangaroo_pin.sweep.keys import SweepError, grid, params_key
from kangaroo_pin.sweep.provenance import check_workers, code_identity
from kangaroo_pin.sweep.store import LOCK_FILE, LOGS_DIR, RESULTS_FILE, load_results, stale_reason
from kangaroo_pin.sweep.summary import summarize
from kangaroo_pin.sweep.tasks import (
    TASKS,
    TaskSpec,
    check_task,
    config_hash,
    database_condition_task,
    experiment_run_task,
    get_task,
    model_com_task,
    register_task,
    rslip_stride_task,
)

__all__ = [
    "SweepError",
    "TaskSpec",
    "TASKS",
    "register_task",
    "get_task",
    "run_sweep",
    "grid",
    "params_key",
    "config_hash",
    "load_results",
    "stale_reason",
    "summarize",
    "export_rows",
    "export_store",
    "code_identity",
    "check_workers",
    "jobqueue_cluster",
    "job_script",
    "JOBQUEUE_KINDS",
    "RESULTS_FILE",
    "LOCK_FILE",
    "LOGS_DIR",
    "PARENT_POLL_S",
    "check_task",
    "model_com_task",
    "rslip_stride_task",
    "database_condition_task",
    "experiment_run_task",
]
