"""A Ctrl-C that lands in a weakref callback is not printed as a traceback, and still stops the work."""

from __future__ import annotations

import signal
import sys
import weakref

import pytest

from kangaroo_pin import interrupts


class _Thing:
    pass


def _collect_with_callback(callback) -> None:
    thing = _Thing()
    ref = weakref.ref(thing, callback)  # noqa: F841 - kept alive so the callback runs when `thing` dies
    del thing  # the callback runs here, where Python swallows what it raises


def test_a_signal_swallowed_in_a_weakref_callback_is_silent_and_raised_again(capsys) -> None:
    with interrupts.install():
        _collect_with_callback(lambda ref: interrupts.handle(signal.SIGINT, None))
        assert interrupts.pending() == signal.SIGINT
        with pytest.raises(KeyboardInterrupt):
            interrupts.check()
    assert capsys.readouterr().err == ""
    assert interrupts.pending() is None  # leaving the block forgets it


def test_sigterm_is_raised_again_as_terminated() -> None:
    with interrupts.install():
        _collect_with_callback(lambda ref: interrupts.handle(signal.SIGTERM, None))
        with pytest.raises(interrupts.Terminated) as caught:
            interrupts.check()
    assert caught.value.signum == signal.SIGTERM


def test_other_unraisable_errors_still_reach_the_previous_hook() -> None:
    seen: list[BaseException] = []
    previous = sys.unraisablehook
    sys.unraisablehook = lambda unraisable: seen.append(unraisable.exc_value)
    try:
        with interrupts.install():
            _collect_with_callback(lambda ref: 1 / 0)
            _collect_with_callback(lambda ref: (_ for _ in ()).throw(KeyboardInterrupt()))  # no signal recorded
    finally:
        sys.unraisablehook = previous
    assert [type(e) for e in seen] == [ZeroDivisionError, KeyboardInterrupt]


def test_install_restores_the_handlers_and_the_hook() -> None:
    before_int, before_term, before_hook = (
        signal.getsignal(signal.SIGINT),
        signal.getsignal(signal.SIGTERM),
        sys.unraisablehook,
    )
    with interrupts.install():
        assert signal.getsignal(signal.SIGINT) is interrupts.handle
        assert signal.getsignal(signal.SIGTERM) is interrupts.handle
        assert sys.unraisablehook is not before_hook
    assert signal.getsignal(signal.SIGINT) is before_int and signal.getsignal(signal.SIGTERM) is before_term
    assert sys.unraisablehook is before_hook
