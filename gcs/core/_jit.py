"""The one place the core touches numba.

Kernels are written as plain Python on floats and float64 arrays, so they read like
the paper's equations and run unchanged (slowly) under ``NUMBA_DISABLE_JIT=1``.

Compiled code is cached on disk so only the first run pays the compile time. numba keys
each cached function on its own file only, so a kernel that calls an edited kernel in
another file would load stale machine code. The cache therefore lives in a folder named
by a hash of every kernel source in the package: any edit starts a fresh cache. A
``NUMBA_CACHE_DIR`` set by the user wins.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar, cast

import numba
from numba import njit

F = TypeVar("F", bound=Callable[..., Any])
_PACKAGE = Path(__file__).resolve().parent.parent
_configured = False


def _sources_digest() -> str:
    h = hashlib.sha1(numba.__version__.encode())
    for path in sorted([*_PACKAGE.glob("core/**/*.py"), *_PACKAGE.glob("sim/**/*.py")]):
        h.update(path.read_bytes())
    return h.hexdigest()[:16]


def _configure_cache() -> None:
    global _configured
    if _configured or os.environ.get("NUMBA_CACHE_DIR"):
        _configured = True
        return
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    cache_dir = base / "smc-gcs" / f"numba-{_sources_digest()}"
    numba.config.CACHE_DIR = str(cache_dir)  # type: ignore[attr-defined]
    _configured = True


def kernel(fn: F) -> F:
    """Compiles ``fn`` to machine code (no Python objects, no GIL, cached on disk)."""
    _configure_cache()
    return cast(F, njit(cache=True, nogil=True)(fn))


def inline_kernel(fn: F) -> F:
    """A :func:`kernel` that numba copies into each caller: for a small helper called
    many times a tick, where passing its arguments costs more than its arithmetic."""
    _configure_cache()
    return cast(F, njit(cache=True, nogil=True, inline="always")(fn))


def ieee_kernel(fn: F) -> F:
    """A :func:`kernel` whose float division follows IEEE 754 (numpy's error model): a
    zero divisor gives inf or nan instead of raising, so no branch guards each division.
    The quotients are the same bits; what changes is the code around them: a branch
    splits the function into blocks, and the compiler fuses a sine and cosine of one
    angle into one ``sincos`` call only within a block. For kernels whose divisors are
    validated nonzero before the call (helpers inlined into it compile the same way)."""
    _configure_cache()
    return cast(F, njit(cache=True, nogil=True, error_model="numpy")(fn))
