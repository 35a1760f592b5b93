"""The tasks ``kangaroo sweep TASK`` runs by name: the registry (``register_task``, ``get_task``, ``TASKS``), what
parameters a task takes (a config task takes any dotted field of its config), the resolved inputs an item's config
hash is made from, and the built-in tasks (registered at the end of this module)."""

from __future__ import annotations

import importlib
import importlib.util
import inspect
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from kangaroo_pin.config_io import apply_overrides, field_paths, to_dict
from kangaroo_pin.jsonutil import jsonable
from kangaroo_pin.sweep.keys import SweepError, digest

__all__ = [
    "TaskSpec",
    "TASKS",
    "RESERVED_NAMES",
    "register_task",
    "get_task",
    "spec_of",
    "config_hash",
    "check_task",
    "model_com_task",
    "rslip_stride_task",
    "database_condition_task",
    "experiment_run_task",
]

LOG_DIR_ARG: str = "log_dir"
"""The keyword a task that can write a run log takes (a directory; not part of the item's key)."""
RESERVED_NAMES: frozenset[str] = frozenset({"export"})
"""Names ``kangaroo sweep`` uses as verbs, so no task may have them."""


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
        """The task's named parameters (a config task's dotted fields are checked by :meth:`resolve_parameter`)."""
        return [
            n
            for n, p in inspect.signature(self.func).parameters.items()
            if p.kind is not p.VAR_KEYWORD and n != LOG_DIR_ARG
        ]

    @property
    def writes_logs(self) -> bool:
        """The task takes ``log_dir`` (a per-item run log)."""
        return LOG_DIR_ARG in inspect.signature(self.func).parameters

    def config_class(self) -> type | None:
        """The config dataclass of a config task (imported), or None."""
        if not self.config:
            return None
        module, _, cls = self.config.partition(":")
        return getattr(importlib.import_module(module), cls)

    def resolve_parameter(self, name: str) -> str:
        """The full name of parameter ``name``: a named parameter, a dotted field of the config, or a config field's
        last part(s) when only one field ends so (``body_mass_scale`` -> ``plant.body_mass_scale``). SweepError
        says what is valid otherwise."""
        if name in self.parameters:
            return name
        cls = self.config_class()
        if cls is None:
            raise SweepError(
                f"task {self.name!r} has no parameter {name!r}; its parameters: {', '.join(self.parameters)}"
            )
        valid = field_paths(cls)
        if name in valid:
            return name
        ends = [v for v in valid if v.endswith("." + name)]
        if len(ends) == 1:
            return ends[0]
        close = ends or [v for v in valid if v.endswith("." + name.rsplit(".", 1)[-1]) or v.startswith(name + ".")]
        what = "is ambiguous" if len(ends) > 1 else "is not a parameter"
        raise SweepError(
            f"task {self.name!r}: {name!r} {what}; it takes any field of {cls.__name__} by its dotted name"
            + (f", e.g. {', '.join(close[:8])}" if close else f" ({', '.join(valid[:12])}, ...)")
        )

    def check_parameter(self, name: str) -> None:
        """SweepError unless the task takes ``name`` (see :meth:`resolve_parameter`)."""
        self.resolve_parameter(name)

    def resolved_inputs(self, params: dict[str, Any]) -> dict[str, Any]:
        """Everything an item runs with: a config task's whole config with ``params`` applied, else the function's
        arguments with its defaults filled in. SweepError if ``params`` do not fit."""
        cls = self.config_class()
        fields = {k: v for k, v in params.items() if k != LOG_DIR_ARG}
        if cls is not None:
            try:
                return to_dict(apply_overrides(cls(), fields))
            except Exception as exc:  # ConfigError, or a value the config refuses
                raise SweepError(f"task {self.name!r}: {exc}") from exc
        return _bound_arguments(self.func, fields)


def _bound_arguments(func: Callable[..., Any], params: dict[str, Any]) -> dict[str, Any]:
    try:
        bound = inspect.signature(func).bind(**params)
    except TypeError as exc:
        raise SweepError(f"{getattr(func, '__name__', func)!r} does not take {sorted(params)}: {exc}") from None
    bound.apply_defaults()
    return dict(bound.arguments)


def config_hash(func: Callable[..., Any], params: dict[str, Any]) -> str:
    """16 hex digits over everything an item of ``func`` runs with (:meth:`TaskSpec.resolved_inputs`; for an
    unregistered callable, its arguments with defaults filled in)."""
    spec = spec_of(func)
    inputs = spec.resolved_inputs(params) if spec is not None else _bound_arguments(func, params)
    return digest(inputs)


TASKS: dict[str, TaskSpec] = {}


def spec_of(func: Callable[..., Any]) -> TaskSpec | None:
    """The registered spec whose function is ``func``, or None."""
    return next((s for s in TASKS.values() if s.func is func), None)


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
    if name in RESERVED_NAMES:
        raise SweepError(f"{name!r} is a verb of kangaroo sweep; name the task otherwise")
    if name in TASKS and not replace:
        raise SweepError(f"a sweep task named {name!r} is registered already (pass replace=True)")
    if seeded is None:
        seeded = "seed" in inspect.signature(func).parameters
    spec = TaskSpec(name, func, description, dict(defaults or {}), seeded, tuple(columns), config)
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
    from kangaroo_pin.model import load_robot  # loads Pinocchio, which the other tasks' workers need not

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
    from kangaroo_pin.rslip.stride import stride  # the template's compiled kernels: only this task's workers

    res = stride(float(speed_m_per_s), math.radians(alpha_deg), math.radians(beta_deg), history=False)
    return jsonable(res.figures())


_DB_CONTEXT: dict[str, Any] = {}


def database_condition_task(speed_m_per_s: float, alpha_deg: float, beta_deg: float) -> dict[str, Any]:
    """One gait-database condition (``kangaroo_pin.control.database.build_condition``) with the default robot,
    R-SLIP parameters and build settings; angles in degrees. Returns the stored record plus ``status_name``.
    (``kangaroo database build`` remains the way to write a database file.)"""
    from kangaroo_pin.control import database as db  # the controller's stack: only this task's workers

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


def experiment_run_task(log_dir: str = "", **fields: Any) -> dict[str, Any]:
    """One scripted experiment (``kangaroo run``) with the given ExperimentConfig fields by dotted name
    (``seed``, ``strides``, ``controller.mode``, ``controller.qp.w_tail``, ``plant.body_mass_scale``, ...; the
    others at their defaults); returns its summary (``kangaroo run --json``'s figures). ``log_dir``: write the
    run's log there (``log.h5``, replaced if present); "" for none."""
    # imported here: the experiment runner loads the controller, the plant and their compiled kernels, which
    # `kangaroo sweep` of any other task does not need
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    config = apply_overrides(ExperimentConfig(), fields)
    result = run_experiment(config, log_dir or None, progress=False, overwrite=True)
    summary = dict(result.summary())
    summary.pop("out_dir", None)  # the record's ``log`` says where a log is
    return summary


def _module_exists(name: str) -> bool:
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
    columns=("strides_completed", "failure_cause", "pitch_rms_deg", "forward_speed_m_per_s"),
)
