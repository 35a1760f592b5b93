"""The live view: paced to real time by default (one control period per drawing call), kept open at the end until
Ctrl-C, told the readout's time, pitches and strides by the runner. Checked with a fake clock and fake viewers (no
meshcat server, no waiting on the wall clock); the page itself in tests/test_viz_live_browser.py."""

from __future__ import annotations

import numpy as np
import pytest

from kangaroo_pin import interrupts
from kangaroo_pin.commands import run as run_command
from kangaroo_pin.viz import ViewerError
from kangaroo_pin.viz.live import RealTimePacer, StrideCounter
from kangaroo_pin.viz.readout import readout_text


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


def test_the_readout_text_and_the_stride_count() -> None:
    assert (
        readout_text(1.25, "stance", 3, 1.234, None)
        == "t = 1.250 s   stance   strides 3\npitch 1.23 deg   estimated - deg"
    )
    assert readout_text(None, "", None, float("nan"), -0.5) == "t = - s   strides -\npitch - deg   estimated -0.50 deg"
    counter = StrideCounter()  # touchdown to touchdown: the first touchdown starts the first stride
    phases = [False, True, True, False, True, False, False, True]
    assert [counter.update(p) for p in phases] == [0, 0, 0, 0, 1, 1, 1, 2] and counter.touchdowns == 3


class _Recorder:
    """A viewer that keeps what the runner tells it."""

    def __init__(self) -> None:
        self.calls: list[dict] = []

    def show(self, q, contacts, **readout) -> bool:  # type: ignore[no-untyped-def]
        self.calls.append(readout | {"n_contacts": len(contacts)})
        return True


def test_the_runner_tells_the_viewer_time_pitches_and_strides() -> None:
    from kangaroo_pin.experiment import ExperimentConfig, run_experiment

    viewer = _Recorder()
    cfg = ExperimentConfig(strides=1)
    result = run_experiment(cfg, progress=False, viewer=viewer)
    calls = viewer.calls
    assert set(calls[0]) == {"t_s", "pitch_rad", "pitch_est_rad", "strides", "n_contacts"}
    t = np.array([c["t_s"] for c in calls])
    np.testing.assert_allclose(np.diff(t), cfg.controller.control_period_s, atol=1e-9)  # every tick, in order
    assert calls[-1]["strides"] == result.strides_completed == 1 and calls[0]["strides"] == 0
    est = np.array([c["pitch_est_rad"] for c in calls], dtype=float)
    true = np.array([c["pitch_rad"] for c in calls])
    late = np.isfinite(est) & (t > 0.2)
    assert late.sum() > 50 and np.sqrt(np.mean((est[late] - true[late]) ** 2)) < np.radians(2.0)


@pytest.mark.parametrize(
    ("flags", "paced"), [([], True), (["--fast"], False), (["--backend", "udp://127.0.0.1:9750"], False)]
)
def test_the_live_view_is_paced_only_when_nothing_else_keeps_real_time(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture, flags: list[str], paced: bool
) -> None:
    import kangaroo_pin.viz as viz
    from kangaroo_pin.cli import build_parser

    made: dict = {}

    class _Live(_Viewer):
        def __init__(self, robot, **kwargs) -> None:  # type: ignore[no-untyped-def]
            super().__init__()
            made.update(kwargs)

    monkeypatch.setattr(viz, "LiveViewer", _Live)
    args = build_parser().parse_args(["run", "--view", *flags])
    cfg = run_command.experiment_config_from_args(args)
    run_command._live_viewer(args, cfg)
    assert made["real_time_step_s"] == (cfg.controller.control_period_s if paced else None)
    assert made["terrain"] is not None and "meshcat: http://" in capsys.readouterr().out
