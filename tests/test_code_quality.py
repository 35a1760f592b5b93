"""The linter, the formatter and the type checker configured in pyproject.toml pass on the whole tree.

They run here so that the README's single test command (and so CI) checks them; each reports what it found.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.parametrize(
    "command",
    [
        ["ruff", "check", "."],
        ["ruff", "format", "--check", "."],
        ["mypy"],
    ],
    ids=["ruff-check", "ruff-format", "mypy"],
)
def test_tool_is_clean(command):
    proc = subprocess.run([sys.executable, "-m", *command], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, f"`{' '.join(command)}` found problems:\n{proc.stdout[-6000:]}\n{proc.stderr[-2000:]}"
