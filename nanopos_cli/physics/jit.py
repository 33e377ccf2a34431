"""numba's ``njit`` for nanopos' compiled kernels, with a cache that follows their sources.

numba keys a cached compilation on the time stamp of the function's own file.  A kernel that
calls into another file (backends/p_loop_kernel.py runs physics/kernel.py's ``step``) or reads
its constants would keep a stale compilation when only the other file changed.  So the cache
lives in a directory named for the version and a hash of every kernel source, under the user's
cache folder ($XDG_CACHE_HOME or ~/.cache, then nanopos/); ``NUMBA_CACHE_DIR``, when set, wins.
Where the folder cannot be written numba compiles in every process instead (about 5 s); where
no cache can be found for a function at all, ``njit`` compiles it uncached (below).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numba

from nanopos_cli import __version__

SOURCES = ("physics/kernel.py", "physics/kernel_response.py", "backends/p_loop_kernel.py",
           "backends/p_loop.py", "backends/drive_loops.py", "control/rest_fit.py",
           "control/adaptive_rls.py", "control/adaptive_kernel.py", "physics/exact.py",
           "physics/normal_draws.py",
           "procedures/rest_watch_kernel.py", "procedures/position_kernel.py",
           "diagnose/periodogram.py", "estimators/zero_phase.py")


def cache_dir(root: Path | None = None) -> Path:
    """Where the kernels' compilations are kept for this version and these sources (of the
    package at ``root``: this one by default)."""
    root = root or Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for rel in SOURCES:
        digest.update((root / rel).read_bytes())
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "nanopos" / f"numba-{__version__}-{digest.hexdigest()[:16]}"


if not os.environ.get("NUMBA_CACHE_DIR"):
    numba.config.CACHE_DIR = str(cache_dir())

def njit(refcounts: bool = True, **options):
    """``numba.njit(**options)``; with ``cache=True``, where numba finds no place to cache a
    function (its source file not readable at that moment, no writable folder: "cannot cache
    function ...: no locator available"), the function is compiled uncached instead: a slower
    start, not an error.

    ``refcounts=False`` compiles without numba's runtime (its ``_nrt`` option): the function
    may not allocate or return an array (numba refuses to compile it then), and the arrays it
    is passed are not reference counted.  numba counts them atomically on every call it cannot
    prune, and in the plant's branching step it prunes few (numba issues 2345, 2350): the
    plant's slip step cost 0.9 us on the paper stage with the counts, 0.35 us without (a stick
    step 0.26 -> 0.05 us), for the same numbers.  The kernels that only read and write arrays they
    are given use it."""
    if not refcounts:
        options["_nrt"] = False

    def decorate(func):
        try:
            return numba.njit(**options)(func)
        except RuntimeError as e:
            if not (options.get("cache") and "cannot cache" in str(e)):
                raise
            return numba.njit(**{**options, "cache": False})(func)
    return decorate
