"""``return_freed_memory()``: make glibc give large freed blocks back to the system, in every process that
handles uploads (the server and each worker).

glibc serves a block of 128 KiB or more with its own ``mmap``, unmapped when freed, but it raises that
threshold to the size of each such block freed (up to 32 MiB): after a few 20 MiB uploads, every later one is
served from the heap, which keeps the high-water mark. Measured with the default service (one worker),
twelve 20.7 MiB GLB uploads: the server process 82 → 251–272 MiB RSS, and 82 → 127 MiB with the threshold
fixed (``make bench-memory``, docs/performance.md). Fixing the threshold turns the adjustment off. Elsewhere
than glibc this does nothing.
"""

from __future__ import annotations

import ctypes
import ctypes.util

MMAP_THRESHOLD_BYTES = 256 * 1024
_M_MMAP_THRESHOLD = -3  # mallopt's parameter number (malloc.h)


def return_freed_memory() -> bool:
    """Fix glibc's mmap threshold at :data:`MMAP_THRESHOLD_BYTES`; whether it was set (False off glibc)."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name)
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES))
