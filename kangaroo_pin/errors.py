"""The project's exception hierarchy: every error the framework raises on purpose is a KangarooError.

Errors say what was wrong, where, and what would be valid. Catch ``KangarooError`` to catch them all.
"""

from __future__ import annotations

import math


class KangarooError(Exception):
    """Root of every error kangaroo-pin raises on purpose."""


class ParameterError(KangarooError, ValueError):
    """A parameter is outside its physical or valid range."""


class ConfigError(ParameterError):
    """A configuration (file, dict or dotted override) does not match its dataclass: an unknown key, a value of the
    wrong type, or a value its dataclass refuses; the message names the dotted field and what is valid."""


class ModelError(KangarooError):
    """The robot description (URDF) is malformed or lacks something the framework needs.

    Attributes:
        path: the file that was checked.
        element: the offending element (e.g. ``link[@name='tail']/inertial/mass``), or None.
    """

    def __init__(self, message: str, *, path: str | None = None, element: str | None = None) -> None:
        self.path = path
        self.element = element
        where = ""
        if path is not None:
            where += f"{path}: "
        if element is not None:
            where += f"{element}: "
        super().__init__(where + message)


class FrameNotFound(ModelError):
    """A frame or joint the caller asked for is not in the model; lists the valid names."""

    def __init__(self, name: str, valid: list[str], kind: str = "frame") -> None:
        self.name = name
        self.valid = list(valid)
        super().__init__(f"no {kind} named {name!r}; valid {kind}s are: {', '.join(self.valid)}")


class RSlipError(KangarooError):
    """Invalid input to the R-SLIP template (bad touchdown condition, etc.)."""


class StrideFailure(KangarooError):
    """A stride of the R-SLIP template failed; ``cause`` names why (see kangaroo_pin.rslip.FailureCause)."""


class DatabaseError(KangarooError):
    """The gait database cannot be built, loaded or queried as asked."""


class SimulationError(KangarooError):
    """The simulation hit a non-finite or runaway state; the message names time, state and likely cause."""


class EstimationError(KangarooError):
    """Bad input or configuration for the estimator."""


class ControlError(KangarooError):
    """Bad configuration of the controller (e.g. a commanded condition outside the database)."""


class LinkError(KangarooError):
    """The link to the robot's I/O board failed: no answer in time, or a socket that cannot be used (the CLI exits 1:
    the input was valid, the robot did not answer)."""

    exit_code = 1


class ProtocolError(LinkError):
    """A packet that does not follow the wire protocol (bad checksum, another version, wrong length or kind).

    Attributes:
        reason: one word for counting refusals: truncated, magic, length, checksum, version, kind, payload.
    """

    def __init__(self, message: str, reason: str = "payload") -> None:
        super().__init__(message)
        self.reason = reason


def check_range(
    name: str, value: float, low: float, high: float, unit: str = "", *, low_open: bool = False, high_open: bool = False
) -> float:
    """Return ``value`` if it lies in [low, high] (ends open as asked), else raise ParameterError.

    The message names the parameter, the value and the valid range, in the given unit.
    """
    v = float(value)
    ok = math.isfinite(v)
    ok = ok and (v > low if low_open else v >= low) and (v < high if high_open else v <= high)
    if not ok:
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        u = f" {unit}" if unit else ""
        raise ParameterError(f"{name} = {value!r}{u} is outside its valid range {lb}{low}, {high}{hb}{u}")
    return v
