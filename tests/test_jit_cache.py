"""numba's on-disk cache: every cached kernel is registered (for the lock
and the fallback), and two processes' saves cannot cross."""
import importlib
import pkgutil
import threading

import pytest

from relax import jit

PACKAGES = ("relax", "continuation", "rodmodel")


def _cached_kernels():
    """(module, name) of every numba kernel with an on-disk cache in the
    three packages."""
    from numba.core.caching import NullCache
    from numba.core.registry import CPUDispatcher
    found = set()
    for pkg in PACKAGES:
        for info in pkgutil.walk_packages(importlib.import_module(pkg).__path__, pkg + "."):
            mod = importlib.import_module(info.name)
            for name, obj in vars(mod).items():
                if (isinstance(obj, CPUDispatcher) and obj.__module__ == info.name
                        and not isinstance(obj._cache, NullCache)):
                    found.add((info.name, name))
    return found


def test_every_cached_kernel_is_registered_and_locked():
    # relax._stream's kernels were left out: a corrupt cache of theirs
    # still raised after the fallback had turned "every" cache off
    kernels = _cached_kernels()
    assert len(kernels) > 20
    registered = {(d.__module__, d.__name__): d for d in jit.dispatchers()}
    assert kernels <= set(registered), kernels - set(registered)
    if jit.fcntl is not None:
        assert all(registered[k]._cache._cache_file._locked for k in kernels)


def _two_processes(tmp_path):
    """Two numba cache files of one kernel, as two processes hold them."""
    from numba.core.caching import IndexDataCacheFile
    return [IndexDataCacheFile(str(tmp_path), "kernel-1.py311", "stamp") for _ in range(2)]


def _pause(cache_file, method, reached, go):
    """Stop `cache_file` at its next call of `method` until `go` is set."""
    run = getattr(cache_file, method)

    def paused(*args):
        reached.set()
        assert go.wait(10)
        return run(*args)
    setattr(cache_file, method, paused)


def _started(f, *args):
    t = threading.Thread(target=f, args=args)
    t.start()
    return t


def test_unlocked_saves_of_two_signatures_cross(tmp_path):
    """The hazard itself, in numba's own code: A reads the index, B writes
    its entry and stops before its data; A writes over B's index and its
    data into the same first free file, which B's data then replaces.
    A's signature now leads to B's machine code."""
    a, b = _two_processes(tmp_path)
    a_read, a_go, b_indexed, b_go = (threading.Event() for _ in range(4))
    _pause(a, "_save_index", a_read, a_go)
    _pause(b, "_save_data", b_indexed, b_go)
    ta = _started(a.save, "signature A", "code A")
    assert a_read.wait(10)
    tb = _started(b.save, "signature B", "code B")
    assert b_indexed.wait(10)
    a_go.set()
    ta.join(10)
    b_go.set()
    tb.join(10)
    assert a.load("signature A") == "code B"
    assert a.load("signature B") is None


@pytest.mark.skipif(jit.fcntl is None, reason="the lock is POSIX only")
def test_locked_saves_of_two_signatures_keep_both(tmp_path):
    a, b = _two_processes(tmp_path)
    for c in (a, b):
        jit.lock_cache_file(c)
    a_read, a_go, b_reads = (threading.Event() for _ in range(3))
    _pause(a, "_save_index", a_read, a_go)
    read = b._load_index
    b._load_index = lambda: (b_reads.set(), read())[1]
    ta = _started(a.save, "signature A", "code A")
    assert a_read.wait(10)
    tb = _started(b.save, "signature B", "code B")
    # B waits for the lock while A is inside its save: it has not even
    # read the index half a second later
    assert not b_reads.wait(0.5)
    a_go.set()
    ta.join(10)
    tb.join(10)
    assert not ta.is_alive() and not tb.is_alive()
    assert a.load("signature A") == "code A" and b.load("signature B") == "code B"
    assert len(list(tmp_path.glob("*.nbc"))) == 2
