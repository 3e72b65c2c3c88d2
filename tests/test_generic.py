"""relax and continuation on problems that are not the rod: Bratu's
y'' + lam e^y + mu y = 0 and the combustion problem y'' + lam
e^(y / (1 + eps y)) = 0, y(0) = y(1) = 0, as (y, y'), p = (lam, mu, eps, a)
with a doubled node at x = a where y and y' are continuous (campaign 8)."""
import math

import numpy as np
import pytest
from numba import njit
from scipy.optimize import brentq

from continuation import ContinuationOptions, ContinuationProblem, continuation
from relax import BVProblem, Mesh, check_jacobians, make_system, newton


@njit(cache=True)
def _rhs(s, y, p, f, J, want_jac):
    lam, mu, eps = p[0], p[1], p[2]
    for i in range(y.shape[0]):
        u = 1.0 + eps * y[i, 0]
        e = math.exp(y[i, 0] / u)
        f[i, 0] = y[i, 1]
        f[i, 1] = -lam * e - mu * y[i, 0]
        if want_jac:
            J[i, 0, 0] = 0.0
            J[i, 0, 1] = 1.0
            J[i, 1, 0] = -lam * e / (u * u) - mu
            J[i, 1, 1] = 0.0


@njit(cache=True)
def _rhs_off(s, y, p, f, J, want_jac):
    # df/dy off by p[4] (relative) in one entry
    _rhs(s, y, p, f, J, want_jac)
    if want_jac:
        for i in range(y.shape[0]):
            J[i, 1, 0] *= 1.0 + p[4]


@njit(cache=True)
def _rhs_unwritten(s, y, p, f, J, want_jac):
    # writes df/dy's nonzero entries only
    for i in range(y.shape[0]):
        e = math.exp(y[i, 0])
        f[i, 0] = y[i, 1]
        f[i, 1] = -p[0] * e - p[1] * y[i, 0]
        if want_jac:
            J[i, 0, 1] = 1.0
            J[i, 1, 0] = -p[0] * e - p[1]


@njit(cache=True)
def _continuous(i, ya, yb, p, E, Ja, Jb, want_jac):
    for k in range(ya.shape[0]):
        E[k] = yb[k] - ya[k]
    if want_jac:
        Ja[:, :] = 0.0
        Jb[:, :] = 0.0
        for k in range(ya.shape[0]):
            Ja[k, k] = -1.0
            Jb[k, k] = 1.0


@njit(cache=True)
def _zero(y, p, E, J, want_jac):
    E[0] = y[0]
    if want_jac:
        J[0, 0] = 1.0
        J[0, 1] = 0.0


@njit(cache=True)
def _flat(y, p, E, J, want_jac):
    E[0] = y[1]
    if want_jac:
        J[0, 0] = 0.0
        J[0, 1] = 1.0


def _problem(rhs=_rhs, moving=False):
    breaks = (lambda p: np.array([0.0, p[3], 1.0])) if moving else None
    return BVProblem(2, 1, rhs, _continuous, _zero, _zero, name="bratu", breaks=breaks,
                     n_params=5)


BRATU = _problem()
# the fold: theta tanh(theta / 4) = 4, lam = theta^2 / (2 cosh^2(theta / 4))
THETA_C = brentq(lambda t: t * math.tanh(t / 4) - 4.0, 3.0, 6.0, xtol=1e-15)
LAM_C = THETA_C ** 2 / (2 * math.cosh(THETA_C / 4) ** 2)


def _lower(x, lam, upper=False):
    """The lower (or upper) Bratu branch: y = -2 ln(cosh((x - 1/2) theta / 2) /
    cosh(theta / 4)) with theta = sqrt(2 lam) cosh(theta / 4)."""
    th = brentq(lambda t: t - math.sqrt(2 * lam) * math.cosh(t / 4),
                *((THETA_C, 40.0) if upper else (1e-12, THETA_C)), xtol=1e-15)
    return np.column_stack([-2 * np.log(np.cosh((x - 0.5) * th / 2) / math.cosh(th / 4)),
                            -th * np.tanh((x - 0.5) * th / 2)])


def _p(lam=1.0, mu=0.0, eps=0.0, a=0.4, off=0.0):
    return np.array([lam, mu, eps, a, off])


def _mesh(m):
    return Mesh([0.0, 0.4, 1.0], [2 * m // 5, 3 * m // 5])


def _fold(problem, m, scheme, p=None, lam0=1.0, **opts):
    """The branch in lam from lam0 on the lower sheet (from Bratu's at
    lam0 or 3, where there is none)."""
    mesh = _mesh(m)
    cp = ContinuationProblem(make_system(problem, mesh, scheme), _p() if p is None else p, 0,
                             name="lam")
    o = ContinuationOptions(**{**dict(ds=0.1, ds_max=0.5, lam_min=0.5, lam_max=10.0), **opts})
    return continuation(cp, _lower(mesh.s, min(lam0, 3.0)), lam0, o)


@pytest.mark.parametrize("scheme,order", [("box", 2), ("gauss3", 6)])
def test_newton_meets_the_closed_form_at_the_order_of_the_scheme(scheme, order):
    errs = []
    for m in (10, 20, 40):
        mesh = _mesh(m)
        r = newton(make_system(BRATU, mesh, scheme), np.zeros((mesh.nodes, 2)), _p(2.0))
        assert r.converged
        errs.append(np.abs(r.y - _lower(mesh.s, 2.0)).max())
    assert errs[-1] < (1e-3 if scheme == "box" else 1e-11)
    for e0, e1 in zip(errs, errs[1:]):
        assert math.log2(e0 / e1) == pytest.approx(order, abs=0.2)


def test_the_bratu_fold_is_located_at_the_order_of_gauss3_and_the_branch_goes_on():
    """The fold of the lower branch, against theta tanh(theta/4) = 4: gauss3
    on 10 and 20 intervals at order 6, and the branch carries on down the
    upper sheet to the lower bound."""
    errs = []
    for m in (10, 20):
        br = _fold(BRATU, m, "gauss3")
        (f,) = br.folds
        assert f.located and abs(f.tangent_lam) < 1e-9
        assert br.stop_reason == "reached the lower bound lam = 0.5"
        assert br.last_state[:, 0].max() > 5.0  # (the upper sheet)
        errs.append(abs(f.value - LAM_C))
    assert errs[1] < 1e-8
    assert math.log2(errs[0] / errs[1]) == pytest.approx(6.0, abs=0.2)


def test_check_jacobians_finds_a_jacobian_off_or_left_unwritten():
    mesh = _mesh(10)
    Y = _lower(mesh.s, 2.0)
    good = check_jacobians(BRATU, mesh, Y, _p(2.0, 0.3, 0.1))
    assert set(good) == {"rhs", "left", "right", "interface"}
    assert max(good.values()) < 1e-8
    off = check_jacobians(_problem(_rhs_off), mesh, Y, _p(2.0, 0.3, 0.1, off=1e-3))
    assert off["rhs"] == pytest.approx(1e-3, rel=1e-3)  # (|df/dy| > 1 at some node)
    assert max(off[k] for k in ("left", "right", "interface")) < 1e-8
    assert check_jacobians(_problem(_rhs_unwritten), mesh, Y, _p(2.0))["rhs"] == math.inf
    # (it calls the kernels itself: the problem's own checks of Y and p)
    with pytest.raises(ValueError, match=r"p have shape \(1,\): allowed at least \(5,\)"):
        check_jacobians(BRATU, mesh, Y, np.array([1.0]))
    with pytest.raises(ValueError, match=r"the state has shape \(11, 2\)"):
        check_jacobians(BRATU, mesh, Y[:-1], _p(2.0))


def test_a_moving_interface_stops_the_branch_at_the_end_of_the_domain():
    """Continued in the position a of the doubled node towards the end x =
    1, a step that moves it past the end has no point: the branch stops
    there (its points kept) where it raised and lost them (campaign 8, D4)."""
    mesh = _mesh(10)
    problem = _problem(moving=True)
    cp = ContinuationProblem(make_system(problem, mesh, "gauss3"), _p(1.0), 3, name="a")
    br = continuation(cp, _lower(mesh.s, 1.0), 0.4,
                      ContinuationOptions(ds=0.2, ds_max=0.5, lam_max=1.0))
    assert br.stop_reason.startswith("minimum step") and len(br.value) > 3
    assert 0.999 < br.value[-1] < 1.0
    # (the state does not depend on a: the condition is continuity)
    assert np.abs(br.last_state - _lower(cp.system.mesh.at([0, br.value[-1], 1])[0],
                                         1.0)).max() < 1e-6


def test_no_step_changes_lam_by_more_than_dlam_max():
    """(With the slack of 10 % the corrector has.)  Corrected steps too, by the folds of the combustion problem's S-curve
    (eps 0.2, folds at lam 4.6479 and 3.5099), where the corrector moved
    lam 5x dlam_max (campaign 8, D6)."""
    br = _fold(BRATU, 20, "gauss3", p=_p(eps=0.2), dlam_max=0.01, ds_max=2.0, lam_max=6.0,
               max_steps=3000)
    assert [round(f.value, 4) for f in br.folds] == [4.6479, 3.5099]
    assert np.abs(np.diff(br.lam)).max() <= 0.011 * (1 + 1e-12)


def test_a_branch_back_at_its_start_value_on_another_sheet_is_not_closed():
    """With a small theta the weighted gap is lam's alone: the S-curve
    passing its start value of lam on its upper sheet was taken for a
    closed curve (campaign 8, D5).  The state has to come back too."""
    br = _fold(BRATU, 20, "gauss3", p=_p(eps=0.2), lam0=4.0, theta=1e-3)
    assert br.stop_reason == "reached the upper bound lam = 10"
    assert len(br.folds) == 2


@pytest.mark.parametrize("change,name", [
    (dict(ds=-0.1), "ds"), (dict(ds_max=1e-9), "ds_max"), (dict(dlam_max=-1.0), "dlam_max"),
    (dict(theta=0.0), "theta"), (dict(max_steps=0), "max_steps"),
    (dict(max_steps=2.5), "max_steps"), (dict(xtol=-1.0), "xtol"),
    (dict(max_corrector=0), "max_corrector"), (dict(shrink=2.0), "shrink"),
    (dict(grow=0.5), "grow"), (dict(min_cos=2.0), "min_cos"), (dict(fold_tol=-1.0), "fold_tol"),
    (dict(lam_min=5.0, lam_max=2.0), "lam_min"), (dict(ds=float("nan")), "ds"),
    (dict(locate_folds=1), "locate_folds"), (dict(bent_start="yes"), "bent_start")])
def test_continuation_options_out_of_range_are_named(change, name):
    with pytest.raises(ValueError, match=f"^{name} = "):
        ContinuationOptions(**change)


def test_bad_arguments_are_named_before_any_work():
    mesh = _mesh(10)
    system = make_system(BRATU, mesh, "box")
    cp = ContinuationProblem(system, _p(), 0)
    Y = _lower(mesh.s, 1.0)
    opts = ContinuationOptions(lam_min=2.0, lam_max=3.0)
    for kwargs, name in ((dict(direction=0), "direction"), (dict(index=1), "index")):
        with pytest.raises(ValueError, match=f"^{name} = "):
            continuation(cp, Y, 2.5, opts, **kwargs)
    with pytest.raises(ValueError, match="^lam0 = 1.0 is out of range"):
        continuation(cp, Y, 1.0, opts)
    with pytest.raises(ValueError, match=r"shape \(9, 2\): allowed .* \(12, 2\)"):
        newton(system, Y[:-3], _p())
    with pytest.raises(ValueError, match="^index = 7"):
        ContinuationProblem(system, _p(), 7)
    # (a kernel read mu past the end of p, and Newton "converged": campaign 8, S2)
    for scheme in ("box", "gauss3"):
        with pytest.raises(ValueError, match=r"p have shape \(1,\): allowed at least \(5,\)"):
            newton(make_system(BRATU, mesh, scheme), Y, np.array([1.0]))
    for n, n_left, name in ((2, 3, "n_left"), (2, -1, "n_left"), (0, 0, "n")):
        with pytest.raises(ValueError, match=f"^{name} = "):
            BVProblem(n, n_left, _rhs, _continuous, _zero, _zero)
    for breaks, intervals in (([0.0, math.nan, 1.0], [2, 2]), ([0.0, math.inf], [2]),
                              ([0.0, 1.0], [2.7])):
        with pytest.raises(ValueError, match="^(breaks|intervals) = "):
            Mesh(breaks, intervals)
    with pytest.raises(ValueError, match="^spacing_nodes = "):
        Mesh.uniform([0.0, 1.0], -3)


def test_uniform_spacing_is_per_unit_length():
    for breaks, intervals in (([0.0, 1.0], (20,)), ([0.0, 10.0], (200,)),
                              ([0.0, 0.5, 2.0], (10, 30))):
        assert Mesh.uniform(breaks, 20).intervals == intervals


def test_a_two_parameter_branch_stores_which_parameter_turned_and_where(tmp_path):
    """A turn of a fold curve in (lam, eps) stores the value of the
    parameter that turned; the file also says which (`component`) and
    the whole point (campaign 8, S4)."""
    import h5py
    from continuation import Branch, Fold
    from continuation.storage import atomic_h5, write_branch
    br = Branch(name="curve", param_name="lam/eps")
    br.value = [np.array([5.0, 0.2]), np.array([5.3, 0.25]), np.array([5.2, 0.3])]
    br.lam, br.arclength = list(br.value), [0.0, 1.0, 2.0]
    br.tangent_lam, br.det_sign = [np.zeros(2)] * 3, [1, 1, 1]
    br.newton_iterations, br.residual_norm = [2, 2, 2], [0.0] * 3
    br.states, br.state_index = [np.zeros((3, 2))], [0]
    br.folds = [Fold(None, 5.2295, {}, None, 0, 0.0, False, True, component=0,
                     point=np.array([5.2295, 0.2458])),
                Fold(None, 0.2458, {}, None, 1, 0.0, False, True, component=1,
                     point=np.array([5.2295, 0.2458]))]
    with atomic_h5(tmp_path / "c.h5") as f:
        write_branch(f.create_group("curve"), br, "lam_eps")
    with h5py.File(tmp_path / "c.h5") as f:
        g = f["curve/folds"]
        assert list(g["component"][()]) == [0, 1]
        assert g["point"].shape == (2, 2) and g["point"][1, 1] == 0.2458
        assert list(g["lam_eps"][()]) == [5.2295, 0.2458]


def test_a_singular_solve_reports_its_residual_streamed_or_factored():
    """y'' = 0 with y'(0) = y'(1) = 0 (any constant solves it): both Newton
    paths say the Jacobian is singular, with the residual at the start
    (the streamed one said inf; campaign 8, S7)."""
    problem = BVProblem(2, 1, _rhs, _continuous, _flat, _flat)
    mesh = _mesh(10)
    out = [newton(make_system(problem, mesh, "gauss3"), np.ones((mesh.nodes, 2)), _p(0.0),
                  memory=memory) for memory in ("factor", "stream")]
    for r in out:
        assert not r.converged and r.message == "not converged: singular Jacobian"
    assert out[0].residual_norm == out[1].residual_norm == 1.0


def test_numbers_of_any_numeric_type_are_taken_as_the_numbers_they_are():
    """A 0-d array (as h5py gives), a numpy scalar or an integral float
    serves where a number or count is asked for, kept as a plain one;
    a start a round-off outside its bound lands on it (campaign 9, S1-S2)."""
    o = ContinuationOptions(ds=np.array(0.2), max_steps=1e3, max_corrector=np.int64(8),
                            ds_max=math.inf, lam_min=[0.5], lam_max=np.float32(3.0))
    assert (type(o.ds), type(o.max_steps), type(o.max_corrector)) == (float, int, int)
    assert type(BVProblem(2.0, np.int64(1), _rhs, _continuous, _zero, _zero).n) is int
    mesh = _mesh(10)
    system = make_system(BRATU, mesh, "box")
    Y = _lower(mesh.s, 1.0)
    r = newton(system, Y, _p(), max_iter=30.0, xtol=np.array(1e-10))
    assert r.converged
    cp = ContinuationProblem(system, _p(), -5)  # (the first of five, from the end)
    assert cp.index == 0
    br = continuation(cp, Y, np.nextafter(1.0, 2.0), ContinuationOptions(lam_min=0.5,
                                                                         lam_max=1.0))
    assert br.stop_reason == "reached the upper bound p[0] = 1" and len(br.value) == 2
    # (lam_min = lam_max: the start alone)
    br = continuation(cp, Y, 1.0, ContinuationOptions(lam_min=1.0, lam_max=1.0))
    assert br.stop_reason.startswith("reached the") and len(br.value) == 2


def test_a_step_past_dlam_max_at_ds_min_is_taken():
    """Steps past 1.1 dlam_max are made again shorter down to ds_min, and
    there taken: with a coarse ds_min (= ds = 0.02, dlam_max 1e-3) the
    branch stopped just past the Bratu fold (campaign 9, D4)."""
    mesh = Mesh([0.0, 1.0], [20])
    cp = ContinuationProblem(make_system(BRATU, mesh, "box"), _p(3.5), 0, name="lam")
    br = continuation(cp, _lower(mesh.s, 3.5), 3.5, ContinuationOptions(
        ds=0.02, ds_min=0.02, dlam_max=1e-3, lam_min=3.0, lam_max=3.6, max_steps=4000))
    assert br.stop_reason == "reached the lower bound lam = 3" and len(br.folds) == 1


def test_a_stop_at_ds_min_for_a_turning_tangent_says_so():
    """Steps the min_cos test rejects down to ds_min were reported as a
    failed corrector, which had converged."""
    mesh = Mesh([0.0, 1.0], [20])
    cp = ContinuationProblem(make_system(BRATU, mesh, "box"), _p(3.0), 0, name="lam")
    br = continuation(cp, _lower(mesh.s, 3.0), 3.0, ContinuationOptions(
        ds=0.5, ds_min=0.5, ds_max=0.5, min_cos=0.999, lam_min=1.0, lam_max=3.6))
    assert br.stop_reason == ("minimum step: the tangent turns by more than 2.56 deg in one "
                              "step (min_cos = 0.999) at lam = 3")


@pytest.mark.parametrize("scheme", ["gauss2", "gauss3"])
def test_stages_not_found_far_away_leave_the_system_as_it_was(scheme):
    """At 3x the upper sheet, warm-started from the lower sheet's, the stages
    of one interval went to nan and were taken for converged (nan passes
    every comparison by), and the next call warm-started from them: the
    residual at the solution itself was nan (campaign 8, S5)."""
    mesh = Mesh([0.0, 1.0], [4])
    good = _lower(mesh.s, 1.0)
    fresh = make_system(BRATU, mesh, scheme).residual(good, _p())
    system = make_system(BRATU, mesh, scheme)
    system.linearize(good, _p())
    assert np.isnan(system.residual(3.0 * _lower(mesh.s, 1.0, upper=True), _p())).any()
    again = system.residual(good, _p())
    assert np.isfinite(again).all() and np.abs(again - fresh).max() < 1e-14
    assert np.isfinite(system.linearize(good, _p())[0]).all()


@pytest.mark.parametrize("scheme", ["gauss2", "gauss3"])
def test_a_state_whose_stages_cannot_be_solved_is_carried_linearly(scheme):
    """Where the stage equations have no solution at Y (y = 800, where
    exp(y) overflows) there is no collocation polynomial to follow, and
    `System.transfer` gives the linear interpolant, as documented: without
    that fallback it read stages that were never solved (a deliberate-fault
    audit, 2026-12-22, passed every test)."""
    mesh = Mesh([0.0, 1.0], [4])
    far = np.full((mesh.nodes, 2), 800.0)
    system = make_system(BRATU, mesh, scheme)
    fine = mesh.refined(2)
    with np.errstate(all="ignore"):  # (the overflow is the point)
        assert not np.all(np.isfinite(system.residual(far, _p())))
        out = system.transfer(far, _p(), fine)
    assert np.array_equal(out, mesh.transfer(far, fine))


def _fold_curve(lam_min, lam_max, direction=1):
    """The Bratu fold curve in (lam, mu) from the fold at mu = 0, continued
    in mu, on gauss3/10."""
    from continuation.codim2 import FoldProblem
    mesh = _mesh(10)
    (f,) = _fold(BRATU, 10, "gauss3").folds
    fp = FoldProblem(make_system(BRATU, mesh, "gauss3"), _p(), (0, 1), names=("lam", "mu"))
    Z0, fp.ell = FoldProblem.start(f.state, f.tangent[0])
    return continuation(fp, Z0, np.array([f.value, 0.0]), ContinuationOptions(
        ds=0.05, ds_max=0.3, lam_min=lam_min, lam_max=lam_max), direction=direction, index=1)


def test_a_fold_curve_leaving_across_a_corner_lands_on_the_bound_it_meets_first():
    """The Bratu fold curve in (lam, mu), lam about 3.514 - 0.356 mu, leaves
    the box lam >= 2, mu <= 4.2 through mu = 4.2 (at lam 2.02), a step
    before it would meet lam = 2.  A step that crossed both landed on the
    bound of the first variable, lam = 2, at mu 4.25, outside the box: a
    phase diagram's fold curve ended above chi_max (campaign 10, D1)."""
    curve = _fold_curve([2.0, -1.0], [10.0, 4.2])
    lam, mu = curve.value[-1]
    assert curve.stop_reason == "reached the upper bound mu = 4.2"
    assert mu == 4.2 and lam == pytest.approx(3.5138 - 0.356 * 4.2, abs=0.01) and lam > 2.0
    assert all(v[0] >= 2.0 and v[1] <= 4.2 for v in curve.value)


def test_a_bound_with_lam_min_equal_to_lam_max_is_the_side_the_branch_heads_to():
    """(It was always "upper".)"""
    for direction, side in ((1, "upper"), (-1, "lower")):
        curve = _fold_curve([0.05, 0.0], [20.0, 0.0], direction)
        assert curve.stop_reason == f"reached the {side} bound mu = 0"


def test_the_bent_predictor_starts_nearer_and_ends_at_the_same_point():
    """Newton starts from the tangent predictor bent by the last step's
    curvature (`palc._step` with `bend`): on Bratu's branch as it turns
    into its fold that start is 5 times nearer the corrected point than
    the tangent's own (0.0099 against 0.050 for a step of 0.3, 0.0023
    against 0.012 for 0.15), it takes no more iterations, and the point
    is the same, since the hyperplane it is corrected on is the
    tangent's."""
    from continuation.palc import _bend, _dot, _step, _weights, initial_point
    mesh = _mesh(50)
    cp = ContinuationProblem(make_system(BRATU, mesh, "gauss3"), _p(), 0, name="lam")
    opts = ContinuationOptions(theta=1.0)
    a = initial_point(cp, _lower(mesh.s, 3.3), 3.3, 1, opts)
    w = _weights(a.Y.size, opts.theta)
    dist = lambda x, y: math.sqrt(_dot((x[0] - y[0], x[1] - y[1]), (x[0] - y[0], x[1] - y[1]),
                                       w))
    ds = 0.3
    b = _step(cp, a, ds, opts, w)
    bend = _bend(a, b, dist((b.Y, b.lam), (a.Y, a.lam)))
    for h in (ds, ds / 2):
        c0, c = _step(cp, b, h, opts, w), _step(cp, b, h, opts, w, bend)
        assert np.abs(c.Y - c0.Y).max() < 1e-9 and abs(c.lam[0] - c0.lam[0]) < 1e-10
        line = (b.Y + h * b.t[0], b.lam + h * b.t[1])
        bent = (line[0] + 0.5 * h * h * bend[0], line[1] + 0.5 * h * h * bend[1])
        off_line, off_bent = dist(line, (c.Y, c.lam)), dist(bent, (c.Y, c.lam))
        assert off_bent < 0.25 * off_line, (h, off_bent, off_line)
        assert c.iterations <= c0.iterations


@njit(cache=True)
def _straight(s, y, p, f, J, want_jac):
    # y'' = 0
    for i in range(y.shape[0]):
        f[i, 0] = y[i, 1]
        f[i, 1] = 0.0
        if want_jac:
            J[i, 0, 0] = 0.0
            J[i, 0, 1] = 1.0
            J[i, 1, 0] = 0.0
            J[i, 1, 1] = 0.0


@njit(cache=True)
def _atan_zero(y, p, E, J, want_jac):
    E[0] = math.atan(y[0])
    if want_jac:
        J[0, 0] = 1.0 / (1.0 + y[0] * y[0])
        J[0, 1] = 0.0


@pytest.mark.parametrize("memory", ["factor", "stream"])
def test_damping_brings_in_a_newton_that_would_run_away(memory):
    """y'' = 0, atan(y(0)) = 0, y'(1) = 0 from y = 3: the full Newton step
    is Newton's on atan, which runs away from there (3, -9.5, 124, ...);
    its simplified correction is 1.17x its own, which the monotonicity
    test (below 1 - lam/4) refuses, and damped Newton arrives at y = 0.
    (Loosened to 1 + lam/4, the factored test passed every test of Newton
    and was caught only by a stability test whose Newton at chi 1e5 then
    failed; this one fails on it directly.)"""
    mesh = _mesh(10)
    problem = BVProblem(2, 1, _straight, _continuous, _atan_zero, _flat, name="atan",
                        n_params=0)
    Y0 = np.column_stack([np.full(mesh.nodes, 3.0), np.zeros(mesh.nodes)])
    r = newton(make_system(problem, mesh, "box"), Y0, np.zeros(0), memory=memory)
    assert r.converged and np.abs(r.y).max() < 1e-10, (r.message, r.y[0])
    assert min(r.damping_history) < 1.0


def test_a_moved_normalization_keeps_the_tangent_a_tangent():
    """After every point of a fold curve the null vector's normalization
    <ell, V> = 1 moves to the current V (`FoldProblem.renormalize`), and
    the tangent must move with it: the mapped tangent solves the extended
    system linearized with the new ell, every row of it (on Bratu's fold
    curve, from a normalization far from V).  (Without its projection
    onto <ell, tV> = 0 every other test passed.)"""
    from continuation.codim2 import FoldProblem
    from continuation.palc import initial_point
    from relax import staircase_to_sparse
    mesh = _mesh(10)
    (f,) = _fold(BRATU, 10, "gauss3").folds
    fp = FoldProblem(make_system(BRATU, mesh, "gauss3"), _p(), (0, 1), names=("lam", "mu"))
    Z0, _ = FoldProblem.start(f.state, f.tangent[0])
    ell = np.random.default_rng(3).random(Z0[:, 2:].shape)
    fp.ell = ell / float(np.sum(ell * Z0[:, 2:]))
    lam0 = np.array([f.value, 0.0])
    pt = initial_point(fp, Z0, lam0, 1, ContinuationOptions(), index=1)
    Z, tZ = fp.renormalize(pt.Y, pt.t[0])
    assert abs(np.max(np.abs(Z[:, 2:])) - 1.0) < 1e-15
    t = np.concatenate([tZ.ravel(), pt.t[1]])
    R, Lb, S, T, Rb, Rl, g, gY, gl = fp.linearize(Z, pt.lam)
    A = np.hstack([staircase_to_sparse(Lb, S, T, Rb).toarray(), Rl])
    B = np.hstack([gY, np.atleast_2d(gl)])
    assert np.abs(A @ t).max() < 1e-9 * np.abs(A).max() * np.abs(t).max()
    assert np.abs(B @ t).max() < 1e-12 * np.abs(B).max() * np.abs(t).max()


@pytest.mark.parametrize("scheme", ["gauss2", "gauss3", "gauss4"])
def test_a_gauss_state_carried_to_another_mesh_is_of_order_s_plus_one(scheme):
    """`System.transfer` follows the collocation polynomial of each
    interval: against Bratu's closed form at the nodes of a mesh that does
    not nest in the source (3m/5 + 1 and 7m/5 + 1 intervals from 2m/5 and
    3m/5), of order s + 1 over two halvings, where linear interpolation
    (the box scheme's interpolant, and what `Mesh.transfer` does) is of
    order 2; nodes the two meshes share keep their values."""
    s = int(scheme[-1])
    errs, lin = [], []
    for m in (10, 40):
        mesh = _mesh(m)
        system = make_system(BRATU, mesh, scheme)
        r = newton(system, np.zeros((mesh.nodes, 2)), _p(2.0))
        assert r.converged
        other = Mesh([0.0, 0.4, 1.0], [3 * m // 5 + 1, 7 * m // 5 + 1])
        exact = _lower(other.s, 2.0)
        errs.append(np.abs(system.transfer(r.y, _p(2.0), other) - exact).max())
        lin.append(np.abs(mesh.transfer(r.y, other) - exact).max())
        box = make_system(BRATU, mesh, "box").transfer(r.y, _p(2.0), other)
        assert np.array_equal(box, mesh.transfer(r.y, other))
        fine = mesh.refined(2)
        assert np.array_equal(system.transfer(r.y, _p(2.0), fine)[::2][:mesh.segment_nodes[0].stop],
                              r.y[:mesh.segment_nodes[0].stop])
    assert math.log2(errs[0] / errs[1]) / 2 == pytest.approx(s + 1, abs=0.2)
    assert math.log2(lin[0] / lin[1]) / 2 == pytest.approx(2.0, abs=0.2)


def test_continuation_starts_at_a_fold_and_follows_each_side(monkeypatch):
    """At the located Bratu fold F_Y is singular and the start's correction
    with lam fixed fails (the branch stopped at once, "corrector failed at
    the start"); corrected normal to the tangent there instead, direction
    +1 follows the upper sheet (the state grows) and -1 the lower, each to
    the lower bound, neither reporting the start as a fold, and the upper
    one ends where the branch traced through the fold does."""
    from continuation.palc import _fix, _start_at_fold, correct, initial_point
    through = _fold(BRATU, 20, "gauss3")
    (f,) = through.folds
    mesh = _mesh(20)
    cp = ContinuationProblem(make_system(BRATU, mesh, "gauss3"), _p(), 0, name="lam")
    opts = ContinuationOptions(ds=0.1, ds_max=0.5, lam_min=0.5, lam_max=10.0)
    assert correct(cp, f.state, np.array([f.lam]), _fix(f.state, 1, 0), f.lam, opts) is None
    ends = {}
    for direction in (1, -1):
        br = continuation(cp, f.state, f.lam, opts, direction=direction)
        assert br.stop_reason == "reached the lower bound lam = 0.5"
        assert br.folds == [] and br.indicator_mismatches == []
        assert abs(br.value[0] - f.value) < 1e-12 and len(br.value) > 5
        assert np.all(np.diff(br.value) < 0)  # (both ways lam falls from its fold)
        ends[direction] = br.last_state
    assert ends[1][:, 0].max() > 5.0 > 0.1 > ends[-1][:, 0].max()
    assert np.abs(ends[1] - through.last_state).max() < 1e-10
    assert np.abs(ends[-1] - _lower(mesh.s, 0.5)).max() < 1e-9
    # past the fold, where no state is near, the start still fails: it is
    # not moved to the fold (a start at lam0 or none)
    br = continuation(cp, f.state, f.lam + 0.1, opts)
    assert br.stop_reason == "corrector failed at the start (lam = 3.61383)" and len(br) == 0
    # away from a fold none is tried; with that gate open, the same start
    # as the plain correction's, the tangent's lam component oriented by
    # direction: in lam on the branch (k = 1) and in mu on the fold curve
    # (k = 2, one extra equation)
    import continuation.palc as palc
    from continuation.codim2 import FoldProblem
    fp = FoldProblem(make_system(BRATU, _mesh(10), "gauss3"), _p(), (0, 1), names=("lam", "mu"))
    (f10,) = _fold(BRATU, 10, "gauss3").folds
    Z0, fp.ell = FoldProblem.start(f10.state, f10.tangent[0])
    for problem, Y0, lam0, index in ((cp, _lower(mesh.s, 2.0), np.array([2.0]), 0),
                                     (fp, Z0, np.array([f10.value, 0.0]), 1)):
        assert _start_at_fold(problem, Y0, lam0, 1, opts, index) is None
        for direction in (1, -1):
            a = initial_point(problem, Y0, lam0, direction, opts, index)
            monkeypatch.setattr(palc, "NEAR_FOLD", math.inf)
            b = _start_at_fold(problem, Y0, lam0, direction, opts, index)
            monkeypatch.undo()
            assert np.abs(a.Y - b.Y).max() < 1e-10 and np.abs(a.lam - b.lam).max() < 1e-10
            assert np.abs(a.t[0] - b.t[0]).max() < 1e-8 and np.abs(a.t[1] - b.t[1]).max() < 1e-8
            assert a.t[1][index] * direction > 0
