"""The phase diagram in (alpha, chi): fold curves, the cusp, alpha sweeps.

The boundary of the bistable region is made of fold curves, so it is
computed as such: a fold found by a one-parameter trace in chi (at
`alpha_seed`) starts a fold curve, continued in (alpha, log chi) both ways
to the parameter bounds with the extended system of `continuation.codim2`.
The cusp, where the two folds of an S-shaped branch merge, is a regular
point of that curve, so both sides of the bistable region come out as one
curve; it is where the curve turns back in both parameters at once (both
components of its tangent vanish), located like a fold.  Sweeps in alpha at
fixed chi, from an extended rod at alpha_min and a folded one at
alpha_max, show the hysteresis loops whose ends lie on the fold curves.
"""
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np

from continuation import Branch, ContinuationProblem, continuation
from continuation.codim2 import FoldProblem
from continuation.palc import _fix, correct

from .model import observables, rod_mesh, rod_system
from .parameters import CHI, KINK0
from .solve import (DEFAULT_CHECK_FLOOR, DEFAULT_CHECK_RTOL, BranchNotFound, ConvergenceError,
                    check_int, check_mesh, check_nodes, check_real, check_rtol, check_scheme,
                    beneath_roundoff, relative, roundoff_note, solve, unresolved)
from .trace import (_check_end, _reached, _rtol_solution, _trace_from_rest, default_options,
                    fold_tol_for, halved_differences, label_of, run_to_rtol, trace)

# where the fold curves stop in chi, below the cusp (by default)
CHI_FLOOR = 10.0
PARAMETERS = {"alpha": (KINK0 + 1, False), "l1": (KINK0, False), "chi": (CHI, True)}
CUSP_TOL = 1e-6
DEFAULT_SWEEPS = (500.0, 1500.0, 3000.0, 1e4)
# the trace's default (about 1e-8): on it the cusp is within 1e-9 and the
# ends of the bistable range at chi = 1e4 within 4e-8 of 160 nodes, for 2x
# the time of box on 200 nodes, which is off by 3e-4 and 9e-5 (README)
DEFAULT_PHASE_NODES = 40
DEFAULT_PHASE_SCHEME = "gauss3"
# With error_estimate the folds and cusps are located to this (|dlam/ds| of
# the turning component) rather than the default 1e-9, so that the halved
# mesh's estimates measure the mesh, not where the locator stopped: at 1e-9
# the cusp's z_end on gauss3/40 was estimated 1.2e-11 against a true
# 9.2e-11 (gauss3/160), at 1e-11 9.4e-11; alpha and chi alike either way
ESTIMATE_FOLD_TOL = 1e-11


@dataclass
class FoldCurve:
    """A fold curve in (first, chi) with the states' z_end along it.

    `first` holds the first parameter (alpha in radians, or l1), `chi` the
    rotation rate; `turns` the located points where the curve turns back in
    a parameter, `cusps` those where it turns in both (cusps).
    """
    name: str
    first_name: str
    first: np.ndarray
    chi: np.ndarray
    z_end: np.ndarray
    turns: list
    cusps: list
    stop_reasons: list
    problem: object = None
    points: list = field(default_factory=list, repr=False)
    seed: object = None
    seed_estimate: dict = None
    ends: list = field(default_factory=list)


def fold_problem(params, mesh, first="alpha", scheme="box"):
    """The extended system of the rod for folds in (first, chi)."""
    i0, lg0 = PARAMETERS[first]
    return FoldProblem(rod_system(params, mesh, scheme), params.as_array(), (i0, CHI),
                       log=(lg0, True), names=(first, "chi"))


# the range of each `first` parameter of a fold curve: l1 within 2 % of
# the rod's ends (at an end itself the kink's segment is gone, so the mesh
# cannot land there: (0, 1) ended every curve on "minimum step")
FIRST_BOUNDS = {"alpha": (0.0, math.pi), "l1": (0.02, 0.98)}


def fold_curve(params, mesh, fold, first="alpha", first_bounds=None,
               chi_bounds=(10.0, 1e4), options=None, name="fold_curve_0", progress=None,
               scheme="box"):
    """Continue the fold `fold` (of a trace in chi at fixed `first`, by
    `scheme`) in (first, chi) both ways to the bounds (`first_bounds`, by
    default FIRST_BOUNDS[first]); one curve through any cusp."""
    if first not in FIRST_BOUNDS:
        raise ValueError(f"first = {first!r} is out of range: allowed one of "
                         f"{', '.join(map(repr, FIRST_BOUNDS))}")
    first_bounds = FIRST_BOUNDS[first] if first_bounds is None else first_bounds
    fp = fold_problem(params, mesh, first, scheme)
    Z0, fp.ell = FoldProblem.start(fold.state, fold.tangent[0])
    i0 = PARAMETERS[first][0]
    lam0 = np.array([params.as_array()[i0], math.log(fold.value)])
    opts = replace(options or default_options(dlam_max=0.1), ds_max=0.5,
                   lam_min=[first_bounds[0], math.log(chi_bounds[0])],
                   lam_max=[first_bounds[1], math.log(chi_bounds[1])])
    obs = lambda Z, p: {"z_end": float(Z[-1, 2])}
    halves = []
    for direction in (-1, 1):
        fp.ell = FoldProblem.start(fold.state, fold.tangent[0])[1]
        # each half from the fold as on a fresh system: the first half's
        # last stages, far along the curve, are no start at the fold (the
        # second half stopped at once, gauss4/9, kappa_r 1, Gamma 0.1, alpha
        # 110.877 deg: the fold at chi 1544.69; helper 29, 2026-12-22)
        fp.system.reset()
        halves.append(continuation(fp, Z0, lam0, opts, direction=direction, observe=obs,
                                   profile_stride=1, name=f"{name}{direction:+d}",
                                   progress=progress))
        if halves[0].stop_reason.startswith("closed curve"):
            # the other way round is the same curve
            halves.append(_start_only(halves[0]))
            break
    back, ahead = halves
    # a half whose extended-system correction fails at the fold itself has
    # no points (gauss4 on 9 nodes, Gamma 0.1, kappa_r 1, alpha 110.877 deg:
    # the fold at chi = 3209 crashed with KeyError 'z_end'): the curve is the
    # other half, from the fold; with neither, no curve starts there
    if len(back) == 0 and len(ahead) == 0:
        raise ConvergenceError(f"the fold at chi = {fold.value:.6g} did not start a fold "
                               f"curve: {back.stop_reason}")
    if len(back) == 0:
        back = _start_only(ahead, back.stop_reason)
    elif len(ahead) == 0:
        ahead = _start_only(back, ahead.stop_reason)
    value = np.array(back.value[::-1] + ahead.value[1:])
    z = np.array(back.values["z_end"][::-1] + ahead.values["z_end"][1:])
    points = list(zip(back.states[::-1], back.lam[::-1])) + list(zip(ahead.states[1:],
                                                                     ahead.lam[1:]))
    turns = back.folds + ahead.folds
    cusps = _cusps(turns)
    return FoldCurve(name, first, value[:, 0], value[:, 1], z, turns, cusps,
                     [back.stop_reason, ahead.stop_reason], fp, points)


def _start_only(br, why="closed curve (the other way round is the same)"):
    """The first point of a continuation branch as a branch of its own,
    stopped for `why`."""
    from continuation import Branch
    one = Branch(name=br.name, param_name=br.param_name)
    one.value, one.lam, one.states = br.value[:1], br.lam[:1], br.states[:1]
    one.values = {k: v[:1] for k, v in br.values.items()}
    one.stop_reason = why
    return one


def _cusps(turns):
    """Turning points where the tangent's other component vanishes as well."""
    out, seen = [], []
    for f in turns:
        other = abs(float(f.tangent[1][1 - f.component]))
        if other < CUSP_TOL and f.located:
            if any(np.allclose(f.point, q, rtol=1e-8, atol=0) for q in seen):
                continue
            seen.append(f.point)
            out.append(f)
    return out


def point_on_curve(curve, fixed, value):
    """The folds of `curve` where parameter `fixed` (0: first, 1: chi)
    equals `value`, each corrected from the stored segment that spans it; a
    list of (first, chi, z_end)."""
    return [q[:3] for q in crossings(curve, fixed, value)]


def crossings(curve, fixed, value):
    """`point_on_curve` with the state (and null vector) of every point:
    a list of (first, chi, z_end, Z)."""
    fp = curve.problem
    x = curve.first if fixed == 0 else curve.chi
    target = value if fixed == 0 else math.log(value)
    xs = x if fixed == 0 else np.log(x)
    hits = np.nonzero((xs[:-1] - target) * (xs[1:] - target) <= 0)[0]
    out = []
    for i in hits:
        seg = _segment_state(curve, i)
        if seg is None:
            continue
        (Za, la), (Zb, lb) = seg
        w = (target - la[fixed]) / (lb[fixed] - la[fixed]) if lb[fixed] != la[fixed] else 0.0
        Z = Za + w * (Zb - Za)
        lam = la + w * (lb - la)
        fp.ell = FoldProblem.start(Z[:, :fp.n], Z[:, fp.n:])[1]
        pt = correct(fp, Z, lam, _fix(Z, 2, fixed), target, replace(default_options()))
        if pt is not None:
            v = fp.value_of(pt.lam)
            out.append((float(v[0]), float(v[1]), float(pt.Y[-1, 2]), pt.Y))
    return out


def _segment_state(curve, i):
    pts = curve.points
    if len(pts) < i + 2:
        return None
    return pts[i], pts[i + 1]


def alpha_sweep(params, mesh, chi, start, alpha_min, alpha_max, chi_min=1e-2, scheme="box",
                fold_tol=None, profile_stride=0, progress=None):
    """Continuation in alpha at fixed chi from an extended rod at alpha_min
    (``start="extended"``) or a folded one at alpha_max, through the folds
    of the hysteresis loop (located to `fold_tol`, default that of
    `default_options`), to the other bound; the states of the first, last
    and every `profile_stride`-th point kept; `progress` as for
    `continuation`, at every point of both traces."""
    a0 = alpha_min if start == "extended" else alpha_max
    rod = params.replace(alpha=a0)
    ref = _trace_from_rest(rod, mesh, min(chi_min, chi / 10), chi, default_options(
        dlam_max=float("inf")), None, 0, progress, "search", scheme)
    if not _reached(ref, math.log(chi)):
        # (a heavy rod standing against its weight turns back below chi: no
        # state at a0 to sweep from)
        return _no_sweep(start, f"the rod at {math.degrees(a0):g} deg did not reach chi = "
                                f"{chi:g} from rest ({ref.stop_reason})")
    pa = rod.replace(chi=chi)
    Y0 = ref.last_state
    if start == "folded" and label_of(Y0[-1, 2], params) != "folded":
        # alpha_max inside the bistable range (below the cusp's angle): the
        # rod from rest is extended there, and a sweep from it only retraced
        # the one from alpha_min backwards; the folded state is the other
        try:
            Y0 = solve(pa, mesh=mesh, scheme=scheme, branch="second").state
        except (BranchNotFound, ConvergenceError) as e:
            return _no_sweep(start, f"no folded state at {math.degrees(a0):g} deg, chi = "
                                    f"{chi:g} ({' '.join(str(e).split())})")
    cp = ContinuationProblem(rod_system(pa, mesh, scheme), pa.as_array(), KINK0 + 1,
                             name="alpha")
    obs = lambda Y, p: {k: v for k, v in observables(pa, mesh, Y).items()
                        if k in ("z_end", "twist_held")}
    opts = default_options(lam_min=alpha_min, lam_max=alpha_max, dlam_max=math.radians(2.0),
                           **_tol(fold_tol))
    br = continuation(cp, Y0, a0, opts, direction=1 if start == "extended" else -1,
                      observe=obs, name=start, profile_stride=profile_stride,
                      progress=progress)
    br.start_label = label_of(Y0[-1, 2], params)
    return br


def _no_sweep(start, why):
    """A sweep that could not start: no points, and why."""
    br = Branch(name=start, param_name="alpha")
    br.stop_reason, br.start_label = f"no sweep: {why}", ""
    return br


def _tol(fold_tol):
    return {} if fold_tol is None else {"fold_tol": fold_tol}


def _sweep_job(args, progress=None):
    params, mesh, chi, start, amin, amax, scheme, fold_tol, keep_states = args
    br = alpha_sweep(params, mesh, chi, start, amin, amax, scheme=scheme, fold_tol=fold_tol,
                     profile_stride=1 if keep_states else 0, progress=progress)
    # (every state only for the growth rates of `phase(stability=True)`,
    # made once the mesh is final: a pilot mesh of rtol keeps them for
    # nothing, 5 kB a point on 42 nodes)
    states = dict(state_index=list(br.state_index), states=list(br.states)) \
        if keep_states else {}
    # each located fold's state and null vector go back too (a few kB), for
    # its error estimate on the halved mesh
    # (.get: a sweep that could not start has no points, and no observables)
    return dict(chi=chi, start=start, alpha=np.array(br.value, dtype=float),
                z_end=np.array(br.values.get("z_end", []), dtype=float),
                twist_held=np.array(br.values.get("twist_held", []), dtype=float),
                stop_reason=br.stop_reason,
                start_label=br.start_label,
                folds=[(f.value, f.values["z_end"], f.values["twist_held"], f.det_sign_changed)
                       for f in br.folds],
                fold_states=[(f.state, f.tangent[0]) if f.located else None
                             for f in br.folds],
                # (the points each fold follows: two stored points can have
                # a fold between them with their alphas in order)
                fold_after=[int(f.after_point) for f in br.folds], **states)


@dataclass
class PhaseResult:
    params: object
    mesh: object
    alpha_min: float
    alpha_max: float
    chi_max: float
    seed_alpha: float
    fold_curves: list
    cusps: list
    sweeps: list
    notes: list
    options: object
    cusp_estimates: list = field(default_factory=list)
    scheme: str = "box"
    rtol: float = None
    hopf_curves: list = None  # of `rodmodel.hopf.HopfCurve`, when asked for
    # the trace at seed_alpha whose folds start the fold curves (for the
    # checks of `_check_seed`; its states are not written)
    seed_trace: object = None


def phase(params, alpha_min=math.radians(30), alpha_max=math.radians(150), chi_max=1e4,
          nodes=None, sweeps=None, jobs=1, seed_alpha=math.pi / 2,
          chi_floor=CHI_FLOOR, mesh=None, progress=None, error_estimate=False, scheme=None,
          rtol=None, stability=False, hopf_curves=False):
    """Fold curves, cusp and alpha sweeps of the rod `params` (its alpha and
    chi are ignored).  A fold curve is continued from each located fold of
    the trace at `seed_alpha`, within (alpha_min, alpha_max) x (chi_floor,
    chi_max), from the fold's own chi up where it lies below chi_floor
    (with a note).

    With `error_estimate`, every cusp is located again on the halved mesh
    and `cusp_estimates` holds, per cusp, a `rodmodel.accuracy.Estimate`
    (or None where it was not found there, with a note); so is the fold of
    the seed trace that starts each fold curve (the curve's
    `seed_estimate`: absolute errors of its chi and z_end), and every point
    where a fold curve meets chi_max, the ends of the bistable range there
    (the curve's `ends`, one `Estimate` of alpha and z_end each), and every
    fold of every sweep (the sweep's ``fold_estimates``, one `Estimate` of
    alpha and z_end per fold, None for one not located or not found).
    The seed trace is made again on the halved mesh, and a note says
    where it folds otherwise there, or finds another set of branches, or
    another state at chi_max (`_check_seed_path`): the fold curves start
    at its folds, and their estimates cannot see a curve this mesh misses.

    Without `nodes`, `mesh`, `rtol` and `error_estimate`, the mesh is
    DEFAULT_PHASE_NODES and checks itself: every fold curve's seed fold
    and its ends at chi_max (the bistable range) are estimated as with
    `error_estimate`, and a note says when a relative estimate is above
    DEFAULT_CHECK_RTOL or one could not be made (a rod this mesh does not
    resolve).

    With `rtol` (instead of `nodes` or `mesh`) the scheme (unless given)
    and the mesh are chosen as for `trace(rtol=...)`, at chi_max and
    `seed_alpha` on the connected branch.  The diagram on it is
    checked as with `error_estimate` (its folds and cusps located to
    rtol/10 or ESTIMATE_FOLD_TOL, whichever is tighter): if the relative
    error estimated for a
    cusp (alpha, chi, z_end), a seed fold (chi, z_end), an end of the
    bistable range at chi_max or a fold of a sweep (alpha, z_end) is above
    rtol, the
    mesh is refined by the factor the scheme's order predicts and the
    diagram made once more; an estimate still above rtol is reported in
    `notes`.

    `sweeps` are the values of chi of the sweeps in alpha, each in
    (0, chi_max] (default: those of DEFAULT_SWEEPS up to chi_max).

    `progress(value)` is called after every point of the seed trace, of
    the fold curves and, with jobs = 1, of the sweeps (True stops them).

    With `stability`, every point of every sweep gets the growth rates of
    `rodmodel.stability` on the final mesh (or on STABILITY_NODES where it
    is finer): each sweep's ``stability``, a dict of arrays
    ``unstable_modes`` and ``growth_rate`` (complex, largest real part)
    per point, and ``nodes``; and ``check``, the counts made again on the
    halved mesh at the middle of every run of equal counts
    (`rodmodel.stability.check_runs`), with a RuntimeWarning where they
    differ.

    With `hopf_curves` (and so `stability`), the Hopf curve
    (`rodmodel.hopf.hopf_curve`) through every Hopf point of the sweeps
    where a stable state starts to whirl (0 unstable modes on one side),
    continued both ways within (alpha_min, alpha_max) x (chi_floor,
    chi_max); a Hopf point that a curve already passes through (at its
    sweep's chi, to 1e-6 rad) starts none.

    Returns
    -------
    PhaseResult
    """
    if len(params.kinks) != 1:
        raise ValueError("phase needs a rod with one kink (its fold curves are continued in "
                         "the kink's angle alpha)")
    alpha_min, alpha_max, seed_alpha, chi_max = (
        check_real(name, v) for name, v in (("alpha_min", alpha_min), ("alpha_max", alpha_max),
                                            ("seed_alpha", seed_alpha), ("chi_max", chi_max)))
    if not 0 <= alpha_min < alpha_max <= math.pi:
        raise ValueError("alpha_min, alpha_max out of range: allowed 0 <= alpha_min < "
                         "alpha_max <= pi (radians)")
    if not alpha_min <= seed_alpha <= alpha_max:
        raise ValueError(f"seed_alpha = {math.degrees(seed_alpha):g} deg is out of range: "
                         f"allowed alpha_min <= seed_alpha <= alpha_max "
                         f"({math.degrees(alpha_min):g} .. {math.degrees(alpha_max):g} deg)")
    chi_floor = check_real("chi_floor", chi_floor)
    if not (math.isfinite(chi_floor) and chi_floor > 0):
        raise ValueError(f"chi_floor = {chi_floor} is out of range: allowed 0 < chi_floor < "
                         f"inf (fold curves are continued in log chi)")
    if not math.isfinite(chi_max) or chi_max <= chi_floor:
        raise ValueError(f"chi_max = {chi_max} is out of range: allowed {chi_floor:g} < "
                         f"chi_max < inf")
    if sweeps is None:
        sweeps = [c for c in DEFAULT_SWEEPS if c <= chi_max]
    sweeps = [check_real("sweeps", c) for c in sweeps]
    for c in sweeps:
        if not 0 < c <= chi_max:
            raise ValueError(f"sweeps: chi = {c:g} is out of range: allowed 0 < chi <= "
                             f"chi_max = {chi_max:g}")
    # (io.write_phase names a sweep by chi to 6 digits: two that print alike
    # would collide)
    named = [f"{c:g}" for c in sweeps]
    twice = next((c for c in named if named.count(c) > 1), None)
    if twice is not None:
        raise ValueError(f"sweeps: chi = {twice} is given twice (to 6 digits)")
    check_nodes(nodes)
    check_scheme(scheme)
    check_mesh(mesh, params)
    check_int("jobs", jobs, 1)
    stability = stability or hopf_curves
    run = (params, alpha_min, alpha_max, chi_max, sweeps, jobs, seed_alpha, chi_floor, progress,
           bool(stability))
    if rtol is not None:
        check_rtol(rtol)
        if mesh is not None:
            raise ValueError("mesh and rtol exclude each other: rtol chooses the mesh")
        return _dynamics(_phase_to_rtol(run, scheme, rtol), chi_floor, progress, hopf_curves)
    default = nodes is None and mesh is None
    mesh = mesh if mesh is not None else rod_mesh(
        params, DEFAULT_PHASE_NODES if nodes is None else nodes)
    out = _phase_on(run, mesh, scheme or DEFAULT_PHASE_SCHEME,
                    ESTIMATE_FOLD_TOL if error_estimate else None)
    if error_estimate:
        _estimate(out)
        _check_seed(out, lambda seed: _check_seed_path(
            seed, (lambda phase, v: progress(v)) if progress else None))
    elif default:
        _check_default(out)
    return _dynamics(out, chi_floor, progress, hopf_curves)


def _dynamics(out, chi_floor, progress, hopf_curves):
    """The sweeps' growth rates (`_sweep_stability`; their states are let
    go either way) and, with `hopf_curves`, the curves through their Hopf
    points (`_hopf_curves`); `progress(None)` before each solve."""
    hook = (lambda: progress(None)) if progress is not None else None
    out = _sweep_stability(out, hook)
    return _hopf_curves(out, chi_floor, hook) if hopf_curves else out


# a Hopf point this close (rad) to where a curve crosses its sweep's chi
# lies on that curve
SAME_HOPF_RAD = 1e-6


def _hopf_curves(out, chi_floor, hook=None):
    """`out.hopf_curves`: the curves through the sweeps' Hopf points where
    a stable state starts to whirl (see `phase`)."""
    from .hopf import hopf_curve
    seeds = [(sw["chi"], h) for sw in out.sweeps
             for h in (sw.get("stability") or {}).get("hopf", ())
             if "error" not in h and min(h["unstable_modes"]) == 0]
    chis = sorted({sw["chi"] for sw in out.sweeps})
    out.hopf_curves = []
    bounds = ((out.alpha_min, out.alpha_max), (chi_floor, out.chi_max))
    for chi, h in seeds:
        if any(c == chi and abs(a - h["alpha"]) < SAME_HOPF_RAD
               for cv in out.hopf_curves for c, a in cv.crossings + [cv.seed[::-1]]):
            continue
        try:
            out.hopf_curves.append(hopf_curve(
                out.params, out.mesh, out.scheme, h["alpha"], chi, h["state"], h["frequency"],
                # (its own chi too: a loop crosses its sweep twice, and the
                # other crossing started a second copy; campaign 7)
                h["unstable_modes"], bounds, chis, hook))
        except RuntimeError as e:
            out.notes.append(f"the Hopf point at alpha = {math.degrees(h['alpha']):.8g} deg, "
                             f"chi = {chi:g} starts no Hopf curve: {e}")
    return out


def _sweep_stability(out, hook=None):
    """The growth rates at every kept state of every sweep (see `phase`);
    the states are let go either way."""
    import warnings
    from .stability import Path, along, check_warning, hopf_along
    for s in out.sweeps:
        states, index = s.pop("states", None), s.pop("state_index", None)
        if states is not None:
            path = Path(lambda v, s=s: out.params.replace(alpha=float(v), chi=s["chi"]),
                        out.scheme, "alpha", 0.0, math.pi, degrees=True)
            turns = s.get("fold_after", ())
            s["stability"] = st = along(out.params, out.mesh, path, index, states, s["alpha"],
                                        hook, check=True, turns=turns)
            if len(index):
                st["hopf"] = hopf_along(path, out.mesh, st, s["alpha"], states, hook, turns)
            w = check_warning(s["stability"], f"the sweep at chi = {s['chi']:g} from "
                              f"{s['start']}", "alpha", np.degrees(s["alpha"]), " deg")
            if w is not None:
                warnings.warn(w, RuntimeWarning, stacklevel=2)
    return out


def _phase_to_rtol(run, scheme, rtol):
    params, chi_max, seed_alpha = run[0], run[3], run[6]
    sol = _rtol_solution(params.replace(alpha=seed_alpha), chi_max, scheme, rtol, run[8])
    scheme, mesh = sol.scheme, sol.mesh

    # every fold and the cusp located to rtol/10 in the turning component
    # of the tangent, as by trace(rtol=...), and at least to the tolerance
    # of error_estimate (not the default 1e-9): the diagram is estimated,
    # and at 1e-9 the cusp's z_end estimate measures where the locator
    # stopped (on the paper's range at rtol = 1e-8, 0.81 of its true error;
    # 1.05 at 1e-11)
    fold_tol = fold_tol_for(rtol, ESTIMATE_FOLD_TOL)

    def checked(mesh):
        out = _phase_on(run, mesh, scheme, fold_tol)
        _estimate(out)
        _check_seed(out, lambda seed: _check_end(seed, sol))
        return out, _worst_relative(out, rtol=rtol)
    out, where = run_to_rtol(checked, mesh, rtol, scheme)
    if where is None:
        out.notes.append(f"rtol = {rtol:g}: no cusp or fold to check; the mesh is the one "
                         f"solve picks at chi_max")
    return out


def _worst_relative(out, floor=0.0, rtol=None):
    """The largest estimated relative error of a diagram and where it is
    (None where nothing was estimated; relative to max(|value|, floor));
    with `rtol`, a note of each value whose target lies beneath round-off
    (`beneath_roundoff`)."""
    def of(est, keys, where):
        return [(est.error[k], est.coarse[k], f"{k} {where}") for k in keys]
    seen = []
    for c, est in zip(out.cusps, out.cusp_estimates):
        if est is not None:
            seen += of(est, ("alpha", "chi", "z_end"), "of the cusp")
    for cv in out.fold_curves:
        if cv.seed_estimate:
            seen += [(cv.seed_estimate["chi"], cv.seed.value,
                      f"chi of the seed fold of {cv.name}"),
                     (cv.seed_estimate["z_end"], cv.seed.values["z_end"],
                      f"z_end at the seed fold of {cv.name}")]
        for e in cv.ends:
            if not math.isnan(e.error["alpha"]):
                seen += of(e, ("alpha", "z_end"), f"where {cv.name} meets chi_max")
    for sw in out.sweeps:
        for e in sw.get("fold_estimates") or ():
            if e is not None:
                seen += of(e, ("alpha", "z_end"), f"at a fold of the sweep at chi = {sw['chi']:g}")
    if rtol is not None:
        out.notes += [roundoff_note(what, v, rtol) for _, v, what in seen
                      if beneath_roundoff(v, rtol, floor)]
    return max(((relative(e, v, floor), what) for e, v, what in seen),
               key=lambda x: x[0]) if seen else (0.0, None)


def _estimate(out):
    """Error estimates of the cusp, the seed folds, the ends at chi_max and
    the sweeps' folds of `out`, from the halved mesh."""
    from .accuracy import chi_fold_estimate, cusp_estimate
    from .solve import ConvergenceError
    out.cusp_estimates = []
    for cv in out.fold_curves:
        for c in cv.cusps:
            try:
                out.cusp_estimates.append(cusp_estimate(out.params, cv, c, out.scheme,
                                                        fold_tol=out.options.fold_tol))
            except ConvergenceError as e:
                out.cusp_estimates.append(None)
                out.notes.append(f"no error estimate for the cusp: {e}")
    _estimate_curves(out)
    for sw in out.sweeps:
        sw["fold_estimates"] = []
        for (alpha, z_end, *_), f in zip(sw["folds"], sw["fold_states"]):
            try:
                est = None if f is None else chi_fold_estimate(
                    out.params, out.mesh, sw["chi"], (alpha, z_end, *f), out.scheme)
            except ConvergenceError as e:
                est = None
                out.notes.append(f"no error estimate: {e}")
            sw["fold_estimates"].append(est)


def _check_seed(out, check):
    """A check of `trace`'s on the seed trace (``check(seed)``, which adds
    to its notes), its notes made the diagram's."""
    seed = out.seed_trace
    before = len(seed.notes)
    check(seed)
    out.notes += [f"the seed trace at alpha = {math.degrees(out.seed_alpha):g} deg: {n}"
                  for n in seed.notes[before:]]


def _check_seed_path(seed, progress=None):
    """A note (in the seed trace's notes) where the seed trace made again
    on the halved mesh differs (`halved_differences`), whether its
    connected branch turns or not: the fold curves start at the seed's
    folds, and the estimates of each (Newton carries of those folds to
    the halved mesh) cannot see fold pairs this mesh adds or misses on the
    way, nor a branch it does not find.  (Box/30 at l1 0.4 with spin drag
    drew 6 fold curves for 10, with a seed fold 3.1x further off than
    estimated; gauss3/40 to chi 1e4 found no second branch, whose fold at
    chi 9173 starts a curve on the halved mesh: both without a note, an
    audit, 2026-12-21.)"""
    why, fine = halved_differences(seed, progress)
    if why:
        seed.notes.append(f"on the halved mesh ({fine.nodes} nodes) {'; '.join(why)}: the fold "
                          f"curves start at its folds, so this mesh may miss or add curves, "
                          f"which the error estimates do not cover (more nodes, or --rtol)")


def _estimate_curves(out):
    """Error estimates of every fold curve's seed fold and of its ends at
    chi_max, from the halved mesh; False where one could not be made."""
    from .accuracy import crossing_estimates, fold_estimate
    from .solve import ConvergenceError
    made = True
    for cv in out.fold_curves:
        try:
            cv.seed_estimate = fold_estimate(out.params.replace(alpha=out.seed_alpha), out.mesh,
                                             cv.seed, out.scheme).error
        except ConvergenceError as e:
            made = False
            out.notes.append(f"no error estimate for the seed fold of {cv.name}: {e}")
        cv.ends, failures = crossing_estimates(out.params, cv, out.chi_max, out.scheme)
        made = made and not failures
        out.notes += [f"no error estimate for an end of {cv.name} at chi_max: {e}"
                      for e in failures]
    return made


def _check_default(out):
    """The default mesh's check of itself (see `phase`)."""
    made = _estimate_curves(out)
    worst, where = _worst_relative(out, DEFAULT_CHECK_FLOOR)
    if worst <= DEFAULT_CHECK_RTOL and made:
        return
    why = (f"estimated relative error {worst:.1e} ({where})" if worst > DEFAULT_CHECK_RTOL
           else "an estimate on the halved mesh could not be made")
    out.notes.append(unresolved(out.mesh, out.scheme, why) + "; the diagram may be wrong "
                     "too (ask for rtol = 1e-8, or more nodes)")


def _phase_on(run, mesh, scheme, fold_tol=None):
    (params, alpha_min, alpha_max, chi_max, sweeps, jobs, seed_alpha, chi_floor, progress,
     keep_states) = run
    notes = []
    opts = default_options(**_tol(fold_tol))
    # sweeps from the extended end first; one from the folded end only where
    # the first did not already arrive there folded (then it is the same curve)
    jobs_args = [(params, mesh, float(c), "extended", alpha_min, alpha_max, scheme, fold_tol,
                  keep_states) for c in sweeps]
    pool = ProcessPoolExecutor(max_workers=jobs) if jobs > 1 else None
    futures = [pool.submit(_sweep_job, a) for a in jobs_args] if pool else None
    try:
        seed = trace(params.replace(alpha=seed_alpha), chi_max, mesh=mesh, options=opts,
                     scheme=scheme, progress=(lambda phase, v: progress(v)) if progress
                     else None)
        folds = [f for b in seed.branches for f in b.branch.folds if f.located]
        curves = []
        for f in folds:
            if any(point_on_curve(c, 0, seed_alpha) and
                   any(abs(q[1] / f.value - 1) < 1e-6 for q in point_on_curve(c, 0, seed_alpha))
                   for c in curves):
                continue
            floor = chi_floor
            if f.value < chi_floor:
                # (a seed fold below the floor starts its curve there: a
                # rod standing against its weight, G -30, folds at chi 7.13)
                # (a hair below: the half heading down lands at once, on a
                # point of its own rather than on the fold again)
                floor = f.value * (1.0 - 1e-6)
                notes.append(f"the seed's fold at chi = {f.value:.6g} lies below chi_floor = "
                             f"{chi_floor:g}: its fold curve is followed from there up")
            try:
                cv = fold_curve(params.replace(alpha=seed_alpha), mesh, f,
                                first_bounds=(alpha_min, alpha_max),
                                chi_bounds=(floor, chi_max), options=replace(opts, dlam_max=0.1),
                                name=f"fold_curve_{len(curves)}", progress=progress,
                                scheme=scheme)
            except ConvergenceError as e:
                notes.append(f"no fold curve from the seed's fold: {e}")
                continue
            if any(_same_ends(cv, c) for c in curves):
                # the seed's two folds near a cusp on one closed curve, which
                # passes alpha = seed_alpha twice between two stored points
                # (l1 0.43, kappa_r 0.01: folds 0.09 apart in chi, 0.03 deg
                # from the cusp), so the check above missed it
                continue
            curves.append(cv)
            curves[-1].seed = f
        if not folds:
            notes.append(f"no fold at alpha = {math.degrees(seed_alpha):g} deg up to "
                         f"chi = {chi_max:g}: no fold curve (the sweeps show any bistability "
                         f"at other angles; another seed angle may start a curve there)")
        # (in this process the sweeps answer `progress` too: the CLI's
        # Ctrl-C waited up to 4 s for the default diagram's last ones)
        sweeps_out = ([fu.result() for fu in futures] if pool
                      else [_sweep_job(a, progress) for a in jobs_args])
        more = [(params, mesh, s["chi"], "folded", alpha_min, alpha_max, scheme, fold_tol,
                 keep_states) for s in sweeps_out
                if not (s["stop_reason"].startswith("reached the upper")
                        and label_of(s["z_end"][-1], params) == "folded")]
        sweeps_out += (list(pool.map(_sweep_job, more)) if pool
                       else [_sweep_job(a, progress) for a in more])
        for s in sweeps_out:
            if len(s["z_end"]):
                s["end_label"] = label_of(s["z_end"][-1], params)
            else:
                s["end_label"] = ""
                notes.append(f"sweep at chi = {s['chi']:g} from {s['start']}: "
                             f"{s['stop_reason']}")
    finally:
        if pool:
            pool.shutdown(cancel_futures=True)
    cusps = [c for cv in curves for c in cv.cusps]
    notes += _folds_on_no_curve(sweeps_out, curves)
    return PhaseResult(params, mesh, alpha_min, alpha_max, chi_max, seed_alpha, curves, cusps,
                       sweeps_out, notes, opts, [], scheme, seed_trace=seed)


def _same_ends(a, b):
    """Whether two fold curves end at the same two points (one curve)."""
    ends = lambda c: sorted(((c.first[0], c.chi[0]), (c.first[-1], c.chi[-1])))
    return all(abs(x[0] - y[0]) <= 1e-6 and abs(x[1] / y[1] - 1.0) <= 1e-6
               for x, y in zip(ends(a), ends(b)))


# a sweep's fold and a fold curve's point at the same chi are one fold of one
# mesh, both located by Newton: far apart, the curve is not in the diagram
SWEEP_FOLD_ON_CURVE = 1e-5  # rad


def _folds_on_no_curve(sweeps, curves):
    """Notes for the sweeps' folds that lie on none of the fold curves: the
    diagram misses part of the boundary there (a seed angle whose trace
    has no fold on that curve: a narrow alpha window, or folds inside the
    region where three states meet)."""
    notes = []
    for s in sweeps:
        alphas = [q[0] for c in curves for q in point_on_curve(c, 1, s["chi"])] \
            if s["folds"] else []
        off = [a for a, *_ in s["folds"]
               if not any(abs(a - b) <= SWEEP_FOLD_ON_CURVE for b in alphas)]
        if off:
            notes.append(f"the sweep at chi = {s['chi']:g} from {s['start']} has folds on no "
                         f"fold curve, at alpha = "
                         f"{', '.join(f'{math.degrees(a):.6g}' for a in off)} deg: the diagram "
                         f"misses that part of the boundary (another seed angle may start it)")
    return notes
