"""Numba's on-disk cache: a lock between processes, and a fallback when it
is unreadable.

numba saves a kernel's compiled signature by reading the kernel's index,
picking the first free data file name, then writing the index and the
file.  Two processes that save two signatures of one kernel at once (test
workers, twirl paper's children, phase jobs, on a cold cache) both pick
`.1.nbc`: the index can then send one signature to the other's machine
code, a crash or a wrong result in every later run (numba issues 4807 and
10128).  `lock_caches` puts each save of a registered kernel under an
exclusive lock on a file in its cache directory, and each load under a
shared one, so that they happen one after another (POSIX only: elsewhere
numba's own unlocked writes stay).  relax locks its own kernels when it is
imported, and `register` those of a problem's module.

A stale, corrupt or foreign cache file makes numba raise while loading it
(for instance a ValueError from its index).  `without_cache` turns caching
off for every kernel of the registered modules, so that the next call
compiles in memory instead.
"""
import contextlib
import os
import traceback

try:
    import fcntl
except ImportError:  # (not POSIX)
    fcntl = None

LOCK_NAME = "twirl-numba-cache.lock"

_MODULES = ["relax._staircase", "relax._box", "relax._gauss", "relax._dense", "relax._stream"]


def register(module_name):
    """Add a module whose numba kernels use cache=True (e.g. a problem's),
    and lock their cache: call it below the module's last kernel."""
    if module_name not in _MODULES:
        _MODULES.append(module_name)
    lock_caches([module_name])


def dispatchers(modules=None):
    import importlib

    from numba.core.registry import CPUDispatcher
    for name in _MODULES if modules is None else modules:
        mod = importlib.import_module(name)
        for obj in vars(mod).values():
            if isinstance(obj, CPUDispatcher):
                yield obj


@contextlib.contextmanager
def _flock(path, how):
    try:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666)
    except OSError:
        fd = None  # (a directory numba cannot write either: it saves nothing there)
    try:
        if fd is not None:
            fcntl.flock(fd, how)
        yield
    finally:
        if fd is not None:
            os.close(fd)  # (which releases the lock)


def lock_cache_file(cache_file):
    """Put the `save` and `load` of one numba IndexDataCacheFile under the
    lock of its directory (once; a no-op without fcntl)."""
    if fcntl is None or getattr(cache_file, "_locked", False):
        return
    path = os.path.join(cache_file._cache_path, LOCK_NAME)
    save, load = cache_file.save, cache_file.load

    def locked_save(key, data):
        with _flock(path, fcntl.LOCK_EX):
            save(key, data)

    def locked_load(key):
        with _flock(path, fcntl.LOCK_SH):
            return load(key)

    cache_file.save, cache_file.load = locked_save, locked_load
    cache_file._locked = True


def lock_caches(modules=None):
    """Lock the on-disk cache of every kernel of `modules` (default: all
    registered ones)."""
    for d in dispatchers(modules):
        cache_file = getattr(getattr(d, "_cache", None), "_cache_file", None)
        if cache_file is not None:
            lock_cache_file(cache_file)


def without_cache():
    """Turn the on-disk cache off for every registered kernel."""
    from numba.core.caching import NullCache
    for d in dispatchers():
        d._cache = NullCache()


def is_cache_failure(exc):
    """Whether `exc` was raised while numba read or wrote its cache."""
    where = os.path.join("numba", "core", "caching.py")
    return any(f.filename.endswith(where) for f in traceback.extract_tb(exc.__traceback__))
