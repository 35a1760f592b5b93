"""The meshcat server subprocess, owned and always shut down: on close, on exceptions, at exit, and (Linux) when
this process dies, even by SIGKILL (the child gets PR_SET_PDEATHSIG).

meshcat 0.3.2's own ``Visualizer()`` starts the server too, but its ``close()`` is broken (ViewerWindow has no
``close``), it prints the URL on stdout, and a killed parent leaves the server running (new session). So the
server is started here and meshcat's client connects to it by its zmq URL.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import io
import os
import queue
import signal
import subprocess
import sys
import threading
import warnings
import weakref
from pathlib import Path
from typing import Any

import zmq

from kangaroo_pin.errors import KangarooError

with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
    warnings.simplefilter("ignore", DeprecationWarning)
    import meshcat

__all__ = ["MeshcatServer", "ViewerError", "child_server_pids"]

_LIVE: weakref.WeakSet[MeshcatServer] = weakref.WeakSet()


class ViewerError(KangarooError):
    """The meshcat viewer could not be started or used (server, browser, page)."""


def _set_pdeathsig() -> None:  # runs in the child between fork and exec
    try:
        libc = ctypes.CDLL("libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:  # pragma: no cover - not Linux
        pass


def child_server_pids(parent_pid: int | None = None) -> list[int]:
    """Live (not zombie) meshcat server processes whose parent is ``parent_pid`` (default: this process).
    Linux only (reads /proc); elsewhere returns []. For checking that nothing was left running."""
    parent = os.getpid() if parent_pid is None else parent_pid
    found: list[int] = []
    proc = Path("/proc")
    if not proc.is_dir():  # pragma: no cover
        return found
    for entry in proc.iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes()
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if b"meshcat.servers.zmqserver" in cmd and int(fields[1]) == parent and fields[0] != "Z":
            found.append(int(entry.name))
    return found


@atexit.register
def _close_all() -> None:
    for server in list(_LIVE):
        server.close()


class MeshcatServer:
    """A meshcat zmq/web server subprocess plus a connected ``meshcat.Visualizer`` (``.visualizer``).

    Args:
        timeout_s: how long to wait for the server to report its URLs [s].
        request_timeout_s: how long one request to the server may take before ViewerError [s].
    """

    def __init__(self, *, timeout_s: float = 30.0, request_timeout_s: float = 30.0) -> None:
        cmd = [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"]
        kwargs: dict[str, Any] = {"start_new_session": True}
        if sys.platform.startswith("linux"):
            kwargs["preexec_fn"] = _set_pdeathsig
        try:
            self.proc: subprocess.Popen | None = subprocess.Popen(
                cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, **kwargs
            )
        except OSError as exc:
            raise ViewerError(f"cannot start the meshcat server ({' '.join(cmd)}): {exc}") from exc
        _LIVE.add(self)
        self.visualizer: Any = None
        try:
            lines: queue.Queue[str | None] = queue.Queue()
            self._drain = threading.Thread(target=self._pump, args=(self.proc.stdout, lines), daemon=True)
            self._drain.start()
            urls: dict[str, str] = {}
            while len(urls) < 2:
                try:
                    line = lines.get(timeout=timeout_s)
                except queue.Empty:
                    raise ViewerError(f"the meshcat server did not report its URLs within {timeout_s} s") from None
                if line is None:
                    raise ViewerError(f"the meshcat server exited early (code {self.proc.wait()})")
                for key in ("zmq_url", "web_url"):
                    if line.startswith(key + "="):
                        urls[key] = line.split("=", 1)[1].strip()
            self.zmq_url, self.web_url = urls["zmq_url"], urls["web_url"]
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL; stdout stays for --json
                self.visualizer = meshcat.Visualizer(zmq_url=self.zmq_url)
            sock = self.visualizer.window.zmq_socket
            sock.setsockopt(zmq.LINGER, 0)
            sock.setsockopt(zmq.RCVTIMEO, int(request_timeout_s * 1000))
            sock.setsockopt(zmq.SNDTIMEO, int(request_timeout_s * 1000))
        except BaseException:
            self.close()
            raise

    @staticmethod
    def _pump(stream: Any, lines: queue.Queue[str | None]) -> None:
        for raw in iter(stream.readline, b""):
            lines.put(raw.decode("utf-8", "replace").strip())
        lines.put(None)

    @property
    def pid(self) -> int | None:
        return None if self.proc is None else self.proc.pid

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def close(self) -> None:
        """Disconnect and kill the server (its whole process group). Idempotent."""
        if self.visualizer is not None:
            with contextlib.suppress(Exception):
                self.visualizer.window.zmq_socket.close(linger=0)
            self.visualizer = None
        proc, self.proc = self.proc, None
        if proc is None:
            return
        _LIVE.discard(self)
        for sig, wait_s in ((signal.SIGTERM, 3.0), (signal.SIGKILL, 10.0)):
            if proc.poll() is not None:
                break
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=wait_s)
        if proc.stdout is not None:
            with contextlib.suppress(Exception):
                proc.stdout.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover
        with contextlib.suppress(Exception):
            self.close()
