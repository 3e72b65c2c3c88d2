"""Error estimates of folds and cusps: they predict the true error."""
import math

import numpy as np
import pytest

from conftest import finer_gauss3
from rodmodel import RodParameters, solve
from rodmodel.model import observables, rod_mesh
from rodmodel.phase import phase
from rodmodel.solve import DEFAULT_CHECK_RTOL, FLOORS, ConvergenceError
from rodmodel.trace import _stable_end, trace

ROD = RodParameters(chi=1.0, alpha=math.pi / 2, l1=2 / 3, G=0.0)


def fold_of(result):
    folds = [f for b in result.branches for f in b.branch.folds if f.located]
    assert len(folds) == 1
    return folds[0]


@pytest.fixture(scope="module")
def reference():
    # sixth order on 160 nodes: error about 1e-9 in chi, far below the
    # errors estimated below
    return trace(ROD, 1e4, nodes=160, scheme="gauss3")


@pytest.fixture(scope="module")
def reference_fold(reference):
    return fold_of(reference)


@pytest.mark.parametrize("scheme,nodes", [("box", 100), ("gauss2", 30), ("gauss3", 20)])
def test_fold_error_estimate_predicts_the_error(reference_fold, scheme, nodes):
    f = fold_of(trace(ROD, 1e4, nodes=nodes, scheme=scheme, error_estimate=True))
    for key, true in (("chi", abs(f.value - reference_fold.value)),
                      ("z_end", abs(f.values["z_end"] - reference_fold.values["z_end"]))):
        est = f.error_estimate[key]
        assert 0.8 < est / true < 1.25, (key, est, true)


def test_a_well_resolved_fold_of_a_coarse_gauss4_trace_is_found_on_the_halved_mesh():
    """The second branch's fold of l1 0.5, G 20, kappa_r 1e-3 on gauss4/8
    (10 nodes), 0.02 off in chi 5169: from the state interpolated linearly
    (8.8 off the collocation polynomials in a moment) Newton on the halved
    mesh lost it, and the fold had no estimate ("not found on the halved
    mesh", a phase audit, 2026-12-21).  From the scheme's interpolant it is
    the fold that the trace on the halved mesh finds by continuation, to
    round-off, and the estimate is their difference at order 8."""
    from rodmodel.accuracy import fold_estimate
    rod = RodParameters(chi=0.0, alpha=math.pi / 2, l1=0.5, G=20.0, kappa_r=1e-3)
    coarse = trace(rod, 1e4, nodes=8, scheme="gauss4")
    halved = trace(rod, 1e4, nodes=16, scheme="gauss4")
    assert halved.mesh.nodes == coarse.mesh.refined(2).nodes
    assert [rb.name for rb in coarse.branches] == [rb.name for rb in halved.branches] \
        == ["connected", "second"]
    (f,), (f2,) = coarse.branches[1].branch.folds, halved.branches[1].branch.folds
    e = fold_estimate(rod, coarse.mesh, f, "gauss4")
    assert e.fine["chi"] == pytest.approx(f2.value, rel=1e-12)
    assert e.fine["z_end"] == pytest.approx(f2.values["z_end"], rel=1e-9)
    assert e.error["chi"] == pytest.approx(abs(f.value - f2.value) * 256 / 255, rel=1e-6)
    assert 1e-2 < e.error["chi"] < 3e-2


def test_a_soft_twist_fold_turned_about_z_on_the_halved_mesh_is_found_there():
    """The second branch's fold of a rod with soft twist (Gamma 0.13) on
    gauss2/10 (12 nodes), 2e-4 off in chi 95.6: the rod near the fold is
    nearly the same rod turned about z (only the clamp of d1, through the
    weak twist stiffness, fixes its turn), and the halved mesh's fold is
    the coarse one turned by 12 deg, farther than Newton on the extended
    system reaches from any carried guess ("not found on the halved mesh",
    an audit's cases 31-33).  Located by continuation on the halved mesh,
    it is the fold the trace there finds, and the estimate is the error."""
    from rodmodel.accuracy import fold_estimate
    rod = RodParameters(chi=0.0, alpha=2.0092822257974086, l1=0.3799623060757552,
                        G=8.134604923047203, Gamma=0.1303731721960051, rho=0.624147186838798)
    chi_max = 3791.592449671699
    coarse = trace(rod, chi_max, nodes=10, scheme="gauss2")
    halved = trace(rod, chi_max, mesh=coarse.mesh.refined(2), scheme="gauss2")
    (f,), (f2,) = coarse.branches[1].branch.folds, halved.branches[1].branch.folds
    turn = math.degrees(math.atan2(f.values["y_end"], f.values["x_end"])
                        - math.atan2(f2.values["y_end"], f2.values["x_end"]))
    assert abs(turn) > 10 and abs(f.values["z_end"] - f2.values["z_end"]) < 1e-4
    e = fold_estimate(rod, coarse.mesh, f, "gauss2")
    assert e.fine["chi"] == pytest.approx(f2.value, rel=1e-12)
    assert e.fine["z_end"] == pytest.approx(f2.values["z_end"], rel=1e-9)
    assert e.error["chi"] == pytest.approx(abs(f.value - f2.value) * 16 / 15, rel=1e-6)
    # the pair is in its asymptotic range: 4x the nodes, 1/256 the error
    (ref,) = trace(rod, chi_max, mesh=coarse.mesh.refined(4), scheme="gauss2") \
        .branches[1].branch.folds
    for key, true in (("chi", abs(f.value - ref.value)),
                      ("z_end", abs(f.values["z_end"] - ref.values["z_end"]))):
        assert 0.8 < e.error[key] / true < 1.25, (key, e.error[key], true)


def test_fold_estimate_written_and_richardson_improves(reference_fold, tmp_path):
    from rodmodel.accuracy import fold_estimate
    from rodmodel.io import read_trace, write_trace
    res = trace(ROD, 1e4, nodes=100, scheme="box", error_estimate=True)
    f = fold_of(res)
    e = fold_estimate(ROD, res.mesh, f, "box")
    assert abs(e.richardson["chi"] - reference_fold.value) < \
        0.05 * abs(e.fine["chi"] - reference_fold.value)
    write_trace(tmp_path / "t.h5", res)
    _, branches = read_trace(tmp_path / "t.h5")
    folds = branches["second"]["folds"]
    assert folds["chi_error_estimate"][0] == f.error_estimate["chi"]
    assert folds["z_end_error_estimate"][0] == f.error_estimate["z_end"]


def _assert_within_rtol(res, reference, rtol):
    """Every fold and every branch's stable end at chi_max of `res` within
    rtol (relative, as rtol measures it: the end's x and y relative to the
    rod's length) of the reference trace; the end estimates predict the
    true errors."""
    assert [rb.name for rb in res.branches] == [rb.name for rb in reference.branches]
    at = ROD.replace(chi=res.chi_max)
    for rb, rr in zip(res.branches, reference.branches):
        ref = observables(at, reference.mesh, _stable_end(rr, res.chi_max))
        for k, est in rb.end_error_estimate.items():
            true = abs(rb.end_values[k] - ref[k])
            assert true < rtol * max(abs(ref[k]), FLOORS.get(k, 0.0)), (rb.name, k, true)
            assert 0.8 < est / true < 1.25, (rb.name, k, est, true)
        assert len(rb.branch.folds) == len(rr.branch.folds)
        for f, fr in zip(rb.branch.folds, rr.branch.folds):
            assert abs(f.value - fr.value) < rtol * fr.value
            assert abs(f.values["z_end"] - fr.values["z_end"]) < rtol * abs(fr.values["z_end"])


KAPPA_R_ROD = RodParameters(chi=1e4, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
FOLLOWS_OTHERWISE = "this mesh does not follow the branch"


def test_trace_end_estimate_notes_a_pair_short_of_the_order():
    """box/80 at chi 1.06e4 with spin drag: the connected end and its
    halved mesh are 3.8e-2 apart in x_end and twist_held's estimate is
    2.9x low, with no note (an audit, 2026-12-21); the mesh halved again
    shows order -1.8 where box's is 2, and the trace says so, as `solve`
    does."""
    rod = RodParameters(chi=0.0, alpha=0.98763, l1=0.41028, G=1.6006, Gamma=1.3072,
                        rho=1.3551, kappa_r=0.01)
    res = trace(rod, 10638.0, scheme="box", nodes=80, error_estimate=True)
    (note,) = [n for n in res.notes if "may understate" in n]
    assert note.startswith("the error estimate at the end of connected") and \
        "observed order in twist_held, from the mesh halved again, is -1.8" in note
    rb = res.branches[0]
    ref = solve(rod.replace(chi=10638.0), scheme="gauss4", nodes=120)  # (gauss3/200: 1e-7)
    assert abs(rb.end_values["twist_held"] - ref.twist_held) > 2.5 * \
        rb.end_error_estimate["twist_held"]


def test_trace_error_estimate_notes_a_mesh_that_follows_the_branch_otherwise():
    # 36 gauss3 nodes fold 10 times on the way to chi = 1e4 and arrive at
    # z_end 0.2304; the halved mesh folds 8 times and arrives at 0.2562 (the
    # connected state, see test_schemes.py).  The fold estimates, Newton
    # carries of the 36-node folds, cannot tell; the path check must
    res = trace(KAPPA_R_ROD, 1e4, nodes=34, scheme="gauss3", error_estimate=True)
    (note,) = [n for n in res.notes if FOLLOWS_OTHERWISE in n]
    assert "folds 8 times (not 10)" in note and "z_end 0.256242 (not 0.230391)" in note


def test_the_path_check_says_when_the_halved_meshs_connected_branch_stops_short(monkeypatch):
    """Where the halved mesh's connected branch does not reach chi_max
    (here made to stop at 5000), the path check says so and why; with the
    branch's own arrival tested in its place it said nothing and passed
    the suite (a deliberate fault, 2026-12-22)."""
    import rodmodel.trace as T
    real = T._trace_on

    def short(run, mesh, scheme, before=None):
        return real(run[:2] + (5000.0,) + run[3:], mesh, scheme, before)
    out = trace(ROD, 1e4, nodes=20, scheme="box")
    assert out.branches[0].branch.stop_reason == "reached the upper bound chi = 10000"
    monkeypatch.setattr(T, "_trace_on", short)
    why, fine = T.halved_differences(out)
    assert fine.nodes == out.mesh.refined(2).nodes
    assert "the connected branch stops before chi_max (reached the upper bound chi = 5000)" \
        in why


UNRESOLVED = "does not resolve this rod"


def test_default_trace_checks_its_ends_and_the_estimates_hold(reference):
    # no nodes, mesh or rtol: the default mesh estimates every branch's
    # stable end on the halved mesh (true errors against 160 nodes)
    res = trace(ROD, 1e4)
    assert not [n for n in res.notes if UNRESOLVED in n]
    at = ROD.replace(chi=1e4)
    assert [rb.name for rb in res.branches] == ["connected", "second"]
    # (the second branch's stable end from `solve`, not from `_stable_end`
    # of the reference trace: a fault there, its unstable last point taken,
    # moved both alike, z_end 0.785 for 0.350)
    second = solve(at, branch="second", nodes=160, scheme="gauss3")
    refs = [observables(at, reference.mesh, reference.branches[0].branch.last_state),
            {k: getattr(second, k) for k in ("z_end", "twist_held", "x_end", "y_end")}]
    for rb, ref in zip(res.branches, refs):
        for k, est in rb.end_error_estimate.items():
            true = abs(rb.end_values[k] - ref[k])
            assert est < DEFAULT_CHECK_RTOL * abs(ref[k]), (rb.name, k, est)
            assert 0.8 < est / true < 1.25, (rb.name, k, est, true)
    # and its fold (seen: both within 1 % of the true errors)
    f, fr = fold_of(res), fold_of(reference)
    for key, true in (("chi", abs(f.value - fr.value)),
                      ("z_end", abs(f.values["z_end"] - fr.values["z_end"]))):
        assert 0.8 < f.error_estimate[key] / true < 1.25, (key, f.error_estimate, true)
    # a mesh the caller chose is not checked: nothing computed unasked; but
    # asked, its ends are estimated as the folds are
    given = trace(ROD, 1e4, nodes=40)
    assert given.branches[0].end_error_estimate is None and fold_of(given).error_estimate is None
    asked = trace(ROD, 100.0, nodes=40, error_estimate=True).branches[0]
    assert set(asked.end_error_estimate) == {"z_end", "twist_held", "x_end", "y_end"}


def test_default_trace_says_when_a_fold_cannot_be_estimated(monkeypatch):
    # a fold Newton cannot carry to the halved mesh is an alarm, as an end is
    import rodmodel.accuracy as acc

    def fails(params, mesh, fold, scheme, options=None):
        raise ConvergenceError("not found (patched)")
    monkeypatch.setattr(acc, "fold_estimate", fails)
    res = trace(ROD, 1e4)
    (note,) = [n for n in res.notes if UNRESOLVED in n]
    assert f"Newton cannot carry the fold of second at chi = {fold_of(res).value:.6g}" in note


def test_default_check_is_no_alarm_for_an_observable_zero_by_symmetry():
    # folded flat (180 deg) the rod has no twist: twist_held is round-off
    # (1e-32) with an estimate of round-off, which relative to |twist_held|
    # alone read 0.3 and said the default mesh did not resolve the rod
    res = trace(ROD.replace(alpha=math.pi), 100.0)
    end = res.branches[0]
    assert abs(end.end_values["twist_held"]) < 1e-20
    assert not [n for n in res.notes if UNRESOLVED in n], res.notes


def test_rtol_is_met_at_once_where_the_observables_are_zero_by_symmetry(recwarn):
    # folded flat on the axis (180 deg, l1 1/2) the rod is the rest state at
    # every chi, z_end = 0: relative to itself, its round-off estimate sent
    # rtol = 1e-6 to 3.5e5 nodes (19 s) and warned that rtol was not met,
    # and trace(rtol=1e-6) did not finish in 120 s
    flat = RodParameters(chi=500.0, alpha=math.pi, l1=0.5)
    for rtol in (1e-6, 1e-8):
        sol = solve(flat, rtol=rtol)
        assert sol.nodes < 100
        assert abs(sol.z_end) < 1e-15 and abs(sol.twist_held) < 1e-15
    res = trace(flat.replace(chi=0.0), 500.0, rtol=1e-6)
    assert res.mesh.nodes < 100
    assert abs(res.branches[0].end_values["z_end"]) < 1e-15
    assert not [w for w in recwarn if "not met" in str(w.message)
                or "cannot be met" in str(w.message)]
    assert not [n for n in res.notes if "cannot be met" in n]


def test_rtol_says_when_a_value_is_too_small_for_its_relative_target():
    """Campaign 6, D3: z_end = -5.1e-9 (a rod whose end passes near the
    motor's plane, not zero by symmetry) at rtol 1e-8 asks for 5e-17,
    beneath round-off: its estimate (8.5e-15, the true error) counted as
    round-off and rtol was silent about a relative error of 1.7e-6.  Now
    it warns, and the absolute error is what the estimate says."""
    rod = RodParameters(chi=5.0, alpha=math.radians(139.60963326645), l1=0.4, G=2.0,
                        Gamma=0.7, rho=0.8)
    with pytest.warns(RuntimeWarning, match="rtol = 1e-08 cannot be met for z_end"):
        sol = solve(rod, rtol=1e-8)
    assert 1e-9 < abs(sol.z_end) < 1e-8
    ref = solve(rod, nodes=400, scheme="gauss4")
    assert abs(sol.z_end - ref.z_end) < 3.0 * sol.error_estimate["z_end"] + 1e-16
    assert abs(sol.z_end - ref.z_end) > 1e-8 * abs(ref.z_end)  # the target is not met


def test_a_target_beneath_round_off_is_judged_against_the_floor_rtol_measures_by():
    """rtol holds the end's (x, y) relative to the rod's length where they
    are smaller (FLOORS): x_end = 0.05 at rtol 1e-13 asks for 1e-13
    absolute, which round-off allows, where relative to itself it would
    ask for 5e-15, which it does not.  The floor left out of the test
    passed every test and would warn of an unmet target that was met (a
    deliberate-fault audit, 2026-12-22)."""
    from rodmodel.solve import FLOORS, beneath_roundoff
    assert not beneath_roundoff(0.05, 1e-13, FLOORS["x_end"])
    assert beneath_roundoff(0.05, 1e-13)
    assert not beneath_roundoff(0.0, 1e-13)  # (zero: no relative target to miss)


def test_the_mesh_scaled_for_rtol_has_at_least_the_intervals_the_order_asks_for():
    """`scaled_for` rounds each segment's intervals up: a segment of one
    interval that the order asks to make 1.9 stays one interval if
    rounded down, and the error there is the pilot's, not the target's.
    Rounding down passed every test (a deliberate-fault audit,
    2026-12-22)."""
    from relax import Mesh
    from rodmodel.solve import scaled_for
    mesh = Mesh([0.0, 0.95, 1.0], [19, 1])
    for scheme, p in (("box", 2), ("gauss3", 6)):
        rel = 0.5e-6 * 1.9 ** p  # (half of rtol = 1e-6 away by the factor 1.9)
        shrink, out = scaled_for(mesh, rel, 1e-6, scheme)
        assert shrink == pytest.approx(1.9, rel=1e-12)
        assert all(k >= m * shrink for k, m in zip(out.intervals, mesh.intervals))
        assert list(out.breaks) == list(mesh.breaks)


def test_rtol_warns_when_its_last_estimate_is_above_the_target(monkeypatch):
    """After its rounds rtol warns where the estimate it reports exceeds
    the target, by however little: with no rounds (the pilot pair's own
    estimate reported), at 2/3 of that estimate it warns and at 3/2 it
    does not.  A warning only above twice the target passed every test (a
    deliberate-fault audit, 2026-12-22)."""
    import importlib
    import warnings
    from rodmodel.solve import target_relative
    S = importlib.import_module("rodmodel.solve")
    monkeypatch.setattr(S, "RTOL_ROUNDS", 0)
    rod = RodParameters(chi=1000.0, alpha=math.radians(87), G=6.79)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        pilot = solve(rod, rtol=1e-6, scheme="gauss3")
    rel = target_relative(pilot.error_estimate, pilot)  # (2.3e-10: gauss3 16/32)
    assert rel > 1e-12  # (rtol's range, at 2/3 of it)
    with pytest.warns(RuntimeWarning, match="not met"):
        solve(rod, rtol=rel / 1.5, scheme="gauss3")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sol = solve(rod, rtol=rel * 1.5, scheme="gauss3")
    assert sol.mesh.nodes == pilot.mesh.nodes


@pytest.fixture(scope="module")
def kappa_r_1000():
    # gauss3 on 160 nodes: twist_held within 3e-8 of 320 nodes
    return solve(KAPPA_R_ROD.replace(chi=1e3), nodes=160)


def test_default_trace_says_when_its_mesh_does_not_resolve_the_rod(kappa_r_1000):
    # rotational drag: the default 42 nodes miss twist_held at chi = 1e3 by
    # 6e-6 relative (at 1e4 by far more, and they miss the second branch
    # that 80 nodes and more find)
    res = trace(KAPPA_R_ROD, 1e3)
    (note,) = [n for n in res.notes if UNRESOLVED in n]
    assert "twist_held at the end of connected" in note
    rb = res.branches[0]
    for k, est in rb.end_error_estimate.items():
        true = abs(rb.end_values[k] - getattr(kappa_r_1000, k))
        assert 0.8 < est / true < 1.25, (k, est, true)
    true_rel = abs(rb.end_values["twist_held"] / kappa_r_1000.twist_held - 1.0)
    assert true_rel > DEFAULT_CHECK_RTOL  # the note is no false alarm


def test_default_solve_warns_where_its_mesh_does_not_resolve_the_rod(kappa_r_1000, paper_rod):
    import warnings
    with pytest.warns(RuntimeWarning, match=f"{UNRESOLVED} at chi = 1000: estimated relative "
                      "error 5.9e-06 of twist_held"):
        sol = solve(KAPPA_R_ROD.replace(chi=1e3))
    assert abs(sol.twist_held / kappa_r_1000.twist_held - 1.0) > DEFAULT_CHECK_RTOL
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = solve(KAPPA_R_ROD.replace(chi=1e3), nodes=40)  # the caller's mesh: no check
        resolved = solve(paper_rod)  # resolved: silent
    assert np.array_equal(again.state, sol.state)
    # a path that did not turn keeps the check's carry as its estimate: the
    # one error_estimate makes; one that turned (twice, here) does not
    assert sol.path_folds == 2 and sol.error_estimate is None and again.error_estimate is None
    asked = solve(paper_rod, nodes=40, error_estimate=True)
    assert resolved.path_folds == 0 and resolved.error_estimate == asked.error_estimate


def test_the_end_position_is_held_to_the_target_at_small_gamma():
    """At small Gamma d1 turns l1 M.d3 / Gamma about the held leg, and the
    end's (x, y) is what a mesh fails first (z_end and twist_held are those
    of Gamma = 1, to 5e-11 here): the default's check and rtol hold x_end
    and y_end to the target too, relative to the rod's length. Before, the
    default mesh was silent with x_end 4.8e-6 off, and rtol = 1e-8 chose
    gauss3/34, on which it is further off still."""
    rod = RodParameters(chi=1000.0, Gamma=0.1)
    with pytest.warns(RuntimeWarning, match=f"{UNRESOLVED} at chi = 1000: estimated relative "
                      "error 4.8e-06 of x_end"):
        solve(rod)
    # (gauss4 on 162 nodes: 1.7e-13 from 242 nodes, and 2.1 s instead of 3.7)
    fine = solve(rod, nodes=160, scheme="gauss4", error_estimate=True)
    assert max(fine.error_estimate[k] for k in ("x_end", "y_end")) < 1e-12
    sol = solve(rod, rtol=1e-8)
    for k in ("x_end", "y_end"):
        true = abs(getattr(sol, k) - getattr(fine, k))
        assert true < 1e-8, (k, true)
        assert 0.5 < sol.error_estimate[k] / true < 2.0, (k, sol.error_estimate[k], true)
    # a trace's default check of its ends, the same way
    (note,) = [n for n in trace(rod, 1e3).notes if UNRESOLVED in n]
    assert "4.8e-06 (x_end at the end of connected)" in note


def test_default_phase_checks_its_seed_fold_and_range(reference_fold, monkeypatch):
    import rodmodel.phase as P
    res = phase(ROD, chi_max=2000.0, sweeps=[])  # the default mesh checks itself: quiet here
    (cv,) = res.fold_curves
    assert not [n for n in res.notes if UNRESOLVED in n]
    assert cv.seed_estimate and len(cv.ends) == 2
    assert abs(cv.seed.value / reference_fold.value - 1) < 1e-8
    # a default too coarse for the rod: gauss3 on 14 nodes, chi of the seed
    # fold off by 9e-6 relative
    monkeypatch.setattr(P, "DEFAULT_PHASE_NODES", 12)
    coarse = phase(ROD, chi_max=2000.0, sweeps=[])
    (note,) = [n for n in coarse.notes if UNRESOLVED in n]
    assert "(14 nodes, gauss3)" in note and "chi of the seed fold" in note
    seed = coarse.fold_curves[0]
    true = abs(seed.seed.value - reference_fold.value)
    assert true > DEFAULT_CHECK_RTOL * reference_fold.value  # no false alarm
    assert 0.5 < seed.seed_estimate["chi"] / true < 2.0, (seed.seed_estimate, true)


def test_trace_error_estimate_path_check_is_quiet_where_the_mesh_follows():
    # to chi = 2000 the same rod folds 4 times on 40 nodes, and so does the
    # halved mesh, to the same state
    phases = set()
    res = trace(KAPPA_R_ROD, 2000.0, nodes=40, scheme="gauss3", error_estimate=True,
                progress=lambda phase, v: phases.add(phase))
    assert len(res.branches[0].branch.folds) == 4
    assert "check" in phases  # the halved-mesh trace reports its points (interruptible)
    assert not [n for n in res.notes if FOLLOWS_OTHERWISE in n]


def test_trace_rtol_meets_its_target(reference):
    phases = set()
    res = trace(ROD, 1e4, rtol=1e-8, progress=lambda phase, v: phases.add(phase))
    assert res.rtol == 1e-8 and res.scheme == "gauss3" and res.notes == []
    assert {"pilot", "connected", "second"} <= phases  # the pilots report their points too
    assert len(res.branches) == 2 and len(res.branches[1].branch.folds) == 1
    # the mesh the connected end needs (49 nodes), far from the reference's
    assert res.mesh.nodes < 80
    _assert_within_rtol(res, reference, 1e-8)


def test_trace_rtol_below_the_default_fold_tolerance():
    """rtol = 1e-11 on the paper's rod: the trace climbs to gauss4 and
    locates its fold to rtol / 10 in dlam/ds.  With the default fold_tol
    (1e-9) alone, the fold's z_end was 4e-11 off on every mesh, and the
    trace noted rtol not met on 59 nodes.  Reference: gauss4 on the mesh
    halved, folds located to 1e-13."""
    from rodmodel.trace import default_options
    paper = RodParameters(chi=1.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    res = trace(paper, 1e4, rtol=1e-11)
    assert res.notes == [] and res.scheme == "gauss4"
    ref = trace(paper, 1e4, mesh=res.mesh.refined(2), scheme="gauss4",
                options=default_options(fold_tol=1e-13))
    assert [len(rb.branch.folds) for rb in res.branches] == [0, 1]
    f, fr = res.branches[1].branch.folds[0], ref.branches[1].branch.folds[0]
    assert abs(f.value - fr.value) < 1e-11 * fr.value
    assert abs(f.values["z_end"] - fr.values["z_end"]) < 1e-11 * abs(fr.values["z_end"])
    assert f.error_estimate["z_end"] < 1e-11 * abs(f.values["z_end"])
    for rb, rr in zip(res.branches, ref.branches):
        ends = observables(paper.replace(chi=1e4), ref.mesh, _stable_end(rr, 1e4))
        for k in rb.end_error_estimate:
            assert abs(rb.end_values[k] - ends[k]) < 1e-11 * max(abs(ends[k]),
                                                                 FLOORS.get(k, 0.0)), (rb.name, k)


def _forced_pilot(monkeypatch, module, runner, mesh):
    """Make `module` pick `mesh` for rtol; the nodes of every run of its
    `runner` are recorded in the list returned."""
    from rodmodel.solve import scheme_for
    monkeypatch.setattr(module, "_rtol_solution", lambda params, chi_max, scheme, rtol, *_:
                        solve(params.replace(chi=chi_max), mesh=mesh,
                              scheme=scheme or scheme_for(rtol)))
    runs = []
    real = getattr(module, runner)
    monkeypatch.setattr(module, runner, lambda run, m, scheme, *more: runs.append(m.nodes) or
                        real(run, m, scheme, *more))
    return runs


def test_trace_rtol_refines_a_mesh_that_misses_it(reference, monkeypatch):
    # a pilot that picks too coarse a mesh (gauss3 on 20 nodes: 1e-6) must
    # be caught by the check of the trace and refined once
    # The refined run starts its second branch from the coarse run's,
    # carried there by Newton, instead of searching for it again
    import rodmodel.trace as T
    coarse = rod_mesh(ROD, 20)
    runs = _forced_pilot(monkeypatch, T, "_trace_on", coarse)
    searches = []
    real_search = T.other_state
    monkeypatch.setattr(T, "other_state", lambda params, mesh, *more: searches.append(
        mesh.nodes) or real_search(params, mesh, *more))
    res = T.trace(ROD, 1e4, rtol=1e-8)
    assert len(runs) == 2 and runs[0] == coarse.nodes and runs[1] > 2 * runs[0]
    assert searches == [coarse.nodes]
    assert res.notes == [] and res.mesh.nodes == runs[1]
    _assert_within_rtol(res, reference, 1e-8)


def test_trace_rtol_notes_a_connected_end_off_the_checked_state(monkeypatch):
    # the trace's connected end at chi_max is compared with the state whose
    # path solve_to_rtol checked by continuation on two meshes; swapped here
    # for the rod's other state there (the second branch's), as a trace
    # that followed the branch elsewhere would end, it must be noted (the
    # unswapped trace has no note: test_trace_rtol_meets_its_target)
    import rodmodel.trace as T
    real = T._rtol_solution

    def other(params, chi_max, scheme, rtol, progress=None):
        sol = real(params, chi_max, scheme, rtol, progress)
        return solve(params.replace(chi=chi_max), mesh=sol.mesh, scheme=sol.scheme,
                     branch="second")
    monkeypatch.setattr(T, "_rtol_solution", other)
    res = T.trace(ROD, 1e4, rtol=1e-8)
    assert [n for n in res.notes if "arrives at chi_max on another state" in n]


def test_the_climb_takes_a_higher_order_whose_pilots_reach_another_better_resolved_state():
    """`_RtolRun.cheapest` on pilot pairs made for it (rtol 1e-8): gauss2/26
    and /50 agree on one state to 5e-5 (its scaled mesh, about 255 nodes,
    costs about 255), gauss3/66 and /130 to 1e-9 (cost 271).  On one state the cheaper
    gauss2 is kept; where gauss3's state is another (z_end 0.4746 against
    0.657, as gauss2's coarse pilots arrived at with spin drag at chi 1e4,
    kappa_r 0.1, where finer meshes of both schemes reach 0.4746) and
    better resolved, gauss2's cost is that of another state and gauss3 is
    taken (helper 27, 2026-12-22: the trace had kept gauss2 and traced on
    2482 nodes)."""
    from types import SimpleNamespace
    from rodmodel.solve import _RtolRun
    rod = RodParameters(chi=1e4, alpha=math.radians(87), l1=2 / 3, G=6.8, kappa_r=0.1)

    def sol(scheme, nodes, z_end, twist_held):
        return SimpleNamespace(scheme=scheme, mesh=rod_mesh(rod, nodes), z_end=z_end,
                               twist_held=twist_held, x_end=0.1, y_end=0.1)

    def run(z_up, twist_up):
        pairs = {"gauss2": (sol("gauss2", 26, 0.657 * (1 + 5e-5), -346.0),
                            sol("gauss2", 50, 0.657, -346.0)),
                 "gauss3": (sol("gauss3", 66, z_up * (1 + 1e-9), twist_up),
                            sol("gauss3", 130, z_up, twist_up))}
        r = _RtolRun(rod, "connected", 1e-2, 1e-8, {})

        def pilot(scheme):
            if scheme not in pairs:
                raise ConvergenceError("no pilot (test)", None, rod.chi)
            return pairs[scheme]
        r.pilot = pilot
        assert r.cost(*pairs["gauss2"]) < r.cost(*pairs["gauss3"])
        return r.cheapest("gauss2", True)[0]

    assert run(0.657, -346.0) == "gauss2"
    assert run(0.4746, -100.0) == "gauss3"


def test_trace_rtol_climbs_to_the_order_whose_mesh_costs_less_per_step():
    """scheme_for(1e-6) is gauss2, the cheapest for the benchmark rods, and
    solve keeps it.  The rotational-drag rod to chi = 1e3 needs 4x fewer
    gauss3 nodes than gauss2 (128 against 482), so a trace's step costs
    less on gauss3 despite its dearer node: the trace climbs to it (5.1 s
    against 6.9 s on gauss2, bench_rtol.py), and its connected end still
    meets rtol."""
    from rodmodel.solve import NODE_COST, scheme_for
    rod = RodParameters(chi=1e3, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    res = trace(rod, 1e3, rtol=1e-6)
    sol = solve(rod, rtol=1e-6)
    assert scheme_for(1e-6) == sol.scheme == "gauss2" and res.scheme == "gauss3"
    assert NODE_COST["gauss3"] * res.mesh.nodes < NODE_COST["gauss2"] * sol.mesh.nodes
    assert not [n for n in res.notes if "rtol" in n]
    end = res.branches[0]
    ref = finer_gauss3(sol)
    for k in ("z_end", "twist_held"):
        assert abs(end.end_values[k] / ref[k] - 1) < 1e-6, k
    assert trace(ROD, 1e4, rtol=1e-6).scheme == "gauss2"


def test_cusp_error_estimate_is_second_order_and_consistent():
    """The cusp on 102 nodes and on 202 nodes (each found from its own seed
    trace), and each located again on the halved mesh: the 202-node cusp
    found both ways agrees, the estimates fall by 4 (box is second order),
    and the 102-node estimate matches its error against the Richardson
    value of the finer pair."""
    r1 = phase(ROD, nodes=100, sweeps=(), error_estimate=True, scheme="box")
    r2 = phase(ROD, mesh=r1.mesh.refined(2), sweeps=(), error_estimate=True, scheme="box")
    (e1,), (e2,) = r1.cusp_estimates, r2.cusp_estimates
    for k in ("alpha", "chi"):
        assert abs(e1.fine[k] - e2.coarse[k]) < 1e-7 * abs(e2.coarse[k])
        assert 3.6 < e1.error[k] / e2.error[k] < 4.4
        true = abs(e1.coarse[k] - e2.richardson[k])
        assert 0.9 < e1.error[k] / true < 1.1


def test_gauss3_phase_cusp_is_sixth_order_and_its_sweeps_agree(tmp_path, monkeypatch):
    """The default phase scheme: the cusp on 22 and 42 nodes, each located
    again on the halved mesh; the estimates fall by 2^6 (within 0.2 in the
    order), the 22-node estimate is its error against the 82-node cusp, and
    the hysteresis ends of a sweep (same scheme) lie on the fold curve to
    far below box's error on 100 nodes (1e-4).  z_end too, since
    error_estimate locates to ESTIMATE_FOLD_TOL: at the default fold_tol the
    42-node cusp found both ways differed by 1.3e-10 in z_end (where the
    locator stopped), now by 1e-12."""
    from rodmodel.phase import point_on_curve
    r1 = phase(ROD, nodes=20, sweeps=(1500.0,), error_estimate=True, scheme="gauss3")
    r2 = phase(ROD, mesh=r1.mesh.refined(2), sweeps=(1500.0,), error_estimate=True,
               scheme="gauss3")
    (e1,), (e2,) = r1.cusp_estimates, r2.cusp_estimates
    for k in ("alpha", "chi", "z_end"):
        assert abs(e1.fine[k] - e2.coarse[k]) < 1e-10 * abs(e2.coarse[k])
        assert 2 ** 5.8 < e1.error[k] / e2.error[k] < 2 ** 6.2
        true = abs(e1.coarse[k] - e2.fine[k])
        assert 0.9 < e1.error[k] / true < 1.1
    # the seed fold's estimate is its error against the finer diagram's
    (c1,), (c2,) = r1.fold_curves, r2.fold_curves
    true = abs(c1.seed.value - c2.seed.value)
    assert 0.8 < c1.seed_estimate["chi"] / true < 1.25
    # the seed trace folds alike on the halved mesh: no note of it
    assert not [n for r in (r1, r2) for n in r.notes if n.startswith("the seed trace")]
    # the sweeps run on the diagram's own mesh (42 nodes for r2, not the
    # default of `nodes`: 20 nodes would be off by 1e-6 from r2's curve)
    for r, tol in ((r1, 1e-7), (r2, 1e-9)):
        (sw,) = r.sweeps
        crossings = [q[0] for q in point_on_curve(r.fold_curves[0], 1, sw["chi"])]
        assert len(sw["folds"]) == len(crossings) == 2
        for f in sw["folds"]:
            assert min(abs(f[0] / c - 1) for c in crossings) < tol
    # each sweep fold's estimate is its error against the same fold on 82
    # nodes (r2's, located again on its halved mesh), and r2's sweep, made
    # by continuation in alpha, has r1's folds' halved-mesh values
    (s1,), (s2,) = r1.sweeps, r2.sweeps
    for f1, f2, e1, e2 in zip(s1["folds"], s2["folds"], s1["fold_estimates"],
                              s2["fold_estimates"]):
        for k, i in (("alpha", 0), ("z_end", 1)):
            assert abs(e1.fine[k] - f2[i]) < 1e-9 * abs(f2[i])
            true = abs(f1[i] - e2.fine[k])
            assert 0.9 < e1.error[k] / true < 1.1, (k, e1.error[k], true)
    import h5py
    from rodmodel.io import write_phase
    write_phase(tmp_path / "p.h5", r1)
    with h5py.File(tmp_path / "p.h5") as f:
        fo = f["alpha_sweeps/1500/from_extended/folds"]
        assert np.allclose(fo["alpha_deg_error_estimate"][()],
                           np.degrees([e.error["alpha"] for e in s1["fold_estimates"]]))
    # where the curve meets chi_max: each end's own estimate, in degrees in
    # the file as on the command line (a deliberate-fault audit, 2026-12-22:
    # radians in the file, and the first end's estimate printed for both,
    # passed every test)
    from rodmodel.cli import _chi_max_lines
    ends = sorted(r1.fold_curves[0].ends, key=lambda e: e.coarse["alpha"])
    errs = [math.degrees(e.error["alpha"]) for e in ends]
    assert len(ends) == 2 and f"{errs[0]:.2g}" != f"{errs[1]:.2g}"
    with h5py.File(tmp_path / "p.h5") as f:
        attrs = f["fold_curves/fold_curve_0"].attrs
        assert sorted(attrs["chi_max_alpha_deg_error_estimate"]) == pytest.approx(sorted(errs),
                                                                                 rel=1e-12)
        assert sorted(attrs["chi_max_alpha_deg"]) == pytest.approx(
            [math.degrees(e.coarse["alpha"]) for e in ends], rel=1e-12)
    (line,) = [x for x in _chi_max_lines(r1.fold_curves, r1.chi_max) if x.startswith("bistable")]
    assert line.endswith(f"(estimated errors {errs[0]:.2g}, {errs[1]:.2g} deg)")
    # a fold or cusp whose estimate could not be made is nan, and the
    # others keep theirs (one such fold dropped its whole sweep's)
    kept = s1["fold_estimates"][1]
    s1["fold_estimates"][0] = None
    r1.cusp_estimates[0] = None
    write_phase(tmp_path / "q.h5", r1)
    with h5py.File(tmp_path / "q.h5") as f:
        fo = f["alpha_sweeps/1500/from_extended/folds"]
        for k, key in (("alpha_deg", "alpha"), ("z_end", "z_end")):
            est = fo[f"{k}_error_estimate"][()]
            assert np.isnan(est[0]) and len(est) == 2
            assert est[1] == (np.degrees(kept.error[key]) if key == "alpha" else kept.error[key])
        assert all(np.isnan(f[f"cusps/{k}_error_estimate"][()]).all()
                   for k in ("alpha_deg", "chi", "z_end"))
        assert "alpha_deg_error_estimate" not in f["cusp"].attrs
    # the same for an end at chi_max: the other end keeps its estimate, and
    # both their values are written (one failed end dropped all four)
    import rodmodel.accuracy as A
    from rodmodel.phase import _estimate_curves, _worst_relative
    cv = r1.fold_curves[0]
    before = {round(e.coarse["alpha"], 9): e for e in cv.ends}
    real, calls = A.chi_fold_estimate, []

    def first_fails(*args):
        calls.append(args)
        if len(calls) == 1:
            raise A.ConvergenceError(f"{args[-1]} was not found on the halved mesh (test)")
        return real(*args)

    monkeypatch.setattr(A, "chi_fold_estimate", first_fails)
    notes = len(r1.notes)
    assert _estimate_curves(r1) is False
    (note,) = r1.notes[notes:]
    assert note.startswith("no error estimate for an end of fold_curve_0 at chi_max: the fold "
                           "at alpha = ") and note.endswith("(test)")
    lost, kept = cv.ends[0], cv.ends[1]
    assert np.isnan(lost.error["alpha"]) and np.isnan(lost.error["z_end"])
    for e in (lost, kept):
        old = before[round(e.coarse["alpha"], 9)]
        assert e.coarse == pytest.approx(old.coarse, rel=1e-12)
    assert kept.error == pytest.approx(before[round(kept.coarse["alpha"], 9)].error, rel=1e-9)
    write_phase(tmp_path / "r.h5", r1)
    with h5py.File(tmp_path / "r.h5") as f:
        attrs = f["fold_curves/fold_curve_0"].attrs
        assert list(attrs["chi_max_alpha_deg"]) == pytest.approx(
            [math.degrees(e.coarse["alpha"]) for e in cv.ends], rel=1e-12)
        est = attrs["chi_max_alpha_deg_error_estimate"]
        assert np.isnan(est[0]) and est[1] == pytest.approx(math.degrees(kept.error["alpha"]))
        assert np.isnan(attrs["chi_max_z_end_error_estimate"][0])
    (line,) = [x for x in _chi_max_lines(r1.fold_curves, r1.chi_max) if x.startswith("bistable")]
    lo, hi = sorted(cv.ends, key=lambda e: e.coarse["alpha"])
    assert line.endswith("(estimated errors " + ", ".join(
        "not estimated" if e is lost else f"{math.degrees(e.error['alpha']):.2g} deg"
        for e in (lo, hi)) + ")")
    # ... and the lost end counts for nothing in the diagram's worst (its
    # nan first in line, with the seed's and the cusp's estimates gone,
    # would be the max: nothing compares greater than nan)
    cv.seed_estimate = None
    worst, where = _worst_relative(r1)
    rel = max(abs(kept.error[k] / kept.coarse[k]) for k in ("alpha", "z_end"))
    assert math.isfinite(worst) and worst >= rel
    monkeypatch.undo()
    # every estimate counts towards the diagram's worst (which the default
    # check and rtol compare with their targets): the z_end of the ends at
    # chi_max left out passed every test (a deliberate fault, 2026-12-22)
    for key in ("alpha", "z_end"):
        e = r1.fold_curves[0].ends[1]
        saved = e.error[key]
        e.error[key] = 0.5 * abs(e.coarse[key])
        assert _worst_relative(r1) == (pytest.approx(0.5),
                                       f"{key} where fold_curve_0 meets chi_max")
        e.error[key] = saved


def test_phase_error_estimate_notes_a_seed_trace_that_folds_otherwise_on_the_halved_mesh():
    """Box/30 with spin drag: the seed trace at 90 deg folds 6 times and
    finds no second branch, where gauss3/40 folds 10 times and has a
    second branch that folds once: the diagram draws 6 fold curves for
    10, and each curve's estimate, a Newton carry of its own seed fold,
    cannot see the ones missing (a seed fold 3.1x further off than
    estimated, with no note, before the check; an audit, 2026-12-21).
    The seed trace made again on the halved mesh folds otherwise, and the
    diagram says so."""
    rod = RodParameters(chi=1.0, alpha=math.pi / 2, l1=0.4, kappa_r=0.1)
    r = phase(rod, math.radians(85), math.radians(95), 3000.0, nodes=30, scheme="box",
              sweeps=(), error_estimate=True)
    (note,) = [n for n in r.notes if n.startswith("the seed trace at alpha = 90 deg")]
    assert "on the halved mesh (62 nodes) the connected branch folds 8 times (not 6); there " \
           "is a second branch (here none)" in note
    ref = trace(rod, 3000.0, nodes=40, scheme="gauss3")
    assert [len(b.branch.folds) for b in ref.branches] == [10, 1]
    assert len(r.fold_curves) < 10


# the phase diagrams checked for rtol stop at chi = 2000: the cusp (963) and
# the seed fold at alpha = 90 deg lie below, and the fold curve is shorter
PHASE_CHI_MAX = 2000.0


@pytest.fixture(scope="module")
def reference_cusp():
    """The cusp and the ends of the bistable range at chi_max of a gauss3
    diagram on 82 nodes, each located again on 162: about 1e-13 off in
    alpha and chi."""
    r = phase(ROD, nodes=80, sweeps=(), chi_max=PHASE_CHI_MAX, error_estimate=True,
              scheme="gauss3")
    (est,), (cv,) = r.cusp_estimates, r.fold_curves
    assert len(cv.ends) == 2
    return dict(est.fine, ends=[e.fine for e in sorted(cv.ends, key=lambda e: e.coarse["alpha"])])


def _assert_phase_within_rtol(res, reference_cusp, reference_fold, rtol, estimated):
    """The cusp and the seed fold of `res` within rtol (relative) of the
    references, and the estimates of the cusp's `estimated` values and of
    the fold near their true errors."""
    assert len(res.cusps) == 1
    (est,) = res.cusp_estimates
    for k in ("alpha", "chi", "z_end"):
        true = abs(est.coarse[k] - reference_cusp[k])
        assert true < rtol * abs(reference_cusp[k]), (k, true)
        if k in estimated:
            assert 0.8 < est.error[k] / true < 1.25, (k, est.error[k], true)
    (cv,) = res.fold_curves
    ends = sorted(cv.ends, key=lambda e: e.coarse["alpha"])
    assert len(ends) == 2
    for e, ref in zip(ends, reference_cusp["ends"]):
        for k in ("alpha", "z_end"):
            true = abs(e.coarse[k] - ref[k])
            assert true < rtol * abs(ref[k]), (k, true)
            assert 0.8 < e.error[k] / true < 1.25, (k, e.error[k], true)
    true = abs(cv.seed.value - reference_fold.value)
    assert true < rtol * reference_fold.value
    assert 0.8 < cv.seed_estimate["chi"] / true < 1.25
    assert abs(cv.seed.values["z_end"] - reference_fold.values["z_end"]) < \
        rtol * abs(reference_fold.values["z_end"])


def test_phase_rtol_meets_its_target_and_is_written(reference_cusp, reference_fold, tmp_path):
    import h5py
    from rodmodel.io import write_phase
    res = phase(ROD, sweeps=(), chi_max=PHASE_CHI_MAX, rtol=1e-8)
    assert res.rtol == 1e-8 and res.scheme == "gauss3" and res.notes == []
    assert res.mesh.nodes < 80
    # z_end at the cusp is 5.9e-11 off on its 47 nodes and estimated at
    # 6.1e-11, at the default fold_tol of 1e-9: the fold curve's differences
    # at codim2.EPS_V = 3e-5 leave the locator's scatter in z_end far below
    # that (at steps of 1e-6 the estimate was 5.8e-11 against 7.4e-11, and
    # this check of z_end fails)
    _assert_phase_within_rtol(res, reference_cusp, reference_fold, 1e-8,
                              ("alpha", "chi", "z_end"))
    write_phase(tmp_path / "p.h5", res)
    with h5py.File(tmp_path / "p.h5", "r") as f:
        assert f.attrs["rtol"] == 1e-8 and f.attrs["scheme"] == "gauss3"
        g = f["fold_curves/fold_curve_0"]
        assert g.attrs["seed_chi"] == res.fold_curves[0].seed.value
        assert g.attrs["seed_chi_error_estimate"] == res.fold_curves[0].seed_estimate["chi"]
        assert f["cusp"].attrs["chi_error_estimate"] == res.cusp_estimates[0].error["chi"]
        assert list(f["cusps/chi_error_estimate"]) == [res.cusp_estimates[0].error["chi"]]
        ends = res.fold_curves[0].ends
        assert list(g.attrs["chi_max_z_end_error_estimate"]) == [e.error["z_end"] for e in ends]
        assert list(g.attrs["chi_max_alpha_deg"]) == [math.degrees(e.coarse["alpha"])
                                                      for e in ends]


def test_phase_rtol_refines_a_mesh_that_misses_it(reference_cusp, reference_fold, monkeypatch):
    # a pilot that picks too coarse a mesh (gauss2 on 24 nodes: 1e-5 in the
    # cusp's chi) must be caught by the check of the diagram and refined once
    import rodmodel.phase as P
    coarse = rod_mesh(ROD, 24)
    runs = _forced_pilot(monkeypatch, P, "_phase_on", coarse)
    res = P.phase(ROD, sweeps=(), chi_max=PHASE_CHI_MAX, rtol=1e-6)
    assert res.scheme == "gauss2"
    assert len(runs) == 2 and runs[0] == coarse.nodes and runs[1] > 2 * runs[0]
    assert res.notes == [] and res.mesh.nodes == runs[1]
    _assert_phase_within_rtol(res, reference_cusp, reference_fold, 1e-6,
                              ("alpha", "chi", "z_end"))


def test_phase_locates_its_folds_to_the_tolerance_rtol_sets(monkeypatch):
    """phase(rtol=...) hands its runs fold_tol = min(1e-9, rtol/10), as
    trace(rtol=...) does, or ESTIMATE_FOLD_TOL where that is tighter (the
    diagram is estimated), and the seed fold is then located to it: on
    gauss3/20 to chi = 2000 the default (1e-9) leaves |dlam/ds| at 3.4e-11
    at the seed fold (so the seed fold's z_end was 1.4e-10 off at chi_max =
    1e4 on gauss4/44, and phase(rtol=1e-10) missed its target on every
    mesh).  The cusp's turning component is located to that tolerance too:
    at fold_tol = 1e-11 it ends between 1.6e-12 (this mesh) and 8e-12 over
    gauss3/16 to /24, the noise of the fold curve's central differences at
    codim2.EPS_V = 3e-5 being below 3.5e-12 there; at steps of 1e-6 it was
    1.3e-11 to 2.1e-10 (2.4e-11 here), the locator's bracket collapsing
    first."""
    import rodmodel.phase as P
    mesh = rod_mesh(ROD, 20)
    run = (ROD, math.radians(30), math.radians(150), PHASE_CHI_MAX, (), 1, math.pi / 2, 10.0,
           None, False)

    def turning(out):
        (cv,) = out.fold_curves
        (c,) = out.cusps
        return abs(cv.seed.tangent[1][0]), abs(c.tangent[1][c.component])
    seed_default, _ = turning(P._phase_on(run, mesh, "gauss3"))
    seed, cusp = turning(P._phase_on(run, mesh, "gauss3", 1e-11))
    assert seed_default > 1e-11 >= seed
    assert cusp <= 1e-11
    given = []

    class Stop(Exception):
        pass

    def record(run, mesh, scheme, fold_tol=None):
        given.append(fold_tol)
        raise Stop
    monkeypatch.setattr(P, "_rtol_solution", lambda params, chi_max, scheme, rtol, *_:
                        solve(params.replace(chi=chi_max), mesh=mesh, scheme="gauss3"))
    monkeypatch.setattr(P, "_phase_on", record)
    for rtol in (1e-11, 1e-6):
        with pytest.raises(Stop):
            P.phase(ROD, sweeps=(), chi_max=PHASE_CHI_MAX, rtol=rtol)
    assert given == [pytest.approx(1e-12), P.ESTIMATE_FOLD_TOL]


@pytest.fixture(scope="module")
def chi_1e6():
    """The rod at chi = 1e6 and its reference, gauss3 on 1282 nodes."""
    rod = RodParameters(chi=1e6, alpha=math.pi / 2)
    return rod, solve(rod, nodes=1280, scheme="gauss3")


@pytest.mark.parametrize("rtol", [1e-6, 1e-8])
def test_rtol_is_met_where_the_pilot_pair_is_short_of_its_asymptotic_range(rtol, chi_1e6):
    # at chi = 1e6 the kink's boundary layer (chi^-1/4 = 0.03) is barely
    # seen by the pilots: gauss3 18/34 differ by 2e-4 (under ASYMPTOTIC)
    # but converge at order 2.9, and the mesh scaled for order 6 missed
    # 1e-8 in twist_held by 4.4x (estimated 4.9e-9, no warning)
    rod, ref = chi_1e6
    sol = solve(rod, rtol=rtol)
    for k in FLOORS.keys() | {"z_end", "twist_held"}:
        true = abs(getattr(sol, k) - getattr(ref, k))
        assert true <= rtol * max(abs(getattr(ref, k)), FLOORS.get(k, 0.0)), k
        assert sol.error_estimate[k] >= 0.5 * true, k


def test_rtol_is_met_where_the_scaled_mesh_sees_its_error_just_under_the_target():
    """At chi = 3e5 (alpha 90 deg) gauss2's pilots scale to 109 nodes, and
    that mesh read against the finer pilot puts twist_held at 9.1e-7, just
    under rtol = 1e-6, where it is 1.0017e-6 off: a pair just short of its
    asymptotic range sees about a tenth too little, hence SEEN_MARGIN.  The
    margin at 1 passed every test and missed the target silently (a
    deliberate-fault audit, 2026-12-22)."""
    rod = RodParameters(chi=3e5, alpha=math.pi / 2)
    rtol = 1e-6
    sol = solve(rod, rtol=rtol)
    ref = solve(rod, nodes=1280, scheme="gauss3")  # (6e-14 from 640 nodes in twist_held)
    for k in FLOORS.keys() | {"z_end", "twist_held"}:
        true = abs(getattr(sol, k) - getattr(ref, k))
        assert true <= rtol * max(abs(getattr(ref, k)), FLOORS.get(k, 0.0)), k
        assert sol.error_estimate[k] >= 0.5 * true, k


def test_a_soft_twist_end_at_chi_max_is_estimated_as_the_stiff_one():
    """Without spin drag the shapes do not depend on Gamma (it sets how far
    the frame turns, not the moments), so the ends where the fold curve of
    the paper's gravity rod (gauss3/20) meets chi_max have the same errors
    at Gamma 0.15 as at 1.  At 0.15 the end at 59.83 deg is the rod turned
    about z on the halved mesh, beyond the extended-system Newton, and the
    continuation that locates it there took more than its 100 steps: "not
    found on the halved mesh" (2026-12-22).  Now both ends are estimated,
    each as at Gamma 1."""
    rod = RodParameters(chi=1.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    ends = []
    for gamma in (1.0, 0.15):
        r = phase(rod.replace(Gamma=gamma), nodes=20, scheme="gauss3", sweeps=(),
                  error_estimate=True)
        assert r.notes == []
        (cv,) = r.fold_curves
        ends.append(sorted(cv.ends, key=lambda e: e.coarse["alpha"]))
    for stiff, soft in zip(*ends):
        for k in ("alpha", "z_end"):
            assert soft.coarse[k] == pytest.approx(stiff.coarse[k], rel=1e-9)
            assert soft.error[k] == pytest.approx(stiff.error[k], rel=1e-4)
