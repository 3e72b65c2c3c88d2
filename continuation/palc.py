"""Pseudo-arclength continuation (Keller) on the bordered staircase.

Unknowns x = (Y, lam) with lam the k free parameters, k - 1 extra scalar
equations g (none for a plain branch; the null-vector normalization for a
fold curve), inner product <a, b> = theta^2 mean(a_Y b_Y) + a_lam . b_lam.
From a point x0 with unit tangent t0 and step ds the predictor is
x0 + ds t0, and the corrector is Newton on::

    [ F_Y     F_lam  ] [dY  ]     [ F(Y, lam)          ]
    [ g_Y     g_lam  ] [dlam] = - [ g(Y, lam)          ]
    [ w t0_Y  t0_lam ]            [ <t0, x - x0> - ds  ]

with w = theta^2 / N: the staircase F_Y bordered by k columns and k rows,
solved by relax.StaircaseLU, which stays regular at folds where F_Y alone is
singular.  The new tangent solves the same bordered matrix with right-hand
side (0, ..., 0, 1), normalized; so <t0, t1> > 0 and the branch is followed
through folds without turning back.
"""
import math

import numpy as np

from relax import SingularMatrixError, StaircaseLU
from relax.mesh import BreaksError

from .branch import Branch, Fold
from .options import ContinuationOptions


class _Point:
    __slots__ = ("Y", "lam", "t", "det_sign", "iterations", "residual")

    def __init__(self, Y, lam, t, det_sign, iterations, residual):
        self.Y, self.lam, self.t = Y, lam, t
        self.det_sign, self.iterations, self.residual = det_sign, iterations, residual


def _weights(N, theta):
    return theta * theta / N


def _vdot(x, y):
    # einsum's own loop, not BLAS: a threaded BLAS dot on a loaded 2-core
    # machine was measured up to 7x slower than the whole corrector step
    return float(np.einsum("i,i->", x, y))


def _correction_norm(dY, dl, Y, lam):
    """RMS of dY scaled per component by max(1, max |Y_i|), and of dl by
    max(1, |lam|), added in quadrature."""
    # (array methods and _vdot: numpy's mean and function wrappers were a
    # twentieth of a coarse trace)
    q = (dY / np.maximum(np.abs(Y).max(axis=0), 1.0)).ravel()
    r = dl / np.maximum(np.abs(lam), 1.0)
    return math.sqrt(_vdot(q, q) / q.size + _vdot(r, r))


def _dot(a, b, w):
    return w * _vdot(a[0].ravel(), b[0].ravel()) + _vdot(a[1], b[1])


# an accepted step changes lam by at most this times dlam_max: the
# predictor aims at dlam_max, and the corrector's own change of lam, of
# second order in the step, would have every capped step rejected at 1
DLAM_SLACK = 1.1


def _rms(a):
    return math.sqrt(float(np.mean(np.square(a))))


def _normalize(t, w):
    nrm = math.sqrt(_dot(t, t, w))
    return (t[0] / nrm, t[1] / nrm)


def _fix(Y, k, i):
    """The constraint row lam_i = value."""
    e = np.zeros(k)
    e[i] = 1.0
    return (np.zeros_like(Y), e)


def correct(cp, Y, lam, row, target, opts, exact_tangent=False):
    """Newton on F(Y, lam) = 0, g(Y, lam) = 0 with one linear constraint.

    The constraint is ``w row_Y . Y + row_lam . lam = target`` with
    row = (row_Y, row_lam) in the weighted inner product.  Once a correction
    is below `opts.chord_below` the factorization is kept (chord steps): one
    more Newton step would cost a factorization to gain what the chord step
    gains anyway, since its contraction is of the size of that correction.
    Returns a `_Point` whose tangent solves the bordered matrix with that
    row, or None when Newton fails.  With `exact_tangent` the tangent is
    computed at the converged point itself rather than at the last
    linearization.
    """
    try:
        return _corrected(cp, Y, lam, row, target, opts, exact_tangent)
    except BreaksError:
        # (a trial that moves an interface past a neighbour or an end of the
        # domain has no point, as a corrector that fails has none; counted
        # for the stop reason of a branch that ends there)
        _OUT_OF_DOMAIN[0] += 1
        return None


# the correctors that met a mesh its interfaces cannot move to (`correct`)
_OUT_OF_DOMAIN = [0]


def _bordered(cp, Y, lam, C, D):
    """The bordered matrix of `cp` at (Y, lam), factored, its last row
    C[k-1], D[k-1] the caller's (the rows above are g's, written here):
    (lu, R, g), lu None where R or F_lam is not finite or it is singular."""
    k = cp.k
    R, Lb, S, T, Rb, Rl, g, GY, Gl = cp.linearize(Y, lam)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(Rl))):
        return None, R, g
    C[:k - 1] = GY
    D[:k - 1] = Gl
    try:
        return StaircaseLU(Lb, S, T, Rb, Rl, C, D, workspace=cp.workspace), R, g
    except SingularMatrixError:
        return None, R, g


def _unit_tangent(lu, shape, k, w):
    """The solution of the factored bordered matrix `lu` for the
    right-hand side (0, ..., 0, 1), normalized: the tangent normal to its
    last row, (state part of `shape`, k parameter components)."""
    N = int(np.prod(shape))
    e = np.zeros(N + k)
    e[-1] = 1.0
    tv = lu.solve(e)
    return _normalize((tv[:N].reshape(shape), tv[N:].copy()), w)


def _corrected(cp, Y, lam, row, target, opts, exact_tangent):
    N = Y.size
    k = cp.k
    w = _weights(N, opts.theta)
    Y = np.array(Y, dtype=float)
    lam = np.array(lam, dtype=float)
    shape = Y.shape
    C = np.empty((k, N))
    D = np.empty((k, k))
    C[k - 1] = w * row[0].ravel()
    D[k - 1] = row[1]
    prev = np.inf
    lu = None
    fresh = True
    rhs = np.empty(N + k)

    def factor(Y, lam):
        return _bordered(cp, Y, lam, C, D)

    for it in range(1, opts.max_corrector + 1):
        if fresh:
            lu, R, g = factor(Y, lam)
            if lu is None:
                return None
        else:
            R, g = cp.residual(Y, lam)
            if not np.all(np.isfinite(R)):
                return None
        rhs[:N] = -R
        rhs[N:N + k - 1] = -g
        rhs[N + k - 1] = -(_vdot(C[k - 1], Y.ravel()) + _vdot(row[1], lam) - target)
        d = lu.solve(rhs)
        dY = d[:N].reshape(shape)
        dl = d[N:]
        nrm = _correction_norm(dY, dl, Y, lam)
        if not math.isfinite(nrm):
            return None
        if it > 2 and nrm > 0.5 * prev:
            if fresh:
                return None
            fresh = True  # the chord stalls: linearize again
            continue
        prev = nrm
        Y = Y + dY
        lam = lam + dl
        fresh = nrm > opts.chord_below
        if nrm <= opts.xtol:
            R, g = cp.residual(Y, lam)
            rn = max(float(np.abs(R).max()), float(np.abs(g).max(initial=0.0)))
            if not math.isfinite(rn):
                return None  # the residual cannot be made here: not a solution
            if rn > opts.ftol * max(1.0, float(np.abs(Y).max())):
                continue
            if exact_tangent:
                lu, _, _ = factor(Y, lam)
                if lu is None:
                    return None
            return _Point(Y, lam, _unit_tangent(lu, shape, k, w), lu.inner_sign, it, rn)
    return None


def initial_point(cp, Y0, lam0, direction, opts, index=0):
    """Correct Y0 with lam_index fixed (the others free) and take the tangent
    whose lam_index component has the sign of `direction`.  Where that
    correction fails (at a fold of lam_index, F_Y is singular), correct
    along the normal to the tangent there instead (`_start_at_fold`)."""
    lam0 = np.atleast_1d(np.asarray(lam0, dtype=float))
    pt = correct(cp, Y0, lam0, _fix(Y0, cp.k, index), lam0[index], opts)
    if pt is None:
        return _start_at_fold(cp, Y0, lam0, direction, opts, index)
    if pt.t[1][index] * direction < 0:
        pt.t = (-pt.t[0], -pt.t[1])
    return pt


# a start whose unit tangent moves lam_index less than this is at a fold of
# it: `direction` cannot be the sign of that component there (a located
# fold's is 1e-10 or so, of either sign)
AT_FOLD = 1e-7
# ... and only a start this near a fold (in the same component, before and
# after its correction) is corrected normal to its tangent: elsewhere a
# failed correction at fixed lam means no solution near Y0 at lam0, and a
# start the corrector moved along the branch would not be at lam0
NEAR_FOLD = 1e-4


def _start_at_fold(cp, Y0, lam0, direction, opts, index):
    """The start corrected on the hyperplane through (Y0, lam0) normal to
    the tangent there, which the bordered matrix with a generic last row
    gives even where F_Y is singular; None where that fails too, or where
    the start is not near a fold of lam_index (NEAR_FOLD).  At a
    fold of lam_index both ways along the branch move it alike, so there
    `direction` +1 is the way along which the state grows (<t_Y, Y0> > 0),
    -1 the other."""
    N, k = Y0.size, cp.k
    w = _weights(N, opts.theta)
    # (a fixed last row, so that a start is reproducible; any row not
    # normal to the tangent serves)
    rng = np.random.default_rng(1)
    C, D = np.empty((k, N)), np.empty((k, k))
    C[k - 1] = w * rng.standard_normal(N)
    D[k - 1] = rng.standard_normal(k)
    try:
        lu = _bordered(cp, Y0, lam0, C, D)[0]
    except BreaksError:
        return None
    if lu is None:
        return None
    t = _unit_tangent(lu, Y0.shape, k, w)
    if not np.all(np.isfinite(t[0])) or not abs(t[1][index]) <= NEAR_FOLD:
        return None
    pt = correct(cp, Y0, lam0, t, w * _vdot(t[0].ravel(), Y0.ravel()) + _vdot(t[1], lam0), opts)
    if pt is None or not abs(pt.t[1][index]) <= NEAR_FOLD:
        return None
    sign = pt.t[1][index] if abs(pt.t[1][index]) > AT_FOLD else _vdot(pt.t[0].ravel(),
                                                                       pt.Y.ravel())
    if sign * direction < 0:
        pt.t = (-pt.t[0], -pt.t[1])
    return pt


def _step(cp, pt, ds, opts, w, bend=None):
    """Predictor and corrector from pt by ds: the point of the curve on
    the hyperplane through the tangent predictor, normal to the tangent.
    With `bend`, the curvature vector dt/ds from the last step
    (ContinuationOptions.bent_start), Newton starts ds^2/2 bend off the
    tangent predictor, nearer the curve: the same point, fewer
    iterations."""
    Yp = pt.Y + ds * pt.t[0]
    lp = pt.lam + ds * pt.t[1]
    target = _dot(pt.t, (Yp, lp), w)
    if bend is not None:
        q = 0.5 * ds * ds
        Yp = Yp + q * bend[0]
        lp = lp + q * bend[1]
    return correct(cp, Yp, lp, pt.t, target, opts)


# the share of the turn min_cos allows that a step is planned to take,
# from the curvature of the last one, with bent_start (steps grown past it
# were rejected by the tangent test: 119 of 846 on the way to chi = 1e5
# with spin drag)
TURN_SHARE = 0.8


def _bend(prev, new, step):
    """(d t_Y/ds, d t_lam/ds) between two consecutive points `step` apart."""
    if not step > 0:
        return None
    return ((new.t[0] - prev.t[0]) / step, (new.t[1] - prev.t[1]) / step)


def _land(cp, pt, i, bound, opts):
    """The point of the branch where lam_i = bound, from the tangent at pt."""
    sigma = (bound - pt.lam[i]) / pt.t[1][i]
    new = correct(cp, pt.Y + sigma * pt.t[0], pt.lam + sigma * pt.t[1], _fix(pt.Y, cp.k, i),
                  bound, opts)
    if new is not None:
        w = _weights(pt.Y.size, opts.theta)
        new.t = _normalize(new.t, w)
        if _dot(new.t, pt.t, w) < 0:
            new.t = (-new.t[0], -new.t[1])
    return new


def locate_turn(cp, a, b, opts, i=0):
    """The turning point in lam_i between points a and b, whose tangents'
    lam_i components have opposite signs (a fold, for a plain branch).

    Regula falsi (Illinois variant) on sigma, the distance along a's tangent:
    the point x(sigma) is corrected on the hyperplane <t_a, x - x_a> = sigma
    and g(sigma) = dlam_i/ds there, with the tangent oriented by t_a.  The
    tangents a and b carry come from the last linearization of their
    corrector, not from the points themselves; near a turn their small
    lam_i components can have the wrong sign (at a cusp, where both
    components vanish, this happens), so g is taken afresh at both ends,
    and if it does not change sign there the turn lies just outside: secant
    steps from the two ends go out to it until it is bracketed.
    Returns (point, converged).
    """
    w = _weights(a.Y.size, opts.theta)

    def at(s):
        Yp = a.Y + s * a.t[0]
        lp = a.lam + s * a.t[1]
        return correct(cp, Yp, lp, a.t, _dot(a.t, (Yp, lp), w), opts, exact_tangent=True)

    s0, s1 = 0.0, _dot(a.t, (b.Y - a.Y, b.lam - a.lam), w)
    p0, p1 = at(s0), at(s1)
    if p0 is None or p1 is None:
        return b, False
    g0, g1 = p0.t[1][i], p1.t[1][i]
    best = p1 if abs(g1) < abs(g0) else p0
    for _ in range(8):
        if abs(best.t[1][i]) <= opts.fold_tol:
            return best, True
        if g0 * g1 < 0:
            break
        if g1 == g0:
            return best, False
        # (s1, g1) the end nearer the turn: the secant goes beyond it
        if abs(g0) < abs(g1):
            s0, g0, s1, g1 = s1, g1, s0, g0
        s = s1 - g1 * (s1 - s0) / (g1 - g0)
        pt = at(s)
        if pt is None:
            return best, False
        s0, g0, s1, g1 = s1, g1, s, pt.t[1][i]
        best = pt
    else:
        return best, False
    side = 0
    for _ in range(60):
        s = s1 - g1 * (s1 - s0) / (g1 - g0)
        pt = at(s)
        if pt is None:
            return best, False
        g = pt.t[1][i]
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


def locate_fold(cp, a, b, opts):
    """The fold of a one-parameter branch between points a and b."""
    return locate_turn(cp, a, b, opts, 0)


def _bounds(opts, k):
    out = []
    for name in ("lam_min", "lam_max"):
        v = np.asarray(getattr(opts, name), dtype=float)
        if v.ndim and v.shape != (k,):
            raise ValueError(f"{name} = {getattr(opts, name)!r} is out of range: allowed a "
                             f"real number or {k} (one per variable)")
        out.append(np.broadcast_to(v, (k,)))
    return tuple(out)


START_SLACK = 1e-12  # relative


def _check_start(cp, Y0, lam0, direction, index, lo, hi):
    """ValueError naming the first of continuation's arguments out of
    range: a start outside the bounds was followed on outside them (or
    to the far bound, backwards)."""
    if direction not in (1, -1) or isinstance(direction, (bool, np.bool_)):
        raise ValueError(f"direction = {direction!r} is out of range: allowed +1 or -1")
    if not (isinstance(index, (int, np.integer)) and 0 <= index < cp.k) or \
            isinstance(index, (bool, np.bool_)):
        raise ValueError(f"index = {index!r} is out of range: allowed 0 <= index < {cp.k}")
    lam0 = np.atleast_1d(np.asarray(lam0, dtype=float))
    if lam0.shape != (cp.k,) or not np.all(np.isfinite(lam0)):
        raise ValueError(f"lam0 = {lam0.tolist()} is out of range: allowed {cp.k} finite "
                         f"number(s)")
    # (a start a round-off outside a bound, a value made by exp and log or
    # a located fold, lands on it at once as one on it does)
    slack = START_SLACK * np.maximum(1.0, np.maximum(np.abs(lo), np.abs(hi)))
    slack = np.where(np.isfinite(slack), slack, 0.0)
    if np.any(lam0 < lo - slack) or np.any(lam0 > hi + slack):
        exact = lambda v: ", ".join(repr(float(x)) for x in v)
        raise ValueError(f"lam0 = {exact(lam0)} is out of range: allowed within the bounds "
                         f"lam_min = {exact(lo)}, lam_max = {exact(hi)}")


def continuation(cp, Y0, lam0, options=None, direction=1, observe=None, profile_stride=0,
                 name="branch", progress=None, index=0):
    """Trace the solution curve of `cp` through (Y0, lam0).

    Parameters
    ----------
    cp : ContinuationProblem or any problem with the same interface
        (`k` free parameters, ``k - 1`` extra equations).
    Y0 : ndarray, shape (M, n)
        A solution, or a good guess, at lam0 (corrected first with lam_index
        fixed; at a fold of lam_index, where F_Y is singular and that
        fails, normal to the tangent instead: a located fold's state and
        value start a branch).
    lam0 : float or array of k floats
        Start values of the continuation variables.
    options : ContinuationOptions
        `lam_min`, `lam_max` may be scalars or one value per variable.
    direction : {+1, -1}
        Initial direction of lam_index; at a fold of lam_index, where both
        ways move it alike, +1 is the way along which the state grows
        (the tangent's state part has <t_Y, Y0> > 0) and -1 the other.
    observe : callable, optional
        ``observe(Y, p) -> dict`` of scalar observables stored per point.
    profile_stride : int
        Keep the node unknowns of every k-th point (0: first and last only).
    name : str
    progress : callable, optional
        Called with the parameter value(s) of each accepted point; True stops.
    index : int
        Which variable `direction` refers to.

    Returns
    -------
    Branch
        Turning points of every variable are in `folds` (their `component`
        says which variable turned).  Two folds within one step (near a
        cusp, with a step longer than their distance) change neither lam's
        direction nor the determinant's sign between the step's ends and
        are not seen: a smaller ds_max, or a larger theta, finds them.
    """
    opts = options or ContinuationOptions()
    k = cp.k
    lo, hi = _bounds(opts, k)
    _check_start(cp, Y0, lam0, direction, index, lo, hi)
    br = Branch(name=name, param_name=cp.name)
    pt = initial_point(cp, np.array(Y0, dtype=float), lam0, direction, opts, index)
    if pt is None:
        at = np.atleast_1d(cp.value_of(np.atleast_1d(lam0)))
        br.stop_reason = f"corrector failed at the start ({cp.name} = {_fmt(at)})"
        return br
    w = _weights(pt.Y.size, opts.theta)
    at_fold = abs(pt.t[1][index]) <= AT_FOLD
    s_total = 0.0
    first = pt
    farthest = 0.0
    _record(br, cp, pt, 0.0, observe, True)
    br.step_size.append(0.0)
    ds = min(opts.ds, opts.ds_max)
    steps = 0
    bend = None  # the curvature at pt, from the step that reached it
    turn_max = math.acos(opts.min_cos)
    while True:
        if steps >= opts.max_steps:
            br.stop_reason = f"step budget ({opts.max_steps} steps) used"
            break
        steps += 1
        out_before = _OUT_OF_DOMAIN[0]
        ds_try = ds
        ti = pt.t[1][index]
        if ti != 0 and math.isfinite(opts.dlam_max):
            ds_try = min(ds, opts.dlam_max / abs(ti))
        if bend is not None:
            kappa = math.sqrt(_dot(bend, bend, w))
            if kappa * ds_try > TURN_SHARE * turn_max:
                # (never above the step the dlam_max cap left, nor below ds_min)
                ds_try = min(ds_try, max(opts.ds_min, TURN_SHARE * turn_max / kappa))
        new = _step(cp, pt, ds_try, opts, w, bend)
        landed = None
        if new is not None:
            new, landed = _land_first(cp, pt, new, lo, hi, opts)
        ok = new is not None and _dot(pt.t, new.t, w) >= opts.min_cos
        turned_too_far = new is not None and not ok
        if ok and landed is None and ds_try > opts.ds_min and \
                abs(new.lam[index] - pt.lam[index]) > DLAM_SLACK * opts.dlam_max:
            # (the predictor's cap is not enough by a fold, where the
            # corrector moves lam by about ds^2 times the curvature: 5x
            # dlam_max on an S-curve): a smaller step, as for a failure,
            # down to ds_min, where the point is taken (a coarse ds_min
            # lost the branch past a fold)
            ok = False
        turns = {}
        if ok and landed is None:
            new, landed, turns = _turn_past_bound(cp, pt, new, ds_try, lo, hi, opts)
            ok = new is not None
        if not ok:
            br.steps_rejected += 1
            if ds_try <= opts.ds_min:
                if _OUT_OF_DOMAIN[0] > out_before:
                    why = "the step moves an interface out of the domain"
                elif turned_too_far:
                    why = (f"the tangent turns by more than "
                           f"{math.degrees(math.acos(opts.min_cos)):.3g} deg in one "
                           f"step (min_cos = {opts.min_cos:.12g})")
                else:
                    why = "corrector failed"
                br.stop_reason = (f"minimum step: {why} at {cp.name} = "
                                  f"{_fmt(np.atleast_1d(cp.value_of(pt.lam)))}")
                break
            ds = max(opts.ds_min, ds_try * opts.shrink)
            continue
        dx = (new.Y - pt.Y, new.lam - pt.lam)
        step = math.sqrt(_dot(dx, dx, w))
        s_total += step
        if hasattr(cp, "renormalize"):
            # problems with a normalization row may move it with the curve
            new.Y, tY = cp.renormalize(new.Y, new.t[0])
            new.t = _normalize((tY, new.t[1]), w)
        if at_fold:
            # (a start at a fold of lam_index: the sign of its tangent's lam
            # component and of its determinant are round-off, and the first
            # step's change of them is no fold)
            pt.det_sign = new.det_sign
        turned = [i for i in range(k) if new.t[1][i] * pt.t[1][i] < 0
                  and not (at_fold and i == index)]
        at_fold = False
        for i in turned:
            _fold(br, cp, pt, new, opts, observe, i, turns.get(i))
        if not turned and new.det_sign != pt.det_sign:
            br.indicator_mismatches.append(len(br.lam) - 1)
        _record(br, cp, new, s_total, observe, False, profile_stride)
        br.step_size.append(ds_try if landed is None else float("nan"))
        # (a step that turned at a bound is two pieces: no curvature)
        bend = (_bend(pt, new, step) if opts.bent_start and landed is None and not turns
                else None)
        pt = new
        if progress is not None and progress(_scalar(cp.value_of(pt.lam), k)):
            br.stop_reason = "stopped by the caller"
            break
        if landed is not None:
            i, bound = landed
            # (where lam_min = lam_max, the side the branch was heading to)
            up = pt.t[1][i] > 0 if lo[i] == hi[i] else bound == hi[i]
            side = "upper" if up else "lower"
            br.stop_reason = (f"reached the {side} bound {_name(cp, i)} = "
                              f"{np.atleast_1d(cp.value_of(pt.lam))[i]:.6g}")
            break
        # a closed curve (an isola, or a fold curve around a region) comes
        # back through its first point, heading the same way, its state
        # too: within this step's change of it (with a small theta the
        # weighted gap is lam's alone, and an S-curve passing its start
        # value of lam on another sheet, 30x the start's state away, was
        # taken for closed)
        gap = (pt.Y - first.Y, pt.lam - first.lam)
        d = math.sqrt(_dot(gap, gap, w))
        farthest = max(farthest, d)
        if d <= ds_try and farthest >= 4.0 * ds_try and _dot(pt.t, first.t, w) > 0 and \
                _rms(gap[0]) <= 2.0 * _rms(dx[0]):
            br.stop_reason = f"closed curve: back at the start after {len(br.lam) - 1} points"
            break
        if new.iterations <= 3:
            ds = min(opts.ds_max, ds * opts.grow)
        elif new.iterations >= 6:
            ds = max(opts.ds_min, ds_try * 0.7)
    if not br.state_index or br.state_index[-1] != len(br.lam) - 1:
        br.states.append(pt.Y)
        br.state_index.append(len(br.lam) - 1)
    br.last_state, br.last_tangent = pt.Y, pt.t
    br.last_lam = _scalar(pt.lam, k)
    return br


def _scalar(x, k):
    x = np.atleast_1d(x)
    return float(x[0]) if k == 1 else np.array(x, dtype=float)


def _fmt(values):
    return ", ".join(f"{v:.6g}" for v in values)


def _name(cp, i):
    names = getattr(cp, "names", None)
    return names[i] if names else cp.name


def _record(br, cp, pt, s, observe, first, stride=0):
    k = cp.k
    br.lam.append(_scalar(pt.lam, k))
    br.value.append(_scalar(cp.value_of(pt.lam), k))
    br.arclength.append(s)
    br.tangent_lam.append(_scalar(pt.t[1], k))
    br.det_sign.append(pt.det_sign)
    br.newton_iterations.append(pt.iterations)
    br.residual_norm.append(pt.residual)
    if observe is not None:
        for key, v in observe(pt.Y, cp.params(pt.lam)).items():
            br.values.setdefault(key, []).append(v)
    i = len(br.lam) - 1
    if first or (stride and i % stride == 0):
        br.states.append(pt.Y)
        br.state_index.append(i)


def _land_first(cp, pt, new, lo, hi, opts):
    """``(point, landed)``: `new` and None where the step from pt stays
    inside the bounds, else the landing on the bound the step meets first
    (by where along the chord each is crossed; one whose landing lies past
    another bound gives way to that one), and ``(i, bound)``; ``(None,
    None)`` where the landing fails or every landing lies past a bound.
    (Taking the first variable's bound ended a fold curve leaving across a
    corner of its box outside it.)"""
    crossed = []
    for i in range(cp.k):
        bound = hi[i] if pt.t[1][i] > 0 else lo[i]
        if math.isfinite(bound) and (new.lam[i] - bound) * pt.t[1][i] >= 0:
            d = new.lam[i] - pt.lam[i]
            crossed.append(((bound - pt.lam[i]) / d if d != 0 else 0.0, i, bound))
    if not crossed:
        return new, None
    crossed.sort()
    for _, i, bound in crossed:
        landing = _land(cp, pt, i, bound, opts)
        if landing is None:
            return None, None
        if not any(_past(landing.lam[j], lo[j], hi[j]) for j in range(cp.k) if j != i):
            return landing, (i, bound)
    return None, None  # (a shorter step sorts it out)


def _past(x, lo, hi):
    """Whether x lies outside [lo, hi] by more than round-off."""
    return x < lo - 1e-12 * max(1.0, abs(lo)) or x > hi + 1e-12 * max(1.0, abs(hi))


def _turn_past_bound(cp, pt, new, ds, lo, hi, opts):
    """A step that turns in lam_i just past a bound can come back short of
    it: neither point is past the bound, though the curve between them
    crossed it (a search in alpha at chi 7e-5 above a fold went round the
    fold 0.006 deg past its target and on to the other sheet, which it
    then took for the solution there).  Where the turn may reach the bound
    it is located, and where it lies past the bound the branch lands on
    the bound from pt instead.  A step that turns and ends past the other
    bound lands on that one, after the turn.

    Returns ``(point, landed, turns)``: `point` is None where the landing
    failed (the caller shrinks the step), `landed` is ``(i, bound)`` or
    None, and `turns` maps i to the ``(point, located)`` of a turn located
    here that the branch keeps (for `_fold`).
    """
    turns = {}
    for i in range(cp.k):
        ta, tb = pt.t[1][i], new.t[1][i]
        if ta * tb >= 0:
            continue
        behind = hi[i] if tb > 0 else lo[i]
        if math.isfinite(behind) and (new.lam[i] - behind) * tb > 0:
            # round the turn and back out past the bound it came from (a
            # second branch traced down from chi_max, 0.14 above its fold)
            landing = _land(cp, new, i, behind, opts)
            if landing is None or landing.t[1][i] * tb <= 0:
                return None, None, {}
            return landing, (i, behind), {}
        bound = hi[i] if ta > 0 else lo[i]
        if not math.isfinite(bound):
            continue
        # the turn's lam_i with dlam_i/ds linear between the two points,
        # twice over: short of the bound even so, it is a fold of the branch
        reach = ds * ta * ta / (2.0 * (ta - tb))
        if (pt.lam[i] + 2.0 * reach - bound) * ta < 0:
            continue
        f, located = turns[i] = locate_turn(cp, pt, new, opts, i)
        if (f.lam[i] - bound) * ta < 0:
            continue
        landing = _land(cp, pt, i, bound, opts)
        if landing is None or landing.t[1][i] * ta <= 0:
            return None, None, {}
        return landing, (i, bound), {}
    return new, None, turns


def _fold(br, cp, a, b, opts, observe, i, turn=None):
    det_changed = a.det_sign != b.det_sign
    if turn is not None:  # located already (`_turn_past_bound`)
        f, located = turn
    elif opts.locate_folds:
        f, located = locate_turn(cp, a, b, opts, i)
    else:
        f, located = (a if abs(a.t[1][i]) < abs(b.t[1][i]) else b), False
    vals = observe(f.Y, cp.params(f.lam)) if observe is not None else {}
    value = np.atleast_1d(cp.value_of(f.lam))
    br.folds.append(Fold(_scalar(f.lam, cp.k), float(value[i]), vals, f.Y, len(br.lam) - 1,
                         abs(float(f.t[1][i])), det_changed, located, component=i,
                         point=value.copy(), tangent=(f.t[0], f.t[1].copy())))
