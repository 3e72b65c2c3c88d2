"""Linear theory of MODEL.md (order chi, alpha = 90 deg, Gamma = 1, G = 0)."""
import numpy as np


def _check(chi, l1):
    from .parameters import _finite
    _finite("chi", chi)
    if not 0.0 < _finite("l1", l1) < 1.0:
        raise ValueError(f"l1 = {l1!r} is out of range: allowed 0 < l1 < 1 (the kink on the rod)")


def linear_y(s, chi, l1):
    """Transverse displacement y(s) to first order in chi.

    Parameters
    ----------
    s : array_like
        Arclength in [0, 1].
    chi, l1 : float
        Rotation rate and kink position.
    """
    _check(chi, l1)
    s = np.asarray(s, dtype=float)
    held = -(chi / 12.0) * s**2 * (3 * l1 - s) * (l1 - 1) ** 2
    free = chi * ((l1**2 / 6 - 3 * l1**3 / 4 + l1**4 - 49 * l1**5 / 120)
                  + l1**2 * s * (0.25 - l1 / 2 + 5 * l1**2 / 24) + s**2 * (l1 / 4 - 1 / 6)
                  + s**3 * (1 / 12 - l1 / 6) + s**4 * l1 / 24 - s**5 / 120)
    return np.where(s <= l1, held, free)


def linear_twist_held(chi, l1):
    """Twist density in the held leg to first order in chi: -chi (1 - l1)^3 / 3."""
    _check(chi, l1)
    return -chi * (1.0 - l1) ** 3 / 3.0
