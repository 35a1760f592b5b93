"""Where a Dask sweep runs: a LocalCluster on this machine (``local``), an existing cluster by its scheduler's
address (``tcp://HOST:PORT``) or scheduler file, or an HPC batch cluster whose workers are batch jobs
(``slurm``, ``pbs``, ``sge``, ``lsf``, ``htcondor``, ``oar``, ``moab``; through ``dask-jobqueue``).

A batch cluster's jobs are described in Dask's configuration (``~/.config/dask/jobqueue.yaml``, see docs/sweep.md);
:func:`jobqueue_cluster` adds what a kangaroo-pin worker needs: one thread per worker process (the simulation
holds the GIL), one process per core unless the file says otherwise, and single-threaded numerical libraries.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import shutil
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from kangaroo_pin.sweep.keys import SweepError

__all__ = ["JOBQUEUE_KINDS", "LOCAL", "check_executor", "is_dask", "jobqueue_cluster", "job_script", "open_client"]

LOCAL: str = "local"
JOBQUEUE_KINDS: dict[str, tuple[str, str]] = {
    "slurm": ("SLURMCluster", "sbatch"),
    "pbs": ("PBSCluster", "qsub"),
    "sge": ("SGECluster", "qsub"),
    "lsf": ("LSFCluster", "bsub"),
    "htcondor": ("HTCondorCluster", "condor_submit"),
    "oar": ("OARCluster", "oarsub"),
    "moab": ("MoabCluster", "msub"),
}
"""``--scheduler`` names of the batch systems: their dask-jobqueue cluster class and job submission command."""
WORKER_PROLOGUE: tuple[str, ...] = (
    "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1",
)
"""Shell lines every batch job runs before its workers: one thread per numerical library (the cores are the
workers')."""


def is_dask(scheduler: str | None, scheduler_file: str | Path | None) -> bool:
    """Whether these executor settings ask for Dask (else: local processes)."""
    return scheduler is not None or scheduler_file is not None


def check_executor(scheduler: str | None, scheduler_file: str | Path | None) -> None:
    """SweepError for executor settings that cannot work (both a scheduler and a file; a missing file), before
    anything runs."""
    if scheduler is not None and scheduler_file is not None:
        raise SweepError("give a scheduler or a scheduler file, not both")
    if scheduler_file is not None and not Path(scheduler_file).is_file():
        raise SweepError(f"the scheduler file {scheduler_file} does not exist (dask scheduler writes it)")


def _distributed() -> Any:
    try:
        return importlib.import_module("distributed")  # the optional sweep extra
    except ImportError as exc:
        raise SweepError(
            "a Dask scheduler was asked for but dask.distributed is not installed (pip install 'kangaroo-pin[sweep]')"
        ) from exc


def jobqueue_cluster(kind: str, **options: Any) -> Any:
    """A dask-jobqueue cluster of ``kind`` (a key of :data:`JOBQUEUE_KINDS`) configured from Dask's configuration,
    ``options`` (dask-jobqueue's keyword arguments: ``cores``, ``memory``, ``walltime``, ``queue``, ``account``,
    ``job_extra_directives``, ...) taking precedence. No job is submitted until the cluster is scaled.

    Raises:
        SweepError: an unknown kind, dask-jobqueue missing, or settings it refuses (e.g. no ``cores``).
    """
    if kind not in JOBQUEUE_KINDS:
        raise SweepError(f"unknown batch system {kind!r}; valid: {', '.join(JOBQUEUE_KINDS)}")
    try:
        jobqueue = importlib.import_module("dask_jobqueue")  # the optional sweep extra
        dask_config = importlib.import_module("dask.config")
    except ImportError as exc:
        raise SweepError("dask-jobqueue is not installed (pip install 'kangaroo-pin[sweep]')") from exc
    cores = options.get("cores", dask_config.get(f"jobqueue.{kind}.cores", None))
    if cores is None:
        raise SweepError(
            f"the {kind} cluster needs its job size: set jobqueue.{kind}.cores (and memory) in "
            f"~/.config/dask/jobqueue.yaml (docs/sweep.md shows one)"
        )
    if dask_config.get(f"jobqueue.{kind}.processes", None) is None:
        options.setdefault("processes", int(cores))  # one single-threaded worker per core
    prologue = list(dask_config.get(f"jobqueue.{kind}.job-script-prologue", None) or [])
    options.setdefault("job_script_prologue", [*WORKER_PROLOGUE, *prologue])
    options.setdefault("scheduler_options", {"dashboard_address": ":8787"})
    try:
        return getattr(jobqueue, JOBQUEUE_KINDS[kind][0])(**options)
    except (ValueError, TypeError, KeyError) as exc:
        raise SweepError(f"dask-jobqueue refused the {kind} settings: {exc}") from exc


def job_script(kind: str, **options: Any) -> str:
    """The batch script one job of :func:`jobqueue_cluster` ``(kind, **options)`` would submit (no job is
    submitted; the cluster's scheduler is started (its dashboard on a free port) and closed)."""
    options.setdefault("scheduler_options", {"dashboard_address": ":0"})
    cluster = jobqueue_cluster(kind, **options)
    try:
        return str(cluster.job_script())
    finally:
        cluster.close()


@contextlib.contextmanager
def open_client(
    scheduler: str | None,
    scheduler_file: str | Path | None,
    *,
    workers: int | None,
    jobs: int | None,
    connect_timeout_s: float,
    announce: Callable[[str], None],
) -> Iterator[Any]:
    """A ``distributed.Client`` for the executor settings, and the cluster it started (closed on exit).

    ``scheduler``: ``local`` (a LocalCluster of ``workers`` single-threaded worker processes, default: CPU count),
    a batch system's name (:data:`JOBQUEUE_KINDS`; ``jobs`` batch jobs, default 1), or a scheduler address;
    ``scheduler_file``: the JSON file a running scheduler wrote (``dask scheduler --scheduler-file FILE``).
    ``announce`` receives the dashboard's URL and, for a batch cluster, the wait for its jobs.
    """
    distributed = _distributed()
    check_executor(scheduler, scheduler_file)
    with contextlib.ExitStack() as stack:
        if scheduler_file is not None:
            address: Any = None
            kwargs: dict[str, Any] = {"scheduler_file": str(scheduler_file)}
        elif scheduler == LOCAL:
            cluster = stack.enter_context(
                distributed.LocalCluster(
                    n_workers=workers or os.cpu_count() or 1,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=":8787",  # another port if that one is taken
                    silence_logs=40,
                )
            )
            address, kwargs = cluster, {}
        elif scheduler in JOBQUEUE_KINDS:
            submit = JOBQUEUE_KINDS[scheduler][1]
            if shutil.which(submit) is None:
                raise SweepError(
                    f"--scheduler {scheduler} submits jobs with {submit}, which is not on this machine's PATH: run the "
                    f"sweep on the cluster's login node (--print-job-script shows the job script anywhere)"
                )
            cluster = stack.enter_context(contextlib.closing(jobqueue_cluster(scheduler)))
            cluster.scale(jobs=jobs or 1)
            announce(f"submitted {jobs or 1} {scheduler} job(s); the sweep starts when the first worker joins")
            address, kwargs = cluster, {}
        else:
            address, kwargs = scheduler, {}
        try:
            client = stack.enter_context(distributed.Client(address, timeout=f"{connect_timeout_s}s", **kwargs))
        except Exception as exc:  # OSError / TimeoutError from the connection attempt
            where = scheduler_file if scheduler_file is not None else scheduler
            raise SweepError(f"cannot connect to the Dask scheduler at {where!r}: {exc}") from exc
        announce(f"Dask dashboard: {client.dashboard_link}")
        _wait_for_a_worker(client, None if scheduler in JOBQUEUE_KINDS else connect_timeout_s)
        yield client


def _wait_for_a_worker(client: Any, timeout_s: float | None) -> None:
    """Block until the cluster has a worker (a batch job may queue for long: ``timeout_s`` None waits for ever)."""
    try:
        client.wait_for_workers(1, timeout=timeout_s)
    except TimeoutError:
        raise SweepError(
            f"the Dask scheduler has no worker after {timeout_s} s; start workers (dask worker ADDRESS) and retry"
        ) from None
