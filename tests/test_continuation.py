"""Pseudo-arclength continuation through folds, branch discovery, fold location."""
import math

import numpy as np
import pytest

from continuation import ContinuationProblem, continuation
from relax import newton
from rodmodel import RodParameters, rod_mesh, rod_system
from rodmodel.trace import _observer, connected_branch, default_options, label_of, trace

SYMMETRIC = RodParameters(chi=0.0, alpha=math.pi / 2, G=0.0)
PAPER = RodParameters(chi=0.0, alpha=math.radians(87), G=6.79)


@pytest.fixture(scope="module")
def traced():
    """Both cases of the acceptance list at N = 200, every state kept."""
    return {name: trace(p, 1e4, nodes=200, profile_stride=1, scheme="box")
            for name, p in [("symmetric", SYMMETRIC), ("paper", PAPER)]}


@pytest.mark.parametrize("case", ["symmetric", "paper"])
def test_two_branches_one_fold(traced, case):
    r = traced[case]
    assert [b.name for b in r.branches] == ["connected", "second"], r.notes
    conn, second = r.branches
    assert conn.label == "extended" and conn.contains_rest
    assert second.label == "folded" and not second.contains_rest
    assert len(conn.branch.folds) == 0 and len(second.branch.folds) == 1
    fold = second.branch.folds[0]
    assert 1000 < fold.value < 3000 and fold.located
    # both ends of the second branch are at chi_max, one nearly folded
    chi = second.branch.array("value")
    assert chi[0] == pytest.approx(1e4) and chi[-1] == pytest.approx(1e4)
    z = second.branch.array("z_end")
    assert abs(z[0] - 1 / 3) < 0.05 and z[-1] > z[0] + 0.2
    for b in r.branches:
        assert np.all(b.branch.array("residual_norm") < 1e-8)


@pytest.mark.parametrize("case", ["symmetric", "paper"])
def test_fold_indicators_agree(traced, case):
    for rb in traced[case].branches:
        for f in rb.branch.folds:
            assert f.det_sign_changed and f.tangent_lam < 1e-9
        assert rb.branch.indicator_mismatches == []
        # sign(det F_y) flips exactly where dchi/ds does
        t = np.sign(rb.branch.array("tangent_lam"))
        d = rb.branch.array("det_sign")
        assert np.all(t * d == t[0] * d[0])


def test_points_on_both_sides_of_the_fold_are_solutions(traced):
    """Independent Newton solves at fixed chi from perturbed stored states."""
    r = traced["symmetric"]
    sb = r.branches[1].branch
    fold = sb.folds[0]
    stable = r.branches[1].stable()
    system = rod_system(SYMMETRIC, r.mesh)
    rng = np.random.default_rng(0)
    checked = {True: 0, False: 0}
    for idx, Y in zip(sb.state_index, sb.states):
        if abs(math.log(sb.value[idx] / fold.value)) > 0.3:
            continue
        p = SYMMETRIC.replace(chi=sb.value[idx]).as_array()
        guess = Y * (1 + 1e-3 * rng.standard_normal(Y.shape))
        res = newton(system, guess, p)
        assert res.converged
        assert np.max(np.abs(res.y - Y)) < 1e-8 * max(1.0, np.max(np.abs(Y)))
        checked[bool(stable[idx])] += 1
    assert checked[True] >= 2 and checked[False] >= 2, checked


def test_fold_location_independent_of_the_path():
    """Different step sizes reach the fold from different points; the
    located fold agrees to 1e-9 relative in chi."""
    r1 = trace(SYMMETRIC, 1e4, nodes=100, scheme="box")
    r2 = trace(SYMMETRIC, 1e4, nodes=100, scheme="box", options=default_options(ds_max=0.05, dlam_max=0.1))
    f1, f2 = r1.branches[1].branch.folds[0], r2.branches[1].branch.folds[0]
    assert len(r2.branches[1].branch) > 1.5 * len(r1.branches[1].branch)
    assert abs(f1.value / f2.value - 1) < 1e-9
    assert abs(f1.values["z_end"] - f2.values["z_end"]) < 1e-7


def test_fold_converges_second_order():
    mesh = rod_mesh(SYMMETRIC, 100)
    folds = []
    for _ in range(3):
        folds.append(trace(SYMMETRIC, 1e4, mesh=mesh, scheme="box").branches[1].branch.folds[0].value)
        mesh = mesh.refined(2)
    order = math.log2((folds[0] - folds[1]) / (folds[1] - folds[2]))
    assert abs(order - 2) < 0.1, (folds, order)


def test_twist_slopes_on_the_connected_branch():
    mesh = rod_mesh(SYMMETRIC, 400)
    br = connected_branch(SYMMETRIC, mesh, 1e-2, 1e6, observe=_observer(SYMMETRIC, mesh))
    chi, tw = br.array("value"), np.abs(br.array("twist_held"))
    small = chi <= 1.0
    assert abs(np.polyfit(np.log(chi[small]), np.log(tw[small]), 1)[0] - 1) < 0.01
    # local slopes, by differences of neighbouring points
    lc, lt = np.log(chi), np.log(tw)
    s = np.diff(lt) / np.diff(lc)
    mid = 0.5 * (lc[1:] + lc[:-1])
    at = lambda c: np.interp(math.log(c), mid, s)
    assert 0.15 < at(1e5) < at(1e6) < 0.27
    assert abs(at(1e6) - 0.25) < 0.02


def test_generic_over_the_parameter():
    """The same driver continues in alpha (a non-log parameter) through folds."""
    p = RodParameters(chi=3000.0, alpha=math.radians(150), G=0.0)
    mesh = rod_mesh(p, 100)
    from rodmodel import solve
    start = solve(p, mesh=mesh, scheme="box")
    cp = ContinuationProblem(rod_system(p, mesh), p.as_array(), 7, name="alpha")
    br = continuation(cp, start.state, p.alpha, default_options(lam_min=math.radians(40),
                                                                lam_max=math.radians(150)),
                      direction=-1, observe=_observer(p, mesh))
    # the folded state ends at a fold in alpha (hysteresis); the branch turns back
    assert len(br.folds) >= 1
    assert all(f.det_sign_changed for f in br.folds)
    assert math.radians(60) < br.folds[0].value < math.radians(100)


def test_a_point_whose_residual_cannot_be_made_is_not_stored():
    """If the residual at a converged correction is not finite (e.g. the
    stage equations of an interval fail there), the corrector fails and
    the trace stops before it: no point with a NaN residual is stored."""
    p = PAPER.replace(chi=1.0)
    mesh = rod_mesh(p, 60)
    cp = ContinuationProblem(rod_system(p, mesh), p.as_array(), 0, log=True, name="chi")
    wall = math.log(50.0)
    real = cp.residual

    def residual(Y, lam):
        R, g = real(Y, lam)
        return (R * np.nan, g) if np.ravel(lam)[0] > wall else (R, g)
    cp.residual = residual  # linearize stays finite: only the final check sees it
    from rodmodel import rest_state
    start = newton(rod_system(p, mesh), rest_state(p, mesh), p.as_array())
    br = continuation(cp, start.y, math.log(1.0), default_options(lam_min=math.log(0.5),
                                                                  lam_max=math.log(1e3)))
    assert br.stop_reason.startswith("minimum step")
    assert np.all(np.isfinite(br.residual_norm)) and max(br.value) <= 50.0 * (1 + 1e-12)


def test_a_corrector_sent_past_the_largest_double_fails_instead_of_raising():
    """A corrector that diverges can put a log parameter beyond exp's range:
    math.exp raised OverflowError out of `trace(..., error_estimate=True)`
    (a fold located again on the halved mesh, gauss4/16 with spin drag at
    chi 8.8e3; an audit, 2026-12-21).  Past it the parameter is inf and the
    residual non-finite, a failed correction, for the plain and the fold
    problem alike."""
    from continuation.palc import _fix, correct
    from rodmodel import rest_state
    from rodmodel.phase import fold_problem
    p = PAPER.replace(chi=1.0)
    mesh = rod_mesh(p, 20)
    cp = ContinuationProblem(rod_system(p, mesh), p.as_array(), 0, log=True, name="chi")
    fp = fold_problem(p, mesh)
    for lam in (709.0, 710.0, 1e4):
        assert cp.value_of(lam) == (math.exp(lam) if lam < 709.5 else math.inf)
        assert fp.value_of([p.alpha, lam])[1] == cp.value_of(lam)
    Y = rest_state(p, mesh)
    lam = np.array([800.0])
    assert correct(cp, Y, lam, _fix(Y, 1, 0), 800.0, default_options()) is None


def test_a_turn_is_located_when_a_stored_tangent_has_the_wrong_sign():
    """Near a turn the stored tangent of a point (from its corrector's last
    linearization) can have a lam component of the wrong sign; this is how
    a cusp was missed.  Two points on the same side of the fold, the nearer
    one's tangent flipped in lam: the fold is still found (just outside the
    pair), to fold_tol, where the fold of the trace is."""
    from continuation.palc import _Point, _dot, _weights, correct, locate_turn
    from rodmodel.trace import _chi_problem
    p = SYMMETRIC
    mesh = rod_mesh(p, 60)
    (fold,) = [f for b in trace(p, 1e4, mesh=mesh, scheme="box").branches
               for f in b.branch.folds]
    cp = _chi_problem(p, mesh, "box")
    opts = default_options()
    w = _weights(fold.state.size, opts.theta)
    tf = (fold.tangent[0], np.atleast_1d(fold.tangent[1]).astype(float))
    lf = np.atleast_1d(fold.lam).astype(float)

    def on_branch(s):
        Yp, lp = fold.state + s * tf[0], lf + s * tf[1]
        return correct(cp, Yp, lp, tf, _dot(tf, (Yp, lp), w), opts, exact_tangent=True)
    a, b = on_branch(0.02), on_branch(0.05)
    assert a.t[1][0] * b.t[1][0] > 0 and abs(a.t[1][0]) > 1e3 * opts.fold_tol
    stale = _Point(a.Y, a.lam, (a.t[0], -a.t[1]), a.det_sign, a.iterations, a.residual)
    pt, located = locate_turn(cp, stale, b, opts)
    assert located and abs(pt.t[1][0]) <= opts.fold_tol
    assert abs(math.exp(pt.lam[0]) / fold.value - 1) < 1e-9


def test_the_parameter_column_is_a_forward_difference_that_moves_no_fold(monkeypatch):
    """R_lam is a forward difference (about 1e-6 relative); it agrees with a
    central difference to that, and the fold traced with the central one
    (1e-10) is the same to 1e-10: where dlam/ds vanishes is where F_Y is
    singular, whatever R_lam is."""
    p = SYMMETRIC
    mesh = rod_mesh(p, 60)
    cp = ContinuationProblem(rod_system(p, mesh), p.as_array(), 0, log=True, name="chi")
    Y = trace(p, 1e3, mesh=mesh, scheme="box").branches[0].branch.last_state
    lam = np.array([math.log(1e3)])
    Rl = cp.linearize(Y, lam)[5][:, 0]

    def central(self, Y, lam, R=None):
        lam = float(np.asarray(lam).reshape(-1)[0])
        d = 1e-6 * max(1.0, abs(lam))
        return (self.system.residual(Y, self.params(lam + d))
                - self.system.residual(Y, self.params(lam - d))) / (2.0 * d)
    Rc = central(cp, Y, lam)
    assert np.max(np.abs(Rl - Rc)) < 1e-5 * np.max(np.abs(Rc))
    assert np.max(np.abs(Rl - Rc)) > 0  # it is not the central difference
    fold = lambda: [f for b in trace(p, 1e4, mesh=mesh, scheme="box").branches
                    for f in b.branch.folds][0]
    forward = fold()
    monkeypatch.setattr(ContinuationProblem, "dresidual", central)
    assert abs(fold().value / forward.value - 1) < 1e-10


def test_kink_angle_derivative_from_the_kink_kernel_alone():
    """In alpha, which only the kink kernel reads, dR/dlam comes from the
    end and kink rows alone: it equals the forward difference of whole
    residuals (gauss3) to their stage solves' round-off, and is exactly
    zero on every pair of nodes inside a leg."""
    from rodmodel import solve
    p = RodParameters(chi=2000.0, alpha=math.radians(100), G=3.0)
    sol = solve(p, nodes=30, scheme="gauss3")
    cp = ContinuationProblem(rod_system(p, sol.mesh, "gauss3"), p.as_array(), 7, name="alpha")
    assert cp._edges_only
    lam = np.array([p.alpha])
    R = cp.system.residual(sol.state, p.as_array())
    dR = cp.dresidual(sol.state, lam, R)
    cp._edges_only = False
    full = cp.dresidual(sol.state, lam, R)
    assert np.max(np.abs(dR - full)) < 1e-8 * np.max(np.abs(full))
    n, nl, j = 15, 9, sol.mesh.interfaces[0]
    kink = slice(nl + n * j, nl + n * (j + 1))
    assert np.max(np.abs(dR[kink])) > 0.1
    inside = np.ones(dR.size, bool)
    inside[kink] = False
    assert np.all(dR[inside] == 0.0)


def test_solve_second_branch_is_the_traced_one_and_absent_below_the_fold():
    """solve(branch="second") gives the folded state of the trace's second
    branch where it exists (alpha 90: for chi above its fold, 1677), and
    says BranchNotFound below the fold, where the continuation in alpha
    from a folded rod ends on the connected state."""
    import pytest
    from rodmodel import BranchNotFound, solve
    from rodmodel.model import observables
    rod = RodParameters(chi=5000.0, alpha=math.pi / 2)
    sol = solve(rod, branch="second")
    tr = trace(rod, 5000.0)
    assert [b.name for b in tr.branches] == ["connected", "second"]
    second = tr.branches[1].branch
    z = observables(rod, tr.mesh, second.states[0])["z_end"]
    assert abs(sol.z_end - z) < 1e-9
    assert abs(sol.z_end - tr.branches[0].branch.array("z_end")[-1]) > 0.1
    with pytest.raises(BranchNotFound, match="no second state at chi = 100"):
        solve(rod.replace(chi=100.0), branch="second")
    # at and below the continuation's start, chi 1e-2, the same (its
    # bounds collapse to one value there, refused for a while: campaign 9, D1)
    for chi in (1e-2, 5e-3):
        with pytest.raises(BranchNotFound, match=f"no second state at chi = {chi:g}"):
            solve(rod.replace(chi=chi), branch="second")


def test_a_search_that_cannot_start_does_not_say_there_is_no_second_state():
    # with rotational drag the reference rod at 30 deg ends folded, so the
    # search has no extended rod to start from; yet the connected branch
    # folds back and forth (471.3, 291.1) and has two stable states at chi
    # = 350, and "no second state" said otherwise
    from rodmodel import BranchNotFound, solve
    rod = RodParameters(chi=350.0, alpha=math.radians(60), l1=0.4, kappa_r=0.1)
    with pytest.raises(BranchNotFound, match="no second state found at chi = 350: the search "
                       "for it could not start: the reference rod at 30 deg did not end "
                       "extended"):
        solve(rod, branch="second")
    tr = trace(rod.replace(chi=0.0), 1000.0)
    assert [round(f.value, 1) for f in tr.branches[0].branch.folds] == [471.3, 291.1]
    assert tr.notes[0].startswith("second branch not found: the search for it could not start")


def _circle_problem():
    """y' = 0 on [0, 1] with y(0)^2 + lam^2 = 1: its solutions are the
    circle of radius 1 in (y, lam), a closed curve with two folds."""
    from numba import njit
    from relax import BoxSystem, BVProblem, Mesh

    @njit
    def rhs(s, y, p, f, J, want_jac):
        for i in range(y.shape[0]):
            f[i, 0] = 0.0
            if want_jac:
                J[i, 0, 0] = 0.0

    @njit
    def none(*args):
        pass

    @njit
    def left(y, p, E, J, want_jac):
        E[0] = y[0] * y[0] + p[0] * p[0] - 1.0
        if want_jac:
            J[0, 0] = 2.0 * y[0]

    mesh = Mesh([0.0, 1.0], [4])
    system = BoxSystem(BVProblem(1, 1, rhs, none, left, none, name="circle"), mesh)
    return ContinuationProblem(system, [0.0], 0, name="lam"), mesh


def test_a_closed_curve_stops_where_it_closes():
    """Continuation around a closed solution curve stops once round, not at
    the step budget (a fold curve around an island of bistability went
    round 4000 steps, minutes), with both folds located."""
    from continuation import ContinuationOptions
    cp, mesh = _circle_problem()
    br = continuation(cp, np.ones((mesh.nodes, 1)), 0.0,
                      ContinuationOptions(ds=0.1, ds_max=0.2, max_steps=500), direction=1)
    assert br.stop_reason.startswith("closed curve")
    # once round: the chords add up to the circumference (in the metric
    # dY^2 + dlam^2, theta = 1), less at most the last step
    assert 2 * math.pi - 0.25 < br.arclength[-1] < 2 * math.pi
    assert sorted(round(f.value, 9) for f in br.folds) == [-1.0, 1.0]
    for Y, lam in zip(br.states, [br.lam[i] for i in br.state_index]):
        assert abs(Y[0, 0] ** 2 + lam ** 2 - 1) < 1e-12


def test_a_turn_just_past_a_bound_stops_at_the_bound_on_the_same_sheet():
    """A step that goes round a fold lying just past the bound comes back
    short of it on the other sheet, and neither point is past the bound: it
    used to carry on there (a search in alpha at chi 7e-5 above a fold took
    the other state for the one sought). On the circle, the bound 1e-4
    short of the fold at lam = 1: the branch stops on the bound, on y > 0."""
    from continuation import ContinuationOptions
    cp, mesh = _circle_problem()
    bound = 1.0 - 1e-4
    for locate in (True, False):
        opts = ContinuationOptions(ds=0.3, ds_max=0.3, max_steps=50, lam_max=bound,
                                   locate_folds=locate)
        br = continuation(cp, np.ones((mesh.nodes, 1)), 0.0, opts, direction=1)
        assert br.stop_reason.startswith("reached the upper bound"), br.stop_reason
        assert br.lam[-1] == bound and max(br.lam) <= bound
        y = br.last_state[0, 0]
        assert y > 0 and abs(y - math.sqrt(1 - bound ** 2)) < 1e-12
        assert br.folds == []


def test_a_turn_just_past_the_lower_bound_stops_there_too():
    """The same heading down: on the circle from lam = 0 with direction -1
    and the lower bound 1e-4 short of the fold at lam = -1, the branch
    stops on the bound, on y > 0.  The turn's reach estimated with one
    factor of the tangent's lam component too few (its sign lost when lam
    falls) passed every test, which all head up (a deliberate-fault
    audit, 2026-12-22)."""
    from continuation import ContinuationOptions
    cp, mesh = _circle_problem()
    bound = -1.0 + 1e-4
    for locate in (True, False):
        opts = ContinuationOptions(ds=0.3, ds_max=0.3, max_steps=50, lam_min=bound,
                                   locate_folds=locate)
        br = continuation(cp, np.ones((mesh.nodes, 1)), 0.0, opts, direction=-1)
        assert br.stop_reason.startswith("reached the lower bound"), br.stop_reason
        assert br.lam[-1] == bound and min(br.lam) >= bound
        y = br.last_state[0, 0]
        assert y > 0 and abs(y - math.sqrt(1 - bound ** 2)) < 1e-12
        assert br.folds == []


def test_a_turn_back_out_past_the_bound_it_came_from_lands_there():
    """From a point on the upper bound heading down to a fold just below
    it, a step round the fold ends above the bound: it lands on the bound
    after the turn, with the fold, rather than keep a point out of range
    (a second branch traced down from chi_max, 0.14 above its fold)."""
    from continuation import ContinuationOptions
    cp, mesh = _circle_problem()
    top = -0.99
    y0 = math.sqrt(1 - top ** 2)
    opts = ContinuationOptions(ds=0.3, ds_max=0.3, max_steps=50, lam_min=-2.0, lam_max=top)
    br = continuation(cp, np.full((mesh.nodes, 1), y0), top, opts, direction=-1)
    assert br.stop_reason.startswith("reached the upper bound"), br.stop_reason
    assert max(br.lam) <= top and br.lam[-1] == top
    assert abs(br.last_state[0, 0] + y0) < 1e-12   # the other sheet, y < 0
    assert [round(f.value, 12) for f in br.folds] == [-1.0]


def test_two_states_at_chi_max_get_two_labels_by_which_is_more_extended():
    # with rotational drag both states at chi_max are nearer the folded
    # z_end (2 l1 - 1) than 1 by label_of's absolute test; the branches
    # are told apart by which end is the more extended
    rod = RodParameters(chi=1.0, alpha=math.pi / 2, l1=2 / 3, kappa_r=0.3)
    r = trace(rod, 1e3, nodes=47, scheme="gauss3")
    conn, second = r.branches
    z_conn, z_second = conn.branch.array("z_end")[-1], second.branch.array("z_end")[0]
    assert label_of(z_conn, rod) == label_of(z_second, rod) == "folded"
    assert z_second > z_conn
    assert (conn.label, second.label) == ("folded", "extended")


def test_a_search_in_alpha_that_runs_out_of_steps_says_what_would_help():
    # the folded state sought at 1 deg from 150 deg passes its fold near
    # 60 deg and follows the other sheets back round: 100 steps end it on
    # the way (the default 2000 arrive at the connected branch's end), and
    # the trace's note says so and names the budget to raise
    p = RodParameters(chi=0.0, alpha=math.radians(1))
    res = trace(p, 1e4, nodes=40, scheme="gauss3", options=default_options(max_steps=100))
    (note,) = [n for n in res.notes if n.startswith("no second branch")]
    assert note.startswith("no second branch: the folded state does not reach alpha = 1 deg "
                           "at chi = 10000")
    assert note.endswith("(step budget (100 steps) used); a larger max_steps "
                         "(twirl trace --max-steps) may get there")


def test_a_start_the_corrector_cannot_take_leaves_no_last_point():
    """Campaign 6, D2: a continuation whose corrector fails at its first
    point returns an empty branch with no last value, and the second-state
    search says so (BranchNotFound, its stop reason in degrees) where it
    raised AttributeError (`Branch.last_lam` unset)."""
    from rodmodel import BranchNotFound, solve
    from rodmodel.trace import _reached
    rod = RodParameters(chi=3471.3, alpha=math.radians(30), l1=0.31, G=-3.0, Gamma=0.19,
                        rho=0.9, kappa_r=0.0207)
    mesh = rod_mesh(rod, 16)
    far = np.full((mesh.nodes, 15), np.nan)  # no Newton step can start from this
    from rodmodel.parameters import CHI
    cp = ContinuationProblem(rod_system(rod, mesh), rod.as_array(), CHI, log=True, name="chi")
    br = continuation(cp, far, math.log(rod.chi), default_options())
    assert len(br) == 0 and br.last_lam is None and not _reached(br, math.log(rod.chi))
    assert br.stop_reason.startswith("corrector failed at the start")
    with pytest.raises(BranchNotFound, match=r"corrector failed at the start \(alpha = 150 deg\)"):
        solve(rod, nodes=16, branch="second")


def test_a_bent_start_follows_the_same_path_to_the_same_end_in_fewer_points():
    """`bent_start` (solve's path to chi) against the tangent start, on a
    rod whose path to chi = 1e4 folds 12 times (alpha 45, l1 0.4, kappa_r
    0.1, gauss3 on 20 nodes): the same folds counted, the same state at
    chi (1.8e-12 apart), in 303 points where the tangent start took 414
    (1089 corrector iterations against 1627)."""
    rod = RodParameters(chi=1e4, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    mesh = rod_mesh(rod, 20)
    plain, bent = (connected_branch(rod, mesh, 1e-2, 1e4,
                                    default_options(locate_folds=False, bent_start=b),
                                    scheme="gauss3") for b in (False, True))
    for br in (plain, bent):
        assert br.stop_reason == "reached the upper bound chi = 10000"
    assert len(bent.folds) == len(plain.folds) == 12
    assert np.abs(bent.last_state - plain.last_state).max() < 1e-10
    assert len(bent.value) < 0.8 * len(plain.value)
    assert sum(bent.newton_iterations) < 0.8 * sum(plain.newton_iterations)


def test_a_traced_branch_with_spin_drag_stores_each_point_s_own_twist():
    """With kappa_r > 0 the twist's leg means use chi (the sixth-order rule
    of `observables`); the trace stored those of chi = 0 (its params'),
    plain trapezoid means, 2.6e-4 off at chi = 1000 (campaign 17, D1):
    every stored point's observables are those of its state at its chi."""
    from rodmodel import observables
    rod = RodParameters(chi=0.0, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    res = trace(rod, chi_max=300.0, nodes=20, scheme="gauss3", profile_stride=1)
    for rb in res.branches:
        b = rb.branch
        assert b.state_index == list(range(len(b.value)))
        for j, Y in zip(b.state_index, b.states):
            want = observables(rod.replace(chi=b.value[j]), res.mesh, Y)
            for k in ("twist_held", "twist_free", "moment_held", "z_end"):
                assert b.values[k][j] == want[k], (rb.name, j, k)


def test_a_bent_path_that_does_not_arrive_is_followed_again_with_the_tangent_start(
        monkeypatch, paper_rod):
    """Where solve's bent path to chi does not arrive (its longer steps
    can jump onto another stretch of a branch that folds many times and
    follow it back to rest: alpha 120, kappa_r 0.3 on 18 nodes, review 18,
    D2), the path is followed again with the tangent start, and what it
    says, or reaches, is the answer; here the bent one is cut short."""
    import dataclasses

    import rodmodel.trace as tr
    from rodmodel import solve
    plain = solve(paper_rod, nodes=20)
    calls = []
    original = tr.connected_branch

    def cut(params, mesh, chi_min, chi_max, opts=None, **kw):
        calls.append(opts.bent_start)
        if opts.bent_start:
            opts = dataclasses.replace(opts, max_steps=5)
        return original(params, mesh, chi_min, chi_max, opts, **kw)
    monkeypatch.setattr(tr, "connected_branch", cut)
    again = solve(paper_rod, nodes=20)
    assert calls == [True, False]
    assert np.abs(again.state - plain.state).max() < 1e-10


SOFT_TWIST_90 = RodParameters(chi=1.0, alpha=math.pi / 2, l1=0.520329202434235,
                              G=-3.0369009550682735, Gamma=0.18377055020453836,
                              rho=0.8326171499744901)


def test_a_state_converged_on_warm_stages_has_a_residual_on_a_fresh_system(monkeypatch):
    """gauss3/8 to chi 1e4 with a soft twist (a phase diagram's seed trace,
    2026-12-22): the second state, converged by the search's continuation
    in alpha on warm stages, had no residual on the fresh system of the
    continuation in chi (its stages not found from the chord of its
    under-resolved intervals), which started no branch, and the trace
    crashed (AttributeError).  From the cubic through both nodes (slopes f)
    the stages are found: the second branch is traced, and its start is a
    solution of a fresh system to round-off, as of the one that found it;
    where the continuation cannot start all the same, a note says so."""
    import rodmodel.trace as T
    from relax.gauss import GaussSystem
    starts = []
    real = T.continuation

    def keep(*args, **kw):
        if kw.get("name") == "second":
            starts.append((args[0], np.array(args[1])))
        return real(*args, **kw)

    monkeypatch.setattr(T, "continuation", keep)
    tr = trace(SOFT_TWIST_90, 1e4, nodes=8, scheme="gauss3")
    assert [(b.name, b.label) for b in tr.branches] == [("connected", "extended"),
                                                         ("second", "folded")]
    assert T._reached(tr.branches[1].branch, math.log(1e4)) and tr.notes == []
    ((cp, Y0),) = starts
    p = cp.params(np.array([math.log(1e4)]))
    fresh = rod_system(SOFT_TWIST_90.replace(chi=1e4), cp.system.mesh, "gauss3")
    assert np.abs(fresh.residual(Y0, p)).max() < 1e-12
    # the chord alone does not find them (the case the cubic is for)
    monkeypatch.setattr(GaussSystem, "_hermite_stages",
                        lambda self, Ya, p, h, a, b: self._linear_stages(Ya))
    fresh = rod_system(SOFT_TWIST_90.replace(chi=1e4), cp.system.mesh, "gauss3")
    assert not np.all(np.isfinite(fresh.residual(Y0, p)))
    # ... and there the trace says the second branch was not followed
    tr = trace(SOFT_TWIST_90, 1e4, nodes=8, scheme="gauss3")
    assert len(tr.branches) == 1
    (note,) = tr.notes
    assert note.startswith("second branch not followed: the state the search found at chi = "
                           "10000 did not start the continuation in chi (corrector failed at "
                           "the start (chi = 10000))")
