"""A process that compiles numba kernels says so once on stderr; the next process loads them from numba's on-disk
cache (``cache=True``) and says nothing."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from kangaroo_pin.compile_notice import MESSAGE

_CALL = """
import numpy as np
from kangaroo_pin.estimation.kernels import propagate_covariance
F = np.eye(5)
propagate_covariance(F, F, F, np.empty((5, 5)))
propagate_covariance(F, F, F, np.empty((5, 5)))
"""


def _stderr(cache_dir: Path) -> str:
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache_dir)}
    return subprocess.run(
        [sys.executable, "-c", _CALL], env=env, capture_output=True, text=True, check=True, timeout=300
    ).stderr


def test_the_first_process_says_it_compiles_and_the_second_loads_silently(tmp_path: Path) -> None:
    first = _stderr(tmp_path)
    assert first.count(MESSAGE) == 1
    assert any(tmp_path.rglob("*.nbi"))  # the compiled kernel's index went to the cache directory
    assert MESSAGE not in _stderr(tmp_path)
