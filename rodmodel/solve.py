"""One steady state at a requested chi, on a named branch."""
import math
from dataclasses import dataclass, field

import numpy as np

from relax import newton

from .model import OBSERVABLES, carried, observables, rest_state, rod_mesh, rod_system
from .parameters import RodParameters, check_real

# gauss3 on 40 nodes, as for trace and phase: against gauss3 on 320 nodes
# z_end is within 4e-11 / 4e-10 / 7e-9 at chi = 1e3 / 1e4 / 1e5 (box on
# 1600 nodes, the default until then: 3e-7 / 4e-7 / 7e-7), in a third of
# box's time (README)
DEFAULT_NODES = 40
DEFAULT_SCHEME = "gauss3"
# The default mesh checks itself by a Newton carry of its result to the
# halved mesh (a few 10 ms): a relative estimate of z_end or twist_held
# above this, 100x the 1e-8 the default is meant for, is a rod it does not
# resolve (rotational drag kappa_r 0.1, alpha 45, l1 0.4: 6e-6 at chi 1e3,
# at 1e4 Newton cannot even carry it; without rotational drag 1e-8 at 1e4
# and 2e-7 at 1e5)
DEFAULT_CHECK_RTOL = 1e-6
# ... relative to max(|q|, 1): an observable that is zero by symmetry (the
# twist of a rod folded flat at 180 deg, -5e-32 with an estimate of 2e-32)
# or passes through zero (z_end of a folded rod with l1 near 1/2) has no
# relative error to speak of, and the rod's length and moments are O(1)
DEFAULT_CHECK_FLOOR = 1.0
CHI_START = 1e-2  # below this Newton starts from the rest state itself


class ConvergenceError(RuntimeError):
    """Newton did not converge; `result` holds the last NewtonResult."""

    def __init__(self, message, result=None, chi=None):
        super().__init__(message)
        self.result = result
        self.chi = chi


@dataclass
class RodSolution:
    """A converged steady state.

    Attributes
    ----------
    params : RodParameters
    mesh : relax.Mesh
    s : ndarray, shape (M,)
        Arclength of every node (the kink appears twice).
    state : ndarray, shape (M, 15)
        Columns r, d3, d1, F, M (x, y, z each), as in MODEL.md.
    converged : bool
        Always True for a returned solution; failures raise ConvergenceError.
    newton_iterations : int
        Newton iterations of the last solve (at the requested chi).
    residual_norm : float
        Max-norm of the discrete residual.
    residual_history : list of float
        Residual max-norm at every Newton iterate of the last solve.
    z_end, x_end, y_end, twist_held, twist_free, moment_held, r_perp_max : float
        Observables named as in MODEL.md.
    scheme : str
        The discretization used.
    error_estimate : dict or None
        Estimated absolute error per observable (see `solve`).
    richardson : dict or None
        Box scheme only: the Richardson-extrapolated observables.
    path_folds : int
        Turning points in chi of the continuation of the connected branch
        that led to this state (0 where Newton started from rest).
    """
    params: RodParameters
    mesh: object
    state: np.ndarray
    converged: bool
    newton_iterations: int
    residual_norm: float
    residual_history: list
    values: dict = field(repr=False)
    scheme: str = "box"
    error_estimate: dict = None
    richardson: dict = None
    rtol: float = None
    path_folds: int = 0

    def __post_init__(self):
        for k, v in self.values.items():
            setattr(self, k, v)

    @property
    def s(self):
        return self.mesh.s

    @property
    def nodes(self):
        return self.mesh.nodes


def solve_at(params, mesh, Y0, scheme="box", **newton_options):
    """Newton at `params` from the guess Y0 on `mesh`; a `relax.NewtonResult`."""
    return newton(rod_system(params, mesh, scheme), Y0, params.as_array(), **newton_options)


def solve_carried(params, mesh, Y, scheme, to, **newton_options):
    """Newton at `params` on the mesh `to` from the state Y on `mesh`,
    carried there by each guess of `model.carried` in turn: the result of
    the first that converges, else of the first."""
    results = []
    for guess in carried(params.as_array(), mesh, Y, scheme, to):
        results.append(solve_at(params, to, guess, scheme, **newton_options))
        if results[-1].converged:
            return results[-1]
    return results[0]


class BranchNotFound(RuntimeError):
    """The requested branch does not exist at this chi (or was not found)."""


BRANCHES = ("connected", "second")


ORDERS = {"box": 2, "gauss2": 4, "gauss3": 6, "gauss4": 8}
# pilot meshes of the accuracy-driven solve, and the scheme for a tolerance
# (from benchmarks/bench_work_precision.py: the cheapest scheme at each error)
PILOT_NODES = {"box": 100, "gauss2": 24, "gauss3": 16, "gauss4": 12}
# what rtol and the default's check hold to the target: z_end and
# twist_held relative to themselves, and the end's (x, y) relative to the
# rod's length (they pass through 0 as the rod turns about z). The (x, y)
# are what a mesh fails first at small Gamma, where d1 turns l1 M.d3 /
# Gamma about the held leg (Gamma 0.03, chi 1e3, gauss3/40: z_end to 5e-11,
# x_end 1.7e-2 off)
TARGETED = ("z_end", "twist_held", "x_end", "y_end")
FLOORS = {"x_end": 1.0, "y_end": 1.0}


def target_relative(err, sol):
    """The largest of the errors `err` (of TARGETED) relative to sol's
    values, as rtol measures them (FLOORS)."""
    return max(relative(err[k], getattr(sol, k), FLOORS.get(k, 0.0)) for k in TARGETED)


# an estimated error this small (absolute) is round-off, not discretization:
# the estimates are differences of values on two meshes, each converged by
# Newton in a norm that scales every unknown by max(1, |y|), so on O(1)
# states they carry a few 1e-16 of noise.  A value zero by symmetry (z_end
# of a rod folded flat on the axis, alpha 180 deg, l1 1/2) has no relative
# error to estimate: relative to itself, that noise sent rtol = 1e-6 to
# 3.5e5 nodes and a "not met" warning
ROUNDOFF = 1e-14


def beneath_roundoff(value, rtol, floor=0.0):
    """Whether a relative target rtol on `value` (relative to max(|value|,
    floor)) asks for an absolute error below ROUNDOFF where the value itself
    is above it: such a target can be neither met nor checked (z_end =
    -5.43e-9 at rtol 1e-8 asks for 5.4e-17; its estimate, 8.5e-15, counted as
    round-off, and rtol said nothing)."""
    return abs(value) > ROUNDOFF and rtol * max(abs(value), floor) < ROUNDOFF


def roundoff_note(what, value, rtol):
    """What `beneath_roundoff` found, in words."""
    return (f"rtol = {rtol:g} cannot be met for {what} = {value:.3g}: it asks for an absolute "
            f"error of {rtol * abs(value):.1e}, below the round-off of the state (about "
            f"{ROUNDOFF:g}), so only the absolute error is known")


def relative(err, value, floor=0.0):
    """err relative to |value|, or to `floor` where |value| is smaller; 0
    for an err at round-off (ROUNDOFF)."""
    if err <= ROUNDOFF:
        return 0.0
    return err / max(abs(value), floor, 1e-300)


# two states of one mesh closer than this (max-norm, relative to the first's
# largest entry) are one solution: distinct solutions are far further apart
SAME_STATE_RTOL = 1e-6


def same_state(Y1, Y2):
    """Whether two converged states on one mesh are the same solution."""
    return float(np.max(np.abs(Y1 - Y2)) / max(1.0, np.max(np.abs(Y1)))) < SAME_STATE_RTOL


def scaled_for(mesh, rel, rtol, scheme):
    """The factor that brings an estimated relative error `rel` of `scheme`
    to half of rtol (half: the estimate is itself only accurate to O(h)),
    and `mesh` with its intervals scaled by it (rounded up, and at least one
    a segment: a rod that the scheme represents exactly, straight or at
    rest, estimates rel = 0)."""
    from relax import Mesh
    shrink = (rel / (0.5 * rtol)) ** (1.0 / ORDERS[scheme])
    return shrink, Mesh(mesh.breaks, [max(1, int(math.ceil(m * shrink))) for m in mesh.intervals])


MAX_NODES = 10**7


def check_int(name, value, low, high=None):
    """ValueError unless value is an integer >= low (and <= high)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low or \
            (high is not None and value > high):
        allowed = (f"{low} <= {name} <= {high:.0g}" if high is not None
                   else f"{name} >= {low}")
        raise ValueError(f"{name} = {value!r} is out of range: allowed an integer {allowed}")


def check_nodes(nodes):
    """ValueError unless nodes is None or an integer in [8, MAX_NODES]."""
    if nodes is not None:
        check_int("nodes", nodes, 8, MAX_NODES)


def check_scheme(scheme):
    """ValueError unless scheme is None or one of ORDERS."""
    if scheme is not None and scheme not in ORDERS:
        raise ValueError(f"scheme = {scheme!r} is not one of {tuple(ORDERS)}")


def check_rtol(rtol):
    """ValueError unless rtol is a number in [1e-13, 1)."""
    if not 1e-13 <= check_real("rtol", rtol) < 1:
        raise ValueError(f"rtol = {rtol!r} is out of range: allowed 1e-13 <= rtol < 1")


def scheme_for(rtol):
    """The cheapest scheme for a relative tolerance (see the README)."""
    return "box" if rtol >= 1e-4 else ("gauss2" if rtol >= 1e-6 else "gauss3")


def solve(params, nodes=None, branch="connected", mesh=None, chi_start=CHI_START,
          scheme=None, error_estimate=False, rtol=None, progress=None, **newton_options):
    """Steady state of the rod at ``params.chi``.

    ``branch="connected"``: the state on the branch through the rest state.
    Below `chi_start` Newton starts from the rest state itself, or for a
    rod with weight from the rest state with G raised from 0 by
    continuation (the equilibrium connected to the weightless rod); above, the
    branch is followed from chi_start by pseudo-arclength continuation in
    log chi (through folds, if it has any) and the state is taken where it
    reaches chi.  ``branch="second"``: the other state at chi that the
    fold count calls stable (folded if the connected one extends, and the
    reverse; the dynamics may not agree: `rodmodel.stability`), found by
    continuation in alpha from a rod that is unambiguously so (see
    `rodmodel.trace`).  The result is polished by Newton at fixed chi,
    whose history is reported.  On a mesh of more than 2 SEQUENCE_PILOT
    nodes the path is followed on SEQUENCE_PILOT nodes and the state
    carried up by Newton, unless that path turns and is not confirmed on
    the pilot's doubled mesh (`_sequenced`).

    Parameters
    ----------
    params : RodParameters
    nodes : int, optional
        Mesh points in all (spacing about 1/nodes), 8 <= nodes <= 1e7.
        Without `nodes`, `mesh`, `rtol` and `error_estimate`, DEFAULT_NODES,
        and the solve checks itself: a RuntimeWarning when the result
        carried to the halved mesh by Newton moves z_end, twist_held or the
        end's (x, y) by more than DEFAULT_CHECK_RTOL (relative, as
        estimated error, to max(|q|, 1)), or
        cannot be carried there: a rod this mesh does not resolve.  Where
        the path to chi did not turn (`path_folds` 0), that carry is the
        one `error_estimate` makes, and the result keeps its estimates.
    branch : {"connected", "second"}
    mesh : relax.Mesh, optional
        Use this mesh (its breaks must be the kink positions) instead of the
        uniform one of `nodes` points; for refinement studies.
    chi_start : float
        Where continuation starts.
    scheme : {"box", "gauss2", "gauss3", "gauss4"}, optional
        Discretization: box (implicit midpoint, order 2) or Gauss-Legendre
        collocation with 2, 3 or 4 stages (orders 4, 6 and 8); default
        `DEFAULT_SCHEME` (gauss3), or the choice of `rtol`.
    error_estimate : bool
        Also solve on the mesh with every interval halved (Newton from the
        interpolated solution) and report in `error_estimate` the estimated
        error of every observable, |q_N - q_2N| 2^p / (2^p - 1) for a scheme
        of order p; for the box scheme `richardson` holds the extrapolated
        values q_2N + (q_2N - q_N) / 3.  With `rtol`, on the mesh rtol
        chose, in place of rtol's own estimates of the four it aims at.
        A RuntimeWarning where the estimate may understate the error: the
        halved mesh's path to chi turns another number of times, reaches
        another state, or Newton cannot carry the state there; or the two
        differ by more than ASYMPTOTIC (relative, as rtol measures) and the
        mesh halved again shows them short of the scheme's order.
    rtol : float, optional
        Accuracy target instead of a mesh: the scheme (`scheme_for`) and
        the mesh are chosen so that the estimated relative error of
        `z_end` and `twist_held`, and that of `x_end` and `y_end` relative
        to the rod's length, is below rtol, from a pilot pair of small
        meshes (checked on a halved mesh when the pair is not yet in its
        asymptotic range; a RuntimeWarning if the target is still missed
        after RTOL_ROUNDS); `nodes` is then ignored.
    progress : callable, optional
        ``progress(value)`` after every accepted point of the continuations
        in chi on the way, and in alpha in the search for the second state
        (value: chi or alpha), pilots' included, and before every
        factorization of the Newton carries up from a pilot (value chi);
        not in the short continuation in G that starts a rod with weight.  Its return value
        is ignored: an exception raised in it stops the solve and
        propagates (the CLI's interrupt check does this).
    **newton_options
        Passed to `relax.newton` (xtol, ftol, max_iter, lambda_min).

    Returns
    -------
    RodSolution

    Raises
    ------
    ConvergenceError
        When chi cannot be reached.
    BranchNotFound
        When ``branch="second"`` and the rod has no second state at chi.
    ValueError
        For a bad `nodes` or `branch`.
    """
    if not isinstance(params, RodParameters):
        raise ValueError("params must be a RodParameters")
    default = nodes is None and mesh is None
    check_nodes(nodes)
    nodes = DEFAULT_NODES if nodes is None else nodes
    if branch not in BRANCHES:
        raise ValueError(f"branch = {branch!r} is not one of {BRANCHES}")
    check_scheme(scheme)
    check_mesh(mesh, params)
    chi_start = check_real("chi_start", chi_start)
    if not 0 < chi_start < math.inf:
        raise ValueError(f"chi_start = {chi_start!r} is out of range: allowed 0 < chi_start < inf")
    if branch == "second" and len(params.kinks) != 1:
        raise ValueError("branch = 'second' needs a rod with one kink (the second state is "
                         "found by continuation in its angle)")
    if branch == "second" and params.chi == 0:
        # with no load the rod is unloaded everywhere (F = M = 0 from the
        # free end), so unique; under its weight there may be another
        # state, but the search for it runs in log chi
        raise BranchNotFound("no second state at chi = 0: with no weight the rod at rest has "
                             "one state, the rest state" if params.G == 0 else
                             "the second state is sought by continuation in log chi, which "
                             "chi = 0 is not on: ask for a small chi > 0 (say 1e-3)")
    if rtol is not None:
        check_rtol(rtol)
        sol = solve_to_rtol(params, branch, chi_start, scheme or scheme_for(rtol), rtol,
                            newton_options, progress=progress)
    else:
        scheme = scheme or DEFAULT_SCHEME
        sol = _sequenced(params, nodes, branch, mesh, chi_start, scheme, newton_options,
                         progress)
    if error_estimate:
        # (with rtol too: its own estimates are of the four it aims at, and
        # error_estimate asks for every observable; campaign 17, D6)
        fine, doubts = _halved(sol, branch, chi_start, newton_options, progress)
        _estimate(sol, fine)
        doubts += _far_apart(sol, fine, newton_options)
        if doubts:
            import warnings
            warnings.warn(f"the error estimate at chi = {sol.params.chi:g} on {sol.mesh.nodes} "
                          f"nodes ({sol.scheme}) may understate the error: "
                          + "; ".join(doubts) + " (ask for rtol, or more nodes)",
                          RuntimeWarning, stacklevel=2)
        rel = target_relative(sol.error_estimate, sol) if rtol is not None else None
        if rel is not None and rel > rtol:
            # (rtol's own estimate, from its pilot meshes, chose the mesh;
            # the one reported is this: review 18, S3)
            import warnings
            warnings.warn(f"rtol = {rtol:g}: the halved mesh estimates relative error "
                          f"{rel:.1e} on the {sol.mesh.nodes} nodes rtol chose, above it",
                          RuntimeWarning, stacklevel=2)
    elif default and rtol is None:
        _check_default(sol, newton_options)
    return sol


UNRESOLVED = "does not resolve this rod"


def unresolved(mesh, scheme, why, where=""):
    """What a default mesh's check of itself says when it fails (the
    default scheme on it is meant for about 1e-8; another, asked for, not)."""
    meant = ", meant for about 1e-8," if scheme == DEFAULT_SCHEME else ""
    return f"the default mesh ({mesh.nodes} nodes, {scheme}){meant} {UNRESOLVED}{where}: {why}"


def _check_default(sol, newton_options):
    """The default mesh's check of itself (see `solve`).  Where the path to
    chi did not turn, the carry is what `error_estimate` would make (see
    `_halved`), so the solution keeps it as its `error_estimate`."""
    fine = sol.mesh.refined(2)
    try:
        carried = refine(sol, fine, **newton_options)
    except ConvergenceError:
        why = f"Newton cannot carry the result to the halved mesh ({fine.nodes} nodes)"
    else:
        err = halved_mesh_estimate({k: getattr(sol, k) for k in TARGETED}, carried.values,
                                   sol.scheme)[0]
        if not sol.path_folds:
            _estimate(sol, carried)
        rel, worst = max((relative(err[k], getattr(sol, k), DEFAULT_CHECK_FLOOR), k)
                         for k in TARGETED)
        if rel <= DEFAULT_CHECK_RTOL:
            return
        why = f"estimated relative error {rel:.1e} of {worst}"
    import warnings
    warnings.warn(unresolved(sol.mesh, sol.scheme, why, f" at chi = {sol.params.chi:g}")
                  + " (ask for rtol = 1e-8, or more nodes)", RuntimeWarning, stacklevel=3)


def _halved(sol, branch, chi_start, newton_options, progress=None):
    """The solution on sol's mesh halved, for its error estimate, and what
    makes the estimate doubtful (phrases; `solve` warns with them): Newton
    from sol; but where sol's path to chi turned, or Newton cannot carry
    it, the state the path reaches there (`_sequenced`: the halved mesh
    may follow the branch to another state, and the estimate must say
    so).  A path that turns another number of times than sol's went
    along another stretch of the branch: with spin drag at chi 1e4 to
    8e4, where coarse paths turn 4 to 12 times, the 6 such pairs of an
    audit of 32 random rods (2026-12-21) understated the error by 3 to
    33x."""
    mesh = sol.mesh.refined(2)
    try:
        fine = refine(sol, mesh, **newton_options)
    except ConvergenceError:
        fine = None
    if fine is not None and not sol.path_folds:
        return fine, []
    path = _sequenced(sol.params, None, branch, mesh, chi_start, sol.scheme, newton_options,
                      progress)
    doubts = []
    if fine is None:
        doubts.append(f"Newton cannot carry the state to the halved mesh ({mesh.nodes} nodes), "
                      f"so the estimate is against the state that mesh's own path reaches")
    elif not same_state(fine.state, path.state):
        doubts.append(f"the {branch} branch on {mesh.nodes} nodes reaches another state than "
                      f"on {sol.mesh.nodes}, and the estimate is against that state")
    if path.path_folds != sol.path_folds:
        doubts.append(f"the path to chi turns {path.path_folds} times on {mesh.nodes} nodes "
                      f"and {sol.path_folds} on {sol.mesh.nodes}")
    return path, doubts


def _far_apart(sol, fine, newton_options):
    """`order_doubt` of the pair (sol, fine), as a list of doubts."""
    def finer():
        try:
            return refine(fine, fine.mesh.refined(2), **newton_options).values
        except ConvergenceError:
            return None
    doubt = order_doubt(sol.values, fine.values, finer, sol.scheme)
    return [doubt] if doubt else []


def order_doubt(coarse, fine, finer, scheme):
    """Whether a pair of values of TARGETED, on a mesh (`coarse`) and on it
    halved (`fine`), is short of its asymptotic range, where the next
    halving need not shrink the difference by 2^p and an estimate from it
    can be low: the doubt in words, or None.  Only a pair further apart
    than ASYMPTOTIC (as rtol trusts its pilots; relative as rtol measures)
    is checked, by `finer()`, the values on the mesh halved again (None
    where Newton cannot make them): an observed order below half the
    scheme's in any observable (differences above round-off) is the doubt.
    In an audit of random rods the pairs 1e-3 to 6e-2 apart whose
    estimates held (to 1.17x) showed orders from 1.29 (box) and 3.69
    (gauss2) up; gauss4/16 at chi 4.2e4 with spin drag showed -3.0 (z_end
    4.3e-4 estimated, 3.9e-3 true), gauss2/30 at 3.7e3 -0.30 (y_end
    understated 2.2x)."""
    step = {k: abs(coarse[k] - fine[k]) for k in TARGETED}
    rels = {k: relative(step[k], coarse[k], FLOORS.get(k, 0.0)) for k in TARGETED}
    rel, worst = max((v, k) for k, v in rels.items())
    if rel <= ASYMPTOTIC:
        return None
    apart = f"the halved mesh moves {worst} by {rel:.1e} (relative)"
    third = finer()
    if third is None:
        return (f"{apart}, and Newton cannot carry its state to the mesh halved again to "
                f"check that the pair is in its asymptotic range")
    p = ORDERS[scheme]
    seen = []
    for k in TARGETED:
        d2 = abs(fine[k] - third[k])
        if rels[k] > 0.0 and d2 > 0.0:
            q = math.log2(step[k] / d2)
            if q < 0.5 * p:
                seen.append((q, k))
    if not seen:
        return None
    q, k = min(seen)
    return (f"{apart}, and its observed order in {k}, from the mesh halved again, is {q:.1f} "
            f"where {scheme}'s is {p}: the pair is not yet in its asymptotic range")


def refine(sol, mesh, **newton_options):
    """The solution on another mesh (same segments), by Newton from `sol`
    carried onto it by its scheme's interpolant."""
    result = solve_carried(sol.params, sol.mesh, sol.state, sol.scheme, mesh, **newton_options)
    if not result.converged:
        raise ConvergenceError(f"Newton on the refined mesh: {result.message}", result,
                               sol.params.chi)
    out = _solution(sol.params, mesh, result, sol.scheme)
    out.path_folds = sol.path_folds  # (the path that led to sol led here)
    return out


def halved_mesh_estimate(coarse, fine, scheme):
    """From values on a mesh and on the same mesh halved (dicts), the
    estimated error of the first, |q_N - q_2N| 2^p / (2^p - 1) for a scheme
    of order p, and for the box scheme the Richardson values
    q_2N + (q_2N - q_N) / 3 (else None)."""
    p = ORDERS[scheme]
    f = 2.0 ** p / (2.0 ** p - 1.0)
    err = {k: abs(coarse[k] - fine[k]) * f for k in coarse}
    rich = ({k: fine[k] + (fine[k] - coarse[k]) / 3.0 for k in coarse}
            if scheme == "box" else None)
    return err, rich


def _estimate(sol, fine):
    """Errors of sol's observables from the solution on the halved mesh."""
    err, rich = halved_mesh_estimate({k: getattr(sol, k) for k in OBSERVABLES},
                                     {k: getattr(fine, k) for k in OBSERVABLES}, sol.scheme)
    sol.error_estimate = err
    if rich is not None:
        sol.richardson = rich


# a pilot pair whose z_end or twist_held differ by more than this is taken
# as not yet in its asymptotic range: the error it predicts for a finer mesh
# is then checked on that mesh halved (see solve_to_rtol)
ASYMPTOTIC = 1e-3
RTOL_ROUNDS = 3
# the scaled mesh's error as its pilot pair and it show it is held to this
# share of rtol: the pilot's own is aimed at half, and a pair just short of
# its asymptotic range sees about a tenth too little (chi 3e5, gauss2/109:
# 9.1e-7 seen, 1.0017e-6 true at rtol 1e-6)
SEEN_MARGIN = 0.75
# doublings of a pilot whose continuation does not follow the branch as
# the doubled mesh's does, at most
PILOT_ROUNDS = 4


def solve_to_rtol(params, branch, chi_start, scheme, rtol, newton_options, climb=False,
                  progress=None):
    """A pilot pair (N, 2N) estimates the error of the finer (where the
    pilot's path may not follow the branch, it is checked and doubled,
    PILOT_ROUNDS times at most); the mesh is scaled by the factor the
    scheme's order predicts for half the target.  That prediction is
    trusted when the pair agree to ASYMPTOTIC; else the scaled mesh is
    itself halved, and so on, RTOL_ROUNDS times at most.  Where the coarser
    state is too far off for Newton on the finer mesh, the finer is solved
    afresh (continuation from chi_start).

    With `climb`, a scheme of higher order where the pilots predict that
    its mesh costs less per Newton iteration (`_RtolRun.cheapest`): for a
    trace or a diagram, which take hundreds of steps on the mesh.  A single
    solve does not climb: its cost is its pilots' continuation, and
    piloting a second scheme costs more than the smaller mesh saves (alpha
    45, l1 0.4, kappa_r 0.1, chi 1e4 at 1e-6: gauss2 on 2326 nodes, 15 s,
    gauss3 on 602, 18 s; climbing, 29 s).  `progress` as for `solve`."""
    run = _RtolRun(params, branch, chi_start, rtol, newton_options, progress)
    scheme, (a, b) = run.cheapest(scheme, climb)
    return run.refined(scheme, a, b)


# cost of a node per Newton iteration against gauss2, from
# benchmarks/bench_scaling.py (full run at 6e6456a, 1e3 nodes: box 7.3,
# gauss2 30.4, gauss3 62.3 us per node and solve; before the block-
# triangular W, 6.8, 39.6, 86.4; gauss4 measured later at 3.5x gauss2,
# 105 us, with gauss3 at 1.97x): what the steps of a trace on the mesh cost
NODE_COST = {"box": 0.24, "gauss2": 1.0, "gauss3": 2.05, "gauss4": 3.5}
HIGHER = {"box": "gauss2", "gauss2": "gauss3", "gauss3": "gauss4"}
CLIMB_GAIN = 2.0


class _RtolRun:
    """The steps of `solve_to_rtol` for one rod, branch and target."""

    def __init__(self, params, branch, chi_start, rtol, newton_options, progress=None):
        self.params, self.branch, self.chi_start = params, branch, chi_start
        self.rtol, self.newton_options, self.progress = rtol, newton_options, progress

    def fresh(self, scheme, mesh, nodes=None):
        return _solve_on(self.params, nodes, self.branch, mesh, self.chi_start, scheme,
                         self.newton_options, self.progress)

    def carried(self, prev, mesh):
        try:
            return refine(prev, mesh, **self.newton_options)
        except ConvergenceError:
            return None

    def on(self, prev, mesh):
        c = self.carried(prev, mesh)
        return c if c is not None else self.fresh(prev.scheme, mesh)

    @staticmethod
    def estimate(a, b):
        """The pair's relative difference, and the estimated errors of b
        (absolute, per observable) and their largest relative value."""
        p = ORDERS[b.scheme]
        step = {k: abs(getattr(b, k) - getattr(a, k)) for k in TARGETED}
        err = {k: d / (2.0 ** p - 1.0) for k, d in step.items()}
        return (target_relative(step, b), err, target_relative(err, b))

    def pilot(self, scheme):
        """The pilot pair (a, b) of `scheme`.

        Which state: a pilot mesh too coarse to follow the branch
        (rotational drag can make it fold many times: the 24-node gauss2
        pilot of alpha 45, l1 0.4, kappa_r 0.1 arrives at chi = 1e4 on
        another state, which Newton then carried to every finer mesh with a
        small error estimate) shows where the path to chi turns or the pair
        is not yet asymptotic.  There the finer pilot is reached by
        continuation as well: on one mesh the two are the same solution or
        two different ones, and until they are the same the pilot is
        doubled."""
        a = self.fresh(scheme, None, PILOT_NODES[scheme])
        b = self.carried(a, a.mesh.refined(2))
        doublings = 0
        while b is None or a.path_folds or self.estimate(a, b)[0] > ASYMPTOTIC:
            c = self.fresh(scheme, a.mesh.refined(2))
            if b is not None and same_state(b.state, c.state):
                break
            if doublings == PILOT_ROUNDS:
                import warnings
                warnings.warn(f"the branch to chi = {self.params.chi:g} is not followed alike "
                              f"on {a.mesh.nodes} and {c.mesh.nodes} nodes: the state found "
                              f"may not be the {self.branch} one", RuntimeWarning, stacklevel=5)
                b = c
                break
            a, b = c, self.carried(c, c.mesh.refined(2))
            doublings += 1
        return a, b

    def cost(self, a, b):
        """What the mesh the pair predicts for rtol costs per iteration."""
        mesh = scaled_for(b.mesh, self.estimate(a, b)[2], self.rtol, b.scheme)[1]
        return NODE_COST[b.scheme] * max(mesh.nodes, b.mesh.nodes)

    def cheapest(self, scheme, climb):
        """From `scheme` up the orders (with `climb`; else `scheme`): the
        scheme whose pilots predict the cheapest mesh, and its pilot pair.
        A higher order is piloted only where it could cost CLIMB_GAIN times
        less (its cheapest mesh being its pilot pair's finer one).  For the
        benchmark rods `scheme_for`'s scheme is the cheapest, or nearly;
        rotational drag needs 4 to 5 times fewer gauss3 nodes than gauss2
        (alpha 90, kappa_r 0.3, to chi 1e3 at 1e-6: the trace on gauss3/250
        92 s, on gauss2/1076 165 s, both before 21266ad cut the repeated
        search for its second branch)."""
        pair = self.pilot(scheme)
        cost = self.cost(*pair)
        while climb and scheme in HIGHER:
            up = HIGHER[scheme]
            if cost <= CLIMB_GAIN * NODE_COST[up] * 2 * PILOT_NODES[up]:
                break
            try:
                pair_up = self.pilot(up)
            except ConvergenceError:
                break
            cost_up = self.cost(*pair_up)
            if cost_up >= cost and not self.better_resolved(pair, pair_up):
                break
            scheme, pair, cost = up, pair_up, cost_up
        return scheme, pair

    def better_resolved(self, pair, pair_up):
        """Whether the higher order's pilots arrive at another state than
        the lower's (their finer pilots further apart than ASYMPTOTIC) and
        resolve it better (a smaller estimated error): the lower pair's
        cost is then that of another state, so it is no argument against
        the higher.  With spin drag at chi kappa_r 1e3 (alpha 87, G 6.8,
        chi 1e4) gauss2/26 and /50 agree on z_end 0.657, a state Newton
        cannot carry to 98 nodes, whose own paths reach 0.456 (and 194
        and 386 nodes 0.415 and 0.4747), and gauss3/66 and /130 on 0.4746,
        the state of finer meshes of both schemes: by cost the trace kept
        gauss2, followed its path afresh on the 506 nodes its pilots asked
        for, and then traced on 2482."""
        b, b_up = pair[1], pair_up[1]
        apart = target_relative({k: abs(getattr(b, k) - getattr(b_up, k)) for k in TARGETED},
                                b_up)
        return apart > ASYMPTOTIC and self.estimate(*pair_up)[2] < self.estimate(*pair)[2]

    def refined(self, scheme, a, b):
        """From the pilot pair, the solution on the mesh that meets rtol."""
        rtol, p = self.rtol, ORDERS[scheme]
        for _ in range(RTOL_ROUNDS):
            diff, err, rel = self.estimate(a, b)
            shrink, mesh = scaled_for(b.mesh, rel, rtol, scheme)
            if shrink <= 1.0:
                break
            c = self.on(b, mesh)
            if diff <= ASYMPTOTIC:
                ratios = [x / y for x, y in zip(mesh.intervals, b.mesh.intervals)]
                pred = {k: e / max(ratios) ** p for k, e in err.items()}
                # the order p is assumed of the pilot pair, not seen: b and c
                # say what it was.  A pair short of its asymptotic range
                # (chi 1e6, gauss3 18/34: errors 2e-4 and 3e-5, order 2.9)
                # predicted 4.9e-9 for the scaled mesh, whose true error was
                # 4.4e-8; there c is halved as a pair that is not asymptotic
                low = min(ratios)
                seen = ({k: abs(getattr(c, k) - getattr(b, k)) / (low ** p - 1.0)
                         for k in err} if low > 1.0 else pred)
                if target_relative(seen, c) <= SEEN_MARGIN * rtol:
                    err = {k: max(pred[k], seen[k]) for k in err}
                    b, rel = c, target_relative(err, c)
                    break
            a, b = c, self.on(c, c.mesh.refined(2))
        else:
            diff, err, rel = self.estimate(a, b)
        import warnings
        if rel > rtol:
            warnings.warn(f"rtol = {rtol:g} not met at chi = {self.params.chi:g}: estimated "
                          f"relative error {rel:.1e} on {b.mesh.nodes} nodes after {RTOL_ROUNDS} "
                          f"rounds", RuntimeWarning, stacklevel=4)
        for k in TARGETED:
            v = getattr(b, k)
            if beneath_roundoff(v, rtol, FLOORS.get(k, 0.0)):
                warnings.warn(roundoff_note(k, v, rtol) + f" (estimated {err[k]:.1e})",
                              RuntimeWarning, stacklevel=4)
        b.error_estimate = err
        b.rtol = rtol
        return b


# a solve on more than twice SEQUENCE_PILOT nodes follows its path to chi
# on SEQUENCE_PILOT nodes and carries the state up by Newton, onto meshes
# SEQUENCE_STEP times finer at a time: on 20000 nodes (gauss3, chi 1e3) the
# continuation itself took 86 s, the pilot and two carries 1.9 s, to the
# same state (1.8e-15).  A pilot whose path turns is checked on its doubled
# mesh where the mesh asked for is finer than DOUBLE_CHECK_ABOVE pilots
SEQUENCE_PILOT = 200
SEQUENCE_STEP = 10
DOUBLE_CHECK_ABOVE = 8


def _sequenced(params, nodes, branch, mesh, chi_start, scheme, newton_options, progress):
    """`_solve_on`, the path followed on a pilot mesh where the mesh is
    fine.  The pilot is trusted where its path to chi does not turn, or
    where it turns and the pilot's doubled mesh, by continuation as well,
    arrives at the same state (as `solve_to_rtol` trusts its pilots: a
    coarse mesh can add or miss fold pairs and end elsewhere); for the
    second state, where it is carried up to a state apart from the
    connected one.  Otherwise, or where the pilot does not converge or
    Newton cannot carry it, the path is followed on the mesh itself."""
    target = mesh if mesh is not None else rod_mesh(params, int(nodes))

    def on(nodes, mesh):
        return _solve_on(params, nodes, branch, mesh, chi_start, scheme, newton_options, progress)
    from_rest = branch == "connected" and params.chi <= chi_start and not params.G
    if target.nodes <= 2 * SEQUENCE_PILOT or from_rest:  # (no path to follow)
        return on(None, target)
    check_mesh(target, params)
    try:
        pilot, conn_end = _solve_with_connected(params, SEQUENCE_PILOT, branch, None, chi_start,
                                                scheme, newton_options, progress)
    except ConvergenceError:  # (a step budget, say): the mesh itself may do better
        return on(None, target)
    pilot_mesh = pilot.mesh
    # the carries' Newton reports before every factorization (seconds each
    # on 1e5 nodes), so the progress hook can stop them too
    carry_options = newton_options if progress is None else \
        dict(newton_options, callback=lambda: progress(params.chi))
    if pilot.path_folds:
        pilot = (_doubling_agrees(pilot, on, carry_options)
                 if target.nodes > DOUBLE_CHECK_ABOVE * SEQUENCE_PILOT else None)
    sol = None if pilot is None else _carried_up(pilot, target, carry_options)
    if sol is not None:
        sol.path_folds = pilot.path_folds
    if sol is not None and branch == "second":
        # the connected end the pilot's search was told apart from, carried
        # up alike (its path is not followed twice)
        try:
            conn = _carried_up(_polished(params, pilot_mesh, conn_end, scheme, newton_options),
                               target, carry_options)
        except ConvergenceError:
            conn = None
        if conn is None or same_state(conn.state, sol.state):
            sol = None
    return sol if sol is not None else on(None, target)


def _doubling_agrees(pilot, on, newton_options):
    """The pilot's doubled mesh by continuation (`on(None, mesh)`) where the
    pilot carried there is the same state, else None."""
    twice = on(None, pilot.mesh.refined(2))
    carried = _carried_up(pilot, twice.mesh, newton_options)
    return twice if carried is not None and same_state(carried.state, twice.state) else None


def _carried_up(sol, target, newton_options):
    """sol carried by Newton onto `target` through uniform meshes
    SEQUENCE_STEP times finer at a time, or None where a carry fails."""
    while sol.mesh.nodes < target.nodes:
        step = sol.mesh.nodes * SEQUENCE_STEP
        mesh = target if step >= target.nodes else rod_mesh(sol.params, step)
        try:
            sol = refine(sol, mesh, **newton_options)
        except ConvergenceError:
            return None
    return sol


def check_mesh(mesh, params):
    """ValueError unless mesh is None or a relax.Mesh with the rod's breaks."""
    from relax import Mesh
    if mesh is None:
        return
    if not isinstance(mesh, Mesh):
        raise ValueError(f"mesh must be a relax.Mesh (rodmodel.rod_mesh(params, nodes) makes "
                         f"one), got {type(mesh).__name__}")
    if len(mesh.breaks) != len(params.breaks) or \
            not np.allclose(mesh.breaks, params.breaks, rtol=0, atol=1e-15):
        raise ValueError(f"mesh breaks {mesh.breaks.tolist()} are not the kinks {params.breaks}")


def _callback(progress):
    """`progress` as a continuation hook that never asks it to stop (a solve
    is stopped by an exception from progress, not by a branch cut short)."""
    if progress is None:
        return None
    return lambda value: progress(value) and False


def _solve_on(params, nodes, branch, mesh, chi_start, scheme, newton_options, progress=None):
    return _solve_with_connected(params, nodes, branch, mesh, chi_start, scheme, newton_options,
                                 progress)[0]


def _solve_with_connected(params, nodes, branch, mesh, chi_start, scheme, newton_options,
                          progress=None):
    """`_solve_on`'s solution and, for branch "second", the connected end
    at chi on the same mesh, which the second state was told apart from
    (else None)."""
    hook = _callback(progress)
    conn_end = None
    if mesh is None:
        mesh = rod_mesh(params, int(nodes))
    else:
        check_mesh(mesh, params)
    chi = params.chi
    path_folds = 0
    if branch == "connected" and chi <= chi_start:
        guess = _rest_under_gravity(params, mesh, scheme, newton_options) if params.G else None
        if guess is None:
            guess = rest_state(params, mesh)
    else:
        from .trace import _reached, connected_branch, default_options, label_of, other_state
        # the path's folds are only counted (a pilot whose path turns is
        # checked), not located: 8 of them on the way to chi = 1e4 at
        # alpha 45, l1 0.4, kappa_r 0.1 on gauss3/60 (10 on 34 nodes); only
        # its end is kept, so its correctors start bent (bent_start: with
        # spin drag, kappa_r 0.01 at chi 1e5 on 42 nodes, 737 points where
        # there were 1349, 3.3 s where there were 7.5)
        # The bent start's longer steps can jump onto another stretch of a
        # branch that folds many times and follow it back to rest (alpha
        # 120, kappa_r 0.3, gauss3/18: "turns back near chi = 2.86e3", 38
        # folds into the tangent start's path, which runs out of steps;
        # review 18, D2): a path that does not arrive is followed again with
        # the tangent start, and what that one says is said
        for bent in (True, False):
            br = connected_branch(params, mesh, min(chi_start, chi), chi,
                                  default_options(locate_folds=False, bent_start=bent),
                                  scheme=scheme, progress=hook)
            if _reached(br, math.log(chi)):
                break
        else:
            # where the branch turned back below chi, say so: the stop
            # reason alone ("reached the lower bound") hides why
            top = max(br.value) if br.value else None
            turned = (f"it turns back near chi = {top:.3g} and " if br.folds and top < chi
                      else "")
            via = (" (the second state is sought from the connected one)"
                   if branch == "second" else "")
            raise ConvergenceError(f"could not reach chi = {chi:g} on the connected branch: "
                                   f"{turned}{br.stop_reason}{via}", None,
                                   br.value[-1] if br.value else None)
        guess = br.last_state
        path_folds = len(br.folds)
        if branch == "second":
            conn_end = br.last_state
            want = "extended" if label_of(guess[-1, 2], params) == "folded" else "folded"
            guess, why = other_state(params, mesh, chi, want, min(chi_start, chi),
                                     hook=lambda phase: hook, scheme=scheme)
            if guess is None:
                from .trace import SEARCH_NOT_STARTED
                head = ("no second state found" if why.startswith(SEARCH_NOT_STARTED)
                        else "no second state")
                raise BranchNotFound(f"{head} at chi = {chi:g}: {why}")
            # below the cusp (or outside the bistable range) the continuation
            # in alpha from a rod that is `want` arrives on the connected state
            if same_state(guess, br.last_state):
                raise BranchNotFound(f"no second state at chi = {chi:g}: the {want} state "
                                     f"found by continuation in alpha is the connected one")
    sol = _polished(params, mesh, guess, scheme, newton_options)
    sol.path_folds = path_folds
    return sol, conn_end


def _polished(params, mesh, guess, scheme, newton_options):
    """Newton at params.chi from `guess`, as a RodSolution."""
    result = solve_at(params, mesh, guess, scheme, **newton_options)
    if not result.converged:
        raise ConvergenceError(f"Newton at chi = {params.chi:g}: {result.message}", result,
                               params.chi)
    return _solution(params, mesh, result, scheme)


def _rest_under_gravity(params, mesh, scheme, newton_options):
    """The equilibrium at params.chi (small) connected to the undeformed rod:
    Newton from rest at G = 0, then continuation in G up to params.G; None
    if that does not arrive (a fold in G on the way).

    A heavy rod has more than one equilibrium, and Newton from the rest
    state itself lands on one or another depending on the mesh and scheme
    (alpha 165 deg, l1 0.5, G 50: z_end 0.67 or 0.03); the one reached by
    raising the weight from zero is the same on every mesh."""
    from continuation import ContinuationProblem, continuation
    from .parameters import G as G_INDEX
    from .trace import _reached, default_options
    p0 = params.replace(G=0.0)
    r0 = solve_at(p0, mesh, rest_state(p0, mesh), scheme, **newton_options)
    if not r0.converged:
        return None
    G = params.G
    pad = 1e-6 * max(1.0, abs(G))  # the start, G = 0, just inside the far bound
    lo, hi = (-pad, G) if G > 0 else (G, pad)
    cp = ContinuationProblem(rod_system(params, mesh, scheme), params.as_array(), G_INDEX,
                             name="G")
    # steps of up to a quarter of the weight: the static branch is smooth,
    # and this start is part of every trace of a rod with weight
    opts = default_options(lam_min=lo, lam_max=hi, ds=1.0, ds_max=5.0,
                           dlam_max=max(1.0, abs(G) / 4.0))
    br = continuation(cp, r0.y, 0.0, opts, direction=1 if G > 0 else -1)
    if br.last_state is None or not _reached(br, G):
        return None
    return br.last_state


def _solution(params, mesh, result, scheme="box"):
    Y = result.y
    if not np.all(np.isfinite(Y)):
        raise ConvergenceError("solution not finite", result, params.chi)
    return RodSolution(params, mesh, Y, True, result.iterations, result.residual_norm,
                       list(result.residual_history), observables(params, mesh, Y), scheme)


__all__ = ["solve", "solve_at", "RodSolution", "ConvergenceError", "BranchNotFound",
           "OBSERVABLES"]
