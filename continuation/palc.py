"""Pseudo-arclength continuation (Keller) on the bordered staircase.

Unknowns x = (Y, lam), inner product <a, b> = theta^2 mean(a_Y b_Y) + a_lam b_lam.
From a point x0 with unit tangent t0 and step ds the predictor is
x0 + ds t0, and the corrector is Newton on::

    [ F_Y    F_lam ] [dY  ]     [ F(Y, lam)                  ]
    [ w t0_Y t0_lam] [dlam] = - [ <t0, x - x0> - ds          ]

with w = theta^2 / N: the staircase F_Y bordered by one column and one
row, solved by relax.StaircaseLU, which stays regular at folds where F_Y
alone is singular.  The new tangent solves the same bordered matrix with
right-hand side (0, 1), normalized; its sign makes <t0, t1> > 0, so the
branch is followed through folds without turning back.
"""
import math

import numpy as np

from relax import SingularMatrixError, StaircaseLU

from .branch import Branch, Fold
from .options import ContinuationOptions


class _Point:
    __slots__ = ("Y", "lam", "t", "det_sign", "iterations", "residual")

    def __init__(self, Y, lam, t, det_sign, iterations, residual):
        self.Y, self.lam, self.t = Y, lam, t
        self.det_sign, self.iterations, self.residual = det_sign, iterations, residual


def _weights(N, theta):
    return theta * theta / N


def _dot(a, b, w):
    return w * float(a[0].ravel() @ b[0].ravel()) + a[1] * b[1]


def _normalize(t, w):
    nrm = math.sqrt(_dot(t, t, w))
    return (t[0] / nrm, t[1] / nrm)


def correct(cp, Y, lam, row, target, opts, exact_tangent=False):
    """Newton on F(Y, lam) = 0 with one linear constraint.

    The constraint is ``w row_Y . Y + row_lam lam = target`` with
    row = (row_Y, row_lam) in the weighted inner product.  Once a correction
    is below `opts.chord_below` the factorization is kept (chord steps): one
    more Newton step would cost a factorization to gain what the chord step
    gains anyway, since its contraction is of the size of that correction.
    Returns a `_Point` whose tangent solves the bordered matrix with that
    row, or None when Newton fails.  With `exact_tangent` the tangent is
    computed at the converged point itself rather than at the last
    linearization.
    """
    N = Y.size
    w = _weights(N, opts.theta)
    cY = (w * row[0]).reshape(1, N)
    clam = np.array([[row[1]]])
    Y = np.array(Y, dtype=float)
    shape = Y.shape
    prev = np.inf
    lu = None
    fresh = True
    rhs = np.empty(N + 1)
    for it in range(1, opts.max_corrector + 1):
        if fresh:
            R, Lb, S, T, Rb, Rl = cp.linearize(Y, lam)
            if not (np.all(np.isfinite(R)) and np.all(np.isfinite(Rl))):
                return None
            try:
                lu = StaircaseLU(Lb, S, T, Rb, Rl.reshape(N, 1), cY, clam,
                                 workspace=cp.workspace)
            except SingularMatrixError:
                return None
        else:
            R = cp.residual(Y, lam)
            if not np.all(np.isfinite(R)):
                return None
        g = float(cY[0] @ Y.ravel()) + row[1] * lam - target
        rhs[:N] = -R
        rhs[N] = -g
        d = lu.solve(rhs)
        dY = d[:N].reshape(shape)
        scale = np.maximum(1.0, np.max(np.abs(Y), axis=0))
        nrm = math.sqrt(float(np.mean((dY / scale) ** 2)) + (d[N] / max(1.0, abs(lam))) ** 2)
        if not math.isfinite(nrm):
            return None
        if it > 2 and nrm > 0.5 * prev:
            if fresh:
                return None
            fresh = True  # the chord stalls: linearize again
            continue
        prev = nrm
        Y = Y + dY
        lam = lam + float(d[N])
        fresh = nrm > opts.chord_below
        if nrm <= opts.xtol:
            R = cp.residual(Y, lam)
            rn = float(np.max(np.abs(R)))
            if rn > opts.ftol * float(np.max(np.maximum(1.0, np.max(np.abs(Y), axis=0)))):
                continue
            if exact_tangent:
                _, Lb, S, T, Rb, Rl = cp.linearize(Y, lam)
                try:
                    lu = StaircaseLU(Lb, S, T, Rb, Rl.reshape(N, 1), cY, clam,
                                     workspace=cp.workspace)
                except SingularMatrixError:
                    return None
            e = np.zeros(N + 1)
            e[N] = 1.0
            tv = lu.solve(e)
            t = _normalize((tv[:N].reshape(shape), float(tv[N])), w)
            return _Point(Y, lam, t, lu.inner_sign, it, rn)
    return None


def initial_point(cp, Y0, lam0, direction, opts):
    """Correct Y0 at fixed lam0 and take the tangent pointing to `direction` in lam."""
    pt = correct(cp, Y0, lam0, (np.zeros_like(Y0), 1.0), lam0, opts)
    if pt is None:
        return None
    if pt.t[1] * direction < 0:
        pt.t = (-pt.t[0], -pt.t[1])
    return pt


def _step(cp, pt, ds, opts, w):
    """Predictor and corrector from pt by ds."""
    Yp = pt.Y + ds * pt.t[0]
    lp = pt.lam + ds * pt.t[1]
    target = _dot(pt.t, (Yp, lp), w)
    return correct(cp, Yp, lp, pt.t, target, opts)


def _land(cp, pt, bound, opts):
    """The point of the branch at lam = bound, from the secant through pt."""
    sigma = (bound - pt.lam) / pt.t[1]
    new = correct(cp, pt.Y + sigma * pt.t[0], bound, (np.zeros_like(pt.Y), 1.0), bound, opts)
    if new is not None:
        w = _weights(pt.Y.size, opts.theta)
        new.t = _normalize(new.t, w)
        if _dot(new.t, pt.t, w) < 0:
            new.t = (-new.t[0], -new.t[1])
    return new


def locate_fold(cp, a, b, opts):
    """The fold between points a and b (tangent lam-components of opposite sign).

    Regula falsi (Illinois variant) on sigma, the distance along a's tangent:
    the point x(sigma) is corrected on the hyperplane <t_a, x - x_a> = sigma
    and g(sigma) = dlam/ds there, with the tangent oriented by t_a.  Returns
    (point, converged).
    """
    w = _weights(a.Y.size, opts.theta)
    s0, g0 = 0.0, a.t[1]
    s1 = _dot(a.t, (b.Y - a.Y, b.lam - a.lam), w)
    g1 = b.t[1] if _dot(a.t, b.t, w) > 0 else -b.t[1]
    best, side = b, 0
    for _ in range(60):
        s = s1 - g1 * (s1 - s0) / (g1 - g0)
        Yp = a.Y + s * a.t[0]
        lp = a.lam + s * a.t[1]
        pt = correct(cp, Yp, lp, a.t, _dot(a.t, (Yp, lp), w), opts, exact_tangent=True)
        if pt is None:
            return best, False
        g = pt.t[1]
        best = pt
        if abs(g) <= opts.fold_tol or abs(s1 - s0) <= 1e-15 * max(1.0, abs(s)):
            return pt, True
        if g * g1 < 0:
            s0, g0 = s1, g1
            side = 0
        elif side == 1:
            g0 *= 0.5
        else:
            side = 1
        s1, g1 = s, g
    return best, False


def continuation(cp, Y0, lam0, options=None, direction=1, observe=None, profile_stride=0,
                 name="branch", progress=None):
    """Trace the branch of `cp` through (Y0, lam0) in the direction of lam.

    Parameters
    ----------
    cp : ContinuationProblem
    Y0 : ndarray, shape (M, n)
        A solution, or a good guess, at lam0 (corrected first at fixed lam0).
    lam0 : float
        Start value of the continuation variable.
    options : ContinuationOptions
    direction : {+1, -1}
        Initial direction of lam.
    observe : callable, optional
        ``observe(Y, p) -> dict`` of scalar observables stored per point.
    profile_stride : int
        Keep the node unknowns of every k-th point (0: first and last only).
    name : str
    progress : callable, optional
        Called with the parameter value of each accepted point; True stops.

    Returns
    -------
    Branch
    """
    opts = options or ContinuationOptions()
    br = Branch(name=name, param_name=cp.name)
    pt = initial_point(cp, np.array(Y0, dtype=float), lam0, direction, opts)
    if pt is None:
        br.stop_reason = f"corrector failed at the start ({cp.name} = {cp.value_of(lam0):.6g})"
        return br
    w = _weights(pt.Y.size, opts.theta)
    s_total = 0.0
    _record(br, cp, pt, 0.0, observe, True)
    ds = opts.ds
    steps = 0
    while True:
        if steps >= opts.max_steps:
            br.stop_reason = f"step budget ({opts.max_steps} steps) used"
            break
        steps += 1
        bound = opts.lam_max if pt.t[1] > 0 else opts.lam_min
        ds_try = min(ds, opts.dlam_max / abs(pt.t[1])) if pt.t[1] != 0 else ds
        new = _step(cp, pt, ds_try, opts, w)
        landed = False
        if new is not None and (new.lam - bound) * pt.t[1] >= 0:
            new = _land(cp, pt, bound, opts)
            landed = new is not None
        ok = new is not None and _dot(pt.t, new.t, w) >= opts.min_cos
        if not ok:
            br.steps_rejected += 1
            if ds <= opts.ds_min:
                at = cp.value_of(pt.lam)
                br.stop_reason = (f"minimum step: corrector failed at {cp.name} = {at:.6g}")
                break
            ds = max(opts.ds_min, ds_try * opts.shrink)
            continue
        ds_taken = math.sqrt(_dot((new.Y - pt.Y, new.lam - pt.lam),
                                  (new.Y - pt.Y, new.lam - pt.lam), w))
        s_total += ds_taken
        if new.t[1] * pt.t[1] < 0:
            _fold(br, cp, pt, new, opts, observe)
        elif new.det_sign != pt.det_sign:
            br.indicator_mismatches.append(len(br.lam) - 1)
        _record(br, cp, new, s_total, observe, False, profile_stride)
        pt = new
        if progress is not None and progress(cp.value_of(pt.lam)):
            br.stop_reason = "stopped by the caller"
            break
        if landed:
            side = "upper" if bound == opts.lam_max else "lower"
            br.stop_reason = f"reached the {side} bound {cp.name} = {cp.value_of(bound):.6g}"
            break
        if new.iterations <= 3:
            ds = min(opts.ds_max, ds * opts.grow)
        elif new.iterations >= 6:
            ds = max(opts.ds_min, ds * 0.7)
    if not br.state_index or br.state_index[-1] != len(br.lam) - 1:
        br.states.append(pt.Y)
        br.state_index.append(len(br.lam) - 1)
    br.last_state, br.last_tangent = pt.Y, pt.t
    br.last_lam = pt.lam
    return br


def _record(br, cp, pt, s, observe, first, stride=0):
    br.lam.append(pt.lam)
    br.value.append(cp.value_of(pt.lam))
    br.arclength.append(s)
    br.tangent_lam.append(pt.t[1])
    br.det_sign.append(pt.det_sign)
    br.newton_iterations.append(pt.iterations)
    br.residual_norm.append(pt.residual)
    if observe is not None:
        for k, v in observe(pt.Y, cp.params(pt.lam)).items():
            br.values.setdefault(k, []).append(v)
    i = len(br.lam) - 1
    if first or (stride and i % stride == 0):
        br.states.append(pt.Y)
        br.state_index.append(i)


def _fold(br, cp, a, b, opts, observe):
    det_changed = a.det_sign != b.det_sign
    if opts.locate_folds:
        f, located = locate_fold(cp, a, b, opts)
    else:
        f, located = (a if abs(a.t[1]) < abs(b.t[1]) else b), False
    vals = observe(f.Y, cp.params(f.lam)) if observe is not None else {}
    br.folds.append(Fold(f.lam, cp.value_of(f.lam), vals, f.Y, len(br.lam) - 1, abs(f.t[1]),
                         det_changed, located))
