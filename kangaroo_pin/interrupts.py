"""Signals that stop a long run, delivered even when Python swallows the first raise.

A signal handler that raises (``KeyboardInterrupt`` for Ctrl-C, :class:`Terminated` for SIGTERM) usually stops the
work at once. But when the signal lands while the interpreter runs a weakref callback or a ``__del__`` (garbage
collection during numpy or numba work), Python prints "Exception ignored in ..." and carries on: the run would go on
to its end. So the handler also records the signal here, and the experiment loop calls :func:`check` once per tick,
which raises it again from a place where it cannot be ignored. :func:`install` sets the handlers together with an
unraisable hook that keeps that swallowed first raise off stderr (its "Exception ignored ... Traceback" would read
as a crash; the signal is not lost, :func:`check` delivers it). Every other unraisable exception still goes to
Python's own hook.
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["Terminated", "handle", "check", "clear", "pending", "install", "unraisable_hook"]

_pending: int | None = None


class Terminated(KeyboardInterrupt):
    """SIGTERM (or another terminating signal) arrived: handled as Ctrl-C is, exit status 128 + ``signum``."""

    def __init__(self, signum: int) -> None:
        super().__init__(f"terminated by signal {signum}")
        self.signum = signum


def _exception(signum: int) -> KeyboardInterrupt:
    return KeyboardInterrupt() if signum == signal.SIGINT else Terminated(signum)


def handle(signum: int, frame: Any) -> None:
    """A signal handler: record the signal and raise it (:func:`check` raises it again if this raise is lost)."""
    global _pending
    _pending = signum
    raise _exception(signum)


def pending() -> int | None:
    """The signal recorded and not yet cleared, or None."""
    return _pending


def check() -> None:
    """Raise the recorded signal's exception, if one arrived."""
    if _pending is not None:
        raise _exception(_pending)


def clear() -> None:
    """Forget a recorded signal (the command that handled it is done)."""
    global _pending
    _pending = None


def unraisable_hook(unraisable: Any, *, fallback: Callable[[Any], None] | None = None) -> None:
    """``sys.unraisablehook``: silent for a signal :func:`handle` raised and Python swallowed (it is recorded, and
    :func:`check` raises it again); everything else is reported by ``fallback`` (Python's default hook)."""
    exc = getattr(unraisable, "exc_value", None)
    if isinstance(exc, KeyboardInterrupt) and _pending is not None:
        return
    (fallback or sys.__unraisablehook__)(unraisable)


@contextmanager
def install(signals: tuple[int, ...] = (signal.SIGINT, signal.SIGTERM)) -> Iterator[None]:
    """Within the block, ``signals`` go to :func:`handle` and swallowed raises stay off stderr; on exit the
    previous handlers and hook come back and the recorded signal is forgotten."""
    previous = {signum: signal.signal(signum, handle) for signum in signals}
    previous_hook = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: unraisable_hook(unraisable, fallback=previous_hook)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
        sys.unraisablehook = previous_hook
        clear()
