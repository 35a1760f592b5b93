"""kangaroo-pin: Pinocchio model-based pitch estimation and regulation for a kangaroo-style hopping robot.

Layers, lowest first: the robot model (``kangaroo_pin.model``) and R-SLIP template (``kangaroo_pin.rslip``),
the plant (``kangaroo_pin.sim``), estimation (``kangaroo_pin.estimation``), control
(``kangaroo_pin.control``), and the experiments / CLI / viewer on top.
"""

from __future__ import annotations

__version__ = "0.1.0"

from kangaroo_pin.errors import KangarooError, ModelError, ParameterError  # noqa: E402
from kangaroo_pin.params import RobotParams, RSlipParams  # noqa: E402


def __getattr__(name: str):  # lazy: importing the package must not import Pinocchio
    if name in ("load_robot", "KangarooModel"):
        from kangaroo_pin import model

        return getattr(model, name)
    raise AttributeError(f"module 'kangaroo_pin' has no attribute {name!r}")


__all__ = [
    "KangarooError",
    "ModelError",
    "ParameterError",
    "RobotParams",
    "RSlipParams",
    "load_robot",
    "KangarooModel",
    "__version__",
]
