"""Error estimates of located folds and cusps, from the mesh with every
interval halved.

A fold of a trace in chi (at fixed alpha) is solved again on the halved
mesh as a point of the extended system F = 0, F_Y V = 0, <ell, V> = 1 with
alpha fixed (`continuation.codim2`), started from the fold state and null
vector interpolated onto that mesh (where Newton fails from there, by
continuation of the branch on that mesh from a nearby point of it,
`_fold_by_continuation`).  A cusp is located again by continuing
the fold curve on the halved mesh through a small box around it.  For a
scheme of order p the estimated error of a value q is
|q_N - q_2N| 2^p / (2^p - 1), as for `solve(error_estimate=True)`; for the
box scheme the Richardson value q_2N + (q_2N - q_N) / 3 is given too.
"""
import math
from dataclasses import dataclass, replace

import numpy as np

from continuation import ContinuationProblem, continuation
from continuation.codim2 import FoldProblem
from continuation.palc import _fix, _weights, correct

from .model import carried
from .phase import _cusps, _tol, crossings, fold_problem
from .solve import ConvergenceError, halved_mesh_estimate
from .trace import default_options


@dataclass
class Estimate:
    """A located value on mesh N, the same on mesh 2N, and the error of the
    first estimated from the two (absolute, per key)."""
    coarse: dict
    fine: dict
    error: dict
    richardson: dict = None


def _estimate(coarse, fine, scheme):
    return Estimate(dict(coarse), dict(fine), *halved_mesh_estimate(coarse, fine, scheme))


def _fold_on_halved(params, mesh, state, null, lam, fixed, scheme, what, options=None):
    """The fold of the extended system on the halved mesh, from `state`
    and null vector `null` on `mesh` interpolated, with parameter `fixed`
    (0: alpha, 1: log chi) held at its value in `lam`: (problem, point);
    ConvergenceError naming `what` when Newton fails there."""
    fine = mesh.refined(2)
    fp = fold_problem(params, fine, scheme=scheme)
    opts = options or default_options()
    # the state by its scheme's interpolant first: from the linear one, 8.8
    # off it on gauss4/10, a well resolved fold was not found (l1 0.5, G 20,
    # chi 5169: 0.02 off on the halved mesh, found in 4 steps from the
    # scheme's)
    guesses = carried(fp.params(lam), mesh, state, scheme, fine)
    V = mesh.transfer(null, fine)
    for Y in guesses:
        Z, fp.ell = FoldProblem.start(Y, V)
        pt = correct(fp, Z, lam, _fix(Z, 2, fixed), lam[fixed], opts)
        if pt is not None:
            return fp, pt
    for Y in guesses:
        pt = _fold_by_continuation(fp, Y, V, lam, fixed, opts)
        if pt is not None:
            return fp, pt
    raise ConvergenceError(f"{what} was not found on the halved mesh ({fine.nodes} nodes)")


# the window of the free parameter (log chi, or alpha in radians) around
# the fold in which `_fold_by_continuation` looks for it: far wider than
# the fold's move between meshes where the estimate means anything (2e-4
# in log chi at most for the soft-twist folds it was made for)
FOLD_WINDOW = 0.05
# ... and the steps it may take there: along a rod turning about z the
# parameter hardly moves (the end at 59.83 deg of the paper's gravity rod
# with Gamma 0.15, gauss3/20 at chi 1e4: 100 steps of at most 0.1 moved
# alpha from 1.04728 to 1.04423, 3e-5 short of the fold; 114 of at most 0.5
# reach it)
FOLD_STEPS = 400


def _fold_by_continuation(fp, Y, V, lam, fixed, opts):
    """The fold of `fp` (on the halved mesh) near the state Y with null
    vector V, located by continuation of the plain branch there in the free
    parameter (the one not `fixed`), then solved exactly as a point of the
    extended system from the located fold; the point, or None.

    Where the rod's twist is soft (Gamma 0.12 to 0.18) the steady states
    near a fold of the second branch are nearly the same rod turned about
    z (drag and weight are symmetric about z; only the clamp of d1 and the
    weak twist stiffness are not): chi changes by 0.15 % over 12 deg of
    turn, so the two meshes' fold states are the same rod turned 12 to 26
    deg apart (gauss2/10, gauss2/14, gauss3/8, their chi 2e-4 apart,
    relative, at most), while Newton on the extended system converges
    from the halved mesh's fold turned by 5 to 12 deg at most, and so from
    no carried guess.  The plain branch is followed there by a bordered
    corrector, regular through the fold, so from any point near it."""
    free = 1 - fixed
    cp = ContinuationProblem(fp.system, fp.params(lam), fp.indices[free], log=fp.logs[free],
                             name=fp.names[free])
    lam0 = lam[free:free + 1]
    # onto the branch across the hyperplane through Y normal to V, where it
    # crosses at an angle (at a fixed parameter the Jacobian is nearly
    # singular there, and on the wrong side of the fold there is no state)
    w = _weights(Y.size, opts.theta)
    a = correct(cp, Y, lam0, (V, np.zeros(1)), w * float(np.sum(V * Y)), opts)
    if a is None:
        return None
    lo = min(float(lam0[0]), float(a.lam[0])) - FOLD_WINDOW
    hi = max(float(lam0[0]), float(a.lam[0])) + FOLD_WINDOW
    o = replace(opts, ds=0.02, ds_max=0.5, dlam_max=FOLD_WINDOW / 4, lam_min=lo, lam_max=hi,
                max_steps=FOLD_STEPS)
    # down first: from either side of a fold where chi is least (as the
    # second branch's, traced down from chi_max) that way leads to it.  Of
    # a fold where it is most the other way does, after the first run has
    # ended on the window's bound (14 to 20 points for these folds)
    for direction in (-1, 1):
        br = continuation(cp, a.Y, a.lam, o, direction=direction, name="fold refinement",
                          progress=_stop_when_turned(cp.value_of(a.lam), direction))
        found = [f for f in br.folds if f.located]
        if not found:
            continue
        f = min(found, key=lambda f: abs(f.lam - float(lam0[0])))
        Z, fp.ell = FoldProblem.start(f.state, f.tangent[0])
        at = np.array(lam, dtype=float)
        at[free] = f.lam
        pt = correct(fp, Z, at, _fix(Z, 2, fixed), at[fixed], opts)
        if pt is not None:
            return pt
    return None


def fold_estimate(params, mesh, fold, scheme, options=None):
    """Error estimate of a fold (chi and z_end) of a trace in chi at
    ``params.alpha`` on `mesh`; raises ConvergenceError when the fold cannot
    be found on the halved mesh."""
    fp, pt = _fold_on_halved(params, mesh, fold.state, fold.tangent[0],
                             np.array([params.alpha, fold.lam]), 0, scheme,
                             f"the fold at chi = {fold.value:.6g}", options)
    chi = float(fp.value_of(pt.lam)[1])
    return _estimate(dict(chi=fold.value, z_end=fold.values["z_end"]),
                     dict(chi=chi, z_end=float(pt.Y[-1, 2])), scheme)


def _stop_when_turned(start, direction):
    """A progress callable that stops a continuation at the first point
    past a turn of its parameter (the turn is located by then): beyond a
    fold as flat as those of `_fold_by_continuation` the way to the
    window's bound took 30 more points, most of the estimate's time."""
    last = [start]

    def stop(value):
        back = (value - last[0]) * direction < 0
        last[0] = value
        return back
    return stop


def cusp_estimate(params, curve, cusp, scheme="box", box=(math.radians(2.0), 0.1),
                  fold_tol=None):
    """Error estimate of a cusp (alpha, chi, z_end) of the fold curve
    `curve` (a `phase.FoldCurve` on `curve.problem`'s mesh): the curve is
    continued on the halved mesh from its stored point nearest the cusp
    through a box of half-widths `box` (alpha in radians, log chi) around
    it, and the cusp located there again (to `fold_tol`, default that of
    `default_options`)."""
    mesh = curve.problem.system.mesh
    fine = mesh.refined(2)
    a_c, chi_c = float(cusp.point[0]), float(cusp.point[1])
    z_c = float(cusp.state[-1, 2])
    # start a few stored points away, so that the cusp is passed, not started on
    lams = np.array([lam for _, lam in curve.points])
    d = np.hypot((lams[:, 0] - a_c) / box[0], (lams[:, 1] - math.log(chi_c)) / box[1])
    inside = np.nonzero(d < 0.5)[0]
    i = int(inside[np.argmax(d[inside])]) if len(inside) else int(np.argmin(d))
    Zc, lam0 = curve.points[i]
    n = curve.problem.n
    fp = fold_problem(params.replace(alpha=float(lam0[0])), fine, scheme=scheme)
    opts = replace(default_options(dlam_max=0.02, **_tol(fold_tol)), ds=0.02, ds_max=0.1,
                   lam_min=[a_c - box[0], math.log(chi_c) - box[1]],
                   lam_max=[a_c + box[0], math.log(chi_c) + box[1]])
    # towards the cusp first: alpha is monotone on the way there (the cusp
    # is its turning point), and the other way only leaves the box
    toward = 1 if a_c >= float(lam0[0]) else -1
    found = []
    for Y in carried(fp.params(lam0), mesh, Zc[:, :n], scheme, fine):
        Z0, fp.ell = FoldProblem.start(Y, mesh.transfer(Zc[:, n:], fine))
        for direction in (toward, -toward):
            br = continuation(fp, Z0, np.array(lam0, dtype=float), opts, direction=direction,
                              name="cusp refinement")
            found += _cusps(br.folds)
            if found:
                break
        if found:
            break
    if not found:
        raise ConvergenceError(f"the cusp at alpha = {math.degrees(a_c):.6g} deg, "
                               f"chi = {chi_c:.6g} was not found again on the halved mesh")
    c = min(found, key=lambda f: abs(f.point[0] - a_c) + abs(math.log(f.point[1] / chi_c)))
    return _estimate(dict(alpha=a_c, chi=chi_c, z_end=z_c),
                     dict(alpha=float(c.point[0]), chi=float(c.point[1]),
                          z_end=float(c.state[-1, 2])), scheme)


def crossing_estimates(params, curve, chi, scheme="box"):
    """Error estimates of the folds where the fold curve `curve` meets
    `chi` (alpha and z_end; the ends of the bistable range there), each
    solved again on the halved mesh with chi fixed, from its state and
    null vector interpolated: (estimates, failures).  An end not found
    there keeps its values with nan errors (`unestimated`), and its
    ConvergenceError's message is in `failures`: one such end had dropped
    the other's estimate and both ends' values from the file."""
    mesh = curve.problem.system.mesh
    n = curve.problem.n
    ests, failures = [], []
    for a, c, z, Z in crossings(curve, 1, chi):
        what = f"the fold at alpha = {math.degrees(a):.6g} deg, chi = {chi:.6g}"
        try:
            ests.append(chi_fold_estimate(params, mesh, chi, (a, z, Z[:, :n], Z[:, n:]), scheme,
                                          what))
        except ConvergenceError as e:
            ests.append(unestimated(dict(alpha=a, z_end=z)))
            failures.append(str(e))
    return ests, failures


def unestimated(coarse):
    """An `Estimate` of the values `coarse` that could not be made: nan
    where the halved mesh's values and the errors would be."""
    nan = {k: math.nan for k in coarse}
    return Estimate(dict(coarse), dict(nan), dict(nan))


def chi_fold_estimate(params, mesh, chi, fold, scheme="box", what=None):
    """Error estimate of a fold in alpha at fixed `chi` on `mesh` (alpha and
    z_end; `fold`: its alpha, z_end, state and null vector), solved again
    on the halved mesh with chi fixed; raises ConvergenceError naming
    `what` when it is not found there."""
    alpha, z_end, state, null = fold
    what = what or (f"the fold of the sweep at chi = {chi:.6g}, alpha = "
                    f"{math.degrees(alpha):.6g} deg")
    fp, pt = _fold_on_halved(params, mesh, state, null, np.array([alpha, math.log(chi)]), 1,
                             scheme, what)
    return _estimate(dict(alpha=alpha, z_end=z_end),
                     dict(alpha=float(fp.value_of(pt.lam)[0]), z_end=float(pt.Y[-1, 2])),
                     scheme)
