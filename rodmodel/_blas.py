"""One BLAS thread for small dense work.

numpy and scipy each bundle an OpenBLAS that runs one thread per core.  On
matrices of a few hundred rows the threads gain nothing, and where the
cores are busy with other work they wait for each other: the growth rates
of `rodmodel.stability` (a sparse LU solve with a few hundred right-hand
sides and the eigenvalues of a matrix of that size) made `twirl trace
--stability` of the paper rod take 18.4 s with two threads and 4.1 s with
one, on this 2-core machine at load 3 (2026-12-20).  `serial_blas` sets
every OpenBLAS loaded in the process to one thread while it runs and then
restores its count; a BLAS that is not OpenBLAS (or a system without
/proc) is left as it is.
"""
import contextlib
import ctypes

_NAMES = ("openblas", "scipy_openblas")
_SUFFIXES = ("", "64_")


def _loaded():
    """(get, set) thread-count functions of every OpenBLAS in the process."""
    try:
        with open("/proc/self/maps") as f:
            paths = {line.split()[-1] for line in f if "openblas" in line and ".so" in line}
    except OSError:
        return []
    out = []
    for path in sorted(paths):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in _NAMES:
            for sfx in _SUFFIXES:
                get = getattr(lib, f"{name}_get_num_threads{sfx}", None)
                put = getattr(lib, f"{name}_set_num_threads{sfx}", None)
                if get is not None and put is not None:
                    out.append((get, put))
    return out


@contextlib.contextmanager
def serial_blas():
    """Every loaded OpenBLAS on one thread inside the block."""
    libs = _loaded()
    before = [get() for get, _ in libs]
    for _, put in libs:
        put(1)
    try:
        yield
    finally:
        for (_, put), n in zip(libs, before):
            put(n)
