"""The live viewer: draws, throttles, and never leaves its meshcat server running."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from kangaroo_pin.model import load_robot
from kangaroo_pin.viz import LiveViewer, ViewerError
from kangaroo_pin.viz._server import child_server_pids as meshcat_servers_of


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_live_viewer_draws_throttles_and_shuts_down() -> None:
    robot = load_robot()
    q = robot.nominal_configuration(z=0.25)
    # one drawing per 1000 s: the second call is inside the throttle however slow the first drawing was (a
    # loaded machine took over 0.2 s for it, which made a 5 Hz throttle's "within 1/5 s" a race)
    with LiveViewer(robot, max_rate_hz=1e-3) as viewer:
        pid = viewer.server_pid
        assert _alive(pid) and meshcat_servers_of(os.getpid()) == [pid]
        assert viewer.url.startswith("http://127.0.0.1:")
        assert viewer.show(q, contacts=[[0.05, -0.1175, 0.0]]) is True
        assert viewer.show(q) is False  # within 1000 s of the last drawing
        assert viewer.show(q, force=True) is True
        assert viewer.frames_drawn == 2
        with pytest.raises(ViewerError, match="shape"):
            viewer.show(np.zeros(3), force=True)
    assert not _alive(pid) and viewer.closed
    with pytest.raises(ViewerError, match="closed"):
        viewer.show(q)
    viewer.close()  # idempotent


def test_server_killed_when_the_block_raises() -> None:
    with pytest.raises(RuntimeError, match="boom"):
        with LiveViewer(load_robot()) as viewer:
            pid = viewer.server_pid
            raise RuntimeError("boom")
    assert not _alive(pid)


_OWNER = textwrap.dedent("""
    import sys
    from kangaroo_pin.model import load_robot
    from kangaroo_pin.viz import LiveViewer
    viewer = LiveViewer(load_robot())
    print(viewer.server_pid, flush=True)
    if sys.argv[1] == "exit":
        sys.stdin.readline()  # the test has seen the server alive (a loaded machine is slow to look)
        sys.exit(0)          # no close(): the atexit hook must shut the server down
    import time
    time.sleep(60)           # killed by the test with SIGKILL: PR_SET_PDEATHSIG must take the server down
""")


@pytest.mark.parametrize("how", ["exit", "sigkill"])
def test_server_dies_with_its_owner(tmp_path: Path, how: str) -> None:
    script = tmp_path / "owner.py"
    script.write_text(_OWNER)
    proc = subprocess.Popen(
        [sys.executable, str(script), how], stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL
    )
    try:
        pid = int(proc.stdout.readline())
        assert _alive(pid)
        if how == "sigkill":
            os.kill(proc.pid, signal.SIGKILL)
        else:
            proc.stdin.write(b"\n")
            proc.stdin.flush()
        proc.wait(timeout=30)
        deadline = time.monotonic() + 10
        while _alive(pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not _alive(pid), f"meshcat server {pid} outlived its owner ({how})"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_the_live_view_of_the_3d_robot_follows_it_in_the_plane_from_above() -> None:
    """The free-flyer robot in the top view: the view centre follows the base in x and y; a bad camera is refused."""
    robot = load_robot("free-flyer")
    q = robot.neutral()
    q[:3] = (1.5, -0.7, 0.25)
    with LiveViewer(robot, max_rate_hz=1e-3, camera="top") as viewer:
        assert viewer.scene.camera_distance_m == 4.0
        assert viewer.show(q, force=True, t_s=0.1, pitch_rad=0.0) is True
        assert viewer.scene.view_centre_m == (pytest.approx(1.5), pytest.approx(0.2))
        assert viewer.scene.view_centre_y_m == pytest.approx(-0.7)
    with pytest.raises(ViewerError, match="'side' or 'top'"):
        LiveViewer(robot, camera="below")
