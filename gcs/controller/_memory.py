"""Gives back the compiler's code pages once every kernel is loaded.

numba's LLVM library (``libllvmlite.so``, about 50 MB of machine code) is paged in while
the kernels are compiled or loaded from the cache, and then never runs again in a
controller process: the loop calls the already compiled kernels. Those pages are clean
and file-backed, so telling the kernel it may drop them (``MADV_DONTNEED`` on the
read-only executable mapping only, never on data) costs nothing but a page fault should
LLVM run again. Resident memory falls by about a third.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import gc
import logging

__all__ = ["freeze_startup_objects", "release_compiler_pages"]

_log = logging.getLogger(__name__)
MADV_DONTNEED = 4
LIBRARY = "libllvmlite"


def release_compiler_pages() -> int:
    """Drops the resident code pages of the LLVM library; returns the bytes released
    (0 where this is not Linux or nothing matched)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        with open("/proc/self/maps", encoding="ascii") as maps:
            lines = maps.readlines()
    except OSError:
        return 0
    released = 0
    for line in lines:
        fields = line.split()
        # Only executable, never-written text: dropping anything writable would lose data.
        if len(fields) < 6 or LIBRARY not in fields[5] or fields[1] != "r-xp":
            continue
        start, end = (int(x, 16) for x in fields[0].split("-"))
        if libc.madvise(ctypes.c_void_p(start), ctypes.c_size_t(end - start), MADV_DONTNEED) == 0:
            released += end - start
        else:
            _log.debug("madvise failed: errno %d", ctypes.get_errno())
    return released


def freeze_startup_objects() -> None:
    """Moves every object alive now out of the cyclic garbage collector's reach.

    numba and its LLVM bindings leave ~100 000 long-lived objects; a full collection walks
    them all and was measured at ~50 ms, several ticks, at a random moment in flight. After
    ``gc.freeze()`` a full collection walks only what the process made since (< 1 ms).
    A process-wide choice, so the command line makes it, not the library.
    """
    gc.collect()
    gc.freeze()
