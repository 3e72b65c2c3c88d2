"""Argument checks that name the argument and its allowed range (a bad
value should fail before any work, not as a solve that did not converge)."""
import math
import numbers

import numpy as np


def _scalar(v):
    # (a 0-d array, as h5py and np.asarray give a number, is that number)
    return v.item() if isinstance(v, np.ndarray) and v.ndim == 0 else v


def is_real(v):
    v = _scalar(v)
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def is_integer(v):
    """An integer, or a real number of integral value (100.0, 1e4)."""
    v = _scalar(v)
    if isinstance(v, numbers.Integral):
        return not isinstance(v, (bool, np.bool_))
    return is_real(v) and math.isfinite(v) and float(v).is_integer()


def real(name, v, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, inf=False,
         lo_name=None):
    """v as a float, or ValueError: a real number in the interval
    (lo, hi) with ends open or closed as asked; +-inf only with `inf`;
    `lo_name` the name of the lower bound where it is another argument."""
    v = _scalar(v)
    ok = is_real(v) and not math.isnan(v) and (inf or math.isfinite(v))
    if ok:
        ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        low = f"{lo_name} = {lo:g}" if lo_name else f"{lo:g}"
        left = f"{low} {'<' if lo_open else '<='} " if lo != -math.inf else ""
        right = f" {'<' if hi_open else '<='} {hi:g}" if hi != math.inf else ""
        raise ValueError(f"{name} = {v!r} is out of range: allowed a real number "
                         f"{left}{name}{right}".rstrip())
    return float(v)


def integer(name, v, lo=None):
    """v as an int, or ValueError: an integer (or a real of integral
    value) >= lo."""
    v = _scalar(v)
    if not (is_integer(v) and (lo is None or v >= lo)):
        bound = f" >= {lo}" if lo is not None else ""
        raise ValueError(f"{name} = {v!r} is out of range: allowed an integer{bound}")
    return int(v)
