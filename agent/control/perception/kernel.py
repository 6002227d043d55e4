"""The numba settings every perception kernel compiles with, and the read-only array helper.

The per-scan loops are numba kernels (``@njit``, compiled once and cached on disk next to their
module): on arrays of a few hundred elements numpy's per-call overhead, not the arithmetic, would
dominate. They compile with ``error_model="numpy"``: a division by zero gives inf/NaN as in numpy
(degenerate fits then fail their acceptance tests) instead of raising. A cached kernel holds
the kernels it calls compiled in: after editing a callee, clear ``__pycache__`` (numba does not
track it).

Parameters are NamedTuples, read by field name. A kernel called from Python takes them as plain
tuples (``tuple(params)``) and rebuilds them with ``Params(*args)``: numba types a plain tuple
argument in its C dispatcher but a NamedTuple in Python, a few microseconds per argument and
call.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from swarm.geometry import is_return

JIT = njit(cache=True, error_model="numpy")

# The one "no return" rule of swarm.geometry, compiled for the kernels (inlined by LLVM).
is_return_jit = JIT(is_return)


def freeze(arr: np.ndarray) -> np.ndarray:
    """``arr``, made read-only (the state objects share arrays; nobody may write them)."""
    arr.setflags(write=False)
    return arr
