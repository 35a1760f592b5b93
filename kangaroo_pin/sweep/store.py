"""A sweep's store: ``STORE/results.jsonl`` (one JSON record per finished item, appended and fsync'd as items
arrive), the lock that keeps a second sweep off it, and which stored records are stale.

A record is **stale** when it was produced by other code (another software version or code hash, see
:mod:`kangaroo_pin.sweep.provenance`) or from another resolved configuration (config hash), or when it predates
these fields. Stale records are run again unless the caller reuses them on purpose.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
from pathlib import Path
from typing import Any

from kangaroo_pin.sweep.keys import SweepError
from kangaroo_pin.sweep.provenance import identity_mismatch

__all__ = ["RESULTS_FILE", "LOCK_FILE", "LOGS_DIR", "load_results", "stale_reason", "Store"]

RESULTS_FILE: str = "results.jsonl"
LOCK_FILE: str = ".lock"
LOGS_DIR: str = "logs"
"""Per-item run logs go to ``STORE/logs/KEY/`` (when asked for)."""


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


def stale_reason(record: dict[str, Any], identity: dict[str, Any], config_hash: str | None = None) -> str:
    """Why a stored record does not stand for a run of this code ("" if it does): other code (version, code hash),
    another resolved config (``config_hash``, when given), or none recorded."""
    if "code_hash" not in record:
        return f"written by kangaroo-pin {record.get('software_version', '(unknown)')} before records had a code hash"
    why = identity_mismatch(record, identity)
    if why:
        return f"run by {why}"
    if config_hash is not None and record.get("config_hash") != config_hash:
        return f"config hash {record.get('config_hash')}, not {config_hash}"
    return ""


class Store:
    """A store opened by one sweep: locked (a second sweep on it raises SweepError naming the holder), its records
    loaded (``done``), records appended with :meth:`write`."""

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

    def log_dir(self, key: str) -> Path:
        """Where item ``key`` writes its run log."""
        return self.dir / LOGS_DIR / key

    def write(self, rec: dict[str, Any]) -> None:
        """Append ``rec`` (one line, fsync'd) and remember it as done."""
        self._f.write(json.dumps(rec, allow_nan=False) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())
        self.done[rec["key"]] = rec

    def close(self) -> None:
        self._f.close()
        self._lock.close()
