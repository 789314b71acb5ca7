"""``heap_trimmer()``: hand freed heap memory back to the system after the work that grew a process, in the
server (after a request) and in each worker (after a task).

glibc serves a block of 128 KiB or more with its own ``mmap`` but raises that threshold to the size of each
such block freed (up to 32 MiB), so after a few large uploads or long clips the next ones come from the heap,
whose high-water mark stays resident. ``malloc_trim(0)`` gives its free pages back. Trimmed after every small
request, though, the pages are faulted in again by the next one (a noticeable share of a 30-frame request),
and fixing the threshold instead (``mallopt``) made every large array an ``mmap`` of fresh pages
(a 3000-frame request ≈ 10 % slower): so the trim runs only once the process has grown by
:data:`TRIM_GROWTH_MB` since the last one (CHANGELOG.md has the measurements).
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Callable

#: the RSS growth (since the last trim) after which a process trims its heap
TRIM_GROWTH_MB = 32.0


def current_rss_mb() -> float:
    """This process's resident set size in MiB (Linux; 0 elsewhere)."""
    try:
        with open(f"/proc/{os.getpid()}/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError, IndexError):
        return 0.0


def heap_trimmer(growth_mb: float = TRIM_GROWTH_MB) -> Callable[[], None]:
    """A function that calls glibc's ``malloc_trim(0)`` when this process has grown by more than
    ``growth_mb`` MiB since the last trim (or since this call); it does nothing off glibc."""
    try:  # the process's own symbols, libc's among them (no ldconfig run, as ctypes.util.find_library does)
        malloc_trim = ctypes.CDLL(None).malloc_trim
    except (OSError, AttributeError):
        return lambda: None
    malloc_trim.argtypes, malloc_trim.restype = [ctypes.c_size_t], ctypes.c_int
    floor = current_rss_mb()

    def trim() -> None:
        nonlocal floor
        if current_rss_mb() - floor > growth_mb:
            malloc_trim(0)
            floor = current_rss_mb()

    return trim
