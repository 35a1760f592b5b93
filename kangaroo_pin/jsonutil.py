"""Turn results (numpy values, dataclasses, enums, result objects) into plain JSON values; NaN/inf become null."""

from __future__ import annotations

import dataclasses
import enum
import math
from typing import Any

import numpy as np


def jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        v = float(x)
        return v if math.isfinite(v) else None
    if x is None or isinstance(x, str):
        return x
    if hasattr(x, "figures") and callable(x.figures):
        return jsonable(x.figures())
    if isinstance(x, enum.Enum):
        return jsonable(x.value)
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return jsonable(dataclasses.asdict(x))
    return repr(x)
