"""Numba's on-disk cache: a fallback when it is unreadable.

A stale, corrupt or foreign cache file makes numba raise while loading it
(for instance a ValueError from its index).  `without_cache` turns caching
off for every kernel of the registered modules, so that the next call
compiles in memory instead.
"""
import os
import traceback

_MODULES = ["relax._staircase", "relax._box", "relax._gauss", "relax._dense"]


def register(module_name):
    """Add a module whose numba kernels use cache=True (e.g. a problem's)."""
    if module_name not in _MODULES:
        _MODULES.append(module_name)


def dispatchers():
    import importlib

    from numba.core.registry import CPUDispatcher
    for name in _MODULES:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher):
                yield obj


def without_cache():
    """Turn the on-disk cache off for every registered kernel."""
    from numba.core.caching import NullCache
    for d in dispatchers():
        d._cache = NullCache()


def is_cache_failure(exc):
    """Whether `exc` was raised while numba read or wrote its cache."""
    where = os.path.join("numba", "core", "caching.py")
    return any(f.filename.endswith(where) for f in traceback.extract_tb(exc.__traceback__))
