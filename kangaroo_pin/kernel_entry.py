"""Direct entry points of the numba kernels on the 500 Hz path: the same compiled code without numba's per-call
type dispatch.

Calling a numba kernel goes through its dispatcher, which types every argument (``typeof``), looks the signature
up and unboxes: about 1 us for a dozen arguments, where the kernels' own work is often less (docs/speed.md). A
tick runs ~10 kernel calls in the controller and ~40 in the plant's four physics steps. :func:`entry_point`
resolves the compiled function for given argument types once (compiling, or loading from numba's cache, now) and
returns it: calling it runs the same machine code as the dispatcher would, bit for bit, without the dispatch.

The entry does not check its arguments' types: an int64 array is read as float64, a 2-D array as 1-D, a strided
view as contiguous. So it is only for call sites whose arguments are, by construction, always of the example's
types: the caller's own preallocated float64 buffers, Pinocchio's float64 vectors, Python floats, ints and bools.
The dispatcher stays the readable reference; with :data:`ENABLED` false (environment variable
``KANGAROO_KERNEL_DISPATCH=1``) :func:`entry_point` returns the dispatcher itself, and
``tests/test_kernel_entry.py`` holds a closed loop run both ways to the same numbers bit for bit.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numba

#: False: :func:`entry_point` returns the dispatchers (every call typed by numba); read when an object resolves its
#: kernels (its construction), so a test can switch it between two builds.
ENABLED: bool = os.environ.get("KANGAROO_KERNEL_DISPATCH", "") != "1"


def entry_point(kernel: Any, *example_args: Any) -> Callable[..., Any]:
    """The compiled entry of numba dispatcher ``kernel`` for the types of ``example_args`` (module docstring), or
    ``kernel`` itself when :data:`ENABLED` is false. Every later call must pass arguments of exactly those types."""
    if not ENABLED:
        return kernel
    signature = tuple(numba.typeof(a) for a in example_args)
    return kernel.compile(signature)
