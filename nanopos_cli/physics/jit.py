"""numba's ``njit`` for nanopos' compiled kernels, with a cache keyed by every source they use.

numba keys a cached compilation on the time stamp of the function's own file only: a kernel
that calls a kernel of another module, or reads its constants, would keep a stale compilation
when only that other module changed.  Here each compiled function gets a cache of its own
(numba's ``FunctionCache`` with a locator of ours; numba's global configuration is left as it
is), kept in physics/kernel_cache.cache_root() and stamped with kernel_cache.source_digest:
the function's module and every nanopos module it imports, transitively (read from the
sources, so no list is kept by hand).  A stamp that differs recompiles.  Where no cache folder
can be written, numba compiles in every process instead: a slower start, not an error.
"""

from __future__ import annotations

import sys

import numba
from numba.core.caching import (
    CompileResultCacheImpl,
    FunctionCache,
    _CacheLocator,
    _SourceFileBackedLocatorMixin,
)

from nanopos_cli.physics.kernel_cache import cache_root, source_digest


class _KeyedLocator(_SourceFileBackedLocatorMixin, _CacheLocator):
    """numba's cache locator for one function: its folder under ``cache_root``, its stamp the
    digest of its module's sources (``source_digest``)."""

    def __init__(self, py_func, py_file):
        self._py_file = py_file
        self._lineno = py_func.__code__.co_firstlineno
        self._stamp = source_digest(py_func.__module__)
        # named for the module, not for the file's folder: a cache compiled in the build tree
        # serves the installed package
        self._cache_path = str(cache_root() / py_func.__module__)

    def get_cache_path(self):
        return self._cache_path

    def get_source_stamp(self):
        return self._stamp


class _KeyedImpl(CompileResultCacheImpl):
    _locator_classes = [_KeyedLocator]


class _KeyedCache(FunctionCache):
    _impl_class = _KeyedImpl


def njit(refcounts: bool = True, cache: bool = True, **options):
    """``numba.njit(**options)`` with the keyed cache above (``cache=False``: none).

    ``refcounts=False`` compiles without numba's runtime (its ``_nrt`` option): the function
    may not allocate or return an array (numba refuses to compile it then), and the arrays it
    is passed are not reference counted.  numba counts them atomically on every call it cannot
    prune, and in the plant's branching step it prunes few (numba issues 2345, 2350): the
    plant's slip step cost 0.9 us on the paper stage with the counts, 0.35 us without."""
    if not refcounts:
        options["_nrt"] = False

    def decorate(func):
        dispatcher = numba.njit(**options)(func)
        if cache and not getattr(sys, "frozen", False):
            try:
                dispatcher._cache = _KeyedCache(func)
            except RuntimeError:        # no folder to cache in: compile in each process
                pass
        return dispatcher
    return decorate
