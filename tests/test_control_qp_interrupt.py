"""A Ctrl-C that lands inside an OSQP solve still stops the work.

OSQP's C code catches SIGINT for the length of a solve (its status "interrupted") and puts the previous handler
back afterwards, so without :func:`deliver_swallowed_interrupt` the signal never reaches Python and a run goes on
to its end with its log open. The solve here is made long on purpose (no termination checks, many iterations) so
that the signal, sent only once the solve has begun, lands inside it.
"""

from __future__ import annotations

import os
import signal
import threading
import time

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from kangaroo_pin import interrupts
from kangaroo_pin.control import pitch_qp
from kangaroo_pin.control.pitch_qp import OSQP_INTERRUPTED, _osqp_solve_private, _osqp_solve_public

N_VARIABLES = 300
MAX_ITERATIONS = 20_000  # about 1-4 s uninterrupted on this machine: the solve outlasts the 0.1 s wait below


def _long_problem() -> tuple[osqp.OSQP, tuple[np.ndarray, ...]]:
    rng = np.random.default_rng(0)
    m = sp.random(N_VARIABLES, N_VARIABLES, density=0.05, random_state=1)
    p = (m @ m.T + sp.eye(N_VARIABLES)).tocsc()
    a = sp.vstack([sp.eye(N_VARIABLES), sp.random(N_VARIABLES, N_VARIABLES, density=0.05, random_state=2)]).tocsc()
    q, lo, up = rng.normal(size=N_VARIABLES), -np.ones(2 * N_VARIABLES), np.ones(2 * N_VARIABLES)
    solver = osqp.OSQP()
    solver.setup(p, q, a, lo, up, verbose=False, check_termination=0, max_iter=MAX_ITERATIONS, warm_starting=False)
    return solver, (q, lo, up, sp.triu(p, format="csc").data.copy(), a.data.copy())


def _interrupt_once_started(started: threading.Event) -> None:
    started.wait(timeout=30)
    time.sleep(0.1)
    os.kill(os.getpid(), signal.SIGINT)


def test_osqp_reports_a_sigint_in_its_solve_as_interrupted() -> None:
    """The premise: OSQP's status for it (a change here means OSQP changed how it treats SIGINT)."""
    assert OSQP_INTERRUPTED == int(osqp.constant("OSQP_SIGINT"))


@pytest.mark.parametrize("solve", [_osqp_solve_private, _osqp_solve_public], ids=["fast path", "public API"])
def test_a_sigint_during_a_solve_reaches_the_run(solve, monkeypatch) -> None:
    statuses: list[int] = []
    deliver = pitch_qp.deliver_swallowed_interrupt

    def recorded(status_val: int) -> None:
        statuses.append(status_val)
        deliver(status_val)

    monkeypatch.setattr(pitch_qp, "deliver_swallowed_interrupt", recorded)
    solver, data = _long_problem()
    started = threading.Event()
    sender = threading.Thread(target=_interrupt_once_started, args=(started,))
    sender.start()
    try:
        with interrupts.install():
            started.set()
            with pytest.raises(KeyboardInterrupt):
                solve(solver, *data)
            assert interrupts.pending() == signal.SIGINT
    finally:
        sender.join(timeout=30)
    assert statuses == [OSQP_INTERRUPTED]  # the signal landed in the solve, and OSQP caught it there
