"""Run logs: one HDF5 file per experiment, written incrementally so a crashed run still leaves a readable log.

>>> from kangaroo_pin.runlog import RunLogWriter, read_run_log
>>> with RunLogWriter("runs/demo/log.h5", config={"duration_s": 2.0}) as log:
...     log.append("truth", {"t_s": 0.0, "q": q, "pitch_rad": 0.01})
...     log.event(0.12, "touchdown", "left")
...     log.set_summary({"hops": 3})
>>> run = read_run_log("runs/demo")          # a run directory (holding log.h5) or the .h5 file itself
>>> run.channels["truth"]["q"].shape          # (n, nq)

The format is documented in docs/runlog.md: root attributes ``format``, ``format_version``,
``software_version``, ``config_json``, ``summary_json``, ``status``, ``created_utc``; one group per channel under
``/channels``, one resizable dataset per field with time along axis 0, and the attribute ``n_records`` on each
channel group counting the rows that were completely written (readers trust only those).

Crash safety: records are buffered and written every ``flush_every`` records or ``flush_interval_s`` seconds,
then ``n_records`` is updated and the file flushed. A process killed at any moment (SIGKILL, power cut) leaves
the log valid up to the last flush. The file is written with ``libver=("v108", "v108")`` on purpose: the
``"latest"`` format (superblock v3) marks the file "open for write" and a killed writer leaves that mark, so the
file can then not be opened without ``h5clear``; SWMR would avoid that but forbids adding channels after the
start.

Format versions: 3 (this writer): what version 2 has, and the root attribute ``provenance_json`` (the writer's
``metadata``: software versions, git commit, model hashes, the terrain's definition), a ``unit`` attribute on every
field dataset (``columns`` and ``column_units`` where the writer described them; see
:mod:`kangaroo_pin.runlog_columns`), and compressed datasets (deflate; the writer compresses the file when it
closes, so the rows it flushes while running stay cheap to write). 2: ``config_json`` holds the run's config as
nested JSON objects (the experiment runner's ``ExperimentConfig`` with its ``controller``, ``plant`` and
``disturbances`` groups, written by :func:`kangaroo_pin.config_io.to_dict`). 1: the same layout, but the experiment
runner stored its config flat with the controller's config as a Python ``repr`` string. This reader reads all three
(``RunLog.format_version`` says which; units of a version 1-2 log come from its field names).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import enum
import errno
import functools
import json
import math
import os
import re
import secrets
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from kangaroo_pin import __version__
from kangaroo_pin.errors import KangarooError
from kangaroo_pin.runlog_columns import flat_table, unit_from_name

__all__ = [
    "RunLogError",
    "RunLogExistsError",
    "RunLogSchemaError",
    "RunLogWriter",
    "RunLog",
    "read_run_log",
    "resolve_log_path",
    "LOG_FILE_NAME",
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "STANDARD_CHANNELS",
    "compress_log",
]

LOG_FILE_NAME: str = "log.h5"
"""File name of the log inside a run directory (``runs/NAME/log.h5``)."""
FORMAT_NAME: str = "kangaroo-pin run log"
FORMAT_VERSION: int = 3
STANDARD_CHANNELS: tuple[str, ...] = ("truth", "sensors", "estimate", "command", "qp", "events")
"""The channels the experiment runner writes; any other name matching ``[A-Za-z][A-Za-z0-9_]*`` is allowed."""
EVENTS_CHANNEL: str = "events"
_LIBVER = ("v108", "v108")
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
_INT64_MIN, _INT64_MAX = -(2**63), 2**63 - 1


class RunLogError(KangarooError):
    """A run log cannot be written or read as asked (the message names the file and what was wrong)."""


class RunLogExistsError(RunLogError, FileExistsError):
    """The log file exists already and ``overwrite`` was not asked for."""


class RunLogSchemaError(RunLogError, ValueError):
    """A record does not match its channel's fields (names, shapes or kinds fixed by the first record)."""


# ---------------------------------------------------------------------------------------------------- helpers
def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return dataclasses.asdict(obj)
    if isinstance(obj, enum.Enum):
        return obj.value
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def _to_json(obj: Any, what: str) -> str:
    try:
        return json.dumps(obj, default=_json_default, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise RunLogError(
            f"the {what} must be JSON-serialisable (dicts, lists, numbers, strings, numpy arrays, dataclasses): {exc}"
        ) from exc


def resolve_log_path(path: str | Path) -> Path:
    """The log file for ``path``: a ``.h5`` file as is, or ``path/log.h5`` for a run directory.

    Raises:
        RunLogError: nothing is there, or the directory holds no ``log.h5``.
    """
    p = Path(path)
    if p.is_dir():
        candidate = p / LOG_FILE_NAME
        if not candidate.is_file():
            raise RunLogError(
                f"{p}: the run directory holds no {LOG_FILE_NAME}; pass a run directory "
                f"(runs/NAME containing {LOG_FILE_NAME}) or the .h5 file itself"
            )
        return candidate
    if not p.exists():
        raise RunLogError(
            f"{p}: no such file or directory; pass a run directory (runs/NAME containing "
            f"{LOG_FILE_NAME}) or a .h5 run log"
        )
    return p


def _write_field_info(dataset: Any, name: str, info: Mapping[str, Any]) -> None:
    """A field dataset's ``unit`` (the described one, else the name's suffix's), ``columns``, ``column_units`` (JSON
    lists) and ``description`` attributes."""
    unit = info.get("unit")
    dataset.attrs["unit"] = unit_from_name(name) if unit is None else str(unit)
    for key in ("columns", "column_units"):
        if info.get(key) is not None:
            dataset.attrs[key] = json.dumps(info[key])
    if info.get("description"):
        dataset.attrs["description"] = str(info["description"])


@dataclass
class _FieldSpec:
    kind: str  # "float", "int", "bool", "str"
    shape: tuple[int, ...]

    @functools.cached_property
    def dtype(self) -> Any:  # read for every field of every record: built once
        return {"float": np.float64, "int": np.int64, "bool": np.bool_, "str": h5py.string_dtype("utf-8")}[self.kind]


def _field_spec(channel: str, name: str, value: Any) -> _FieldSpec:
    if isinstance(value, str):
        return _FieldSpec("str", ())
    arr = np.asarray(value)
    if arr.dtype.kind == "b":
        kind = "bool"
    elif arr.dtype.kind in "iu":
        kind = "int"
    elif arr.dtype.kind == "f":
        kind = "float"
    else:
        raise RunLogSchemaError(
            f"channel {channel!r}, field {name!r}: values must be numbers, booleans, "
            f"fixed-size numeric arrays or strings; got {type(value).__name__} "
            f"(dtype {arr.dtype})"
        )
    return _FieldSpec(kind, tuple(int(s) for s in arr.shape))


def _fast_acceptor(name: str, spec: _FieldSpec) -> tuple[str, frozenset[type], tuple[int, ...], Any]:
    """(the field's name, the scalar types kept as they are, shape, the array dtype kept as it is) of a field, for
    :meth:`_Channel.check_fast`: float, bool, int (within int64) and str scalars of their kind, arrays of the
    field's shape and exact dtype."""
    scalar: frozenset[type] = frozenset()
    if not spec.shape:
        kept = {
            "float": frozenset({float, np.float64}),
            "bool": frozenset({bool, np.bool_}),
            "int": frozenset({int}),  # within int64 (check_fast's range check)
            "str": frozenset({str}),
        }
        scalar = kept.get(spec.kind, scalar)
    dtype = np.dtype(spec.dtype) if spec.kind in ("float", "bool", "int") else None
    return name, scalar, spec.shape if spec.shape else (-1,), dtype


class _Channel:
    """One channel's datasets and pending rows."""

    def __init__(
        self, group: Any, name: str, first: dict[str, Any], chunk_rows: int, info: Mapping[str, Mapping[str, Any]]
    ) -> None:
        self.name = name
        self.group = group
        self.specs: dict[str, _FieldSpec] = {k: _field_spec(name, k, v) for k, v in first.items()}
        if self.specs["t_s"].kind not in ("float", "int") or self.specs["t_s"].shape != ():
            raise RunLogSchemaError(f"channel {name!r}: t_s must be a scalar time [s]; got {first['t_s']!r}")
        self.specs["t_s"] = _FieldSpec("float", ())
        self.datasets = {}
        for k, spec in self.specs.items():
            self.datasets[k] = group.create_dataset(
                k,
                shape=(0, *spec.shape),
                maxshape=(None, *spec.shape),
                dtype=spec.dtype,
                chunks=(chunk_rows, *spec.shape) if spec.shape else (chunk_rows,),
            )
            self.datasets[k].attrs["kind"] = spec.kind
            _write_field_info(self.datasets[k], k, info.get(k, {}))
        group.attrs["fields"] = json.dumps(list(self.specs))
        group.attrs["n_records"] = 0
        self.n_written = 0
        # the pending rows by field (one list per field, in self.specs' order): what write_pending turns into blocks
        self.keys = self.specs.keys()
        self.columns: list[list[Any]] = [[] for _ in self.specs]
        self.n_pending = 0
        self._t_column = self.columns[list(self.specs).index("t_s")]
        self._fast_plan = tuple(_fast_acceptor(k, spec) for k, spec in self.specs.items())
        self.last_t = -math.inf
        self.last_written_t: float | None = None
        self.row_bytes = sum(
            (64 if spec.kind == "str" else np.dtype(spec.dtype).itemsize) * int(np.prod(spec.shape, dtype=np.int64))
            for spec in self.specs.values()
        )
        self.chunk_bytes = sum(
            chunk_rows * (16 if spec.kind == "str" else np.dtype(spec.dtype).itemsize) * int(np.prod(spec.shape))
            for spec in self.specs.values()
        )

    def pending_bytes(self) -> int:
        """An upper bound of the bytes the pending rows take in the file [bytes]: their data, plus one new chunk
        per field (and its index) when they cross a chunk boundary; strings at up to 64 bytes each."""
        if not self.n_pending:
            return 0
        strings = sum(len(v) for col, s in zip(self.columns, self.specs.values()) if s.kind == "str" for v in col)
        return self.n_pending * self.row_bytes + strings + 2 * self.chunk_bytes + 4096

    def add(self, record: dict[str, Any]) -> None:
        """Check ``record`` (:meth:`check`) and add it to the pending rows."""
        fast = self.check_fast(record)
        values: Iterable[Any] = fast if fast is not None else self.check(record).values()
        for col, v in zip(self.columns, values):
            col.append(v)
        self.n_pending += 1

    def check_fast(self, record: dict[str, Any]) -> list[Any] | None:
        """The record's values in field order when every one already has its field's type and shape, as
        :meth:`check` keeps them (a float, bool or str scalar of a field of that kind, an array of the field's
        shape and exact dtype), and its time is finite and not before the last: what :meth:`check` would return, without
        its general conversions; None when any value needs them (or is wrong: :meth:`check` says what)."""
        if record.keys() != self.keys:
            return None
        out = []
        for k, scalar_types, shape, dtype in self._fast_plan:
            v = record[k]
            tv = type(v)
            if (tv in scalar_types and (tv is not int or _INT64_MIN <= v <= _INT64_MAX)) or (
                tv is np.ndarray and v.shape == shape and v.dtype is dtype
            ):
                out.append(v)
            else:
                return None
        t = float(record["t_s"])
        if not (math.isfinite(t) and t >= self.last_t):
            return None
        self.last_t = t
        return out

    def check(self, record: dict[str, Any]) -> dict[str, Any]:
        if record.keys() != self.specs.keys():
            keys, expected = set(record), set(self.specs)
            missing, extra = sorted(expected - keys), sorted(keys - expected)
            raise RunLogSchemaError(
                f"channel {self.name!r}: a record must have the fields of the channel's first "
                f"record {sorted(expected)}; missing {missing}, unexpected {extra}"
            )
        out = {}
        for k, spec in self.specs.items():
            v = record[k]
            tv = type(v)
            # values that already have the field's dtype and shape are kept as they are (np.stack takes scalars and
            # arrays alike at the flush): what np.asarray(v).astype(dtype, copy=False) below would give
            if not spec.shape:
                if (
                    ((tv is float or tv is np.float64) and spec.kind == "float")
                    or ((tv is bool or tv is np.bool_) and spec.kind == "bool")
                    or (tv is int and spec.kind == "int" and -(2**63) <= v < 2**63)
                ):
                    out[k] = v
                    continue
            elif tv is np.ndarray and v.shape == spec.shape and v.dtype == spec.dtype:
                out[k] = v
                continue
            if spec.kind == "str":
                if not isinstance(v, str):
                    raise RunLogSchemaError(
                        f"channel {self.name!r}, field {k!r}: expected a string, got {type(v).__name__}"
                    )
                out[k] = v
                continue
            if isinstance(v, str):
                raise RunLogSchemaError(f"channel {self.name!r}, field {k!r}: expected a {spec.kind}, got a string")
            arr = np.asarray(v)
            if arr.shape != spec.shape:
                raise RunLogSchemaError(
                    f"channel {self.name!r}, field {k!r}: expected shape {spec.shape} (fixed by "
                    f"the first record), got {arr.shape}"
                )
            out[k] = arr.astype(spec.dtype, copy=False)
        t = float(out["t_s"])
        if not math.isfinite(t):
            raise RunLogSchemaError(f"channel {self.name!r}: t_s must be finite, got {record['t_s']!r}")
        if t < self.last_t:
            raise RunLogSchemaError(f"channel {self.name!r}: t_s must not decrease; got {t} after {self.last_t}")
        self.last_t = t
        return out

    def write_pending(self) -> None:
        if not self.n_pending:
            return
        n_new = self.n_pending
        start, stop = self.n_written, self.n_written + n_new
        for (k, spec), rows in zip(self.specs.items(), self.columns):
            ds = self.datasets[k]
            # one np.array call builds the (n, *shape) block from scalars or equal-shape arrays alike: the values
            # np.stack gives, at a tenth of its cost for scalars and a third for arrays (benchmarks/bench_runlog.py)
            data = np.array(rows, dtype=spec.dtype)
            # HDF5's own extend / hyperslab write (what ds.resize and ds[start:stop] = data do, without h5py's
            # per-call selection machinery: about a third of a flush)
            ds.id.set_extent((stop, *spec.shape))
            file_space = ds.id.get_space()
            file_space.select_hyperslab((start,) + (0,) * len(spec.shape), data.shape)
            ds.id.write(h5py.h5s.create_simple(data.shape), file_space, data)
        # the commit marker is updated last: a reader trusts only rows below n_records
        self.group.attrs["n_records"] = stop
        self.n_written = stop
        self.last_written_t = float(self._t_column[-1])
        self.clear_pending()

    def clear_pending(self) -> None:
        for col in self.columns:
            col.clear()
        self.n_pending = 0


# ---------------------------------------------------------------------------------------------------- writer
class RunLogWriter:
    """Write a run log incrementally. A context manager; ``close()`` is idempotent.

    Args:
        path: the ``.h5`` file to create (parent directories are created).
        config: the run's full configuration, stored as JSON in the root attribute ``config_json``.
        software_version: stored in ``software_version`` (default: ``kangaroo_pin.__version__``).
        overwrite: replace an existing file (default: refuse with RunLogExistsError). A file another process is
            writing is refused even so.
        metadata: what the run was made with (software versions, git commit, model hashes, the terrain...), stored
            as JSON in the root attribute ``provenance_json`` (its ``git_commit`` also as the attribute
            ``git_commit``).
        compression_level: deflate level (1-9) the file is compressed with when it closes (None: left as written).
        flush_every: write buffered records after this many appends (all channels together).
        flush_interval_s: ... or when this much wall time has passed since the last write [s].
        chunk_rows: HDF5 chunk length along time.
        events_at_once: an event flushes the log at once (default); False: events are buffered like other records
            (a writer with rows every tick then bounds their loss to ``flush_every`` records or
            ``flush_interval_s``, without an fsync per event).

    Records: ``append(channel, record)`` with ``record`` a dict of scalars, fixed-size arrays or strings that
    holds ``t_s`` (time [s], non-decreasing per channel). A channel's fields, shapes and kinds are fixed by its
    first record. Events (``event(t_s, kind, detail)``) are written at once unless ``events_at_once`` is False.

    The log is written to a hidden temporary file beside ``path`` and put in place (an atomic link, or with
    ``overwrite`` an atomic rename over the old file) at the first flush that writes records, or at a ``complete``
    close: an existing log is replaced only once the new run has recorded something, and a run that fails before
    that leaves nothing (and the old log untouched). Every flush is followed by ``fsync``. Space for each flush is
    reserved (``posix_fallocate``) before HDF5 writes it: on a full disk the writer keeps what it flushed, closes
    the file and raises RunLogError.

    On leaving the ``with`` block the root attribute ``status`` becomes ``"complete"``, ``"interrupted"``
    (KeyboardInterrupt, which the CLI also raises on SIGTERM) or ``"failed"`` (any other exception; ``error`` holds
    its text); a killed writer leaves ``"running"``.
    """

    def __init__(
        self,
        path: str | Path,
        config: dict[str, Any],
        *,
        software_version: str | None = None,
        metadata: Mapping[str, Any] | None = None,
        compression_level: int | None = 4,
        overwrite: bool = False,
        flush_every: int = 500,
        flush_interval_s: float = 1.0,
        chunk_rows: int = 1024,
        events_at_once: bool = True,
    ) -> None:
        if not isinstance(config, dict):
            raise RunLogError(f"config must be a dict, got {type(config).__name__}")
        if flush_every < 1 or not (flush_interval_s > 0) or chunk_rows < 1:
            raise RunLogError(
                f"flush_every ({flush_every}) and chunk_rows ({chunk_rows}) must be >= 1 and "
                f"flush_interval_s ({flush_interval_s}) > 0"
            )
        if compression_level is not None and not 1 <= compression_level <= 9:
            raise RunLogError(f"compression_level must be 1-9 (deflate) or None; got {compression_level!r}")
        if software_version is None:
            software_version = __version__
        metadata = dict(metadata or {})
        provenance_json = _to_json(metadata, "metadata")
        self._compression_level = compression_level
        self._field_info: dict[str, dict[str, dict[str, Any]]] = {}
        self.path = Path(path)
        self._overwrite = bool(overwrite)
        _check_target(self.path, self._overwrite)
        config_json = _to_json(config, "config")
        _make_parent(self.path)
        self._tmp: Path | None = self.path.with_name(f".{self.path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
        try:
            # no chunk cache: rows are written once, in whole flushes, and never read back; HDF5's default 1 MiB
            # cache per dataset grew the writer's memory by tens of MB over a long run (benchmarks/bench_runlog.py)
            self._file = h5py.File(self._tmp, "x", libver=_LIBVER, rdcc_nbytes=0)
        except OSError as exc:
            raise RunLogError(f"{self.path}: cannot create the log file in {self.path.parent}: {exc}") from exc
        self._fd: int | None = _vfd(self._file)
        a = self._file.attrs
        a["format"] = FORMAT_NAME
        a["format_version"] = FORMAT_VERSION
        a["software_version"] = str(software_version)
        a["config_json"] = config_json
        a["provenance_json"] = provenance_json
        a["git_commit"] = str(metadata.get("git_commit", ""))
        a["summary_json"] = "null"
        a["status"] = "running"
        a["error"] = ""
        a["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        self._channels_group = self._file.create_group("channels")
        self._channels: dict[str, _Channel] = {}
        self._flush_every = int(flush_every)
        self._flush_interval_s = float(flush_interval_s)
        self._chunk_rows = int(chunk_rows)
        self._events_at_once = bool(events_at_once)
        self._n_pending = 0
        self._last_flush = time.monotonic()
        self._reserved_bytes = 0  # the file's size on disk, reserved ahead of HDF5's own end of allocation
        self._broken = ""  # why writing stopped (a full disk), or ""
        self._file.flush()

    # ------------------------------------------------------------------ writing
    @property
    def closed(self) -> bool:
        return self._file is None

    @property
    def in_place(self) -> bool:
        """The log is at ``path`` (it has recorded something or was closed complete), not at its temporary name."""
        return self._tmp is None

    def _require_open(self) -> None:
        if self._file is None:
            raise RunLogError(f"{self.path}: the log is closed" + (f" ({self._broken})" if self._broken else ""))

    def append(self, channel: str, record: dict[str, Any]) -> None:
        """Buffer one record on ``channel`` (created by its first record); written at the next flush."""
        ch = self._channels.get(channel) if type(channel) is str else None
        if ch is not None and type(record) is dict and record.keys() == ch.keys and self._file is not None:
            ch.add(record)  # a known channel (its name and fields checked at its first record)
        else:
            self._append_new(channel, record, ch)
        self._n_pending += 1
        if (
            (channel == EVENTS_CHANNEL and self._events_at_once)
            or self._n_pending >= self._flush_every
            or time.monotonic() - self._last_flush >= self._flush_interval_s
        ):
            self.flush()

    def _append_new(self, channel: str, record: dict[str, Any], ch: _Channel | None) -> None:
        """append()'s checks of the channel's name, the record and its field names; the record added."""
        self._require_open()
        if not isinstance(channel, str) or not _NAME_RE.match(channel):
            raise RunLogError(
                f"channel name {channel!r} is not valid: use letters, digits and _, starting with a "
                f"letter (standard channels: {', '.join(STANDARD_CHANNELS)})"
            )
        if not isinstance(record, dict) or "t_s" not in record:
            raise RunLogSchemaError(
                f"channel {channel!r}: a record is a dict holding the time t_s [s]; got {record!r:.200}"
            )
        if ch is None or record.keys() != ch.specs.keys():  # a known channel's own fields are valid names
            for k in record:
                if not isinstance(k, str) or not _NAME_RE.match(k):
                    raise RunLogSchemaError(f"channel {channel!r}: field name {k!r} is not valid (letters, digits, _)")
        if ch is None:
            group = self._channels_group.create_group(channel)
            ch = _Channel(group, channel, record, self._chunk_rows, self._field_info.get(channel, {}))
            self._channels[channel] = ch
        ch.add(record)

    def describe(
        self,
        channel: str,
        field_name: str,
        *,
        unit: str | None = None,
        columns: Sequence[str] | Sequence[Sequence[str]] | None = None,
        column_units: Sequence[str] | None = None,
        description: str = "",
    ) -> None:
        """Describe a field (before or after its channel's first record): its ``unit`` (default: the one its name's
        suffix says), its ``columns``' names (one list for a vector, one per axis for a matrix), the unit of each
        column of a vector whose columns differ (``column_units``), and a ``description``. Stored as attributes of
        the field's dataset."""
        self._require_open()
        info = {"unit": unit, "columns": columns, "column_units": column_units, "description": description}
        self._field_info.setdefault(channel, {})[field_name] = info
        ch = self._channels.get(channel)
        if ch is not None and field_name in ch.datasets:
            _write_field_info(ch.datasets[field_name], field_name, info)

    def event(self, t_s: float, kind: str, detail: str = "", value: float = math.nan) -> None:
        """Record a phase event or failure on the ``events`` channel (written at once unless the writer was made
        with ``events_at_once=False``), with the number it carries
        as ``value`` (NaN: none; its meaning and unit depend on the kind, e.g. a detection's estimated time [s]).

        Conventional kinds: ``touchdown``, ``liftoff`` (detail: ``left``/``right``/``both``), ``failure``
        (detail: the cause), ``note``.
        """
        self.append(
            EVENTS_CHANNEL, {"t_s": float(t_s), "kind": str(kind), "detail": str(detail), "value": float(value)}
        )

    def set_summary(self, summary: dict[str, Any]) -> None:
        """Store the run's summary (JSON in the root attribute ``summary_json``); may be called again."""
        self._require_open()
        if not isinstance(summary, dict):
            raise RunLogError(f"summary must be a dict, got {type(summary).__name__}")
        self._file.attrs["summary_json"] = _to_json(summary, "summary")
        self.flush()

    def flush(self) -> None:
        """Write all buffered records, flush the file and fsync it; put it in place if it now holds records.

        Raises:
            RunLogError: the disk is full (or the file may not grow): the log keeps what earlier flushes wrote and
                is closed; or another log took ``path`` meanwhile (without ``overwrite``).
        """
        self._require_open()
        n_rows = sum(ch.n_pending for ch in self._channels.values())
        self._reserve(sum(ch.pending_bytes() for ch in self._channels.values()))
        try:
            for ch in self._channels.values():
                ch.write_pending()
            self._file.flush()
            if self._fd is not None:
                os.fsync(self._fd)
        except (OSError, RuntimeError) as exc:
            self._stop_writing(f"writing failed ({exc})")
        self._n_pending = 0
        self._last_flush = time.monotonic()
        if n_rows and self._tmp is not None:
            self._put_in_place()

    def _reserve(self, n_bytes: int) -> None:
        """Make sure the disk holds room for the next ``n_bytes`` of records and the closing metadata."""
        if self._fd is None or self._reserved_bytes < 0:
            return
        eoa = int(self._file.id.get_filesize())  # HDF5's end of allocation [bytes]
        need = eoa + 2 * n_bytes + _RESERVE_BYTES
        if need <= self._reserved_bytes:
            return
        target = need + max(_RESERVE_BYTES, eoa // 4)  # grow in steps of a quarter: few fallocate calls
        try:
            os.posix_fallocate(self._fd, 0, target)
        except OSError as exc:
            if exc.errno in (errno.ENOSPC, errno.EFBIG, errno.EDQUOT):
                self._stop_writing(f"the disk is full ({exc.strerror})")
            self._reserved_bytes = -1  # the file system cannot reserve space: write without it
            return
        self._reserved_bytes = target

    def _stop_writing(self, why: str) -> None:
        """Drop the unwritten records, close the file keeping what was flushed, and raise RunLogError."""
        t_last = max((t for ch in self._channels.values() if (t := ch.last_written_t) is not None), default=None)
        for ch in self._channels.values():
            ch.clear_pending()
        self._broken = why
        kept = f"up to t = {t_last:.3f} s" if t_last is not None else "its config only"
        try:
            self._file.attrs["status"] = "failed"
            self._file.attrs["error"] = f"RunLogError: {why}; records after the last flush were not written"
            self._file.close()
        except Exception:  # the metadata could not be written either: the file keeps its last flush
            pass
        self._file = None
        if self._tmp is not None:  # nothing was recorded yet: nothing to keep
            self._tmp.unlink(missing_ok=True)
            self._tmp = None
            raise RunLogError(f"{self.path}: {why} before the first records were written; no log was written")
        raise RunLogError(f"{self.path}: {why}; the log keeps what was flushed ({kept}) and is closed")

    def _put_in_place(self) -> None:
        """Move the temporary file to ``path``: a link that fails if a file is there, or (overwrite) a rename."""
        assert self._tmp is not None
        tmp = self._tmp
        try:
            if self._overwrite:
                _check_not_being_written(self.path)
                os.replace(tmp, self.path)
            else:
                _link_no_clobber(tmp, self.path)
        except RunLogError:
            self._discard()
            raise
        except OSError as exc:
            self._discard()
            raise RunLogError(f"{self.path}: cannot put the log in place: {exc}") from exc
        self._tmp = None
        _fsync_dir(self.path.parent)

    def _discard(self) -> None:
        """Close and delete the temporary file (nothing of it was put in place)."""
        if self._file is not None:
            try:
                self._file.close()
            except Exception:
                pass
            self._file = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None

    def close(self, status: str = "complete", error: str = "") -> None:
        """Flush, set ``status`` (and ``error``) and close. Idempotent.

        A log that recorded nothing is put in place only when ``status`` is ``complete``; otherwise its temporary
        file is deleted (and an existing log at ``path`` is left as it was).
        """
        if self._file is None:
            return
        try:
            self.flush()
        except BaseException:
            self._discard()
            raise
        if self._file is None:  # flush() gave up on a full disk, or lost the name to another log
            return
        if self._tmp is not None and status != "complete":
            self._discard()
            return
        try:
            self._file.attrs["status"] = status
            self._file.attrs["error"] = error
            self._file.flush()
            eoa = int(self._file.id.get_filesize())
            if self._fd is not None:
                os.fsync(self._fd)
        finally:
            self._file.close()
            self._file = None
        if self._reserved_bytes > eoa:  # give back the space reserved past the end of the file
            os.truncate(self._tmp or self.path, eoa)
        if self._tmp is not None:
            self._put_in_place()
        if self._compression_level is not None:
            compress_log(self.path, self._compression_level)

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, KeyboardInterrupt):
            self.close("interrupted", str(exc) or "KeyboardInterrupt")
        else:
            self.close("failed", f"{exc_type.__name__}: {exc}")

    def __del__(self) -> None:  # pragma: no cover - best effort for a forgotten close
        try:
            if getattr(self, "_file", None) is not None:
                self.close("unclosed")
        except Exception:
            pass


_RESERVE_BYTES = 1 << 20
"""Disk space the writer keeps reserved past what HDF5 has allocated: room for a flush's metadata and the closing
status [bytes]."""


def _vfd(f: Any) -> int | None:
    """The POSIX file descriptor of an h5py file (the default sec2 driver), or None for another driver."""
    try:
        fd = f.id.get_vfd_handle()
    except Exception:
        return None
    return int(fd) if isinstance(fd, int) and fd >= 0 else None


def _check_target(path: Path, overwrite: bool) -> None:
    """RunLogError unless ``path`` may be written: not a directory; absent, or ``overwrite`` and not being written."""
    if path.is_dir():
        raise RunLogError(f"{path} is a directory; give the log file's path (e.g. {path / LOG_FILE_NAME})")
    if path.exists():
        if not overwrite:
            raise RunLogExistsError(
                f"{path} exists already; pass overwrite=True (CLI: --overwrite) to replace it, or choose another "
                f"run name"
            )
        _check_not_being_written(path)


def _check_not_being_written(path: Path) -> None:
    """RunLogError if another process holds ``path`` open for writing (its HDF5 file lock)."""
    try:
        with h5py.File(path, "r"):
            pass
    except OSError as exc:
        if _is_lock_error(exc):
            raise RunLogError(
                f"{path} is being written by another run (it holds the file's lock); --overwrite does not replace "
                f"a live log: wait for that run to end or choose another run name"
            ) from None
        # not readable as HDF5 (damaged, or not a log): --overwrite may replace it


def _is_lock_error(exc: BaseException) -> bool:
    return "unable to lock file" in str(exc).lower()


def _make_parent(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError) as exc:
        raise RunLogError(f"{path}: cannot create the directory {path.parent} (a file is in the way): {exc}") from exc
    except OSError as exc:
        raise RunLogError(f"{path}: cannot create the directory {path.parent}: {exc}") from exc


def _link_no_clobber(src: Path, dst: Path) -> None:
    """Give ``src`` the name ``dst`` unless ``dst`` exists (atomic: a hard link), then drop the name ``src``."""
    try:
        os.link(src, dst)
    except FileExistsError:
        raise RunLogExistsError(
            f"{dst} was created by another run while this one started; choose another run name (nothing of this run "
            f"was kept)"
        ) from None
    except OSError as exc:
        if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV):
            raise
        if dst.exists():  # a file system without hard links: a checked rename (not atomic)
            raise RunLogExistsError(f"{dst} was created by another run while this one started") from None
        os.rename(src, dst)
        return
    os.unlink(src)


def _fsync_dir(directory: Path) -> None:
    """fsync a directory, so a rename or link in it survives a power cut (best effort)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


_COPY_ROWS = 65536
"""Rows copied at a time when a log is compressed (bounded memory for a long run)."""


def compress_log(path: str | Path, level: int = 4) -> bool:
    """Rewrite a closed log with its committed rows deflate-compressed (``shuffle`` + gzip ``level``); True if done.

    The compressed copy is written to a hidden temporary file beside ``path``, fsync'd and renamed over it, so the
    log at ``path`` is always either the old or the new file. A failure to write the copy (a full disk, an HDF5
    error) keeps the log as it was and returns False; an interruption (Ctrl-C) deletes the copy and raises.
    """
    p = Path(path)
    tmp = p.with_name(f".{p.name}.{os.getpid()}-{secrets.token_hex(4)}.pack.tmp")
    try:
        with h5py.File(p, "r") as src, h5py.File(tmp, "x", libver=_LIBVER) as dst:
            dst.attrs.update(src.attrs)
            channels = dst.create_group("channels")
            for name, group in src.get("channels", {}).items():
                _copy_channel(group, channels.create_group(name), level)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, p)
    except (OSError, RuntimeError, ValueError, KeyError):
        tmp.unlink(missing_ok=True)
        return False
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(p.parent)
    return True


def _copy_channel(src: Any, dst: Any, level: int) -> None:
    """Copy a channel group's committed rows (``n_records``) and attributes into ``dst``, compressed."""
    dst.attrs.update(src.attrs)
    n = int(src.attrs.get("n_records", 0))
    for key, ds in src.items():
        row_shape = ds.shape[1:]
        m = min(n, ds.shape[0])
        chunk_rows = ds.chunks[0] if ds.chunks else 1024
        out = dst.create_dataset(
            key,
            shape=(m, *row_shape),
            maxshape=(None, *row_shape),
            dtype=ds.dtype,
            chunks=(max(1, min(chunk_rows, m)), *row_shape),
            compression="gzip",
            compression_opts=level,
            shuffle=True,
        )
        out.attrs.update(ds.attrs)
        for start in range(0, m, _COPY_ROWS):
            stop = min(m, start + _COPY_ROWS)
            out[start:stop] = ds[start:stop]
    dst.attrs["n_records"] = min([n, *(ds.shape[0] for ds in src.values())])


# ---------------------------------------------------------------------------------------------------- reader
@dataclass
class RunLog:
    """A run log read back. ``channels[name][field]`` is a numpy array with time along axis 0.

    Attributes:
        path: the file read.
        config: the configuration dict the run was started with.
        software_version: the kangaroo-pin version that wrote it.
        summary: the summary dict the runner set at the end, or None.
        status: ``complete``, ``interrupted``, ``failed``, or ``running`` (the writer was killed).
        error: the exception text when status is ``failed``.
        created_utc: ISO time the log was opened.
        channels: per channel, per field, the committed rows (string fields: arrays of ``str``).
        format_version: the log format the file was written in (see the module docstring).
        provenance: what the run was made with (the writer's ``metadata``; empty before format 3).
        field_attrs: per channel, per field read, its ``unit`` and, where described, ``columns``, ``column_units``
            and ``description`` (a format 1-2 log: the units its field names say).
    """

    path: Path
    config: dict[str, Any]
    software_version: str
    summary: dict[str, Any] | None
    status: str
    error: str
    created_utc: str
    channels: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    format_version: int = FORMAT_VERSION
    provenance: dict[str, Any] = field(default_factory=dict)
    field_attrs: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)

    def has(self, channel: str, field_name: str | None = None) -> bool:
        ch = self.channels.get(channel)
        if ch is None:
            return False
        return field_name is None or field_name in ch

    def channel(self, name: str) -> dict[str, np.ndarray]:
        """The fields of channel ``name``; RunLogError lists the channels present if it is absent."""
        try:
            return self.channels[name]
        except KeyError:
            raise RunLogError(
                f"{self.path}: no channel {name!r}; the log has: {', '.join(sorted(self.channels)) or '(none)'}"
            ) from None

    def events(self) -> list[tuple[float, str, str]]:
        """The events as (t_s, kind, detail) tuples, in time order (empty if none were logged)."""
        ev = self.channels.get(EVENTS_CHANNEL)
        if not ev:
            return []
        return [(float(t), str(k), str(d)) for t, k, d in zip(ev["t_s"], ev["kind"], ev["detail"])]

    def event_values(self) -> list[tuple[float, str, str, float]]:
        """The events as (t_s, kind, detail, value) tuples: ``value`` the number the event carries (NaN: none, and for
        every event of a log written before format 3)."""
        ev = self.channels.get(EVENTS_CHANNEL)
        if not ev:
            return []
        values = ev["value"] if "value" in ev else np.full(len(ev["t_s"]), math.nan)
        return [(t, k, d, float(v)) for (t, k, d), v in zip(self.events(), values)]

    def unit(self, channel: str, field_name: str) -> str:
        """The unit of a field (``""``: unitless; its name's suffix's if the log does not say)."""
        return str(self.field_attrs.get(channel, {}).get(field_name, {}).get("unit", unit_from_name(field_name)))

    def table(self, channel: str) -> dict[str, np.ndarray]:
        """Channel ``name`` as flat 1-D columns: scalars by their field's name, array elements as
        ``field_<column>`` (names from the ``columns`` attribute, else indices; :mod:`kangaroo_pin.runlog_columns`)."""
        return flat_table(self.channel(channel), self.field_attrs.get(channel, {}))

    def to_dataframe(self, channel: str) -> Any:
        """Channel ``channel`` as a pandas DataFrame of :meth:`table`'s columns (RunLogError without pandas)."""
        try:
            # pandas is optional (the ``logs`` extra) and takes about 0.5 s to import: loaded only when asked for
            import pandas as pd
        except ImportError:
            raise RunLogError(
                "to_dataframe needs pandas: pip install 'kangaroo-pin[logs]' (or pandas); RunLog.table(channel) gives "
                "the same columns as numpy arrays"
            ) from None
        return pd.DataFrame(self.table(channel))

    def __len__(self) -> int:
        return len(self.channels)


def read_run_log(
    path: str | Path,
    *,
    channels: bool = True,
    fields: Mapping[str, Sequence[str]] | None = None,
    max_rows: int | None = None,
) -> RunLog:
    """Read a run log: ``path`` is a ``.h5`` log or a run directory holding ``log.h5``.

    ``channels=False`` reads only the root attributes (config, summary, status, ...): ``RunLog.channels`` is empty.
    ``fields`` reads only the named channels and, of each, the named fields that exist (``t_s`` always);
    ``max_rows`` reads every k-th row of each channel but ``events``, k chosen so at most ``max_rows`` rows are read
    (bounded memory for plotting a long run).

    Reads only the rows each channel committed (``n_records``), so a log whose writer was killed reads back up
    to its last flush. A log still being written (a run in progress) is read without HDF5 file locking, up to
    its last flush, best effort. Raises RunLogError (naming the file) if it is missing, not HDF5 or not a run
    log.
    """
    p = resolve_log_path(path)
    f = _open_for_reading(p)
    with f:
        a = f.attrs
        if a.get("format") != FORMAT_NAME:
            raise RunLogError(
                f"{p}: an HDF5 file but not a kangaroo-pin run log (root attribute format="
                f"{a.get('format')!r}, expected {FORMAT_NAME!r})"
            )
        try:
            version = int(a.get("format_version", 0))
            if version > FORMAT_VERSION:
                raise RunLogError(
                    f"{p}: log format version {version} is newer than this reader ({FORMAT_VERSION}); "
                    f"upgrade kangaroo-pin"
                )
            data, attrs = _read_channels(f, fields, max_rows) if channels else ({}, {})
            summary = json.loads(a.get("summary_json", "null"))
            config = json.loads(a.get("config_json", "{}"))
            provenance = json.loads(a.get("provenance_json", "{}"))
        except (OSError, RuntimeError, KeyError, ValueError, TypeError) as exc:  # json.JSONDecodeError is a ValueError
            raise RunLogError(
                f"{p}: the log is damaged (its root attributes or channels cannot be read: {exc}); the run that wrote "
                f"it may have hit a full disk or been cut off mid-write"
            ) from None
        return RunLog(
            path=p,
            config=config,
            software_version=str(a.get("software_version", "")),
            summary=summary,
            status=str(a.get("status", "")),
            error=str(a.get("error", "")),
            created_utc=str(a.get("created_utc", "")),
            channels=data,
            format_version=version,
            provenance=provenance,
            field_attrs=attrs,
        )


def _open_for_reading(p: Path) -> Any:
    """The h5py file of a log: without file locking if a writer (a run in progress) holds it; RunLogError naming
    what is wrong otherwise (damaged or truncated, not HDF5)."""
    try:
        return h5py.File(p, "r")
    except OSError as exc:
        text = str(exc)
        if _is_lock_error(exc):  # a writer (a run in progress) holds the file: read what it has flushed
            try:
                return h5py.File(p, "r", locking=False)
            except OSError as exc2:
                raise RunLogError(
                    f"{p}: the log is open for writing by another process (a run in progress?) "
                    f"and could not be read meanwhile: {exc2}; read it when the run ends"
                ) from exc2
        if "open for write" in text:
            try:  # a file in the superblock-v3 format whose writer died (not written by this module)
                return h5py.File(p, "r", swmr=True)
            except OSError:
                raise RunLogError(
                    f"{p}: the file is marked open for writing (its writer may still run or have "
                    f"died); try `h5clear -s {p}`: {exc}"
                ) from exc
        if "truncated file" in text:
            raise RunLogError(
                f"{p}: the log is damaged: the file is shorter than its own header says ({exc}); its writer was cut "
                f"off mid-write (a full disk?)"
            ) from None
        if "signature" in text and p.stat().st_size > 0:
            with p.open("rb") as fh:
                if fh.read(8) == b"\x89HDF\r\n\x1a\n":
                    raise RunLogError(
                        f"{p}: the log is damaged (an HDF5 file whose metadata is corrupt: {exc})"
                    ) from None
        raise RunLogError(f"{p}: not a readable HDF5 file: {exc}") from exc


def _read_channels(
    f: Any, select: Mapping[str, Sequence[str]] | None = None, max_rows: int | None = None
) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, dict[str, Any]]]]:
    """The channels' committed rows (``n_records``) of an open log file (see :func:`read_run_log`), and their
    fields' attributes (:func:`_field_attrs`)."""
    channels: dict[str, dict[str, np.ndarray]] = {}
    attrs: dict[str, dict[str, dict[str, Any]]] = {}
    for name, group in f.get("channels", {}).items():
        if select is not None and name not in select:
            continue
        n = int(group.attrs.get("n_records", 0))
        order = json.loads(group.attrs.get("fields", "[]")) or list(group)
        if select is not None:
            order = [k for k in order if k == "t_s" or k in select[name]]
        step = 1 if max_rows is None or name == EVENTS_CHANNEL else max(1, -(-n // max(1, max_rows)))
        fields = {}
        for k in order:
            if k not in group:
                raise KeyError(f"channel {name!r} lists the field {k!r} but has no dataset for it")
            ds = group[k]
            attrs.setdefault(str(name), {})[k] = _field_attrs(ds, k)
            m = min(n, ds.shape[0])
            if ds.attrs.get("kind") == "str" or h5py.check_string_dtype(ds.dtype) is not None:
                fields[k] = np.array(ds.asstr()[:m:step], dtype=object).astype(str) if m else np.array([], dtype=str)
            else:
                fields[k] = ds[:m:step] if m else ds[:0]
        channels[str(name)] = fields
    return channels, attrs


def _field_attrs(ds: Any, name: str) -> dict[str, Any]:
    """A field dataset's unit (its name's suffix's when the log has none), columns, column units, description."""
    a = ds.attrs
    out: dict[str, Any] = {"unit": str(a.get("unit", unit_from_name(name)))}
    for key in ("columns", "column_units"):
        if key in a:
            out[key] = json.loads(a[key])
    if "description" in a:
        out["description"] = str(a["description"])
    return out
