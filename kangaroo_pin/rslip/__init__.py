"""The R-SLIP template of Section II: stance/flight dynamics, strides, fixed points, stability, Fig. 3.

Radians and SI inside; conventions and derivation in docs/rslip.md.

    from kangaroo_pin.rslip import stride, find_fixed_points
    res = stride(1.5, math.radians(44), math.radians(58))
    res.stance_time_s, res.flight_time_s, res.next_alpha_rad
"""

from __future__ import annotations

from kangaroo_pin.rslip.analysis import (
    BasinResult,
    FixedPoint,
    MapPoint,
    basin_of_attraction,
    eigenvalue_step_study,
    find_fixed_points,
    fixed_point_map,
    next_alpha,
    periodic_landing_angle,
    return_map_eigenvalue,
)
from kangaroo_pin.rslip.stride import (
    FailureCause,
    StrideResult,
    beta_range_rad,
    default_step_s,
    stride,
    touchdown_state,
    validate_touchdown,
)

__all__ = [
    "stride",
    "StrideResult",
    "FailureCause",
    "touchdown_state",
    "validate_touchdown",
    "beta_range_rad",
    "default_step_s",
    "next_alpha",
    "periodic_landing_angle",
    "find_fixed_points",
    "FixedPoint",
    "MapPoint",
    "return_map_eigenvalue",
    "eigenvalue_step_study",
    "basin_of_attraction",
    "BasinResult",
    "fixed_point_map",
    "plot_fixed_point_map",
]


def __getattr__(name: str):  # lazy: matplotlib only when plotting
    if name == "plot_fixed_point_map":
        from kangaroo_pin.rslip.plot import plot_fixed_point_map

        return plot_fixed_point_map
    raise AttributeError(f"module 'kangaroo_pin.rslip' has no attribute {name!r}")
