"""Parameters of a kinked rod (MODEL.md), validated."""
import math
import numbers
from dataclasses import dataclass, field

import numpy as np

# layout of the float array that the kernels receive
CHI, G, GAMMA, RHO, KAPPA_R, NKINKS = range(6)
KINK0 = 6  # then (position, angle) per kink


def check_real(name, value):
    """value as a float; ValueError unless it is a real number (numpy's
    included, bool and strings not: float() took "1" and True as 1.0)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number, got {value!r}")
    return float(value)


def _finite(name, value):
    v = check_real(name, value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def _check(name, value, ok, allowed):
    v = _finite(name, value)
    if not ok(v):
        raise ValueError(f"{name} = {v!r} is out of range: allowed {allowed}")
    return v


@dataclass(frozen=True)
class RodParameters:
    """Dimensionless parameters of MODEL.md.

    Parameters
    ----------
    chi : float
        Rotation rate zeta_perp omega L^4 / A, chi >= 0.
    alpha : float
        Exterior kink angle in radians, 0 <= alpha <= pi.
    l1 : float
        Kink position L1 / L, 0 < l1 < 1.
    G : float
        Net weight per length w L^3 / A along +z (any finite value).
    Gamma : float
        Twist-to-bend stiffness ratio C / A, Gamma > 0.
    rho : float
        Drag anisotropy zeta_par / zeta_perp, rho > 0.
    kappa_r : float
        Rotational drag zeta_r / (zeta_perp L^2), kappa_r >= 0.
    kinks : sequence of (position, angle), optional
        Several kinks; when given it replaces (l1, alpha), and `l1`, `alpha`
        then report the first kink.  Positions strictly increasing in (0, 1).
    """
    chi: float
    alpha: float = math.pi / 2
    l1: float = 2.0 / 3.0
    G: float = 0.0
    Gamma: float = 1.0
    rho: float = 0.5
    kappa_r: float = 0.0
    kinks: tuple = field(default=None)

    def __post_init__(self):
        put = lambda k, v: object.__setattr__(self, k, v)
        put("chi", _check("chi", self.chi, lambda v: v >= 0, "chi >= 0"))
        put("G", _finite("G", self.G))
        put("Gamma", _check("Gamma", self.Gamma, lambda v: v > 0, "Gamma > 0"))
        put("rho", _check("rho", self.rho, lambda v: v > 0, "rho > 0"))
        put("kappa_r", _check("kappa_r", self.kappa_r, lambda v: v >= 0, "kappa_r >= 0"))
        if self.kinks is None:
            kinks = ((self.l1, self.alpha),)
        else:
            try:
                kinks = tuple((a, b) for a, b in self.kinks)
            except (TypeError, ValueError):
                raise ValueError("kinks must be a sequence of (position, angle) pairs") from None
            if not kinks:
                raise ValueError("kinks must hold at least one (position, angle) pair")
        checked = []
        for i, (pos, ang) in enumerate(kinks):
            tag = "" if len(kinks) == 1 else f" of kink {i}"
            pname = "l1" if self.kinks is None else f"position{tag}"
            aname = "alpha" if self.kinks is None else f"angle{tag}"
            pos = _check(pname, pos, lambda v: 0 < v < 1, "0 < l1 < 1")
            ang = _check(aname, ang, lambda v: 0 <= v <= math.pi, "0 <= alpha <= pi (radians)")
            checked.append((pos, ang))
        if any(b[0] <= a[0] for a, b in zip(checked, checked[1:])):
            raise ValueError("kink positions must be strictly increasing")
        put("kinks", tuple(checked))
        put("l1", checked[0][0])
        put("alpha", checked[0][1])

    def replace(self, **changes):
        """A copy with some parameters changed (validated again)."""
        d = dict(chi=self.chi, G=self.G, Gamma=self.Gamma, rho=self.rho, kappa_r=self.kappa_r)
        if "alpha" in changes or "l1" in changes:
            if len(self.kinks) > 1:
                raise ValueError("alpha and l1 name the single kink; change kinks instead")
            d.update(alpha=changes.pop("alpha", self.alpha), l1=changes.pop("l1", self.l1))
        else:
            d["kinks"] = self.kinks
        d.update(changes)
        return RodParameters(**d)

    @property
    def breaks(self):
        """Segment ends [0, kink positions..., 1]."""
        return [0.0] + [k[0] for k in self.kinks] + [1.0]

    def as_array(self):
        """The float array that the numba kernels read (layout above)."""
        p = [self.chi, self.G, self.Gamma, self.rho, self.kappa_r, float(len(self.kinks))]
        for pos, ang in self.kinks:
            p += [pos, ang]
        return np.array(p, dtype=float)

    def rest_z_end(self):
        """z of the free end of the undeformed rod (the chi = 0 solution)."""
        return float(rest_end(self.kinks)[2])


def _rest_frames(kinks):
    """Tangent and director of every segment of the undeformed rod."""
    t = np.array([0.0, 0.0, 1.0])
    d = np.array([1.0, 0.0, 0.0])
    frames = [(t, d)]
    for _, a in kinks:
        c, s = math.cos(a), math.sin(a)
        t, d = c * t + s * d, -s * t + c * d
        frames.append((t, d))
    return frames


def rest_end(kinks):
    """Free-end position of the undeformed rod."""
    breaks = [0.0] + [k[0] for k in kinks] + [1.0]
    r = np.zeros(3)
    for (t, _), a, b in zip(_rest_frames(kinks), breaks[:-1], breaks[1:]):
        r = r + (b - a) * t
    return r


def degrees_as_given(angle):
    """`angle` (radians) in degrees, as short as names the same radians:
    30 deg came back from a file as 29.999999999999996 (campaign 17, S3).
    Only a round-off is dropped: a shorter value is returned only where
    it converts back to `angle` exactly; otherwise it is math.degrees."""
    deg = math.degrees(angle)
    for digits in range(1, 16):
        short = float(f"{deg:.{digits}g}")
        if math.radians(short) == angle:
            return short
    return deg
