"""The layering the design promises: the onboard stack runs without the simulator; the contract imports neither."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest


def _loaded_after_import(*packages: str) -> list[str]:
    """Modules loaded in a fresh interpreter after importing ``packages`` and every module inside them."""
    code = (
        "import importlib, json, pkgutil, sys\n"
        f"for name in {list(packages)!r}:\n"
        "    pkg = importlib.import_module(name)\n"
        "    for info in pkgutil.walk_packages(pkg.__path__, name + '.'):\n"
        "        importlib.import_module(info.name)\n"
        "print(json.dumps(sorted(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout
    return json.loads(out)


def test_onboard_stack_imports_no_simulator():
    loaded = _loaded_after_import("kangaroo_pin.control", "kangaroo_pin.estimation")
    assert {"kangaroo_pin.control.controller", "kangaroo_pin.estimation.ekf"} <= set(loaded)  # really imported
    leaked = [m for m in loaded if m.startswith(("kangaroo_pin.sim", "kangaroo_pin.experiment", "kangaroo_pin.viz"))]
    assert leaked == []


@pytest.mark.parametrize("package", ["kangaroo_pin.robot"])
def test_contract_imports_neither_side(package):
    loaded = _loaded_after_import(package)
    leaked = [
        m for m in loaded if m.startswith(("kangaroo_pin.sim", "kangaroo_pin.control", "kangaroo_pin.estimation"))
    ]
    assert leaked == []
    assert "pinocchio" not in loaded  # the contract is plain data: no rigid-body library needed to read a sample
