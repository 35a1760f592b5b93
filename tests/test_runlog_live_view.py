"""The live view: paced to real time by default (one control period per drawing call), kept open at the end until
Ctrl-C. Checked with a fake clock and a fake viewer (no meshcat server, no waiting on the wall clock)."""

from __future__ import annotations

import pytest

from kangaroo_pin import interrupts
from kangaroo_pin.commands import run as run_command
from kangaroo_pin.viz import ViewerError
from kangaroo_pin.viz.live import RealTimePacer


class _Clock:
    def __init__(self) -> None:
        self.now = 100.0
        self.slept: list[float] = []

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.slept.append(dt)
        self.now += dt


def test_the_pacer_holds_a_fast_loop_to_real_time_and_never_waits_on_a_slow_one() -> None:
    clock = _Clock()
    pacer = RealTimePacer(0.002, clock=clock, sleep=clock.sleep)
    for _ in range(100):  # a loop that takes no time at all: every tick waits its 2 ms
        pacer.tick()
    assert clock.now - 100.0 == pytest.approx(100 * 0.002) and pacer.ticks == 100
    assert pacer.waited_s == pytest.approx(0.2)  # each tick stands for 2 ms, the first one too
    slow = RealTimePacer(0.002, clock=clock, sleep=clock.sleep)
    clock.slept.clear()
    for _ in range(50):
        clock.now += 0.005  # each tick of the loop takes 5 ms: slower than real time, so no waiting after the first
        slow.tick()
    assert clock.slept == [pytest.approx(0.002)]  # the first tick's step only
    with pytest.raises(ViewerError, match="positive"):
        RealTimePacer(0.0)


class _Viewer:
    url = "http://127.0.0.1:7000/static/"

    def __init__(self) -> None:
        self.closed = False

    def close(self) -> None:
        self.closed = True


def test_the_viewer_stays_open_until_ctrl_c(monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture) -> None:
    naps = []

    def nap(dt: float) -> None:
        naps.append(dt)
        if len(naps) == 3:
            raise KeyboardInterrupt  # the user's Ctrl-C

    monkeypatch.setattr(run_command.time, "sleep", nap)
    viewer = _Viewer()
    run_command._hold(viewer, keep=True)
    assert viewer.closed and len(naps) == 3 and interrupts.pending() is None
    assert "until Ctrl-C" in capsys.readouterr().err
    quick = _Viewer()
    run_command._hold(quick, keep=False)  # --no-keep
    assert quick.closed and len(naps) == 3
