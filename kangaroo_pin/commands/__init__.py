"""CLI command modules: one per noun (``kangaroo <noun> <verb>``), each with ``register(subparsers)``.

Import rule here, and only here: a command module imports the library it runs inside the command's function,
not at module top. ``kangaroo --help`` builds every noun's parser, so module-top imports would load Pinocchio,
numba kernels, matplotlib, meshcat and h5py for every invocation: measured 0.44 s for ``kangaroo --help`` against
1.3 s for importing the simulator, controller, viewer, plots, run log and R-SLIP packages alone.
"""
