"""All steady branches of one rod as chi grows, by pseudo-arclength continuation.

The branch connected to rest starts at chi_min from the rest state (with
gravity, from the rest state with its weight raised from G = 0 by
continuation in G, see `rodmodel.solve`) and is continued in log chi up to
chi_max, through any folds.

The second branch is found without a guess from the user.  At chi_max a rod
whose kink angle makes it fold (150 deg) or extend (30 deg) unambiguously,
whichever state the connected branch did not end in, is reached from rest
in the same way; that state is then continued in alpha, at fixed chi_max,
back to the requested alpha.  If it arrives there as a state different from
the connected branch's end, it is a second branch, traced in log chi from
chi_max downward, through its fold and back up to chi_max.  If the alpha
continuation meets a fold in alpha first, the requested rod has no second
state at chi_max and only one branch is reported.
"""
import math
from dataclasses import dataclass, field, replace

import numpy as np

from continuation import ContinuationOptions, ContinuationProblem, continuation

from .model import observables as _observables
from .model import rod_mesh, rod_system
from .parameters import CHI, KINK0, RodParameters
from .solve import (CHI_START, DEFAULT_CHECK_FLOOR, DEFAULT_CHECK_RTOL, FLOORS, TARGETED,
                    ConvergenceError, beneath_roundoff, check_int, check_mesh, check_nodes,
                    check_real, check_rtol, check_scheme, halved_mesh_estimate, order_doubt,
                    relative, roundoff_note, same_state, scaled_for, scheme_for, solve,
                    solve_carried, solve_to_rtol, unresolved)

ALPHA_FOLDS = math.radians(150.0)
ALPHA_EXTENDS = math.radians(30.0)
DEFAULT_TRACE_NODES = 40
# the cheapest setting for about 1e-8 relative error up to chi = 1e4
# (benchmarks/bench_work_precision.py): 6th-order Gauss collocation on 40 nodes
DEFAULT_TRACE_SCHEME = "gauss3"
# With rtol, folds are located until |dlam/ds| <= FOLD_TOL_PER_RTOL rtol
# (when that is below options.fold_tol): z_end at a fold is off by about
# |dlam/ds| dz/ds / (d2lam/ds2), so the default 1e-9 alone left the
# paper rod's fold z_end 4e-11 to 3e-10 off (as far below 1e-9 as the
# locator happens to stop; the halved-mesh estimate, solved there exactly,
# includes it: 3.08e-10 for a true 3.09e-10 on gauss3/42) and made rtol =
# 1e-11 unreachable on any mesh (the halved-mesh estimates were that
# noise); at 1e-12 the trace
# meets 1e-11 on gauss4/43 with a fold estimate of 3e-13
FOLD_TOL_PER_RTOL = 0.1


def fold_tol_for(rtol, fold_tol):
    """The fold tolerance that serves rtol: FOLD_TOL_PER_RTOL rtol, or
    `fold_tol` where that is tighter already."""
    return min(fold_tol, FOLD_TOL_PER_RTOL * rtol)


def default_options(**changes):
    """Continuation settings used by `trace` (see ContinuationOptions)."""
    base = dict(ds=0.1, ds_max=2.0, theta=0.1, dlam_max=0.3)
    base.update(changes)
    return ContinuationOptions(**base)


@dataclass
class RodBranch:
    """A traced branch of the rod.

    Attributes
    ----------
    name : str
        ``connected`` or ``second``.
    label : str
        ``extended`` or ``folded``: the end state at chi_max where the branch
        was entered (its stable end); of two branches, the one whose end
        there has the larger z_end is ``extended``.
    contains_rest : bool
    branch : continuation.Branch
        Points (chi in `value`), observables, folds, stop reason.
    end_error_estimate : dict, optional
        With `rtol`, `error_estimate` or the default mesh (see `trace`):
        estimated absolute errors of z_end, twist_held, x_end and y_end
        (`solve.TARGETED`) at the branch's stable end at chi_max (from the
        halved mesh), and `end_values` their values there.
    """
    name: str
    label: str
    contains_rest: bool
    branch: object
    end_error_estimate: dict = None
    end_values: dict = None
    # set by rodmodel.stability.trace_stability (growth rates at the stored
    # states), else None
    stability: dict = None

    def stable(self):
        """Per point: on the stable side (before the first fold of the
        branch, or after an even number of folds)."""
        n = len(self.branch)
        folds_before = np.zeros(n, dtype=int)
        for f in self.branch.folds:
            folds_before[f.after_point + 1:] += 1
        return folds_before % 2 == 0


@dataclass
class TraceResult:
    params: RodParameters
    mesh: object
    chi_min: float
    chi_max: float
    options: ContinuationOptions
    branches: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    scheme: str = "box"
    rtol: float = None
    # whether the folds' error estimates were made (`_estimate_folds`):
    # then a branch with none has empty datasets of them, as the layout says
    folds_estimated: bool = False


def label_of(z_end, params):
    """``extended`` when z_end is nearer 1 than the folded 2 l1 - 1."""
    folded = 2.0 * params.l1 - 1.0
    return "extended" if abs(z_end - 1.0) <= abs(z_end - folded) else "folded"


def _observer(params, mesh):
    # at the point's own chi (p[CHI]): with spin drag the leg means of the
    # twist use chi (model._twist_moment_derivatives), and the trace's
    # params have chi = 0, which gave the plain trapezoid mean
    return lambda Y, p: _observables(params.replace(chi=float(p[CHI])), mesh, Y)


def _chi_problem(params, mesh, scheme="box"):
    return ContinuationProblem(rod_system(params, mesh, scheme), params.as_array(), CHI, log=True,
                               name="chi")


def _trace_from_rest(params, mesh, chi_min, chi_max, opts, observe, stride, progress, name,
                     scheme="box"):
    start = solve(params.replace(chi=chi_min), mesh=mesh, scheme=scheme)
    cp = _chi_problem(params, mesh, scheme)
    o = _with_bounds(opts, math.log(chi_min), math.log(chi_max))
    return continuation(cp, start.state, math.log(chi_min), o, direction=1, observe=observe,
                        profile_stride=stride, name=name, progress=progress)


def _with_bounds(opts, lo, hi):
    return replace(opts, lam_min=lo, lam_max=hi)


def _reached(br, lam):
    return br.last_lam is not None and abs(br.last_lam - lam) <= 1e-12 * max(1.0, abs(lam))


def connected_branch(params, mesh, chi_min, chi_max, opts=None, observe=None, stride=0,
                     progress=None, scheme="box"):
    """The branch through the rest state, from chi_min to chi_max."""
    return _trace_from_rest(params, mesh, chi_min, chi_max, opts or default_options(),
                            observe, stride, progress, "connected", scheme)


# (a heavy rod at 150 deg turns back below chi, G = 200; a rod with strong
# rotational drag at 30 deg may end folded, kappa_r 0.1, l1 0.4: the method
# has no reference, and a second state may well exist)
SEARCH_NOT_STARTED = "the search for it could not start"


def other_state(params, mesh, chi, want, chi_min=1e-2, opts=None, hook=None, scheme="box"):
    """A `want` (``folded`` or ``extended``) state of the rod at chi, found
    by continuation in alpha from a rod that is unambiguously so.

    `hook(phase)` gives the progress callable of a phase (``search chi``,
    ``search alpha``).  Returns ``(state, None)`` or ``(None, reason)``;
    a reason that starts with SEARCH_NOT_STARTED says nothing about
    whether the state exists (the reference rod failed), the others that
    the continuation in alpha found none.
    """
    # only the end state of the search is kept, so it need not resolve the
    # parameter finely nor locate its folds (a rod with rotational drag can
    # fold tens of times on the way: 20 folds at 30 deg, kappa_r 0.3)
    if not chi > 0:
        return None, "the search runs in log chi, which chi = 0 is not on"
    opts = replace(opts or default_options(), dlam_max=float("inf"), locate_folds=False)
    hook = hook or (lambda phase: None)
    alpha_far = ALPHA_FOLDS if want == "folded" else ALPHA_EXTENDS
    far = params.replace(alpha=alpha_far)
    try:
        far_br = _trace_from_rest(far, mesh, min(chi_min, chi), chi, opts, None, 0,
                                  hook("search chi"), "search", scheme)
    except ConvergenceError as e:
        return None, f"{SEARCH_NOT_STARTED}: the reference rod did not converge ({e})"
    if not _reached(far_br, math.log(chi)):
        return None, (f"{SEARCH_NOT_STARTED}: the reference rod at {math.degrees(alpha_far):g} "
                      f"deg did not reach chi = {chi:g} ({far_br.stop_reason})")
    if label_of(far_br.last_state[-1, 2], params) != want:
        return None, (f"{SEARCH_NOT_STARTED}: the reference rod at {math.degrees(alpha_far):g} "
                      f"deg did not end {want} at chi = {chi:g}")
    pa = far.replace(chi=chi)
    cpa = ContinuationProblem(rod_system(pa, mesh, scheme), pa.as_array(), KINK0 + 1,
                              name="alpha")
    lo, hi = sorted((alpha_far, params.alpha))
    alpha_br = continuation(cpa, far_br.last_state, alpha_far, _with_bounds(opts, lo, hi),
                            direction=1 if params.alpha > alpha_far else -1,
                            progress=hook("search alpha"), name="search")
    if not _reached(alpha_br, params.alpha):
        from .io import in_degrees
        return None, (f"the {want} state does not reach alpha = "
                      f"{math.degrees(params.alpha):g} deg at chi = {chi:g} "
                      f"({in_degrees(alpha_br.stop_reason)})")
    return alpha_br.last_state, None


def trace(params, chi_max, chi_min=1e-2, nodes=None, options=None,
          profile_stride=0, progress=None, mesh=None, scheme=None, error_estimate=False,
          rtol=None):
    """Trace the branch connected to rest and, if there is one, the second branch.

    Parameters
    ----------
    params : RodParameters
        The rod (its chi is ignored); one kink.
    chi_max, chi_min : float
        Range of chi, 0 < chi_min < chi_max.
    nodes : int, optional
        Mesh points (spacing about 1/nodes).  Without `nodes`, `mesh` and
        `rtol`, DEFAULT_TRACE_NODES, and the trace checks itself: every
        located fold (chi and z_end, its `error_estimate`) and z_end and
        twist_held at every branch's stable end at chi_max
        (`end_error_estimate`) are estimated as with `rtol`, and a note
        says when a relative estimate is above DEFAULT_CHECK_RTOL or a fold
        or an end could not be estimated: a rod this mesh does not resolve.
    options : ContinuationOptions, optional
        Defaults: `default_options()`.
    profile_stride : int
        Keep the whole state of every k-th point (0: first and last only).
    progress : callable, optional
        ``progress(phase, value)`` after every accepted point, value being
        chi, or alpha in radians in phase ``search alpha``; True stops.
        Phases: ``connected``, ``search chi``, ``search alpha``,
        ``second``; ``check``, the halved-mesh trace of `error_estimate`;
        ``pilot``, the solves with which `rtol` picks the mesh (value chi),
        where the return value is ignored, as for `solve`.
    mesh : relax.Mesh, optional
        Use this mesh instead of the uniform one of `nodes` points.
    scheme : {"box", "gauss2", "gauss3", "gauss4"}, optional
        Discretization (orders 2, 4, 6, 8); the defaults (gauss3 on 40 nodes)
        give observables and folds to about 1e-8 relative up to chi = 1e4
        for rods without rotational drag (with it, not always: see `nodes`).
        With `rtol`, the default is `scheme_for(rtol)`, or the scheme of
        higher order where its mesh costs less per step (see `_rtol_solution`).
    error_estimate : bool
        Locate every fold again on the mesh with every interval halved and
        set its `error_estimate` (absolute errors of chi and z_end, see
        `rodmodel.accuracy`); a fold not found there gets a note instead.
        z_end, twist_held and the end's (x, y) at every branch's stable end
        at chi_max are estimated there too (`end_error_estimate`; x and y
        relative to the rod's length).
        Where the connected branch folds, the whole trace is made on that
        mesh too, and a note says so if a branch folds another number of
        times there, a second branch is found on one mesh only, or the
        connected branch ends on another state (the estimates cannot see
        that; `_check_path`).
    rtol : float, optional
        Accuracy target instead of a mesh (`nodes` is then ignored).  The
        mesh is the one `solve(..., rtol=rtol)` picks at chi_max on the
        connected branch, where the boundary layer at the kink is
        narrowest.  The trace on it is then checked: every fold is
        estimated as with `error_estimate`, and so are z_end, twist_held and
        the end's (x, y) at every branch's stable end at chi_max
        (`end_error_estimate`).  If
        a relative estimate is above rtol, the mesh is refined by the
        factor that the scheme's order predicts and the trace run once
        more; an estimate still above rtol is reported in `notes`.  Folds
        are located to FOLD_TOL_PER_RTOL rtol in dlam/ds (where that is
        tighter than `options.fold_tol`).

    Returns
    -------
    TraceResult
    """
    if len(params.kinks) != 1:
        raise ValueError("trace needs a rod with one kink (the second branch is found by "
                         "continuation in its angle)")
    chi_min = check_real("chi_min", chi_min)
    chi_max = check_real("chi_max", chi_max)
    if not (math.isfinite(chi_min) and chi_min > 0):
        raise ValueError(f"chi_min = {chi_min} is out of range: allowed chi_min > 0")
    if not (math.isfinite(chi_max) and chi_max > chi_min):
        raise ValueError(f"chi_max = {chi_max} is out of range: allowed chi_min < chi_max < inf")
    check_nodes(nodes)
    check_scheme(scheme)
    check_mesh(mesh, params)
    check_int("profile_stride", profile_stride, 0)
    opts = options or default_options()
    if rtol is not None:
        check_rtol(rtol)
        if mesh is not None:
            raise ValueError("mesh and rtol exclude each other: rtol chooses the mesh")
        opts = replace(opts, fold_tol=fold_tol_for(rtol, opts.fold_tol))
    run = (params, chi_min, chi_max, opts, profile_stride, progress)
    if rtol is not None:
        return _trace_to_rtol(run, scheme, rtol)
    default = nodes is None and mesh is None
    mesh = mesh if mesh is not None else rod_mesh(
        params, DEFAULT_TRACE_NODES if nodes is None else nodes)
    out = _trace_on(run, mesh, scheme or DEFAULT_TRACE_SCHEME)
    if error_estimate or default:
        _estimate_ends(out)
        _estimate_folds(out)
    if error_estimate:
        _check_path(out, progress)
    if default:
        _check_default(out)
    return out


def _check_default(out):
    """The default mesh's check of itself (see `trace`), from the estimates
    made."""
    worst, where = _worst_relative(out, DEFAULT_CHECK_FLOOR)
    unestimated = [f"the end of {rb.name}" for rb in out.branches
                   if rb.end_error_estimate is None and _stable_end(rb, out.chi_max) is not None]
    unestimated += [f"the fold of {rb.name} at chi = {f.value:.6g}" for rb in out.branches
                    for f in rb.branch.folds if f.located and f.error_estimate is None]
    if worst <= DEFAULT_CHECK_RTOL and not unestimated:
        return
    why = (f"estimated relative error {worst:.1e} ({where})" if worst > DEFAULT_CHECK_RTOL
           else f"Newton cannot carry {unestimated[0]} to the halved mesh")
    out.notes.append(unresolved(out.mesh, out.scheme, why) + "; its branches and folds may "
                     "be wrong too (ask for rtol = 1e-8, or more nodes)")


def _phase_hook(progress):
    """For ``progress(phase, value)`` (or None), the one-argument hook of
    a phase as a function of the phase (None without progress)."""
    return (lambda phase: (lambda v: progress(phase, v))) if progress else (lambda phase: None)


def _trace_on(run, mesh, scheme, before=None):
    """The trace on `mesh`; `before`, a trace of the same rod on a coarser
    mesh, lends its second branch's start (see `_second_start`)."""
    params, chi_min, chi_max, opts, profile_stride, progress = run
    observe = _observer(params, mesh)
    out = TraceResult(params, mesh, chi_min, chi_max, opts, scheme=scheme)
    hook = _phase_hook(progress)
    _branches(out, params, mesh, chi_min, chi_max, opts, observe, profile_stride, hook, scheme,
              before)
    return out


def _rtol_solution(params, chi_max, scheme, rtol, progress=None):
    """The solution at chi_max on the connected branch whose scheme and mesh
    serve rtol, as `solve(rtol=...)` picks them, but with no scheme given,
    the one of `scheme_for` or of higher order whose mesh costs less per
    step (a trace takes hundreds of steps on it; `solve_to_rtol`).
    `progress(value)` as for `solve`."""
    try:
        return solve_to_rtol(params.replace(chi=chi_max), "connected", CHI_START,
                             scheme or scheme_for(rtol), rtol, {}, climb=scheme is None,
                             progress=progress)
    except ConvergenceError as e:
        raise ConvergenceError(f"rtol = {rtol:g} chooses the mesh at chi_max = {chi_max:g} on "
                               f"the connected branch, which was not reached ({e}); give "
                               f"nodes (--nodes) instead", e.result, e.chi) from None


def _trace_to_rtol(run, scheme, rtol):
    sol = _rtol_solution(run[0], run[2], scheme, rtol, _phase_hook(run[5])("pilot"))
    done = []

    def checked(mesh):
        out = _trace_on(run, mesh, sol.scheme, done[-1] if done else None)
        done.append(out)
        _check_end(out, sol)
        _estimate_folds(out)
        _estimate_ends(out)
        return out, _worst_relative(out, rtol=rtol)
    return run_to_rtol(checked, sol.mesh, rtol, sol.scheme)[0]


def _check_path(out, progress=None):
    """Where the connected branch turned, a note if the mesh with every
    interval halved follows the branches otherwise: the fold estimates
    are Newton carries of this trace's folds to that mesh, blind to fold
    pairs the coarser mesh adds or misses on the way, to another state at
    chi_max (rotational drag: alpha 45, l1 0.4, kappa_r 0.1 on 36 gauss3
    nodes folds 10 times to z_end 0.230 at chi = 1e4, on 69 nodes 8 times
    to 0.256) and to a second branch found on one mesh only.  So the trace
    is made there too (`halved_differences`)."""
    if not out.branches[0].branch.folds:
        return
    why, fine = halved_differences(out, progress)
    if why:
        out.notes.append(f"on the halved mesh ({fine.nodes} nodes) {'; '.join(why)}: this mesh "
                         f"does not follow the branches, and the error estimates do not cover "
                         f"that (more nodes, or --rtol)")


def halved_differences(out, progress=None):
    """The trace `out` made again on the mesh with every interval halved,
    and what differs there, in words: a branch's number of folds, a second
    branch on one mesh only, the connected branch's state at chi_max (this
    end carried there by Newton) or its stopping short.  `progress(phase,
    value)` as for `trace`, its phase ``check``.  A second branch starts
    from this one's, carried by Newton (`_second_start`), where there is
    one.  Returns the differences and the halved mesh."""
    fine = _trace_on((out.params, out.chi_min, out.chi_max, out.options, 0,
                      (lambda phase, v: progress("check", v)) if progress else None),
                     out.mesh.refined(2), out.scheme, before=out)
    why = [f"the {a.name} branch folds {len(b.branch.folds)} times (not {len(a.branch.folds)})"
           for a, b in zip(out.branches, fine.branches)
           if len(a.branch.folds) != len(b.branch.folds)]
    if len(out.branches) != len(fine.branches):
        why.append("there is a second branch (here none)" if len(fine.branches) == 2
                   else "there is no second branch (here one)")
    conn, br = out.branches[0].branch, fine.branches[0].branch
    end = math.log(out.chi_max)
    if _reached(br, end) and _reached(conn, end):
        if not _same_end(out, conn.last_state, out.mesh, br.last_state, fine.mesh):
            why.append(f"the connected branch arrives at chi_max at z_end "
                       f"{br.last_state[-1, 2]:.6g} (not {conn.last_state[-1, 2]:.6g})")
    elif _reached(conn, end):
        why.append(f"the connected branch stops before chi_max ({br.stop_reason})")
    return why, fine.mesh


def _same_end(out, Y, mesh, ref, ref_mesh):
    """Whether the state Y on `mesh` at chi_max is the state `ref` on
    `ref_mesh`: Y carried there by Newton is `ref` (None where Newton
    fails)."""
    Y = _carried(out.params, out.chi_max, Y, mesh, ref_mesh, out.scheme)
    return None if Y is None else same_state(Y, ref)


def _carried(params, chi, Y, mesh, to, scheme):
    """The state Y on `mesh` at chi carried to the mesh `to` by Newton, or None."""
    r = solve_carried(params.replace(chi=chi), mesh, Y, scheme, to)
    return r.y if r.converged else None


def _check_end(out, sol):
    """A note where the connected branch arrives at chi_max on another state
    than `sol`, whose path solve_to_rtol checked by continuation on two
    meshes: the trace then did not follow the branch on its mesh, which
    its own estimates (Newton carries of its states) cannot tell."""
    conn = out.branches[0].branch
    if not _reached(conn, math.log(out.chi_max)):
        return
    same = _same_end(out, sol.state, sol.mesh, conn.last_state, out.mesh)
    if same is None:
        out.notes.append("the connected end at chi_max was not checked: Newton could not "
                         f"carry the checked state to {out.mesh.nodes} nodes")
    elif not same:
        out.notes.append(f"the connected branch on {out.mesh.nodes} nodes arrives at chi_max "
                         f"on another state (z_end {conn.last_state[-1, 2]:.6g}) than the "
                         f"one its path was checked to reach (z_end {sol.z_end:.6g}): the "
                         f"trace does not follow the branch there")


def run_to_rtol(checked, mesh, rtol, scheme):
    """``checked(mesh)`` gives a result (with `notes`) and its largest
    estimated relative error and where it is; when that misses rtol, the
    mesh is refined by the factor that the scheme's order predicts and the
    run made once more (`scaled_for`); a miss after that goes into the
    result's notes.
    Returns the result (its `rtol` set) and where its worst error is."""
    for attempt in range(2):
        out, (worst, where) = checked(mesh)
        if worst <= rtol or attempt == 1:
            break
        mesh = scaled_for(mesh, worst, rtol, scheme)[1]
    out.rtol = rtol
    if worst > rtol:
        out.notes.append(f"rtol = {rtol:g} not met: estimated relative error {worst:.1e} "
                         f"({where}) on {mesh.nodes} nodes")
    return out, where


def _stable_end(rb, chi_max):
    """The state of a branch at chi_max on its stable side, or None."""
    b = rb.branch
    if rb.name == "connected":
        return b.last_state if _reached(b, math.log(chi_max)) else None
    return b.states[0]  # the second branch starts at its stable end


def _estimate_ends(out):
    """`end_error_estimate` of every branch, from the halved mesh."""
    p = out.params.replace(chi=out.chi_max)
    fine = out.mesh.refined(2)
    for rb in out.branches:
        Y = _stable_end(rb, out.chi_max)
        if Y is None:
            continue
        r = solve_carried(p, out.mesh, Y, out.scheme, fine)
        if not r.converged:
            out.notes.append(f"no error estimate at the end of {rb.name}: Newton on the halved "
                             f"mesh: {r.message}")
            continue
        coarse, fin = _observables(p, out.mesh, Y), _observables(p, fine, r.y)
        rb.end_error_estimate = halved_mesh_estimate({k: coarse[k] for k in TARGETED},
                                                     {k: fin[k] for k in TARGETED},
                                                     out.scheme)[0]
        rb.end_values = {k: coarse[k] for k in TARGETED}

        def finer():
            # (box/80 at chi 2.1e4 with spin drag: y_end estimated 2.6e-2,
            # truly 0.19, with no note; an audit, 2026-12-21)
            mesh = fine.refined(2)
            r2 = solve_carried(p, fine, r.y, out.scheme, mesh)
            return _observables(p, mesh, r2.y) if r2.converged else None
        doubt = order_doubt(coarse, fin, finer, out.scheme)
        if doubt:
            out.notes.append(f"the error estimate at the end of {rb.name} may understate the "
                             f"error: {doubt}")


def _worst_relative(out, floor=0.0, rtol=None):
    """The largest estimated relative error of a trace and where it is
    (relative to max(|value|, floor)); with `rtol`, a note of each value
    whose target lies beneath round-off (`beneath_roundoff`)."""
    worst, where = 0.0, "none estimated"

    def see(err, value, what, key=None):
        nonlocal worst, where
        at = max(floor, FLOORS.get(key, 0.0))
        rel = relative(err, value, at)
        if rel > worst:
            worst, where = rel, what
        if rtol is not None and beneath_roundoff(value, rtol, at):
            out.notes.append(roundoff_note(what, value, rtol))
    for rb in out.branches:
        for f in rb.branch.folds:
            if f.error_estimate:
                see(f.error_estimate["chi"], f.value, f"chi of the fold on {rb.name}")
                see(f.error_estimate["z_end"], f.values["z_end"],
                    f"z_end at the fold on {rb.name}")
        if rb.end_error_estimate:
            for k, e in rb.end_error_estimate.items():
                see(e, rb.end_values[k], f"{k} at the end of {rb.name}", k)
    return worst, where


def _estimate_folds(out):
    from .accuracy import fold_estimate
    out.folds_estimated = True
    for rb in out.branches:
        for f in rb.branch.folds:
            if not f.located:
                continue
            try:
                f.error_estimate = fold_estimate(out.params, out.mesh, f, out.scheme).error
            except ConvergenceError as e:
                out.notes.append(f"no error estimate for the fold of {rb.name} at chi = "
                                 f"{f.value:.6g}: {e}")


def _second_start(before, params, mesh, chi_max, scheme, conn_end):
    """The start of `before`'s second branch carried to `mesh` by Newton,
    or None.  A trace refined for rtol starts its second branch there
    rather than search for it again (for a rod with rotational drag that
    search is most of a trace: kappa_r 0.3 at 90 deg, 61 of 81 s).  The
    coarser trace's errors were near rtol, distinct states are O(1) apart,
    so Newton lands on the same state; where it fails, or lands on the
    connected end, the caller searches."""
    if before is None or len(before.branches) < 2:
        return None
    Y = _carried(params, chi_max, before.branches[1].branch.states[0], before.mesh, mesh,
                 scheme)
    return None if Y is None or same_state(Y, conn_end) else Y


def _branches(out, params, mesh, chi_min, chi_max, opts, observe, profile_stride, hook, scheme,
              before=None):
    conn = connected_branch(params, mesh, chi_min, chi_max, opts, observe, profile_stride,
                            hook("connected"), scheme)
    if len(conn) == 0:
        # the continuation's corrector can refuse the converged rest state
        # solve gave (options xtol = 0 or ftol = 0 crashed here with
        # AttributeError: no point, no z_end): a failure, said as such
        raise ConvergenceError(f"the connected branch did not start at chi = {chi_min:g}: "
                               f"{conn.stop_reason}", chi=chi_min)
    conn_label = label_of(conn.array("z_end")[-1], params)
    out.branches.append(RodBranch("connected", conn_label, True, conn))
    if not _reached(conn, math.log(chi_max)):
        out.notes.append(f"connected branch stopped before chi_max: {conn.stop_reason}")
        return out
    want = "extended" if conn_label == "folded" else "folded"
    state = _second_start(before, params, mesh, chi_max, scheme, conn.last_state)
    if state is None:
        state, why = other_state(params, mesh, chi_max, want, chi_min, opts, hook, scheme)
    if state is None:
        # past its fold in alpha the search follows the other sheets back
        # round, which can take more than the budget (Gamma = 0.1, alpha =
        # 1 deg, chi = 1e4: 2000 steps end at 107 deg; 8000 arrive); trace
        # is where the budget can be raised
        more = ("; a larger max_steps (twirl trace --max-steps) may get there"
                if "step budget" in why else "")
        head = ("second branch not found" if why.startswith(SEARCH_NOT_STARTED)
                else "no second branch")
        out.notes.append(f"{head}: {why}{more}")
        return out
    if same_state(state, conn.last_state):
        out.notes.append(f"no second branch at chi = {chi_max:g}: the continuation in alpha "
                         f"from {'an' if want == 'extended' else 'a'} {want} rod arrives at the "
                         f"connected branch's end")
        return out
    second = continuation(_chi_problem(params, mesh, scheme), state, math.log(chi_max),
                          _with_bounds(opts, math.log(chi_min), math.log(chi_max)),
                          direction=-1, observe=observe, profile_stride=profile_stride,
                          name="second", progress=hook("second"))
    if len(second) == 0:
        # (the start is a converged state of this scheme and mesh, found by
        # the search's continuation in alpha: its correction at fixed chi
        # failing is the engine's failure, said as such, not a crash)
        out.notes.append(f"second branch not followed: the state the search found at chi = "
                         f"{chi_max:g} did not start the continuation in chi "
                         f"({second.stop_reason})")
        return out
    same = (_reached(second, math.log(chi_max)) and
            same_state(second.last_state, conn.last_state)) or \
        (_reached(second, math.log(chi_min)) and
         same_state(second.last_state, conn.states[0]))
    if same:
        out.notes.append("the other state at chi_max lies on the connected branch (traced "
                         "through its folds); not stored twice")
        return out
    # two states at chi_max: the less extended is the folded one.  The
    # absolute test of label_of (z_end nearer 1 or 2 l1 - 1) can give both
    # one label (kappa_r 0.3 at 90 deg: 0.297 and 0.663, both "folded")
    extended = second.array("z_end")[0] > conn.array("z_end")[-1]
    out.branches[0].label = "folded" if extended else "extended"
    out.branches.append(RodBranch("second", "extended" if extended else "folded", False,
                                  second))
    return out
