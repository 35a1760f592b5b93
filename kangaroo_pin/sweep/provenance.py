"""Which code produced a record: kangaroo-pin's version, a hash of its installed source, its git commit; and the
check that a cluster's workers run that same code.

The **code hash** is what decides: SHA-256 over every source and data file of the installed package (``*.py``,
the URDF, the gait database; the linked ``control``, ``estimation`` and ``urdf`` folders included), so it is the same
for a wheel and an editable install of one tree, changes with any edit of the code (committed or not), and does not
change for an edit of the docs. The git commit (``-dirty`` when tracked files differ from it) is recorded to find
the code again; it is None outside a git checkout.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
from pathlib import Path
from typing import Any

import kangaroo_pin
from kangaroo_pin import __version__
from kangaroo_pin.sweep.keys import SweepError

__all__ = [
    "code_identity",
    "code_hash",
    "tree_hash",
    "source_files",
    "git_commit",
    "identity_mismatch",
    "check_workers",
    "IDENTITY_FIELDS",
]

IDENTITY_FIELDS: tuple[str, ...] = ("software_version", "code_hash", "git_commit")
"""The record fields that say which code produced it."""

_SOURCE_SUFFIXES: tuple[str, ...] = (".py", ".urdf", ".npz", ".json")
_PACKAGE_DIR = Path(kangaroo_pin.__file__).resolve().parent


def source_files(root: Path) -> list[Path]:
    """The files under ``root`` the code hash covers (``*.py``, ``*.urdf``, ``*.npz``, ``*.json``; linked folders
    followed, ``__pycache__`` left out), sorted."""
    return sorted(
        Path(top) / name
        for top, _, names in os.walk(root, followlinks=True)  # into the control/estimation/urdf links
        for name in names
        if name.endswith(_SOURCE_SUFFIXES) and "__pycache__" not in Path(top).parts
    )


def tree_hash(root: Path) -> str:
    """16 hex digits of SHA-256 over :func:`source_files` of ``root`` (relative path and bytes of each)."""
    h = hashlib.sha256()
    for p in source_files(root):
        h.update(str(p.relative_to(root)).encode("utf-8") + b"\0")
        h.update(p.read_bytes() + b"\0")
    return h.hexdigest()[:16]


@functools.lru_cache(maxsize=1)
def code_hash() -> str:
    """The installed package's :func:`tree_hash` (computed once per process)."""
    return tree_hash(_PACKAGE_DIR)


def _git(*args: str) -> str:
    return subprocess.run(
        ["git", "-C", str(_PACKAGE_DIR), *args], check=True, capture_output=True, text=True, timeout=10
    ).stdout.strip()


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The commit of the git checkout the package runs from (``-dirty`` appended when tracked files differ from it),
    or None when the package is not in a checkout of its own (a wheel) or git is not there."""
    try:
        top = Path(_git("rev-parse", "--show-toplevel"))
        if (top / "kangaroo_pin").resolve() != _PACKAGE_DIR:  # installed inside some other repository
            return None
        head = _git("rev-parse", "HEAD")
        dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("-dirty" if dirty else "")


def code_identity() -> dict[str, Any]:
    """``software_version``, ``code_hash`` and ``git_commit`` of the code in this process."""
    return {"software_version": __version__, "code_hash": code_hash(), "git_commit": git_commit()}


def _describe(ident: dict[str, Any]) -> str:
    return (
        f"kangaroo-pin {ident.get('software_version')} (code {ident.get('code_hash')}, "
        f"commit {ident.get('git_commit') or 'unknown'})"
    )


def identity_mismatch(record: dict[str, Any], expected: dict[str, Any]) -> str:
    """Why ``record`` was not produced by the code ``expected`` describes ("" if it was): the version or the code
    hash differs (the commit is information: one tree has one code hash whatever its commit)."""
    for name in ("software_version", "code_hash"):
        if record.get(name) != expected.get(name):
            return f"{_describe(record)}, not {_describe(expected)}"
    return ""


def check_workers(client: Any, expected: dict[str, Any]) -> int:
    """Raise SweepError unless every worker of the Dask ``client`` runs the code ``expected`` describes (each
    worker is asked for its :func:`code_identity`); returns the number of workers checked."""
    try:
        found = client.run(code_identity)
    except ImportError as exc:  # the workers' environment has no (or another) kangaroo-pin
        raise SweepError(
            f"the Dask workers cannot import kangaroo-pin's sweep module ({exc}); install kangaroo-pin "
            f"{__version__} where the workers run (pip install -e . at the same commit)"
        ) from exc
    bad = {addr: ident for addr, ident in found.items() if identity_mismatch(ident, expected)}
    if bad:
        lines = "; ".join(f"{addr} runs {_describe(ident)}" for addr, ident in sorted(bad.items())[:5])
        raise SweepError(
            f"{len(bad)} of {len(found)} Dask workers run other code than this client ({_describe(expected)}): "
            f"{lines}; install the same kangaroo-pin (same commit, no local edits) where the workers run, or "
            f"restart them from this environment"
        )
    return len(found)
