"""The viewers' readout: time, phase, pitch (true and estimated) and strides, in a box at the top left of the page.

The replay page carries one value per frame (:func:`readout_frames`, a few bytes each) and a script
(:func:`readout_script`) that shows the frame the animation is at, ten times a second while it plays and whenever it
is seeked (``replay.html#t=0.42`` too). The live view's page gets its text from Python (:func:`readout_text`, the
same layout) through the meshcat server (:data:`LIVE_READOUT_SCRIPT`, kangaroo_pin.viz.live).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from kangaroo_pin.runlog import RunLog

__all__ = [
    "READOUT_FIELDS",
    "READOUT_BOX_ID",
    "LIVE_READOUT_SCRIPT",
    "readout_frames",
    "readout_script",
    "readout_text",
]

READOUT_BOX_ID: str = "kangaroo-readout"
"""The element id of the readout box on both pages."""
_BOX_CSS = (
    "position:absolute;left:8px;top:8px;z-index:10;padding:4px 8px;background:rgba(255,255,255,0.85);"
    "font:13px monospace;color:#222;white-space:pre;pointer-events:none"
)

READOUT_FIELDS: dict[str, tuple[str, ...]] = {
    "truth": ("pitch_rad", "in_stance"),
    "estimate": ("pitch_rad",),
    "events": ("kind", "detail"),
}
"""What the readout reads of a log, besides the replay's own fields."""


def _at(t_log: np.ndarray, values: np.ndarray, t_frames: np.ndarray) -> np.ndarray:
    """``values`` at each frame time: the last sample at or before it (the first before the log starts)."""
    idx = np.clip(np.searchsorted(t_log, t_frames, side="right") - 1, 0, len(t_log) - 1)
    return values[idx]


def _rounded(values: np.ndarray, digits: int) -> list[float | None]:
    return [round(float(v), digits) if math.isfinite(float(v)) else None for v in values]


def readout_frames(run: RunLog, t_frames: np.ndarray) -> dict[str, Any]:
    """Per frame: ``t_s``, ``pitch_deg`` (true), ``pitch_est_deg`` (None without an estimate), ``phase``
    (``stance`` / ``flight`` from ``truth/in_stance``, "" without it) and ``strides`` (true touchdowns so far, less
    the first: the strides completed)."""
    truth, est = run.channels.get("truth", {}), run.channels.get("estimate", {})
    n = len(t_frames)
    out: dict[str, Any] = {"t_s": _rounded(t_frames, 4)}
    if "pitch_rad" in truth and len(truth["t_s"]):
        out["pitch_deg"] = _rounded(np.degrees(_at(truth["t_s"], truth["pitch_rad"], t_frames)), 2)
    if "pitch_rad" in est and len(est["t_s"]):
        out["pitch_est_deg"] = _rounded(np.degrees(_at(est["t_s"], est["pitch_rad"], t_frames)), 2)
    if "in_stance" in truth and len(truth["t_s"]):
        stance = _at(truth["t_s"], np.asarray(truth["in_stance"], dtype=bool), t_frames)
        out["phase"] = ["stance" if s else "flight" for s in stance]
    touchdowns = np.array([t for t, kind, _ in run.events() if kind == "touchdown"])
    out["strides"] = [max(0, int(np.count_nonzero(touchdowns <= t)) - 1) for t in t_frames] if n else []
    return out


def readout_script(frames: dict[str, Any], fps: float) -> str:
    """The page script that shows the readout of the frame on screen (``viewer.animator.time`` [s] into the clip)."""
    data = json.dumps(frames | {"fps": fps}, separators=(",", ":"))
    return f"""<script>
(function () {{
  var r = {data};
  var box = document.createElement("div");
  box.id = "{READOUT_BOX_ID}";
  box.style.cssText = "{_BOX_CSS}";
  document.body.appendChild(box);
  function fmt(x) {{ return x === null || x === undefined ? "-" : x.toFixed(2); }}
  function show() {{
    var a = (typeof viewer !== "undefined" && viewer.animator) ? viewer.animator : null;
    var i = Math.max(0, Math.min(r.t_s.length - 1, Math.round(((a && a.time) || 0) * r.fps)));
    var line = "t = " + r.t_s[i].toFixed(3) + " s";
    if (r.phase) {{ line += "   " + r.phase[i]; }}
    line += "   strides " + r.strides[i];
    if (r.pitch_deg) {{ line += "\\npitch " + fmt(r.pitch_deg[i]) + " deg"; }}
    if (r.pitch_est_deg) {{ line += "   estimated " + fmt(r.pitch_est_deg[i]) + " deg"; }}
    box.textContent = line;
  }}
  window.kangarooReadout = {{ frames: r, show: show }};
  setInterval(show, 100);
  show();
}})();
</script>
"""


def _fmt(x_deg: float | None) -> str:
    return "-" if x_deg is None or not math.isfinite(x_deg) else f"{x_deg:.2f}"


def readout_text(
    t_s: float | None, phase: str, strides: int | None, pitch_deg: float | None, pitch_est_deg: float | None
) -> str:
    """The readout's two lines, as the replay's script lays them out: ``t = 1.234 s   stance   strides 3`` and
    ``pitch 1.23 deg   estimated 1.10 deg`` (``-`` for what is not known)."""
    t = "-" if t_s is None or not math.isfinite(t_s) else f"{t_s:.3f}"
    line = f"t = {t} s" + (f"   {phase}" if phase else "") + f"   strides {'-' if strides is None else strides}"
    return line + f"\npitch {_fmt(pitch_deg)} deg   estimated {_fmt(pitch_est_deg)} deg"


LIVE_READOUT_SCRIPT: str = f"""(function (v) {{
  var box = document.getElementById("{READOUT_BOX_ID}");
  if (!box) {{
    box = document.createElement("div");
    box.id = "{READOUT_BOX_ID}";
    box.style.cssText = "{_BOX_CSS}";
    document.body.appendChild(box);
  }}
  var node = v.scene_tree.find(["kangaroo_readout"]);
  setInterval(function () {{
    var text = node.object.kangaroo_text;
    if (typeof text === "string" && box.textContent !== text) {{ box.textContent = text; }}
  }}, 100);
  return function () {{}};
}})(this)"""
"""The live page's readout: evaluated once by the page (meshcat's ``set_control`` command evaluates its callback),
it shows the text that each drawing sets as the property ``kangaroo_text`` of the scene node ``/kangaroo_readout``,
polled ten times a second."""
