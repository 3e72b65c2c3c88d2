"""Large work arrays on ordinary pages.

numpy asks the kernel for transparent huge pages (madvise) on every array of
4 MB or more.  Where the kernel then compacts memory synchronously on the
first touch (THP defrag = madvise, as on the machines this was measured
on), a fresh 360 MB Jacobian took 1.2-1.7 s to fill instead of 0.16 s, so a
Newton iteration at 1e5 nodes cost three times one at 1e3 per node.  The
engine's entry points switch the advice off while they run and restore the
caller's setting on return; the arrays are no slower to use afterwards
(measured: the factorization takes the same time on either kind of page).
"""
import functools

try:
    from numpy._core.multiarray import _set_madvise_hugepage
except ImportError:  # numpy < 2
    try:
        from numpy.core.multiarray import _set_madvise_hugepage
    except ImportError:
        _set_madvise_hugepage = None


def small_pages(fn):
    """Run `fn` with numpy's huge-page advice off, restoring it after."""
    if _set_madvise_hugepage is None:
        return fn

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        old = _set_madvise_hugepage(False)
        try:
            return fn(*args, **kwargs)
        finally:
            _set_madvise_hugepage(old)
    return wrapper
