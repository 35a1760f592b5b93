"""What every figure of the project is drawn with: a matplotlib figure on the Agg canvas (headless, outside pyplot's
global state), saved to a new file renamed into place (never half a PNG), and the error for a figure that cannot be
written."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from kangaroo_pin.errors import KangarooError

__all__ = ["PlotError", "new_figure", "save_png"]


class PlotError(KangarooError):
    """The figures cannot be written where asked."""


def new_figure(size: tuple[float, float]) -> Any:
    """A figure of ``size`` [inch] on the Agg canvas, outside pyplot (no global state, no display needed)."""
    fig = Figure(figsize=size)
    FigureCanvasAgg(fig)
    return fig


def save_png(fig: Any, path: Path, dpi: int) -> Path:
    """Write ``fig`` to ``path`` at ``dpi`` (a temporary file beside it, renamed into place); PlotError if not."""
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    try:
        fig.savefig(tmp, dpi=dpi)
        tmp.replace(path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise PlotError(f"cannot write the figure {path}: {exc.strerror or exc}") from None
    return path
