"""Keep freed heap memory in an evaluating process instead of handing it back to the kernel.

One gait evaluation allocates a few MB of arrays (the kinematics' Jacobians, the contact
split's lane workspace) and frees them at its end.  glibc's malloc gives large blocks
their own ``mmap`` and trims the heap's free top once it exceeds a threshold, so every
evaluation got its memory back from the kernel as fresh pages, each a page fault on first
touch: hundreds per evaluation, a millisecond or more of an evaluation of about three
(issue 17).  ``retain_freed_memory`` raises both thresholds, so after the first evaluation
the blocks come from memory the process already holds; the process then keeps up to its
peak heap (tens of MB for the optimiser).  It changes where arrays live, never a number.
Elsewhere than glibc it does nothing.  Every evaluating process sets it: the optimiser's
evaluators (serial, pool and Dask workers) and the service loop's planner and dynamics nodes.
"""

from __future__ import annotations

import ctypes
import functools

_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
"""glibc's mallopt parameters (malloc.h)."""
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
"""Blocks below this come from the heap (glibc's largest allowed value on 64-bit: 32 MiB)."""
TRIM_THRESHOLD_BYTES = 256 * 1024 * 1024
"""Free memory at the heap's top is returned to the kernel only above this."""


@functools.cache
def retain_freed_memory() -> bool:
    """Set the thresholds once per process; whether malloc accepted them (False off glibc)."""
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (or no C library symbols): nothing to tune
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) and mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES))
