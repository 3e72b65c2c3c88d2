"""Box, Richardson and Gauss collocation: observed orders, invariants,
error estimates and the accuracy target."""
import math

import numpy as np
import pytest

from conftest import finer_gauss3
from relax.gauss import tableau
from relax import newton
from rodmodel import RodParameters, rod_mesh, rod_system, solve
from rodmodel.solve import refine

CASE_A = RodParameters(chi=1000.0, alpha=math.radians(87), G=6.79)
CASE_C = RodParameters(chi=1e5, alpha=math.pi / 2, G=0.0)


def orders(values):
    d = np.diff(np.asarray(values))
    return np.log2(np.abs(d[:-1] / d[1:]))


def sequence(params, scheme, nodes, levels):
    """Solutions on meshes halved `levels - 1` times (Newton from the last)."""
    sol = solve(params, nodes=nodes, scheme=scheme)
    out = [sol]
    for _ in range(levels - 1):
        out.append(refine(out[-1], out[-1].mesh.refined(2)))
    return out


@pytest.fixture(scope="module")
def pilot_c():
    return solve(CASE_C, nodes=60, scheme="gauss3")


def test_tableau_is_gauss():
    for s in (1, 2, 3, 4):
        c, A, b = tableau(s)
        # order conditions of a 2s-order collocation method
        for k in range(1, 2 * s + 1):
            assert abs(b @ c ** (k - 1) - 1 / k) < 1e-14
        for k in range(1, s + 1):
            assert np.allclose(A @ c ** (k - 1), c ** k / k, atol=1e-14)


@pytest.mark.parametrize("scheme,nodes,want", [("box", 100, 2), ("gauss2", 24, 4),
                                                ("gauss3", 12, 6)])
def test_orders_case_a(scheme, nodes, want):
    sols = sequence(CASE_A, scheme, nodes, 4)
    for name in ("z_end", "twist_held"):
        o = orders([getattr(s, name) for s in sols])
        assert np.all(np.abs(o - want) < 0.2), (scheme, name, o)


def test_gauss4_is_eighth_order():
    """Order 8 leaves a window of about two halvings between the coarse
    meshes where the rod's boundary layers are not yet resolved and
    round-off (1e-14 in the differences): case (a) from 10 nodes, whose
    finest triple (20, 40, 80) is in it for both observables, and z_end in
    case (c) from 20 nodes.  (twist_held of case (c) is still
    pre-asymptotic, 10.2 then 6.7, when its differences reach 4e-12.)"""
    sols = sequence(CASE_A, "gauss4", 10, 4)
    for name in ("z_end", "twist_held"):
        o = orders([getattr(s, name) for s in sols])
        assert abs(o[-1] - 8) < 0.2, (name, o)
    o = orders([s.z_end for s in sols])
    assert np.all(np.abs(o - 8) < 0.2), o
    sols = sequence(CASE_C, "gauss4", 20, 3)
    o = orders([s.z_end for s in sols])
    assert abs(o[0] - 8) < 0.2, o
    # the differences are above round-off (the test would mean nothing at 1e-15)
    assert abs(sols[2].z_end - sols[1].z_end) > 1e-12


def test_richardson_is_fourth_order():
    sols = sequence(CASE_A, "box", 100, 5)
    for name in ("z_end", "twist_held"):
        v = np.array([getattr(s, name) for s in sols])
        rich = v[1:] + (v[1:] - v[:-1]) / 3
        o = orders(rich)
        assert np.all(np.abs(o - 4) < 0.2), (name, o)


@pytest.mark.parametrize("scheme,nodes,want", [("box", 200, 2), ("gauss2", 192, 4),
                                                ("gauss3", 40, 6)])
def test_orders_case_c(pilot_c, scheme, nodes, want):
    start = refine(pilot_c, rod_mesh(CASE_C, nodes)) if scheme == "gauss3" else None
    if start is None:
        from rodmodel.solve import solve_at, _solution
        mesh = rod_mesh(CASE_C, nodes)
        res = solve_at(CASE_C, mesh, pilot_c.mesh.transfer(pilot_c.state, mesh), scheme)
        assert res.converged
        start = _solution(CASE_C, mesh, res, scheme)
    sols = [start]
    for _ in range(3):
        sols.append(refine(sols[-1], sols[-1].mesh.refined(2)))
    for name in ("z_end", "twist_held"):
        o = orders([getattr(s, name) for s in sols])
        assert np.all(np.abs(o - want) < 0.2), (scheme, name, o)


@pytest.mark.parametrize("scheme", ["box", "gauss2", "gauss3", "gauss4"])
def test_invariants_every_scheme(scheme):
    sol = solve(CASE_A.replace(Gamma=0.7), nodes=30, scheme=scheme)
    Y = sol.state
    assert np.max(np.abs(np.linalg.norm(Y[:, 3:6], axis=1) - 1)) < 1e-13
    assert np.max(np.abs(np.linalg.norm(Y[:, 6:9], axis=1) - 1)) < 1e-13
    assert np.max(np.abs(np.einsum("ij,ij->i", Y[:, 3:6], Y[:, 6:9]))) < 1e-13
    mu = np.einsum("ij,ij->i", Y[:, 12:15], Y[:, 3:6])
    for sl in sol.mesh.segment_nodes:
        assert np.ptp(mu[sl]) < 1e-11


def test_error_estimates_are_right():
    ref = solve(CASE_A, nodes=120, scheme="gauss3")
    for scheme, nodes in (("box", 200), ("gauss2", 30), ("gauss3", 14), ("gauss4", 10)):
        sol = solve(CASE_A, nodes=nodes, scheme=scheme, error_estimate=True)
        for name in ("z_end", "twist_held"):
            true = abs(getattr(sol, name) - getattr(ref, name))
            est = sol.error_estimate[name]
            assert 0.7 * true < est < 1.4 * true, (scheme, name, true, est)
    box = solve(CASE_A, nodes=200, scheme="box", error_estimate=True)
    assert abs(box.richardson["z_end"] - ref.z_end) < 1e-3 * box.error_estimate["z_end"]


@pytest.mark.parametrize("rtol", [1e-6, 1e-8])
def test_accuracy_target_is_met(rtol):
    ref = solve(CASE_A, nodes=120, scheme="gauss3")
    sol = solve(CASE_A, rtol=rtol)
    for name in ("z_end", "twist_held"):
        assert abs(getattr(sol, name) / getattr(ref, name) - 1) < rtol
        assert sol.error_estimate[name] < rtol * abs(getattr(sol, name))


def _true_relative_errors(sol, factor=3):
    """Against gauss3 on the solution's mesh made `factor` times finer
    (Newton from it)."""
    ref = finer_gauss3(sol, factor)
    return {k: abs(getattr(sol, k) - ref[k]) / abs(ref[k]) for k in ("z_end", "twist_held")}


def test_rtol_pilot_pair_estimates_the_finer_error_as_richardson_does():
    """rtol's estimate of a pair's finer member, |q_N - q_2N| / (2^p - 1),
    is that member's true error (against gauss3 on 200 nodes) to a few
    per cent for box/200 and gauss2/48; the denominator 2^p instead, a
    quarter low for the box scheme, passed every test (a deliberate-fault
    audit, 2026-12-22)."""
    from rodmodel.solve import TARGETED, _RtolRun
    ref = solve(CASE_A, nodes=200, scheme="gauss3")
    for scheme, nodes in (("box", 100), ("gauss2", 24)):
        a = solve(CASE_A, nodes=nodes, scheme=scheme)
        b = refine(a, a.mesh.refined(2))
        err = _RtolRun.estimate(a, b)[1]
        for k in TARGETED:
            true = abs(getattr(b, k) - getattr(ref, k))
            assert 0.95 < err[k] / true < 1.05, (scheme, k, err[k], true)


def test_accuracy_target_is_met_where_the_pilot_is_far_off():
    """A rod with rotational drag whose connected branch folds 8 times on
    the way to chi = 1e4.  The 24-node gauss2 pilot does not follow it: it
    arrives on another state (z_end 0.38 against 0.26), and refining that
    state by Newton met rtol for the wrong solution.  The reference is the
    connected state by continuation on gauss3/66 (where 66 and 130 nodes
    follow the branch alike), carried by Newton to 16x the intervals (1.2e-10
    from gauss3/130 carried to 16x; continuation on 66 nodes takes half the
    time of 130)."""
    from relax import Mesh
    from rodmodel.solve import refine
    rod = RodParameters(chi=1e4, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    sol = solve(rod, rtol=1e-6)
    # the turns of the path that led to the state, which rtol's Newton
    # carries from its pilots reported as 0
    assert sol.path_folds == 8
    coarse = solve(rod, nodes=64, scheme="gauss3")
    ref = refine(coarse, Mesh(coarse.mesh.breaks, [16 * k for k in coarse.mesh.intervals]))
    for k in ("z_end", "twist_held"):
        e = abs(getattr(sol, k) / getattr(ref, k) - 1)
        assert e < 1e-6, (k, e)
        assert 0.7 < sol.error_estimate[k] / abs(getattr(sol, k)) / e < 1.4


def test_error_estimate_says_when_the_halved_mesh_follows_the_branch_elsewhere():
    """gauss3 on 36 nodes follows the rotational-drag rod's branch (8 folds)
    to another state at chi = 1e4 than 70 nodes do (z_end 0.230 against
    0.256).  Newton from it onto the halved mesh landed on a third state and
    estimated 0.015 for an error of 0.026, silently; the estimate is now
    against the state continuation reaches on the halved mesh, it is the
    true error to 25 %, and a warning says why."""
    rod = RodParameters(chi=1e4, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    with pytest.warns(RuntimeWarning, match="reaches another state .*; the path to chi turns "
                                            "8 times on 70 nodes and 10 on 36"):
        sol = solve(rod, nodes=34, scheme="gauss3", error_estimate=True)
    connected = 0.2560143  # z_end of the connected state (see above)
    true = abs(sol.z_end - connected)
    assert true > 0.01
    assert 0.8 * true < sol.error_estimate["z_end"] < 1.25 * true


def test_a_refined_solution_keeps_the_turns_of_the_path_that_led_to_it():
    """`refine` carries a state by Newton, so the path that led to the
    coarse state led to the refined one: its `path_folds` are the coarse
    one's, on which the estimate's path check (`_halved`) and rtol's pilot
    check key.  Dropped (0, as if Newton had started from rest), a rod
    whose path turns 10 times on gauss3/36 passed every test (a
    deliberate-fault audit, 2026-12-22)."""
    rod = RodParameters(chi=1e4, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    sol = solve(rod, nodes=34, scheme="gauss3")
    assert sol.path_folds > 0
    assert refine(sol, sol.mesh.refined(2)).path_folds == sol.path_folds


def test_error_estimate_says_when_its_pair_is_short_of_the_order():
    """Spin drag at chi 4.2e4: gauss4 on 16 nodes and its halved mesh are
    2.4e-2 apart in x_end, and their estimates of z_end and y_end were
    3 to 4x low, silently (an audit of random rods); the mesh halved
    again shows order -2.3 where gauss4's is 8.  A rod whose pair is as
    far apart but shows the order stays silent, its estimates right."""
    import warnings
    from rodmodel.solve import ASYMPTOTIC, target_relative
    keys = ("z_end", "twist_held", "x_end", "y_end")
    short = RodParameters(chi=4.2e4, alpha=math.radians(63.8), l1=0.51, G=16.7, Gamma=2.4,
                          rho=0.84, kappa_r=0.01)
    with pytest.warns(RuntimeWarning, match="observed order in .* is -?[0-9.]+ where gauss4's is "
                                            "8: the pair is not yet in its asymptotic range"):
        sol = solve(short, scheme="gauss4", nodes=16, error_estimate=True)
    ref = solve(short, scheme="gauss4", nodes=60)  # (within 4e-5 of 100 nodes in z_end)
    low = max(abs(getattr(sol, k) - getattr(ref, k)) / sol.error_estimate[k] for k in keys)
    assert low > 2.5, low
    held = RodParameters(chi=3700.0, alpha=math.radians(170.66), l1=0.584, G=19.03,
                         Gamma=0.42, rho=1.8, kappa_r=0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = solve(held, scheme="gauss4", nodes=16, error_estimate=True)
    assert target_relative(sol.error_estimate, sol) > ASYMPTOTIC  # (so the order was checked)
    ref = solve(held, scheme="gauss4", nodes=40)
    for k in keys:
        assert 0.8 < abs(getattr(sol, k) - getattr(ref, k)) / sol.error_estimate[k] < 1.25, k


def test_accuracy_target_when_newton_cannot_carry_a_state_to_the_finer_mesh(monkeypatch):
    # where the coarse state is out of Newton's reach on the finer mesh, the
    # finer one is solved afresh (continuation): the target is met the same,
    # but whether the pilots follow the branch alike cannot be told (that
    # takes Newton from one to the other), and the solve says so
    import importlib
    S = importlib.import_module("rodmodel.solve")

    def refuse(sol, mesh, **kw):
        raise S.ConvergenceError("refused by the test")
    monkeypatch.setattr(S, "refine", refuse)
    with pytest.warns(RuntimeWarning, match="not followed alike"):
        sol = solve(CASE_A, rtol=1e-8)
    for k, e in _true_relative_errors(sol).items():
        assert e < 1e-8, (k, e)


def test_a_state_whose_collocation_polynomials_swing_is_carried_by_the_linear_interpolant():
    """gauss3/42 with spin drag at chi 1e5 does not resolve the state: its
    collocation polynomials swing between the nodes (8 off the linear
    interpolant), Newton on the halved mesh fails from them, and the carry
    falls back to the linear interpolant, from which it converges (as
    `model.carried` says).  Carrying by the polynomials alone passed every
    test (a deliberate-fault audit, 2026-12-22)."""
    from rodmodel.model import carried
    from rodmodel.solve import same_state, solve_at
    p = CASE_C.replace(kappa_r=0.01)
    sol = solve(p, nodes=40, scheme="gauss3")
    fine = sol.mesh.refined(2)
    poly = carried(p.as_array(), sol.mesh, sol.state, "gauss3", fine)[0]
    assert not solve_at(p, fine, poly, "gauss3").converged  # (what the fallback is for)
    out = refine(sol, fine)  # (raises where no guess converges)
    linear = sol.mesh.transfer(sol.state, fine)
    assert same_state(out.state, solve_at(p, fine, linear, "gauss3").y)


@pytest.mark.parametrize("scheme", ["gauss2", "gauss3", "gauss4"])
def test_chunked_stages_agree(scheme, monkeypatch):
    """Stage work in chunks of intervals, with W refactored per chunk (no W
    kept between calls, as on large meshes), gives the same residual and
    blocks as one chunk with W kept, and Newton the same solution."""
    import relax.gauss as gauss
    p = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    sol = solve(p, nodes=60, scheme=scheme)
    mesh = sol.mesh
    Y = sol.state * (1.0 + 1e-3 * np.sin(np.arange(sol.state.size)).reshape(sol.state.shape))
    one = rod_system(p, mesh, scheme)
    monkeypatch.setattr(gauss, "W_CACHE_BYTES", 0)
    many = gauss.GaussSystem(one.problem, mesh, one.stages, chunk=7)
    assert not many._cache_w and one._cache_w and many.chunk == 7
    pa = p.as_array()
    for a, b in zip(one.linearize(Y, pa), many.linearize(Y, pa)):
        assert np.allclose(a, b, rtol=1e-12, atol=1e-13)
    r1, r2 = newton(one, Y, pa), newton(many, Y, pa)
    assert r1.converged and r2.converged
    assert np.max(np.abs(r1.y - r2.y)) < 1e-11


def test_box_jacobian_in_chunks_is_the_same(monkeypatch):
    """The box blocks made a chunk of intervals at a time equal those made in
    one pass, and reused buffers hold the same values as fresh ones."""
    import relax.problem as problem
    p = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    sol = solve(p, nodes=60, scheme="box")
    pa = p.as_array()
    whole = rod_system(p, sol.mesh).linearize(sol.state, pa)
    monkeypatch.setattr(problem, "BOX_CHUNK", 7)
    chunked = rod_system(p, sol.mesh)
    for _ in range(2):
        for a, b in zip(whole, chunked.linearize(sol.state, pa, reuse=True)):
            assert np.array_equal(a, b)


@pytest.mark.parametrize("scheme", ["gauss2", "gauss3", "gauss4"])
def test_split_stage_solve_agrees_with_exact_w(scheme, monkeypatch):
    """The stage equations solved by simplified steps on the eigen-split
    W ~ I - h A x Jbar converge to the stages that Newton with the exact W
    finds (forced by making every split factorization fail, which is also
    the fallback path), and contract fast on a fine mesh."""
    import relax._gauss as _g
    import relax.gauss as gauss
    p = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    sol = solve(p, nodes=60, scheme=scheme)
    Y = sol.state * (1.0 + 1e-3 * np.sin(np.arange(sol.state.size)).reshape(sol.state.shape))
    pa = p.as_array()
    steps = []
    real_step = _g.split_step

    def counted(*a):
        steps.append(real_step(*a))
        return steps[-1]
    monkeypatch.setattr(_g, "split_step", counted)
    R_split = rod_system(p, sol.mesh, scheme).residual(Y, pa)
    assert steps and steps[-1] <= 1e-14
    # from the linear interpolant, each step gains at least two digits here
    assert all(b < 1e-2 * a for a, b in zip(steps, steps[1:]) if b > 1e-15)
    monkeypatch.setattr(_g, "split_factor", lambda *a: 1)  # "singular"
    steps.clear()
    R_exact = rod_system(p, sol.mesh, scheme).residual(Y, pa)
    assert not steps
    assert np.max(np.abs(R_split - R_exact)) < 1e-13 * max(1.0, np.max(np.abs(R_exact)))
    assert gauss.split(3)[0].shape == (2,) and gauss.split(2)[0].shape == (1,)
    assert gauss.split(4)[0].shape == (2,)  # two complex pairs


def test_residual_calls_never_chord_on_stale_w():
    """Only a linearization leaves W factored at converged stages for
    every interval: residual calls that solve their stages on the split W
    (or fail half way through factoring W) must not make later calls take
    chord steps on whatever W holds.  W starts as garbage (nan) here; the
    residuals of a fresh system for every call are the reference."""
    import relax.gauss as gauss
    p = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    sol = solve(p, nodes=40, scheme="gauss3")
    pa = p.as_array()
    sy = rod_system(p, sol.mesh, "gauss3")
    sy._Wlu[:] = np.nan
    for k in range(3):
        Y = sol.state * (1.0 + 1e-4 * (k + 1) * np.cos(np.arange(sol.state.size))
                         .reshape(sol.state.shape))
        R = sy.residual(Y, pa)
        ref = gauss.GaussSystem(sy.problem, sol.mesh, 3).residual(Y, pa)
        assert np.all(np.isfinite(R))
        assert np.max(np.abs(R - ref)) < 1e-12 * max(1.0, np.max(np.abs(ref)))


@pytest.mark.parametrize("scheme", ["gauss2", "gauss3"])
def test_heavy_rod_starts_from_rest_with_its_weight_raised(scheme):
    """A heavy rod (G = 50) on 40 nodes: Newton on the collocation
    equations from the rest state itself fails; `solve` raises the weight
    from zero by continuation in G and finds the collocation solution (on
    40 nodes within 1e-6 of the same scheme on 160, where the box solution
    is off by 1e-4)."""
    from rodmodel import rest_state
    from rodmodel.solve import solve_at
    p = RodParameters(chi=0.01, alpha=math.radians(90), l1=0.5, G=50.0)
    mesh = rod_mesh(p, 40)
    assert not solve_at(p, mesh, rest_state(p, mesh), scheme).converged
    sol = solve(p, mesh=mesh, scheme=scheme)
    fine = solve(p, nodes=160, scheme=scheme)
    box = solve(p, mesh=mesh, scheme="box")
    assert sol.converged and sol.scheme == scheme
    assert abs(sol.z_end - fine.z_end) < 1e-6 and abs(box.z_end - fine.z_end) > 1e-5


def test_heavy_rod_has_one_connected_equilibrium_on_every_mesh():
    """Alpha 165 deg, l1 0.5, G 50 has two equilibria at chi = 0.01; Newton
    from the rest state lands on one or the other depending on the mesh
    and scheme (gauss3: 40 and 100 nodes on z_end 0.03, 200 on 0.67), but
    the start of the connected branch is the same on all of them."""
    from rodmodel import rest_state
    from rodmodel.solve import solve_at
    p = RodParameters(chi=0.01, alpha=math.radians(165), l1=0.5, G=50.0)
    raw = {n: solve_at(p, rod_mesh(p, n), rest_state(p, rod_mesh(p, n)), "gauss3")
           for n in (40, 200)}
    z_raw = {n: r.y[-1, 2] for n, r in raw.items() if r.converged}
    assert len(z_raw) == 2 and abs(z_raw[40] - z_raw[200]) > 0.5
    z = [solve(p, nodes=n, scheme=s).z_end for s, n in
         (("gauss3", 40), ("gauss3", 100), ("gauss3", 200), ("box", 100), ("gauss2", 40))]
    assert max(z) - min(z) < 1e-3


def test_solve_default_is_the_trace_default_and_meets_1e_8():
    """`solve` without a scheme or mesh: gauss3 on 40 nodes (as trace and
    phase), within 1e-8 of gauss3 on 80 nodes in z_end and twist_held at
    chi = 1e3 and 1e4 (box on 1600 nodes, the old default, is off by 3e-7
    and 1.3e-6 there)."""
    for chi in (1e3, 1e4):
        p = CASE_A.replace(chi=chi)
        d, f = solve(p), solve(p, nodes=80, scheme="gauss3")
        assert d.scheme == "gauss3" and d.nodes < 50
        for k in ("z_end", "twist_held"):
            assert abs(getattr(d, k) / getattr(f, k) - 1) < 1e-8, (chi, k)


@pytest.mark.parametrize("scheme,order,nodes", [("box", 2, 40), ("gauss2", 4, 20), ("gauss3", 6, 20)])
def test_leg_means_with_rotational_drag_keep_the_scheme_order(scheme, order, nodes):
    # with kappa_r > 0 the twist varies along a leg, and its leg mean must
    # be taken to the order of the node values (a trapezoid rule is second
    # order, and held gauss3's twist there)
    rod = RodParameters(chi=100.0, alpha=math.radians(45), l1=0.4, kappa_r=1.0)
    sols = sequence(rod, scheme, nodes, 4)
    for name in ("twist_held", "twist_free", "moment_held", "z_end"):
        obs = orders([getattr(s, name) for s in sols])
        assert np.all(np.abs(obs - order) < 0.2), (name, obs)


def test_twist_moment_follows_the_rotational_drag():
    # (M.d3)' = chi kappa_r d3.z = chi kappa_r z' where |d3| = 1 (MODEL.md):
    # M.d3 - chi kappa_r z is constant on each leg of the ODE.  The stages
    # do not keep |d3| = 1, so the scheme keeps it to its order, not to
    # round-off: its spread falls 64x per halving on gauss3.  And the held
    # leg's mean of M.d3 is its value at the clamp plus chi kappa_r times
    # the leg's mean height
    rod = RodParameters(chi=100.0, alpha=math.radians(45), l1=0.4, kappa_r=1.0)
    spreads = []
    for sol in sequence(rod, "gauss3", 40, 3):
        Y, held = sol.state, sol.mesh.segment_nodes[0]
        mu = np.einsum("ij,ij->i", Y[:, 12:15], Y[:, 3:6])
        inv = mu - rod.chi * rod.kappa_r * Y[:, 2]
        spreads.append(np.ptp(inv[held]) / np.max(np.abs(mu[held])))
    assert np.all(np.abs(np.log2(np.array(spreads[:-1]) / spreads[1:]) - 6) < 0.2), spreads
    assert spreads[-1] < 1e-10
    fine = refine(sol, sol.mesh.refined(4))
    zf = fine.state[fine.mesh.segment_nodes[0], 2]
    sf = fine.mesh.s[fine.mesh.segment_nodes[0]]
    # Romberg on the trapezoid rule (h and 2h): fourth order, 1e-12 here
    zbar = (4 * np.trapezoid(zf, sf) - np.trapezoid(zf[::2], sf[::2])) / 3 / rod.l1
    assert abs(sol.moment_held - (inv[held][0] + rod.chi * rod.kappa_r * zbar)) < \
        1e-8 * abs(sol.moment_held)


def test_free_leg_twist_is_the_rotational_drag_on_its_height():
    # as above, M.d3 - chi kappa_r z is constant on the free leg, and M = 0
    # at the free end, so M.d3 = -chi kappa_r (z_end - z) there: twist_free
    # is -chi kappa_r (z_end - <z>_free) / Gamma, <z>_free the mean height
    # over the leg's length 1 - l1.  (Dividing the free leg's integral by 1
    # instead passed every test; with kappa_r = 0 twist_free is 0.)
    rod = RodParameters(chi=800.0, alpha=math.radians(87), G=6.79, Gamma=0.7, kappa_r=0.05)
    sol = solve(rod, nodes=40, scheme="gauss3")
    sol = refine(sol, sol.mesh.refined(4))  # (an even number of intervals per leg)
    free = sol.mesh.segment_nodes[-1]
    z, s, dz = sol.state[free, 2], sol.mesh.s[free], sol.state[free, 5]

    def trapezoid(k):
        # with its Euler-Maclaurin end term (z' = d3.z): fourth order
        h = s[k] - s[0]
        return np.trapezoid(z[::k], s[::k]) - h * h / 12 * (dz[-1] - dz[0])
    zbar = (16 * trapezoid(1) - trapezoid(2)) / 15 / (1 - rod.l1)
    expected = -rod.chi * rod.kappa_r * (sol.z_end - zbar) / rod.Gamma
    assert abs(sol.twist_free / expected - 1) < 1e-12, (sol.twist_free, expected)


def test_largest_distance_from_the_axis_between_nodes_keeps_the_scheme_order():
    # a sharply kinked rod at chi = 3000 is farthest from the axis inside
    # the held leg: the largest node value alone would be second order
    # (and jumps as the nearest node changes); from the interpolant it is
    # sixth order on gauss3
    rod = RodParameters(chi=3000.0, alpha=math.radians(170), l1=0.5)
    sols = sequence(rod, "gauss3", 40, 4)
    Y = sols[-1].state
    j = int(np.argmax(np.hypot(Y[:, 0], Y[:, 1])))
    assert 0.05 < sols[-1].mesh.s[j] < 0.45
    obs = orders([s.r_perp_max for s in sols])
    assert np.all(np.abs(obs - 6) < 0.2), obs


def test_error_estimate_with_rtol_is_of_every_observable_on_the_mesh_rtol_chose(paper_rod):
    """`error_estimate` with `rtol` gave rtol's estimates of the four it
    aims at alone, and no Richardson values (campaign 17, D6): now the
    halved mesh's of every observable, as on that mesh asked for."""
    from rodmodel import OBSERVABLES
    sol = solve(paper_rod, rtol=1e-6, scheme="box", error_estimate=True)
    on = solve(paper_rod, mesh=sol.mesh, scheme="box", error_estimate=True)
    assert sorted(sol.error_estimate) == sorted(OBSERVABLES)
    for k in OBSERVABLES:
        assert sol.error_estimate[k] == pytest.approx(on.error_estimate[k], rel=1e-6, abs=1e-15)
        assert sol.richardson[k] == pytest.approx(on.richardson[k], rel=1e-12, abs=1e-15)
    assert sol.error_estimate["z_end"] < 1e-6 * abs(sol.z_end)


def test_error_estimate_with_rtol_warns_where_it_is_above_rtol(paper_rod, monkeypatch):
    """rtol's pilots chose the mesh; the halved mesh's estimate is the one
    reported, and one above rtol is said (review 18, S3): here the
    'halved' state is made a coarse one."""
    import importlib
    sv = importlib.import_module("rodmodel.solve")  # (rodmodel.solve is the function)
    coarse = solve(paper_rod, nodes=10, scheme="box")
    monkeypatch.setattr(sv, "_halved", lambda sol, *a, **k: (coarse, []))
    with pytest.warns(RuntimeWarning, match="the halved mesh estimates relative error .* rtol "
                                            "chose, above it"):
        sol = solve(paper_rod, rtol=1e-6, scheme="box", error_estimate=True)
    assert sol.error_estimate["z_end"] > 1e-6 * abs(sol.z_end)
