"""Fold curves in two parameters, the cusp, and the alpha sweeps."""
import math

import numpy as np
import pytest

from continuation.codim2 import FoldProblem
from relax import Mesh
from rodmodel import RodParameters, rod_mesh, rod_system, solve
from rodmodel.phase import fold_curve, phase, point_on_curve
from rodmodel.trace import trace

from conftest import fd

G0 = RodParameters(chi=0.0, alpha=math.pi / 2, G=0.0)


def test_extended_system_jacobian_against_differences():
    """Blocks (with the directional second derivatives) and the parameter
    columns of the fold system against central differences of its residual."""
    from relax import staircase_to_sparse
    p = RodParameters(chi=300.0, alpha=1.4, G=2.0, Gamma=0.8, rho=0.6)
    mesh = Mesh(p.breaks, [3, 2])
    fp = FoldProblem(rod_system(p, mesh), p.as_array(), (7, 0), log=(False, True))
    rng = np.random.default_rng(0)
    from rodmodel import rest_state
    Y = rest_state(p, mesh) + 0.05 * rng.standard_normal((mesh.nodes, 15))
    V = rng.standard_normal((mesh.nodes, 15))
    Z, fp.ell = FoldProblem.start(Y, V)
    lam = np.array([1.4, math.log(300.0)])
    R, Lb, S, T, Rb, Rl, g, gY, gl = fp.linearize(Z, lam)
    A = staircase_to_sparse(Lb, S, T, Rb).toarray()
    An = fd(lambda x: fp.residual(x.reshape(Z.shape), lam)[0], Z.ravel().copy())
    assert np.max(np.abs(A - An)) < 1e-6 * max(1.0, np.max(np.abs(An)))
    Ln = fd(lambda l: fp.residual(Z, l)[0], lam.copy())
    assert np.max(np.abs(Rl - Ln)) < 1e-6 * max(1.0, np.max(np.abs(Ln)))
    gn = fd(lambda x: fp.residual(x.reshape(Z.shape), lam)[1], Z.ravel().copy())
    assert np.allclose(gY, gn, atol=1e-8)


def test_kink_angle_column_from_the_kink_kernel_alone(monkeypatch):
    """The kink angle reaches only the kink kernel, so the fold system's
    alpha column is made from `System.edges` (no condensation): it equals
    the column from whole linearizations at alpha +- d (gauss3, two kinks,
    where only the second kink's angle is continued), whose rows away
    from the kinks and ends differ only by the stage solves' round-off."""
    from relax.problem import System
    from rodmodel.model import ROD
    p = RodParameters(chi=500.0, kinks=((0.4, 1.2), (0.7, 0.5)), G=1.0)
    pa = p.as_array()
    assert [i for i in range(pa.size) if ROD.reads_only_edges(pa, i)] == [7, 9]
    mesh = Mesh(p.breaks, [4, 3, 3])
    from rodmodel import rest_state
    rng = np.random.default_rng(1)
    Y = rest_state(p, mesh) + 0.05 * rng.standard_normal((mesh.nodes, 15))
    V = rng.standard_normal((mesh.nodes, 15))
    lam = np.array([0.5, math.log(500.0)])
    cols = []
    calls = []
    edges = System.edges
    monkeypatch.setattr(System, "edges", lambda *a: calls.append(1) or edges(*a))
    for only in (True, False):
        if not only:
            monkeypatch.setattr(FoldProblem, "_edges_only", lambda self, c: False)
        fp = FoldProblem(rod_system(p, mesh, "gauss3"), pa, (9, 0), log=(False, True))
        Z, fp.ell = FoldProblem.start(Y, V)
        cols.append(fp.linearize(Z, lam)[5])
    assert len(calls) == 2  # the angle's two sides; chi takes whole linearizations
    assert np.max(np.abs(cols[0] - cols[1])) < 1e-10 * np.max(np.abs(cols[1]))
    assert np.max(np.abs(cols[0][:, 0])) > 1e-3


@pytest.fixture(scope="module")
def diagram():
    return phase(G0, nodes=100, sweeps=(1500.0, 1e4), scheme="box")


def test_fold_curve_matches_one_parameter_folds(diagram):
    curve = diagram.fold_curves[0]
    for a in (85.0, 90.0, 95.0):
        folds = [f.value for b in trace(G0.replace(alpha=math.radians(a)), 1e4,
                                        mesh=diagram.mesh, scheme="box").branches for f in b.branch.folds]
        on_curve = [q[1] for q in point_on_curve(curve, 0, math.radians(a))]
        assert len(folds) == 1 and on_curve
        for c in on_curve:
            assert abs(c / folds[0] - 1) < 1e-6, (a, c, folds)


def test_one_curve_through_the_cusp(diagram):
    assert len(diagram.fold_curves) == 1 and len(diagram.cusps) == 1
    cusp = diagram.cusps[0]
    # both tangent components vanish there: the curve reverses in the plane
    assert np.max(np.abs(cusp.tangent[1])) < 1e-6
    assert 95 < math.degrees(cusp.point[0]) < 110 and 500 < cusp.point[1] < 1500
    curve = diagram.fold_curves[0]
    # both ends at chi_max, the cusp the lowest chi: one curve bounds the region
    assert curve.chi[0] == pytest.approx(1e4) and curve.chi[-1] == pytest.approx(1e4)
    assert cusp.point[1] == pytest.approx(curve.chi.min(), rel=1e-3)
    # the boundary is not monotone in alpha: the curve also turns back in alpha alone
    assert any(t.component == 0 and abs(t.tangent[1][1]) > 0.1 for t in curve.turns)


def test_hysteresis_ends_lie_on_the_fold_curve(diagram):
    curve = diagram.fold_curves[0]
    checked = 0
    for sw in diagram.sweeps:
        crossings = [q[0] for q in point_on_curve(curve, 1, sw["chi"])]
        assert len(sw["folds"]) == len(crossings) == 2
        for f in sw["folds"]:
            assert min(abs(f[0] / c - 1) for c in crossings) < 1e-5
            assert f[3]  # det(F_y) changed sign too
            checked += 1
    assert checked == 4


def test_fold_curve_in_l1_and_chi():
    """Nothing is specific to alpha: the kink position is continued instead
    (the mesh moves with it)."""
    mesh = rod_mesh(G0, 100)
    r = trace(G0, 1e4, mesh=mesh, scheme="box")
    fold = r.branches[1].branch.folds[0]
    curve = fold_curve(G0, mesh, fold, first="l1", first_bounds=(0.55, 0.75),
                       chi_bounds=(10.0, 1e4))
    assert curve.first.min() < 0.6 < curve.first.max()
    (l1, chi, z), *_ = point_on_curve(curve, 0, 0.6)
    p06 = G0.replace(l1=0.6)
    mesh06 = Mesh(p06.breaks, mesh.intervals)
    folds = [f.value for b in trace(p06, 1e4, mesh=mesh06, scheme="box").branches for f in b.branch.folds]
    assert min(abs(chi / f - 1) for f in folds) < 1e-6


def test_a_fold_curve_in_l1_runs_to_its_default_bound():
    """l1's range is (0.02, 0.98) by default: at an end of the rod the
    kink's segment is gone and no mesh lands there, and the curve towards
    the clamp ended on "minimum step" (campaign 9, D3; with (0, pi), the
    range of alpha, it raised out of the domain: campaign 8, D4)."""
    mesh = rod_mesh(G0, 40)
    fold = trace(G0, 1e4, mesh=mesh, scheme="box").branches[1].branch.folds[0]
    curve = fold_curve(G0, mesh, fold, first="l1", chi_bounds=(10.0, 1e4))
    assert sorted(curve.stop_reasons) == ["reached the lower bound l1 = 0.02",
                                          "reached the upper bound chi = 10000"]


def test_a_seed_fold_below_the_floor_starts_its_curve_there():
    """A seed fold below chi_floor (here 3000, the fold at 1677.41) was
    passed to a continuation that now refuses a start outside its bounds,
    and the whole diagram was lost (campaign 9, D2: G -30 folds at chi
    7.13 under the default floor 10)."""
    r = phase(G0, chi_floor=3000.0, sweeps=())
    (c,) = r.fold_curves
    assert c.chi.min() == pytest.approx(1677.41, abs=0.01)
    assert c.chi.max() == pytest.approx(1e4, rel=1e-12)
    assert np.all(np.abs(np.diff(c.chi)) > 0)  # (no point twice)
    assert any("lies below chi_floor = 3000" in n for n in r.notes)


def test_cusp_near_the_chi_floor_is_found_at_the_defaults():
    """l1 = 0.3, G = 3 at the default scheme and mesh: the cusp (chi about
    36) was missed when the stored tangent of the step before it had a
    component of the wrong sign.  One cusp, at the curve's lowest chi, with
    both tangent components vanishing."""
    r = phase(G0.replace(l1=0.3, G=3.0), sweeps=())
    assert len(r.fold_curves) == 1 and len(r.cusps) == 1
    cusp, curve = r.cusps[0], r.fold_curves[0]
    assert np.max(np.abs(cusp.tangent[1])) < 1e-6
    assert cusp.point[1] == pytest.approx(curve.chi.min(), rel=1e-6)
    assert 110 < math.degrees(cusp.point[0]) < 125


def test_default_sweeps_stop_at_chi_max():
    r = phase(G0, nodes=20, chi_max=2000.0, scheme="box")
    assert sorted({sw["chi"] for sw in r.sweeps}) == [500.0, 1500.0]


def test_a_closed_fold_curve_is_traced_once_round():
    """With rotational drag (kappa_r 0.01) the folds seeded at alpha 45 deg
    lie on a closed fold curve around an island of bistability near chi =
    9000: traced once round (it went round for 2 x 2000 steps), its ends
    the same point."""
    rod = G0.replace(kappa_r=0.01)
    r = phase(rod, seed_alpha=math.radians(45), sweeps=())
    (c,) = r.fold_curves
    assert c.stop_reasons[0].startswith("closed curve")
    assert len(c.chi) < 200
    assert 5000 < c.chi.min() and c.chi.max() < 1e4
    assert abs(c.chi[0] / c.chi[-1] - 1) < 0.05 and abs(c.first[0] - c.first[-1]) < 0.05


def test_a_phase_file_has_its_turns_in_degrees_and_each_sweep_its_own_labels(diagram, tmp_path):
    """The turns of a curve lie in the diagram's alpha range, in degrees,
    the cusp among them; a sweep's start and end labels are those of its
    first and last z_end (a deliberate-fault audit, 2026-12-22: turns in
    radians, and the two labels swapped, passed every test)."""
    import h5py
    from rodmodel.io import write_phase
    from rodmodel.trace import label_of
    write_phase(tmp_path / "p.h5", diagram)
    with h5py.File(tmp_path / "p.h5") as f:
        lo, hi = f.attrs["alpha_min_deg"], f.attrs["alpha_max_deg"]
        a = f["fold_curves/fold_curve_0/turns/alpha_deg"][()]
        assert len(a) and np.all((lo <= a) & (a <= hi)), a
        assert np.abs(a - f["cusp"].attrs["alpha_deg"]).min() < 1e-9
        labels = set()
        for chi in f["alpha_sweeps"]:
            for start in f[f"alpha_sweeps/{chi}"]:
                g = f[f"alpha_sweeps/{chi}/{start}"]
                z = g["z_end"][()]
                assert g.attrs["start_label"] == label_of(z[0], G0) == start[len("from_"):]
                assert g.attrs["end_label"] == label_of(z[-1], G0)
                labels.add((g.attrs["start_label"], g.attrs["end_label"]))
    assert ("extended", "folded") in labels  # (a sweep that crosses the bistable range)


def test_every_cusp_is_written_and_read(tmp_path):
    # with rotational drag (l1 0.4, kappa_r 0.1) the fold curve has three
    # cusps below chi 450, a swallowtail; the file used to keep the first
    import h5py
    from rodmodel.io import read_phase, write_phase
    r = phase(RodParameters(chi=1.0, alpha=math.pi / 2, l1=0.4, kappa_r=0.1), chi_max=450.0,
              sweeps=[])
    assert len(r.cusps) == 3
    for c in r.cusps:  # each turns back in both parameters at once
        assert np.max(np.abs(c.tangent[1])) < 1e-6
    write_phase(tmp_path / "p.h5", r)
    with h5py.File(tmp_path / "p.h5", "r") as f:
        assert list(f["cusps/alpha_deg"]) == [math.degrees(c.point[0]) for c in r.cusps]
        assert list(f["cusps/chi"]) == [c.point[1] for c in r.cusps]
        assert list(f["cusps/z_end"]) == [c.values["z_end"] for c in r.cusps]
        assert f["cusp"].attrs["chi"] == r.cusps[0].point[1]
        assert "chi_error_estimate" not in f["cusps"]  # none made: none written
    cusp = read_phase(tmp_path / "p.h5")[2]
    assert list(cusp["all"]["chi"]) == [c.point[1] for c in r.cusps]


def test_a_diagram_with_nothing_in_it_is_plotted_and_says_so(tmp_path):
    # below the seed fold (chi = 1677 at 90 deg) there is no fold curve;
    # the figure used to call legend() on empty axes (two matplotlib
    # warnings, an empty box) and now says what is missing
    pytest.importorskip("matplotlib")
    import warnings
    from rodmodel.io import read_phase, write_phase
    from rodmodel.plots import plot_phase
    res = phase(RodParameters(chi=0.0), chi_max=500.0, sweeps=())
    assert res.fold_curves == [] and res.cusps == []
    write_phase(tmp_path / "p.h5", res)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plot_phase(*read_phase(tmp_path / "p.h5"), tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 10_000


def test_a_sweep_that_cannot_start_is_a_note_not_a_traceback(tmp_path):
    # a rod standing against its weight (G = -12) at 30 deg turns back below
    # chi = 3000: there is no extended state to sweep from, and the sweep
    # job died in an AttributeError on its empty branch
    from rodmodel.io import read_phase, write_phase
    res = phase(RodParameters(chi=0.0, l1=2 / 3, G=-12.0), chi_max=3000.0, sweeps=[3000.0],
                nodes=24)
    assert any("no sweep: the rod at 30 deg did not reach chi = 3000" in n for n in res.notes)
    starts = {s["start"]: s for s in res.sweeps}
    assert len(starts["extended"]["z_end"]) == 0
    folded = starts["folded"]
    assert folded["stop_reason"].startswith("reached the lower") and len(folded["z_end"]) > 10
    write_phase(tmp_path / "p.h5", res)
    read_phase(tmp_path / "p.h5")


def test_a_sweep_fold_on_no_fold_curve_is_a_note():
    # in a narrow window (85 .. 102 deg) the seed trace at 90 deg meets only
    # the left curve; the right boundary bulges in to 100.57 deg near chi
    # 3000 and no curve through it was started: the diagram missed it, the
    # figure shaded monostable points as bistable, and nothing said so
    res = phase(RodParameters(chi=0.0, l1=2 / 3), alpha_min=math.radians(85),
                alpha_max=math.radians(102), chi_max=1e4, sweeps=[3000.0])
    (note,) = [n for n in res.notes if "folds on no fold curve" in n]
    assert "chi = 3000 from extended" in note and "alpha = 100.571 deg" in note
    # and on the default range every sweep fold is on the curve
    full = phase(RodParameters(chi=0.0, l1=2 / 3), chi_max=1e4, sweeps=[3000.0])
    assert not [n for n in full.notes if "folds on no fold curve" in n], full.notes


def test_one_closed_fold_curve_through_two_seed_folds_is_one_curve():
    # the seed trace's two folds lie 0.03 deg from a cusp on one closed
    # curve, which passes the seed angle twice between two stored points:
    # it was continued twice, and its cusp listed twice
    rod = RodParameters(chi=0.0, l1=0.43, G=-0.52, rho=1.68, Gamma=0.64, kappa_r=0.01)
    res = phase(rod, alpha_min=math.radians(20), alpha_max=math.radians(120), chi_max=4200.0,
                sweeps=[2500.0], nodes=24)
    assert len(res.fold_curves) == 2
    at = [(round(math.degrees(c.point[0]), 6), round(c.point[1], 4)) for c in res.cusps]
    assert len(at) == len(set(at)) == 6
    (note,) = [n for n in res.notes if "folds on no fold curve" in n]
    assert "alpha = 70.8073, 69.1638 deg" in note


def test_only_a_curve_ending_on_chi_max_at_both_ends_is_shaded(tmp_path, monkeypatch):
    # closed through chi_max, a curve that ends on an alpha bound shaded a
    # monostable bulge as bistable, and curves from chi = 10 a false strip
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt
    from rodmodel.plots import plot_phase
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    attrs = dict(chi_max=1e4, alpha_min_deg=30.0, alpha_max_deg=150.0)
    curves = {"fold_curve_0": dict(alpha_deg=np.array([60.0, 100.0, 110.0]),
                                   chi=np.array([1e4, 1e3, 1e4]), z_end=np.zeros(3)),
              "fold_curve_1": dict(alpha_deg=np.array([150.0, 140.0, 150.0]),
                                   chi=np.array([2e3, 3e3, 4e3]), z_end=np.zeros(3)),
              "fold_curve_2": dict(alpha_deg=np.array([40.0, 45.0]),
                                   chi=np.array([10.0, 1e4]), z_end=np.zeros(2))}
    plot_phase(attrs, curves, None, {}, tmp_path / "p.png")
    ax1 = kept[0].axes[0]
    assert len(ax1.patches) == 1  # the fill of fold_curve_0 only
    assert any("unshaded" in t.get_text() for t in ax1.texts)


def test_the_sweep_panel_draws_the_middle_of_a_hysteresis_loop_dashed(tmp_path, monkeypatch):
    # the loop's middle, between its two folds in alpha, was drawn solid
    # like the stable ends
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt
    from rodmodel.plots import _between_turns, plot_phase
    assert _between_turns(np.array([0.0, 1, 2, 3, 2, 1, 2, 3])) == [(0, 4), (3, 6), (5, 8)]
    assert _between_turns(np.array([0.0, 1, 2])) == [(0, 3)]
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    a = np.array([30.0, 60, 100, 90, 70, 110, 150])
    sweeps = {3000.0: {"from_extended": dict(alpha_deg=a, z_end=np.linspace(1, 0.34, 7))}}
    plot_phase(dict(chi_max=1e4), {}, None, sweeps, tmp_path / "p.png")
    lines = [ln for ln in kept[0].axes[1].lines  # (not the dotted z = 1, 2 l1 - 1 guides)
             if len(ln.get_xdata()) > 1 and ln.get_linestyle() != ":"]
    styles = [(ln.get_linestyle(), list(ln.get_xdata())) for ln in lines]
    assert styles == [("-", [30.0, 60, 100]), ("--", [100.0, 90, 70]), ("-", [70.0, 110, 150])]


def test_the_bistable_label_is_inside_the_shaded_region(tmp_path, monkeypatch):
    # it sat at the curve's mean alpha, which a curve bulging sideways
    # (here out to 150 deg near chi 1500) put outside the region (60..70
    # deg higher up)
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt
    from matplotlib.path import Path

    from rodmodel.plots import plot_phase
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    a = np.array([60.0, 60, 60, 100, 150, 150, 150, 70, 70])
    chi = np.array([1e4, 3e3, 1e3, 900, 1200, 1500, 1800, 2500, 1e4])
    curves = {"fold_curve_0": dict(alpha_deg=a, chi=chi, z_end=np.zeros(len(a)))}
    plot_phase(dict(chi_max=1e4, alpha_min_deg=30.0, alpha_max_deg=160.0), curves, None, {},
               tmp_path / "p.png")
    label, = [t for t in kept[0].axes[0].texts if t.get_text() == "bistable"]
    x, y = label.get_position()
    region = Path(np.column_stack([np.append(a, a[0]), np.log(np.append(chi, 1e4))]))
    assert region.contains_point((x, math.log(y))), (x, y)


def test_curves_that_meet_chi_max_once_each_are_reported():
    # two curves with one end each at chi_max printed nothing at all (a
    # tester's S2: kappa_r 1, chi_max 2000, ends at 107.886 and 127.509 deg)
    from types import SimpleNamespace as NS

    from rodmodel.cli import _chi_max_lines

    def end(deg):
        return NS(coarse=dict(alpha=math.radians(deg)), error=dict(alpha=math.radians(0.01)))
    both = NS(name="fold_curve_0", ends=[end(110.0), end(60.0)])
    assert _chi_max_lines([both], 1e4) == [
        "bistable at chi = 10000: alpha in [60, 110] deg (estimated errors 0.01, 0.01 deg)"]
    once = [NS(name="fold_curve_0", ends=[end(127.509)]), NS(name="fold_curve_1",
                                                             ends=[end(107.886)])]
    assert _chi_max_lines(once, 2000) == [
        "fold curves meet chi = 2000 once each: fold_curve_1 at alpha = 107.886 deg, "
        "fold_curve_0 at alpha = 127.509 deg"]
    assert _chi_max_lines(once[:1], 2000) == []


def test_sweeps_keep_no_states_and_no_rates_unasked(diagram):
    assert all("stability" not in sw and "states" not in sw for sw in diagram.sweeps)


def test_phase_stability_along_the_sweeps(tmp_path, capsys):
    """--stability: the rates at every point of every sweep.  Along a
    sweep the parity of the unstable count is the fold count's clear of
    the folds, and at a point of the folded sweep in the bistable window
    the rates are those of `solve(branch="second")` there (an independent
    path to the same state: continuation in chi, then in alpha); the
    counts hold on the halved mesh, and the sweep's Hopf point is a trace's
    too (below)."""
    import dataclasses

    import h5py

    from rodmodel.cli import main
    from rodmodel.stability import growth_rates, trace_stability
    out = tmp_path / "p.h5"
    assert main(["phase", "--alpha-min", "83", "--alpha-max", "105", "--chi-max", "3000",
                 "--sweeps", "3000", "--stability", "-o", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "sweep at chi = 3000 from folded: stability at" in printed
    assert printed.count("checked on 82 nodes inside") == 2
    with h5py.File(out) as f:
        for start in ("extended", "folded"):
            g = f[f"alpha_sweeps/3000/from_{start}"]
            st = g["stability"]
            a = g["alpha_deg"][()]
            assert np.array_equal(st["index"][()], np.arange(len(a)))
            assert np.array_equal(st["alpha_deg"][()], a)
            d = np.sign(np.diff(a))  # folds passed before each point: turns in alpha
            turns = np.concatenate([[0, 0], np.cumsum(d[1:] != d[:-1])])
            clear = np.array([np.all(np.abs(x - g["folds/alpha_deg"][()]) > 0.05) for x in a])
            assert clear.sum() >= len(a) - 2
            assert np.array_equal((st["unstable_modes"][()] % 2)[clear], (turns % 2)[clear])
            # a point inside every run (3 from extended: 0, 1 past the
            # fold, 3 past the whirl's start; 2 from folded, the whirl),
            # made again on 82 nodes with the same count
            ck = st["check"]
            at = ck["index"][()]
            assert len(at) == {"extended": 3, "folded": 1}[start] and not len(ck["unresolved"])
            assert np.array_equal(ck["unstable_modes_halved"][()], st["unstable_modes"][()][at])
            assert np.all(np.abs(a[at][:, None] - g["folds/alpha_deg"][()][None, :]) > 0.05)
        g = f["alpha_sweeps/3000/from_folded"]
        a = g["alpha_deg"][()]
        i = int(np.argmin(np.abs(a - 92.0)))
        lead = complex(g["stability/growth_rate_re"][i], g["stability/growth_rate_im"][i])
    rod = G0.replace(chi=3000.0, alpha=math.radians(a[i]))
    s = solve(rod, nodes=40, branch="second")
    lam = growth_rates(rod, s.mesh, s.state, s.scheme)
    assert lam[0].real == pytest.approx(lead.real, rel=1e-5)
    assert abs(lam[0].imag) == pytest.approx(abs(lead.imag), rel=1e-5)
    # Where the count changes by two between points with no turn of alpha
    # between, a complex pair crosses: located in alpha.  On the middle
    # sheet it lies at 85.752855 deg on 42 nodes (1 -> 3; estimated error
    # 1.2e-6 deg, the rates of gauss3's order 6; the box rates put it at
    # 84.24 deg, Richardson 85.83); a trace in chi at that alpha, an
    # independent path to the same point of the Hopf curve, finds its own
    # crossing at chi = 3000
    assert "Hopf point: a complex pair crosses at alpha = 85.75285" in printed
    with h5py.File(out) as f:
        h = f["alpha_sweeps/3000/from_extended/stability/hopf"]
        (alpha,), (err,) = h["alpha_deg"][()], h["alpha_deg_error_estimate"][()]
        assert h["unstable_modes"][()].tolist() == [[1, 3]] and h.attrs["errors"] == ""
        assert len(f["alpha_sweeps/3000/from_folded/stability/hopf/alpha_deg"]) == 0
    assert 85.7 < alpha < 85.8 and 0.0 < err < 1e-4
    res = trace(G0.replace(chi=0.0, alpha=math.radians(alpha)), 3500.0, profile_stride=1)
    # (the rates of the branch looked at, the second: those of the
    # connected one, 45 of the 77 points and their checks, are not used)
    trace_stability(dataclasses.replace(res, branches=res.branches[1:2]))
    at = [x["chi"] for x in res.branches[1].stability["hopf"] if x["unstable_modes"] == (1, 3)]
    assert any(abs(c - 3000.0) < 1e-6 * 3000.0 for c in at), at



def test_the_sweep_panel_marks_whirls_the_fold_count_does_not_see(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from rodmodel.plots import plot_phase
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    a = np.array([30.0, 60, 100, 90, 70, 110, 150])
    st = dict(index=np.arange(7), unstable_modes=np.array([0, 0, 0, 1, 1, 2, 0]))
    sweeps = {3000.0: {"from_extended": dict(alpha_deg=a, z_end=np.linspace(1, 0.34, 7),
                                             stability=st)}}
    plot_phase(dict(chi_max=1e4), {}, None, sweeps, tmp_path / "p.png")
    marks = [ln for ln in kept[0].axes[1].lines if ln.get_marker() == "o" and
             len(ln.get_xdata())]
    # the saddle's odd counts are the dashed middle already; the pair at 110 is not
    assert [list(ln.get_xdata()) for ln in marks] == [[110.0]]


def test_a_sweep_from_the_folded_end_starts_folded_inside_the_bistable_range():
    # alpha_max = 100 deg is below the cusp's angle, where the rod from rest
    # is extended: the "from_folded" sweep started extended and retraced the
    # other backwards, and the folded state (z_end 0.414) was never shown
    from rodmodel.io import in_degrees
    from rodmodel.phase import alpha_sweep
    mesh = rod_mesh(G0, 40)
    br = alpha_sweep(G0, mesh, 1500.0, "folded", math.radians(30), math.radians(100),
                     scheme="gauss3")
    second = solve(G0.replace(chi=1500.0, alpha=math.radians(100)), mesh=mesh, branch="second")
    assert br.start_label == "folded"
    assert br.values["z_end"][0] == pytest.approx(second.z_end, abs=1e-9)
    (fold,) = br.folds  # the folded state's own end, as on the full sweep at 1500
    assert 93.0 < math.degrees(fold.value) < 94.0
    assert in_degrees(br.stop_reason) == "reached the upper bound alpha = 100 deg"


def test_a_sweep_in_this_process_answers_progress_at_every_point():
    # the sweeps had no progress hook: the CLI's Ctrl-C waited up to 4 s
    # for the default diagram's last sweeps
    from rodmodel.phase import _sweep_job
    mesh = rod_mesh(G0, 24)
    seen = []
    out = _sweep_job((G0, mesh, 1500.0, "extended", math.radians(80), math.radians(100),
                      "gauss3", None, False), seen.append)
    lo, hi = math.radians(80) - 1e-9, math.radians(100) + 1e-9
    alphas = [v for v in seen if lo <= np.ravel(v)[0] <= hi]  # (and a few of the chi trace's)
    assert len(seen) > len(alphas) >= len(out["alpha"]) - 1 > 5


def test_a_sweep_keeps_its_chi_whole(tmp_path):
    """A sweep's group is named with 6 digits (as sweeps are told apart),
    and its chi is kept whole in an attribute, which read_phase returns:
    1234.5678 came back as 1234.57 (campaign 17, D5)."""
    import h5py
    from rodmodel.io import read_phase, write_phase
    chi = 1234.5678
    res = phase(RodParameters(chi=0.0), chi_max=1500.0, sweeps=[chi], nodes=12,
                alpha_min=math.radians(85), alpha_max=math.radians(95))
    write_phase(tmp_path / "p.h5", res)
    sweeps = read_phase(tmp_path / "p.h5")[3]
    assert list(sweeps) == [chi]
    with h5py.File(tmp_path / "p.h5") as f:
        assert list(f["alpha_sweeps"]) == ["1234.57"]


def _half_fails(monkeypatch, which):
    """fold_curve's `continuation` with the halves in `which` (-1, +1)
    returning a branch of no points, as the extended-system corrector does
    when it fails at the fold itself."""
    import rodmodel.phase as P
    from continuation import Branch
    real = P.continuation

    def cont(cp, Y0, lam0, opts, direction=1, **kw):
        if direction in which:
            br = Branch(name=kw.get("name", "branch"), param_name="alpha/chi")
            br.stop_reason = "corrector failed at the start (alpha/chi = 1.93517, 3209.14)"
            return br
        return real(cp, Y0, lam0, opts, direction=direction, **kw)
    monkeypatch.setattr(P, "continuation", cont)


@pytest.mark.parametrize("which", [(-1,), (1,)])
def test_fold_curve_is_its_other_half_where_one_half_cannot_start(monkeypatch, which):
    """A half of no points (gauss4 on 9 nodes, Gamma 0.1, rho 0.3, kappa_r
    1, G -2.18, alpha 110.877 deg: the fold at chi 1544.69 started one way
    only) crashed fold_curve with KeyError 'z_end'; the curve is the other
    half, from the fold, and the empty half's stop reason says why."""
    seed = trace(G0, 1e4, nodes=12, scheme="box")
    f = [f for b in seed.branches for f in b.branch.folds if f.located][0]
    _half_fails(monkeypatch, which)
    cv = fold_curve(G0, seed.mesh, f, chi_bounds=(10.0, 1e4), scheme="box")
    assert len(cv.first) == len(cv.chi) == len(cv.z_end) > 1
    k = 0 if which == (-1,) else -1
    assert cv.first[k] == pytest.approx(G0.alpha) and cv.chi[k] == pytest.approx(f.value)
    assert cv.stop_reasons[0 if which == (-1,) else 1].startswith("corrector failed")


def test_phase_notes_a_seed_fold_that_starts_no_fold_curve(monkeypatch):
    """Neither half starting: phase notes it and goes on (it crashed with
    KeyError 'z_end', also through `twirl phase`, exit 1 with a traceback)."""
    from rodmodel import ConvergenceError
    seed = trace(G0, 1e4, nodes=12, scheme="box")
    f = [f for b in seed.branches for f in b.branch.folds if f.located][0]
    _half_fails(monkeypatch, (-1, 1))
    with pytest.raises(ConvergenceError, match="did not start a fold curve"):
        fold_curve(G0, seed.mesh, f, chi_bounds=(10.0, 1e4), scheme="box")
    out = phase(G0, chi_max=1e4, nodes=12, scheme="box", sweeps=())
    assert out.fold_curves == []
    assert any("did not start a fold curve" in n for n in out.notes)


def test_each_half_of_a_fold_curve_starts_at_its_fold_as_on_a_fresh_system():
    """Both halves of a fold curve start at the seed's fold on one fold
    system: the second half started from the stages the first left far
    along the curve and stopped at once ("corrector failed at the start";
    gauss4/9, Gamma 0.1, rho 0.3, kappa_r 1, G -2.18, at 110.877 deg the
    fold at chi 1544.69, which starts both ways from a fresh system;
    helper 29's fuzzing, 2026-12-22).  Each half now starts as on a fresh
    system, and the curve runs through the seed's fold both ways: it turns
    at a cusp near 104.7 deg, and both halves end on alpha's upper bound."""
    rod = RodParameters(chi=0.0, alpha=1.9351670563218861, G=-2.1804359223611547, Gamma=0.1,
                        rho=0.3, kappa_r=1.0)
    seed = trace(rod, 3300.0, nodes=9, scheme="gauss4")
    (f,) = [f for b in seed.branches for f in b.branch.folds
            if f.located and abs(f.value - 1544.69) < 0.1]
    bounds = (math.radians(100), math.radians(120))
    cv = fold_curve(rod, seed.mesh, f, first_bounds=bounds, chi_bounds=(10.0, 3300.0),
                    scheme="gauss4")
    assert [r.split(" = ")[0] for r in cv.stop_reasons] == ["reached the upper bound alpha"] * 2
    assert cv.first.max() == pytest.approx(bounds[1]) and cv.first.min() > bounds[0]
    k = int(np.argmin(np.abs(np.log(cv.chi / f.value)) + np.abs(cv.first - rod.alpha)))
    assert 10 < k < len(cv.chi) - 10
    assert cv.chi[k] == pytest.approx(f.value, rel=1e-9) and cv.first[k] == pytest.approx(rod.alpha)
