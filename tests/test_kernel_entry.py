"""The kernels' direct entry points (kangaroo_pin/kernel_entry.py) run the dispatchers' code: a closed loop against
the plant gives the same numbers bit for bit with them and with numba's dispatchers (the readable reference)."""

from __future__ import annotations

import numpy as np
import pytest

from kangaroo_pin import kernel_entry
from kangaroo_pin.control import qp_kernels
from kangaroo_pin.control.controller import Controller, ControllerConfig
from kangaroo_pin.estimation.kernels import state_usable
from kangaroo_pin.sim.backend_sim import SimBackend, SimConfig


def _closed_loop(entries: bool, monkeypatch: pytest.MonkeyPatch, ticks: int = 700) -> list[tuple]:
    """Every tick's voltages, pitch estimate, QP answer and the plant's state, with or without the entries."""
    monkeypatch.setattr(kernel_entry, "ENABLED", entries)
    backend = SimBackend(SimConfig(keep_truth_log=False))
    ctl = Controller(ControllerConfig(mode="closed-loop"))
    assert (ctl.qp._build_and_solve is qp_kernels.build_and_solve) is not entries  # resolved as asked
    s = backend.reset(2)
    out = []
    for _ in range(ticks):
        cmd = ctl.step(s)
        s = backend.step(cmd)
        r = ctl.last
        qp = () if r is None or r.qp is None else (r.qp.x.tobytes(), r.qp.active, r.qp.pitch_acc_predicted_rad_per_s2)
        plant = backend._plant
        out.append(
            (
                cmd.hip_left_v,
                cmd.hip_right_v,
                cmd.tail_v,
                r and r.pitch_est_rad,
                qp,
                plant.q.tobytes(),
                plant.v.tobytes(),
            )
        )
    return out


def test_entry_points_give_the_dispatchers_numbers_bit_for_bit(monkeypatch: pytest.MonkeyPatch) -> None:
    with_entries = _closed_loop(True, monkeypatch)
    with_dispatch = _closed_loop(False, monkeypatch)
    assert len(with_entries) == len(with_dispatch) == 700
    assert sum(1 for t in with_entries if t[4]) > 300  # the QP ran
    for a, b in zip(with_entries, with_dispatch, strict=True):
        assert a == b


def test_entry_point_is_the_dispatcher_when_disabled(monkeypatch: pytest.MonkeyPatch) -> None:
    x, P = np.zeros(5), np.eye(5)
    monkeypatch.setattr(kernel_entry, "ENABLED", False)
    assert kernel_entry.entry_point(state_usable, x, P) is state_usable
    monkeypatch.setattr(kernel_entry, "ENABLED", True)
    fast = kernel_entry.entry_point(state_usable, x, P)
    assert fast is not state_usable
    P[2, 2] = -1.0
    assert fast(x, P) == state_usable(x, P) is False
    P[2, 2] = 1.0
    assert fast(x, P) == state_usable(x, P) is True
