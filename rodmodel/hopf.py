"""Hopf curves: where a steady state starts to whirl, in the (alpha, chi) plane.

A Hopf point of a sweep in alpha (`stability.hopf_along`) is one point of
a curve in (alpha, chi) along which a complex pair of growth rates sits
on the imaginary axis: g(alpha, chi) = Re lambda(alpha, chi) = 0, lambda
the pair followed by its frequency, on the sheet of states followed by
Newton from the neighbouring point.  The curve is continued by
pseudo-arclength in x = (alpha, log chi): the tangent is normal to the
gradient of g (forward differences), the predictor steps along it and the
corrector solves g = 0 along the gradient by secant.  It ends on the
box's bounds, where the pair turns real (its frequency falls below
FREQUENCY_MIN: it meets a fold curve, a Bogdanov-Takens point), or where
the sheet of states ends (Newton fails as the steps shrink below DS_MIN:
the curve meets the sheet's fold curve and turns back in the plane, which
a continuation in (alpha, chi) cannot follow).  The pair is the states'
scheme's own on their mesh, followed by inverse iteration from the last
point's (`stability._pair_at`, `rates.rate_near`): of order 2s for s
Gauss stages, 2 for box states.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from .model import observables
from .stability import COMPLEX_MIN, _NotFound, _pair_at, _stability_mesh

DS0, DS_MIN, DS_MAX = 0.05, 1e-4, 0.1  # steps in (alpha rad, log chi)
FD_STEP = 1e-6  # of the forward differences of g
XTOL = 1e-10  # of the corrector, along the gradient
MAX_CORRECTOR = 8
FREQUENCY_MIN = 1e-3  # a pair this slow is about to turn real
JUMP = 4.0  # a state that moved this many times more per step than the last: another sheet
MAX_STEPS = 400


@dataclass
class HopfCurve:
    """A Hopf curve: per point `alpha`, `chi`, `frequency` (|Im lambda| of
    the pair), `z_end`, `twist_held`, in order along it (the end below the
    seed in chi first); `seed` the
    (alpha, chi) it was continued from and `unstable_modes` the counts on
    either side there; `stop_reasons` of its two ends (first, last);
    `crossings` the (chi, alpha) where it crosses the other sweeps' chi,
    each located on the curve."""
    alpha: np.ndarray
    chi: np.ndarray
    frequency: np.ndarray
    z_end: np.ndarray
    twist_held: np.ndarray
    seed: tuple
    unstable_modes: tuple
    stop_reasons: tuple
    crossings: list = field(default_factory=list)


class _Rod:
    """g and the state at points x = (alpha, log chi) of one rod, mesh and
    scheme: Newton from the state of the last point, the pair the one
    nearest the last (in the complex plane: two pairs can share a
    frequency, the paper rod's -0.60 +- 0.85i and the crossing one at chi
    3072, alpha 123 deg)."""

    def __init__(self, params, mesh, scheme):
        self.params, self.mesh, self.scheme = params, mesh, scheme
        self.on = _stability_mesh(params, mesh)

    def at(self, x):
        return self.params.replace(alpha=float(x[0]), chi=math.exp(float(x[1])))

    def pair(self, x, Y, ref):
        """(Re lambda, lambda, state) at x from the state Y, lambda the rate
        of positive imaginary part nearest `ref`; None where Newton fails
        or no pair is there."""
        if not 0.0 < x[0] < math.pi:
            return None
        try:
            lam_c, Yx = _pair_at(self.at(x), self.scheme, self.mesh, Y, self.on, ref,
                                 "a curve point")
        except _NotFound:
            return None
        if lam_c.imag <= COMPLEX_MIN:
            return None
        return lam_c.real, lam_c, Yx

    def gradient(self, x, Y, ref, g0):
        out = np.empty(2)
        for i in range(2):
            xe = np.array(x, dtype=float)
            xe[i] += FD_STEP
            r = self.pair(xe, Y, ref)
            if r is None:
                return None
            out[i] = (r[0] - g0) / FD_STEP
        return out

    def correct(self, xp, n, Y, ref, slope, reach, r0=None):
        """g = 0 on the line xp + sigma n, |sigma| <= reach, by secant from
        sigma = 0 (the second guess from the slope of g along n; `r0` the
        `pair` at xp where it is known): (x, lambda, state) or None."""
        s0, r0 = 0.0, r0 if r0 is not None else self.pair(xp, Y, ref)
        if r0 is None:
            return None
        s1 = -r0[0] / slope
        for _ in range(MAX_CORRECTOR):
            if not abs(s1) <= reach:
                return None
            r1 = self.pair(xp + s1 * n, r0[2], ref)
            if r1 is None:
                return None
            if abs(s1 - s0) <= XTOL or r1[0] == 0.0:
                return xp + s1 * n, r1[1], r1[2]
            d = r1[0] - r0[0]
            if d == 0.0:
                return None
            s0, r0, s1 = s1, r1, s1 - r1[0] * (s1 - s0) / d
        return None

    def on_axis(self, x, free, Y, ref, reach):
        """g = 0 along the coordinate `free` through x, the other held
        (where the seed, a bound or another sweep's chi fixes it): `correct`
        along that axis with the slope of g there, from the state Y and the
        pair nearest `ref`, within `reach`; (x, lambda, state) or None."""
        r = self.pair(x, Y, ref)
        g = None if r is None else self.gradient(x, r[2], r[1], r[0])
        if g is None or g[free] == 0.0:
            return None
        n = np.zeros(2)
        n[free] = 1.0
        return self.correct(x, n, r[2], r[1], g[free], reach, r0=r)


def hopf_curve(params, mesh, scheme, alpha, chi, Y, frequency, counts, bounds,
               other_chi=(), progress=None):
    """The Hopf curve through a Hopf point (alpha, chi) of the rod `params`
    on `mesh` (`scheme`), Y the state there and `frequency` that of the
    pair (the point is corrected in alpha first, so a guess near one will
    do), `counts` the unstable counts on either side; continued both ways
    within `bounds` = ((alpha_lo, alpha_hi), (chi_lo, chi_hi)).  Where it
    crosses a chi of `other_chi` the crossing is located on it
    (`HopfCurve.crossings`).  `progress()` is called before every step (it
    may raise to stop)."""
    _check(mesh, alpha, chi, Y, frequency, bounds, other_chi)
    rod = _Rod(params, mesh, scheme)
    lo = np.array([bounds[0][0], math.log(bounds[1][0])])
    hi = np.array([bounds[0][1], math.log(bounds[1][1])])
    # (the point corrected in alpha at its chi: a seed located by bracketing
    # on the count is a Hopf point to its tolerance, one given by hand need
    # not be)
    start = rod.on_axis(np.array([alpha, math.log(chi)]), 0, Y, 1j * frequency, DS_MAX)
    if start is None:
        raise RuntimeError(f"no Hopf point of a pair near frequency {frequency:.4g} at "
                           f"alpha = {math.degrees(alpha):.8g} deg, chi = {chi:.8g}")
    alpha = float(start[0][0])
    halves, reasons, crossings = [], [], []
    for direction in (1.0, -1.0):
        pts, why = _walk(rod, start, direction, lo, hi, other_chi, crossings, progress)
        halves.append(pts)
        reasons.append(why)
    pts = halves[1][::-1] + [start] + halves[0]
    for c in other_chi:
        # (a curve that lands on a chi bound that is another sweep's chi
        # crosses it there: unrecorded, that sweep's Hopf point started
        # the same curve again; campaign 7)
        on = [float(x[0]) for x, _, _ in pts if abs(math.exp(x[1]) - c) <= 1e-9 * c
              and x is not start[0]]  # (the seed is no crossing of its own chi)
        if on and not any(cc == c for cc, _ in crossings):
            crossings.append((c, on[0]))
    alpha_, chi_, freq_, z, tw = [], [], [], [], []
    for x, lam, Yp in pts:
        obs = observables(rod.at(x), mesh, Yp)
        alpha_.append(x[0])
        chi_.append(math.exp(x[1]))
        freq_.append(abs(lam.imag))
        z.append(obs["z_end"])
        tw.append(obs["twist_held"])
    return HopfCurve(np.array(alpha_), np.array(chi_), np.array(freq_), np.array(z),
                     np.array(tw), (alpha, chi), tuple(counts), (reasons[1], reasons[0]),
                     sorted(crossings))


def _finite(x):
    try:
        return math.isfinite(float(x))
    except (TypeError, ValueError):
        return False


def _check(mesh, alpha, chi, Y, frequency, bounds, other_chi):
    """ValueError naming the argument of `hopf_curve` that is out of range
    (a seed outside the bounds gave a one-point curve, a chi bound of 0 a
    math domain error; campaign 7)."""
    from .model import ROD
    try:
        (a_lo, a_hi), (c_lo, c_hi) = bounds
    except (TypeError, ValueError):
        raise ValueError("bounds must be ((alpha_lo, alpha_hi), (chi_lo, chi_hi))") from None
    if not (_finite(a_lo) and _finite(a_hi) and 0.0 <= a_lo < a_hi <= math.pi):
        raise ValueError(f"bounds[0] = ({a_lo!r}, {a_hi!r}) is out of range: allowed "
                         f"0 <= alpha_lo < alpha_hi <= pi (radians)")
    if not (_finite(c_lo) and _finite(c_hi) and 0.0 < c_lo < c_hi):
        raise ValueError(f"bounds[1] = ({c_lo!r}, {c_hi!r}) is out of range: allowed "
                         f"0 < chi_lo < chi_hi, finite")
    if not (_finite(alpha) and a_lo <= alpha <= a_hi):
        raise ValueError(f"alpha = {alpha!r} is out of range: allowed within the bounds, "
                         f"{a_lo:g} <= alpha <= {a_hi:g} (radians)")
    if not (_finite(chi) and c_lo <= chi <= c_hi):
        raise ValueError(f"chi = {chi!r} is out of range: allowed within the bounds, "
                         f"{c_lo:g} <= chi <= {c_hi:g}")
    if not (_finite(frequency) and frequency > 0.0):
        raise ValueError(f"frequency = {frequency!r} is out of range: allowed > 0, finite")
    if any(not (_finite(c) and c > 0.0) for c in other_chi):
        raise ValueError(f"other_chi = {list(other_chi)!r} is out of range: allowed values "
                         f"> 0, finite")
    if np.shape(Y) != (mesh.nodes, ROD.n):
        raise ValueError(f"Y has shape {np.shape(Y)}: allowed ({mesh.nodes}, {ROD.n}), one "
                         f"row of the {ROD.n} unknowns per node of the mesh")


def _walk(rod, start, direction, lo, hi, other_chi, crossings, progress):
    """The points of one half of the curve from `start`, and why it ended."""
    x, lam, Y = start
    g = rod.gradient(x, Y, lam, lam.real)
    if g is None or not np.any(g):
        return [], "no gradient of Re lambda at the seed"
    t = np.array([-g[1], g[0]]) / np.hypot(*g)
    # (direction 1 is toward larger chi at the seed, so that the curve runs
    # from the end found below it to the one above)
    t *= direction * (1.0 if (t[1], t[0]) >= (0.0, 0.0) else -1.0)
    ds, moved, pts = DS0, None, []
    for _ in range(MAX_STEPS):
        if progress is not None:
            progress()
        xp = x + ds * t
        out = (xp < lo) | (xp > hi)
        if np.any(out):
            return _landed(pts, rod, x, lam, Y, t, xp, lo, hi, out)
        n = g / np.hypot(*g)
        r = rod.correct(xp, n, Y, lam, np.hypot(*g), ds)
        if r is not None and np.any((r[0] < lo) | (r[0] > hi)):
            # (corrected across a bound the prediction was inside of)
            out = (r[0] < lo) | (r[0] > hi)
            return _landed(pts, rod, x, lam, Y, t, r[0], lo, hi, out)
        if r is not None:
            step = float(np.max(np.abs(r[2] - Y))) / ds
            if moved is not None and step > JUMP * moved or \
                    abs(abs(r[1].imag) - abs(lam.imag)) > 0.3 * abs(lam.imag):
                r = None  # another sheet, or another pair
        g_new = None if r is None else rod.gradient(r[0], r[2], r[1], r[1].real)
        if g_new is None:
            ds *= 0.5
            if ds < DS_MIN:
                return pts, (f"the sheet of states ends near alpha = "
                             f"{math.degrees(x[0]):.6g} deg, chi = {math.exp(x[1]):.6g} "
                             f"(steps below {DS_MIN:g}: where a Hopf curve meets a fold "
                             f"curve)")
            continue
        x_new, lam_new, Y_new = r
        for c in other_chi:
            if (math.log(c) - x[1]) * (math.log(c) - x_new[1]) < 0.0:
                at = _on_chi(rod, math.log(c), x, x_new, lam, Y, Y_new)
                if at is not None:
                    crossings.append((c, at))
        moved = step
        t_new = np.array([-g_new[1], g_new[0]]) / np.hypot(*g_new)
        t = t_new if t_new @ t > 0 else -t_new
        x, lam, Y, g = x_new, lam_new, Y_new, g_new
        pts.append((x, lam, Y))
        if abs(lam.imag) < FREQUENCY_MIN:
            return pts, (f"the pair turns real (frequency {abs(lam.imag):.2g}) near alpha = "
                         f"{math.degrees(x[0]):.6g} deg, chi = {math.exp(x[1]):.6g}")
        ds = min(1.5 * ds, DS_MAX)
    return pts, f"the step budget ({MAX_STEPS})"


def _bound_reason(xp, lo, hi, out):
    i = int(np.argmax(out))
    v = lo[i] if xp[i] < lo[i] else hi[i]
    return (f"reached the bound alpha = {math.degrees(v):.6g} deg" if i == 0 else
            f"reached the bound chi = {math.exp(v):.6g}")


def _landed(pts, rod, x, lam, Y, t, xp, lo, hi, out):
    """The points of a half curve whose step from x along t (to xp) left
    the box, with its point on the bound (`_land`), and why it ended: on
    the bound, or short of it where no Hopf point was found there (the
    reason said it was reached where the curve stopped 4 deg short;
    campaign 7)."""
    landed = _land(rod, x, lam, Y, t, xp, lo, hi, out)
    if landed is not None:
        return pts + landed, _bound_reason(xp, lo, hi, out)
    i = int(np.argmax(out))
    v = lo[i] if xp[i] < lo[i] else hi[i]
    bound = f"alpha = {math.degrees(v):.6g} deg" if i == 0 else f"chi = {math.exp(v):.6g}"
    return pts, (f"stopped short of the bound {bound} near alpha = {math.degrees(x[0]):.6g} "
                 f"deg, chi = {math.exp(x[1]):.6g} (no Hopf point found on the bound from there)")


def _land(rod, x, lam, Y, t, xp, lo, hi, out):
    """The curve's point on the bound that the step from x along t (to xp)
    crossed: g = 0 along that bound, from where the tangent meets it ([]
    where x is on it already, None where none is found)."""
    i = int(np.argmax(out))
    v = lo[i] if xp[i] < lo[i] else hi[i]
    if abs(x[i] - v) <= 1e-12 * max(1.0, abs(v)):
        return []  # x is on it already (a seed on the bound)
    # (a tangent along the bound: the corrector crossed it, start at x)
    s = (v - x[i]) / t[i] if abs(t[i]) > 1e-12 else 0.0
    xb = x + min(max(s, -2.0 * DS_MAX), 2.0 * DS_MAX) * t
    xb[i] = v
    r = rod.on_axis(xb, 1 - i, Y, lam, DS_MAX)
    return None if r is None else [r]


def _on_chi(rod, u, x0, x1, lam, Y0, Y1):
    """alpha where the curve between its points x0 and x1 crosses log chi
    = u: g = 0 along alpha at that chi, from the chord's alpha."""
    w = (u - x0[1]) / (x1[1] - x0[1])
    xc = np.array([x0[0] + w * (x1[0] - x0[0]), u])
    r = rod.on_axis(xc, 0, (1.0 - w) * Y0 + w * Y1, lam, abs(x1[0] - x0[0]) + DS_MIN)
    return None if r is None else float(r[0][0])
