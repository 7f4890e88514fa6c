"""The arrays handed to the numba kernels: C-contiguous and writable, so that each kernel compiles once.

numba compiles one specialisation per argument type, and a read-only array is a type of its own. The
write-protected arrays this package hands out on purpose (a scenario's x0 and set-points, a current's velocity,
a sensor's indices and R, a broadcast failure mask) made a second copy of several kernels: the plant's took
~40 s more of compilation on a fresh machine, and a node whose warm-up happened to use the other type loaded
the second copy in its first control step (a 70-100 ms latency spike). Every kernel call site passes such
inputs through `kernel_array`; test/unit/test_kernel_args.py checks it."""
from __future__ import annotations

import numpy as np

__all__ = ["is_kernel_array", "kernel_array"]


def is_kernel_array(a, dtype=np.float64) -> bool:
    """a is already what a kernel is given: a C-contiguous, writable ndarray of `dtype`."""
    # flags.carray = C-contiguous, aligned and writeable (numba types a misaligned array apart too); one flags
    # object instead of two: this check runs several times per control step
    return isinstance(a, np.ndarray) and a.dtype == dtype and a.flags.carray


def kernel_array(a, dtype=np.float64) -> np.ndarray:
    """a as a C-contiguous, writable array of `dtype`: a itself when it already is one (no copy), else a copy."""
    if is_kernel_array(a, dtype):
        return a
    return np.array(a, dtype=dtype, order="C")
