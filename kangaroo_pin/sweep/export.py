"""A store's records as one table: CSV (always) or Parquet (with pyarrow, from the sweep extra).

One row per item (the last record of each key), columns: the record's fields (``key``, ``task``, ``status``,
``error``, ``software_version``, ``code_hash``, ``git_commit``, ``config_hash``, ``elapsed_s``, ``host``,
``finished_utc``, ``log``), ``stale`` (why the record is stale for the code exporting it, else ""), then
``params.NAME`` and ``result.NAME`` (nested results flattened with dots; lists as JSON text).
"""

from __future__ import annotations

import csv
import importlib
import json
from pathlib import Path
from typing import Any

from kangaroo_pin.sweep.keys import SweepError
from kangaroo_pin.sweep.provenance import code_identity
from kangaroo_pin.sweep.store import RESULTS_FILE, load_results, stale_reason

__all__ = ["FORMATS", "export_rows", "export_store"]

FORMATS: tuple[str, ...] = ("csv", "parquet")
RECORD_COLUMNS: tuple[str, ...] = (
    "key",
    "task",
    "status",
    "error",
    "stale",
    "software_version",
    "code_hash",
    "git_commit",
    "config_hash",
    "elapsed_s",
    "host",
    "finished_utc",
    "log",
)


def _flatten(prefix: str, value: Any, out: dict[str, Any]) -> None:
    if isinstance(value, dict):
        for k, v in value.items():
            _flatten(f"{prefix}.{k}", v, out)
    elif isinstance(value, list):
        out[prefix] = json.dumps(value)
    else:
        out[prefix] = value


def export_rows(store: str | Path) -> tuple[list[str], list[dict[str, Any]]]:
    """(columns, rows) of the store's records; SweepError if the store holds none."""
    records = load_results(store)
    if not records:
        raise SweepError(f"{Path(store) / RESULTS_FILE} holds no records (is {store} a sweep store?)")
    identity = code_identity()
    rows = []
    for rec in records.values():
        row = {c: rec.get(c) for c in RECORD_COLUMNS}
        row["stale"] = stale_reason(rec, identity)
        _flatten("params", rec.get("params") or {}, row)
        _flatten("result", rec.get("result") if isinstance(rec.get("result"), dict) else {}, row)
        rows.append(row)
    extra = sorted({c for r in rows for c in r} - set(RECORD_COLUMNS), key=lambda c: (not c.startswith("params."), c))
    return [*RECORD_COLUMNS, *extra], rows


def _column_type(values: list[Any]) -> str:
    """``bool``, ``float``, ``str`` or ``json`` (mixed kinds: written as JSON text) for one column."""
    kinds = {
        "bool" if isinstance(v, bool) else "float" if isinstance(v, (int, float)) else "str"
        for v in values
        if v is not None
    }
    return kinds.pop() if len(kinds) == 1 else ("str" if not kinds else "json")


def _write_parquet(path: Path, columns: list[str], rows: list[dict[str, Any]]) -> None:
    try:
        pa = importlib.import_module("pyarrow")  # the optional sweep extra
        pq = importlib.import_module("pyarrow.parquet")
    except ImportError as exc:
        raise SweepError(
            "Parquet export needs pyarrow (pip install 'kangaroo-pin[sweep]'); --csv needs nothing more"
        ) from exc
    arrays = {}
    for c in columns:
        values = [r.get(c) for r in rows]
        kind = _column_type(values)
        if kind == "float":
            values = [None if v is None else float(v) for v in values]
        elif kind == "json":
            values = [None if v is None else json.dumps(v) for v in values]
        arrays[c] = pa.array(values, type={"bool": pa.bool_(), "float": pa.float64()}.get(kind, pa.string()))
    pq.write_table(pa.table(arrays), path)


def export_store(store: str | Path, out: str | Path, fmt: str) -> int:
    """Write the store's records to ``out`` as ``fmt`` (``csv`` or ``parquet``); returns the rows written."""
    if fmt not in FORMATS:
        raise SweepError(f"unknown export format {fmt!r}; valid: {', '.join(FORMATS)}")
    columns, rows = export_rows(store)
    path = Path(out)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        with path.open("w", encoding="utf-8", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=columns, restval="")
            writer.writeheader()
            writer.writerows(rows)
    else:
        _write_parquet(path, columns, rows)
    return len(rows)
