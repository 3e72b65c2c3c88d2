"""Argument checks that name the argument and its allowed range (a bad
value should fail before any work, not as a solve that did not converge)."""
import math
import numbers

import numpy as np


def is_real(v):
    return isinstance(v, numbers.Real) and not isinstance(v, (bool, np.bool_))


def is_integer(v):
    return isinstance(v, numbers.Integral) and not isinstance(v, (bool, np.bool_))


def real(name, v, lo=-math.inf, hi=math.inf, lo_open=False, hi_open=False, inf=False):
    """v as a float, or ValueError: a real number in the interval
    (lo, hi) with ends open or closed as asked; +-inf only with `inf`."""
    ok = is_real(v) and not math.isnan(v) and (inf or math.isfinite(v))
    if ok:
        ok = (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        left = f"{lo:g} {'<' if lo_open else '<='} " if lo != -math.inf else ""
        right = f" {'<' if hi_open else '<='} {hi:g}" if hi != math.inf else ""
        raise ValueError(f"{name} = {v!r} is out of range: allowed a real number "
                         f"{left}{name}{right}".rstrip())
    return float(v)


def integer(name, v, lo=None):
    """v as an int, or ValueError: an integer >= lo."""
    if not (is_integer(v) and (lo is None or v >= lo)):
        bound = f" >= {lo}" if lo is not None else ""
        raise ValueError(f"{name} = {v!r} is out of range: allowed an integer{bound}")
    return int(v)
