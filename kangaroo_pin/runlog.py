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

Format versions: 2 (this writer): ``config_json`` holds the run's config as nested JSON objects (the experiment
runner's ``ExperimentConfig`` with its ``controller``, ``plant`` and ``disturbances`` groups, written by
:func:`kangaroo_pin.config_io.to_dict`). 1: the same layout, but the experiment runner stored its config flat with
the controller's config as a Python ``repr`` string. This reader reads both (``RunLog.format_version`` says which).
"""

from __future__ import annotations

import dataclasses
import datetime as _dt
import enum
import functools
import json
import math
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import h5py
import numpy as np

from kangaroo_pin import __version__
from kangaroo_pin.errors import KangarooError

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
]

LOG_FILE_NAME: str = "log.h5"
"""File name of the log inside a run directory (``runs/NAME/log.h5``)."""
FORMAT_NAME: str = "kangaroo-pin run log"
FORMAT_VERSION: int = 2
STANDARD_CHANNELS: tuple[str, ...] = ("truth", "sensors", "estimate", "command", "qp", "events")
"""The channels the experiment runner writes; any other name matching ``[A-Za-z][A-Za-z0-9_]*`` is allowed."""
EVENTS_CHANNEL: str = "events"
_LIBVER = ("v108", "v108")
_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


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


class _Channel:
    """One channel's datasets and pending rows."""

    def __init__(self, group: Any, name: str, first: dict[str, Any], chunk_rows: int) -> None:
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
        group.attrs["fields"] = json.dumps(list(self.specs))
        group.attrs["n_records"] = 0
        self.n_written = 0
        self.pending: list[dict[str, Any]] = []
        self.last_t = -math.inf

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
                if ((tv is float or tv is np.float64) and spec.kind == "float") or (
                    (tv is bool or tv is np.bool_) and spec.kind == "bool"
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
        if not self.pending:
            return
        n_new = len(self.pending)
        start, stop = self.n_written, self.n_written + n_new
        for k, spec in self.specs.items():
            ds = self.datasets[k]
            rows = [r[k] for r in self.pending]
            data = (
                np.array(rows, dtype=spec.dtype)
                if spec.kind == "str"
                else np.ascontiguousarray(np.stack(rows), dtype=spec.dtype)
            )
            # HDF5's own extend / hyperslab write (what ds.resize and ds[start:stop] = data do, without h5py's
            # per-call selection machinery: about a third of a flush)
            ds.id.set_extent((stop, *spec.shape))
            file_space = ds.id.get_space()
            file_space.select_hyperslab((start,) + (0,) * len(spec.shape), data.shape)
            ds.id.write(h5py.h5s.create_simple(data.shape), file_space, data)
        # the commit marker is updated last: a reader trusts only rows below n_records
        self.group.attrs["n_records"] = stop
        self.n_written = stop
        self.pending.clear()


# ---------------------------------------------------------------------------------------------------- writer
class RunLogWriter:
    """Write a run log incrementally. A context manager; ``close()`` is idempotent.

    Args:
        path: the ``.h5`` file to create (parent directories are created).
        config: the run's full configuration, stored as JSON in the root attribute ``config_json``.
        software_version: stored in ``software_version`` (default: ``kangaroo_pin.__version__``).
        overwrite: replace an existing file (default: refuse with RunLogExistsError).
        flush_every: write buffered records after this many appends (all channels together).
        flush_interval_s: ... or when this much wall time has passed since the last write [s].
        chunk_rows: HDF5 chunk length along time.

    Records: ``append(channel, record)`` with ``record`` a dict of scalars, fixed-size arrays or strings that
    holds ``t_s`` (time [s], non-decreasing per channel). A channel's fields, shapes and kinds are fixed by its
    first record. Events (``event(t_s, kind, detail)``) are written at once.

    On leaving the ``with`` block the root attribute ``status`` becomes ``"complete"``, ``"interrupted"``
    (KeyboardInterrupt) or ``"failed"`` (any other exception; ``error`` holds its text); a killed writer leaves
    ``"running"``.
    """

    def __init__(
        self,
        path: str | Path,
        config: dict[str, Any],
        *,
        software_version: str | None = None,
        overwrite: bool = False,
        flush_every: int = 500,
        flush_interval_s: float = 1.0,
        chunk_rows: int = 1024,
    ) -> None:
        if not isinstance(config, dict):
            raise RunLogError(f"config must be a dict, got {type(config).__name__}")
        if flush_every < 1 or not (flush_interval_s > 0) or chunk_rows < 1:
            raise RunLogError(
                f"flush_every ({flush_every}) and chunk_rows ({chunk_rows}) must be >= 1 and "
                f"flush_interval_s ({flush_interval_s}) > 0"
            )
        if software_version is None:
            software_version = __version__
        self.path = Path(path)
        if self.path.is_dir():
            raise RunLogError(
                f"{self.path} is a directory; give the log file's path (e.g. {self.path / LOG_FILE_NAME})"
            )
        if self.path.exists() and not overwrite:
            raise RunLogExistsError(
                f"{self.path} exists already; pass overwrite=True (CLI: --overwrite) to replace "
                f"it, or choose another run name"
            )
        config_json = _to_json(config, "config")
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
        except (FileExistsError, NotADirectoryError) as exc:
            raise RunLogError(
                f"{self.path}: cannot create the directory {self.path.parent} (a file is in the way): {exc}"
            ) from exc
        except OSError as exc:
            raise RunLogError(f"{self.path}: cannot create the directory {self.path.parent}: {exc}") from exc
        try:
            self._file = h5py.File(self.path, "w", libver=_LIBVER)
        except OSError as exc:
            raise RunLogError(f"{self.path}: cannot create the log file: {exc}") from exc
        a = self._file.attrs
        a["format"] = FORMAT_NAME
        a["format_version"] = FORMAT_VERSION
        a["software_version"] = str(software_version)
        a["config_json"] = config_json
        a["summary_json"] = "null"
        a["status"] = "running"
        a["error"] = ""
        a["created_utc"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        self._channels_group = self._file.create_group("channels")
        self._channels: dict[str, _Channel] = {}
        self._flush_every = int(flush_every)
        self._flush_interval_s = float(flush_interval_s)
        self._chunk_rows = int(chunk_rows)
        self._n_pending = 0
        self._last_flush = time.monotonic()
        self._file.flush()

    # ------------------------------------------------------------------ writing
    @property
    def closed(self) -> bool:
        return self._file is None

    def _require_open(self) -> None:
        if self._file is None:
            raise RunLogError(f"{self.path}: the log is closed")

    def append(self, channel: str, record: dict[str, Any]) -> None:
        """Buffer one record on ``channel`` (created by its first record); written at the next flush."""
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
        ch = self._channels.get(channel)
        if ch is None or record.keys() != ch.specs.keys():  # a known channel's own fields are valid names
            for k in record:
                if not isinstance(k, str) or not _NAME_RE.match(k):
                    raise RunLogSchemaError(f"channel {channel!r}: field name {k!r} is not valid (letters, digits, _)")
        if ch is None:
            ch = _Channel(self._channels_group.create_group(channel), channel, record, self._chunk_rows)
            self._channels[channel] = ch
        ch.pending.append(ch.check(record))
        self._n_pending += 1
        if (
            channel == EVENTS_CHANNEL
            or self._n_pending >= self._flush_every
            or time.monotonic() - self._last_flush >= self._flush_interval_s
        ):
            self.flush()

    def event(self, t_s: float, kind: str, detail: str = "") -> None:
        """Record a phase event or failure on the ``events`` channel (written at once).

        Conventional kinds: ``touchdown``, ``liftoff`` (detail: ``left``/``right``/``both``), ``failure``
        (detail: the cause), ``note``.
        """
        self.append(EVENTS_CHANNEL, {"t_s": float(t_s), "kind": str(kind), "detail": str(detail)})

    def set_summary(self, summary: dict[str, Any]) -> None:
        """Store the run's summary (JSON in the root attribute ``summary_json``); may be called again."""
        self._require_open()
        if not isinstance(summary, dict):
            raise RunLogError(f"summary must be a dict, got {type(summary).__name__}")
        self._file.attrs["summary_json"] = _to_json(summary, "summary")
        self.flush()

    def flush(self) -> None:
        """Write all buffered records and flush the file to disk."""
        self._require_open()
        for ch in self._channels.values():
            ch.write_pending()
        self._file.flush()
        self._n_pending = 0
        self._last_flush = time.monotonic()

    def close(self, status: str = "complete", error: str = "") -> None:
        """Flush, set ``status`` (and ``error``) and close. Idempotent."""
        if self._file is None:
            return
        try:
            self.flush()
            self._file.attrs["status"] = status
            self._file.attrs["error"] = error
        finally:
            self._file.close()
            self._file = None

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        elif issubclass(exc_type, KeyboardInterrupt):
            self.close("interrupted", "KeyboardInterrupt")
        else:
            self.close("failed", f"{exc_type.__name__}: {exc}")

    def __del__(self) -> None:  # pragma: no cover - best effort for a forgotten close
        try:
            if getattr(self, "_file", None) is not None:
                self.close("unclosed")
        except Exception:
            pass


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

    def __len__(self) -> int:
        return len(self.channels)


def read_run_log(path: str | Path, *, channels: bool = True) -> RunLog:
    """Read a whole run log: ``path`` is a ``.h5`` log or a run directory holding ``log.h5``.

    ``channels=False`` reads only the root attributes (config, summary, status, ...): ``RunLog.channels`` is empty.

    Reads only the rows each channel committed (``n_records``), so a log whose writer was killed reads back up
    to its last flush. A log still being written (a run in progress) is read without HDF5 file locking, up to
    its last flush, best effort. Raises RunLogError (naming the file) if it is missing, not HDF5 or not a run
    log.
    """
    p = resolve_log_path(path)
    try:
        f = h5py.File(p, "r")
    except OSError as exc:
        if "lock" in str(exc):  # a writer (a run in progress) holds the file: read what it has flushed
            try:
                f = h5py.File(p, "r", locking=False)
            except OSError as exc2:
                raise RunLogError(
                    f"{p}: the log is open for writing by another process (a run in progress?) "
                    f"and could not be read meanwhile: {exc2}; read it when the run ends"
                ) from exc2
        elif "open for write" in str(exc):
            try:  # a file in the superblock-v3 format whose writer died (not written by this module)
                f = h5py.File(p, "r", swmr=True)
            except OSError:
                raise RunLogError(
                    f"{p}: the file is marked open for writing (its writer may still run or have "
                    f"died); try `h5clear -s {p}`: {exc}"
                ) from exc
        else:
            raise RunLogError(f"{p}: not a readable HDF5 file: {exc}") from exc
    with f:
        a = f.attrs
        if a.get("format") != FORMAT_NAME:
            raise RunLogError(
                f"{p}: an HDF5 file but not a kangaroo-pin run log (root attribute format="
                f"{a.get('format')!r}, expected {FORMAT_NAME!r})"
            )
        version = int(a.get("format_version", 0))
        if version > FORMAT_VERSION:
            raise RunLogError(
                f"{p}: log format version {version} is newer than this reader ({FORMAT_VERSION}); upgrade kangaroo-pin"
            )
        data = _read_channels(f) if channels else {}
        summary = json.loads(a.get("summary_json", "null"))
        return RunLog(
            path=p,
            config=json.loads(a.get("config_json", "{}")),
            software_version=str(a.get("software_version", "")),
            summary=summary,
            status=str(a.get("status", "")),
            error=str(a.get("error", "")),
            created_utc=str(a.get("created_utc", "")),
            channels=data,
            format_version=version,
        )


def _read_channels(f: Any) -> dict[str, dict[str, np.ndarray]]:
    """Every channel's committed rows (``n_records``) of an open log file."""
    channels: dict[str, dict[str, np.ndarray]] = {}
    for name, group in f.get("channels", {}).items():
        n = int(group.attrs.get("n_records", 0))
        order = json.loads(group.attrs.get("fields", "[]")) or list(group)
        fields = {}
        for k in order:
            ds = group[k]
            m = min(n, ds.shape[0])
            if ds.attrs.get("kind") == "str" or h5py.check_string_dtype(ds.dtype) is not None:
                fields[k] = np.array(ds.asstr()[:m], dtype=object).astype(str) if m else np.array([], dtype=str)
            else:
                fields[k] = ds[:m]
        channels[str(name)] = fields
    return channels
