"""One line on stderr when this process compiles numba kernels, so that a progress bar waiting at 0 is explained.

Every kernel is compiled with ``cache=True``: a process loads what an earlier one compiled from numba's on-disk cache
(``__pycache__`` beside the kernel's module, or numba's per-user cache directory when the installed package's folder
is not writable, or ``$NUMBA_CACHE_DIR`` when set). A compilation therefore happens only in the first process after
an install or a change of a kernel; numba broadcasts it as a ``numba:compile`` event (a cache hit broadcasts none),
and the listener here prints :data:`MESSAGE` once per process. Every kernel module calls :func:`install`.
"""

from __future__ import annotations

import sys

from numba.core import event

MESSAGE = "kangaroo: compiling numba kernels (first run only; later runs load them from numba's cache) ..."


class _CompileNotice(event.Listener):
    """Prints :data:`MESSAGE` on stderr at the first compilation of this process."""

    def __init__(self) -> None:
        self.said = False

    def on_start(self, event: event.Event) -> None:
        if not self.said:
            self.said = True
            print(MESSAGE, file=sys.stderr, flush=True)

    def on_end(self, event: event.Event) -> None:
        pass


_NOTICE: _CompileNotice | None = None


def install() -> None:
    """Register the notice for this process's numba compilations (idempotent)."""
    global _NOTICE
    if _NOTICE is None:
        _NOTICE = _CompileNotice()
        event.register("numba:compile", _NOTICE)
