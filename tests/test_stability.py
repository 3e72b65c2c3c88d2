"""Linear stability from the rod's dynamics (rodmodel/stability.py)."""
import math

import numpy as np
import pytest

from rodmodel import RodParameters, solve, solve_at
from rodmodel.solve import refine
from rodmodel.model import rest_state, rod_mesh
from rodmodel.stability import growth_rates, unstable_modes
from rodmodel.trace import trace

# clamped-free beam: beta_k are the roots of cos(b) cosh(b) = -1
BETA = (1.875104068711961, 4.694091132974175)


@pytest.mark.parametrize("chi", [1.0, 10.0])
def test_the_straight_rod_relaxes_as_the_cantilever(chi):
    """Straight along z (alpha = 0) the rod is steady at every chi, and a
    transverse w = x + i y obeys w_t = -w''''/chi - i w (the drag on the
    turning frame): lambda = -beta_k^4 / chi -+ i, to second order on the
    box scheme's Jacobian."""
    rod = RodParameters(chi=chi, alpha=0.0)
    errs = []
    for nodes in (40, 80):
        mesh = rod_mesh(rod, nodes)
        lam = growth_rates(rod, mesh, rest_state(rod, mesh))
        assert np.allclose(np.abs(lam[:4].imag), 1.0, atol=1e-9)
        assert np.allclose(lam[:4:2].real, lam[1:4:2].real, rtol=1e-9)  # conjugate pairs
        errs.append([abs(lam[2 * k].real + b ** 4 / chi) / (b ** 4 / chi)
                     for k, b in enumerate(BETA)])
    errs = np.array(errs)
    assert np.all(errs[1] < 2e-3), errs
    assert np.all(np.abs(np.log2(errs[0] / errs[1]) - 2.0) < 0.1), errs


def test_the_paper_rod_connected_state_is_stable(paper_rod):
    for chi in (100.0, 3000.0):
        s = solve(paper_rod.replace(chi=chi), nodes=60)
        lam = growth_rates(s.params, s.mesh, s.state)
        assert lam[0].real < 0, lam[:3]


@pytest.fixture(scope="module")
def paper_trace():
    rod = RodParameters(chi=0.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    return rod, trace(rod, 1e4, profile_stride=1)


def test_the_fold_moves_one_growth_rate_through_zero(paper_trace):
    """Across the second branch's fold the count of unstable modes changes
    by one: on the side the fold count calls unstable, one real positive
    rate; on the other, two, a complex pair (a whirl of the twisted held
    leg, which no fold count sees: see the README, "Stability")."""
    rod, res = paper_trace
    second = res.branches[1]
    b, stable = second.branch, second.stable()
    seen = {True: [], False: []}
    for i, Y in zip(b.state_index, b.states):
        # clear of the fold, and below the saddle's own narrow whirl (a second
        # pair unstable for chi 2346 .. 2554 on 42 nodes, 2312 .. 2531 by Richardson)
        if 1950.0 < b.value[i] < 2300.0:
            lam = growth_rates(rod.replace(chi=b.value[i]), res.mesh, Y)
            grow = lam[lam.real > 0]
            seen[bool(stable[i])].append(grow)
    assert seen[True] and seen[False]
    for grow in seen[False]:
        assert len(grow) == 1 and abs(grow[0].imag) < 1e-9
    for grow in seen[True]:
        assert len(grow) == 2 and abs(grow[0].imag) > 0.1
        assert grow[0] == pytest.approx(grow[1].conjugate(), rel=1e-9)


def test_the_folded_state_whirls_between_the_fold_and_chi_8000(paper_rod):
    """The complex pair of the folded state: growth 0.115 +- 0.519i at chi
    = 3000 on 60 nodes (0.1163 on gauss3/60 states, 0.1148 on box/60), and
    it turns stable again below chi = 1e4."""
    lam = {}
    for chi in (3000.0, 1e4):
        s = solve(paper_rod.replace(chi=chi), nodes=60, branch="second")
        lam[chi] = growth_rates(s.params, s.mesh, s.state)
    assert lam[3000.0][0].real == pytest.approx(0.116, abs=0.005)
    assert abs(lam[3000.0][0].imag) == pytest.approx(0.519, abs=0.01)
    assert unstable_modes(paper_rod.replace(chi=1e4), s.mesh, s.state) == 0


def test_stability_says_what_it_cannot_do():
    rod = RodParameters(chi=0.0)
    mesh = rod_mesh(rod, 20)
    with pytest.raises(ValueError, match="chi"):
        growth_rates(rod, mesh, rest_state(rod, mesh))


@pytest.mark.parametrize("chi,kappa_r,Gamma", [(10.0, 0.05, 1.0), (100.0, 0.01, 2.0)])
def test_the_spin_drag_relaxes_the_twist_by_diffusion(chi, kappa_r, Gamma):
    """Straight along z with spin drag the twist angle phi obeys
    chi kappa_r phi_t = Gamma phi'' (clamped at 0, free of moment at 1):
    real lambda = -Gamma ((k - 1/2) pi)^2 / (chi kappa_r), to second order,
    whatever the steady twist M.d3 = chi kappa_r (s - 1) does to the
    bending modes (the twist has no first-order coupling to them)."""
    rod = RodParameters(chi=chi, alpha=0.0, kappa_r=kappa_r, Gamma=Gamma)
    exact = np.array([Gamma * ((k + 0.5) * math.pi) ** 2 / (chi * kappa_r) for k in range(2)])
    errs = []
    for nodes in (40, 80):
        s = solve(rod, nodes=nodes)
        lam = growth_rates(rod, s.mesh, s.state)
        assert lam[0].real < 0
        real = np.sort(-lam[np.abs(lam.imag) < 1e-9].real)
        errs.append(np.abs(real[:2] - exact) / exact)
    errs = np.array(errs)
    assert np.all(errs[1] < 2e-3), errs
    assert np.all(np.abs(np.log2(errs[0] / errs[1]) - 2.0) < 0.1), errs


def test_the_spin_drag_slows_the_whirl_of_the_folded_state(paper_rod):
    """The experiment's own spin drag (kappa_r = (a/L)^2 (ln(L/2a) + c),
    2.3e-4 for a = 0.16 cm, L = 29 cm, c = 3.19) leaves the folded state's
    complex pair unstable at 200 rpm (chi 2200), only slower; four times
    more damps it below the kappa_r = 0 rate by more."""
    lead = []
    for kappa_r in (0.0, 2.3e-4, 1e-3):
        rod = paper_rod.replace(chi=2200.0, kappa_r=kappa_r)
        s = solve(rod, nodes=60, branch="second")
        lam = growth_rates(rod, s.mesh, s.state)
        assert unstable_modes(rod, s.mesh, s.state) == 2 and abs(lam[0].imag) > 0.1
        lead.append(lam[0].real)
    assert 0.0 < lead[2] < lead[1] < lead[0], lead


def test_rates_the_mesh_cannot_resolve_are_not_counted(paper_rod):
    """The box scheme drags an interval at the mean rate of its ends, so a
    rate alternating from node to node is hardly dragged: with spin drag,
    the extended state at chi 8000 on 40 nodes has such a mode at +3e10
    (on 60 nodes none), 1e5 times what the mesh resolves.  Dropped, the
    two meshes agree on the count and on the slowest rate."""
    from rodmodel.stability import resolved_rate
    rod = paper_rod.replace(chi=8000.0, kappa_r=2.3e-4)
    lead = []
    for nodes in (40, 60):
        s = solve(rod, nodes=nodes)
        lam = growth_rates(rod, s.mesh, s.state)
        h = s.mesh.h[s.mesh.h > 0].min()
        assert np.abs(lam).max() <= resolved_rate(rod, h)
        assert unstable_modes(rod, s.mesh, s.state) == 0
        lead.append(lam[0])
    assert abs(lead[0].real - lead[1].real) < 0.02 * abs(lead[1].real), lead
    assert abs(abs(lead[0].imag) - abs(lead[1].imag)) < 1e-3, lead


def test_cli_solve_stability(capsys):
    import json

    from rodmodel.cli import main
    assert main(["solve", "--chi", "3000", "--alpha", "87", "--gravity", "6.79", "--branch",
                 "second", "--stability", "--json"]) == 0
    st = json.loads(capsys.readouterr().out)["stability"]
    assert st["unstable_modes"] == 2 and st["nodes"] == 42
    (re0, im0), (re1, im1) = st["growth_rates"][:2]
    assert re0 == pytest.approx(0.116, abs=0.005) and re1 == re0 and im1 == -im0
    # a finer mesh is interpolated onto STABILITY_NODES first
    assert main(["solve", "--chi", "3000", "--nodes", "400", "--stability"]) == 0
    assert "unstable_modes     0 (on 202 nodes)" in capsys.readouterr().out


def test_cli_stability_refuses_what_it_cannot_do_before_any_work(capsys):
    from rodmodel.cli import main
    assert main(["solve", "--chi", "0", "--stability"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--chi" in err and "stability" in err


def clear_of_folds(chi, index, folds):
    """The stored points further than 1e-3 (relative, in chi) from every
    fold: nearer, the box Jacobian's own fold (h^2 away) may lie on the
    other side of the point (the paper rod's point 0.2 past its fold, at
    chi 1934.37, still has the complex pair of the side before it)."""
    return np.array([all(abs(chi[i] - f) > 1e-3 * f for f in folds) for i in index])


def test_trace_stability_has_the_parity_of_the_fold_count(paper_trace):
    """At every stored state clear of a fold the count of unstable modes
    is even exactly where the fold count says stable: each fold moves one
    real rate through zero, complex pairs come two at a time (an
    independent check of both: eigenvalues against det-sign folds)."""
    import warnings

    from rodmodel.stability import runs, trace_stability
    rod, res = paper_trace
    # (the three stored states within 1.2 % of the fold have no box steady
    # state near them on 42 nodes, the box scheme's own fold lying above:
    # there the rates are all gauss3's, and silent)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        trace_stability(res)
    for rb in res.branches:
        st, stable = rb.stability, rb.stable()
        assert len(st["index"]) == len(rb.branch)
        clear = clear_of_folds(rb.branch.value, st["index"], [f.value for f in rb.branch.folds])
        assert clear.sum() >= len(rb.branch) - 2
        assert np.array_equal((st["unstable_modes"] % 2 == 0)[clear],
                              stable[st["index"]][clear])
    chi = np.asarray(res.branches[1].branch.value)
    counts = [c for c, _, _ in runs(chi[res.branches[1].stability["index"]],
                                    res.branches[1].stability["unstable_modes"])]
    # from chi_max down to the fold, and back up: the saddle's own narrow
    # whirl (1 -> 3 -> 1) near chi 2350 .. 2550, then its wider one
    assert counts == [0, 2, 1, 3, 1, 3]
    assert set(res.branches[0].stability["unstable_modes"]) == {0}


def test_the_counts_are_checked_away_from_the_ends_of_their_runs_and_from_turns():
    """One point per run of equal counts: the nearest its middle whose
    neighbours have its count (a branch's own first and last points are
    ends, not crossings) and between which the parameter does not turn
    (a fold, where a state at fixed parameter moves with the mesh)."""
    from rodmodel.stability import _checkable
    counts = np.array([0, 0, 0, 0, 2, 2, 1, 1, 1, 1, 1])
    index = 2 * np.arange(11)  # every second of 21 points stored
    values = np.concatenate([np.linspace(1, 10, 15), np.linspace(9.5, 7, 6)])  # turns at 14
    # run 0..3: 1 (of 1 and 2, nearest 1.5); run 4..5: no inner point;
    # run 6..10: 7 has the turn between its neighbours, 8 is the middle
    assert _checkable(counts, index, values) == ([1, 8], 1)
    assert _checkable(np.array([0, 3]), np.array([0, 5]), np.arange(6.0)) == ([], 2)
    assert _checkable(np.array([0, 0]), np.array([0, 5]), np.arange(6.0)) == ([0], 0)


def test_trace_stability_checks_its_counts_on_the_halved_mesh(paper_trace):
    """One point inside every run of equal counts is made again on the
    halved mesh.  On the paper rod's middle sheet a complex pair (frequency
    0.97) is unstable only for chi 2312.36 .. 2531.30 (the Hopf points on
    42 nodes, gauss3 rates; the box rates put them at 2346 .. 2554, their
    Richardson values at 2312.23 .. 2531.31): of the stored points only
    the one at chi 2363 lies inside, with 3 unstable modes, and its
    neighbours at 2215 and 2539 outside, with 1, as on 162 nodes.  That run is too short
    to check (no point inside it); the other five runs' checks agree."""
    from rodmodel.solve import solve_at
    from rodmodel.stability import check_warning, count_unstable, trace_stability
    rod, res = paper_trace
    if res.branches[1].stability is None:
        trace_stability(res)
    first = res.branches[0].stability["check"]
    assert len(first["index"]) == 1 and not len(first["unresolved"])
    st = res.branches[1].stability
    ck = st["check"]
    assert ck["nodes"] == 82 and len(ck["index"]) == 5 and not len(ck["unresolved"])
    assert ck["runs_unchecked"] == 1
    assert np.array_equal(ck["unstable_modes_halved"],
                          st["unstable_modes"][np.searchsorted(st["index"], ck["index"])])
    assert check_warning(st, "branch second", "chi", b_value := res.branches[1].branch.value) \
        is None
    b = res.branches[1].branch
    lo, hi = sorted(h["chi"] for h in st["hopf"] if h["unstable_modes"] in ((1, 3), (3, 1))
                    and h["chi"] < 3000.0)
    assert lo == pytest.approx(2312.36, abs=0.01) and hi == pytest.approx(2531.30, abs=0.01)
    inside = [k for k, j in enumerate(st["index"]) if lo < b_value[j] < hi]
    assert len(inside) == 1 and st["unstable_modes"][inside[0]] == 3
    near = [inside[0] - 1, inside[0], inside[0] + 1]  # (its neighbours on the sheet)
    assert [round(b_value[st["index"][k]]) for k in near] == [2215, 2363, 2539]
    assert [st["unstable_modes"][k] for k in near] == [1, 3, 1]
    fine = res.mesh.refined(4)
    for k in near:
        p = rod.replace(chi=b.value[st["index"][k]])
        Y = solve_at(p, fine, res.mesh.transfer(b.states[k], fine), res.scheme)
        assert Y.converged
        assert count_unstable(growth_rates(p, fine, Y.y, res.scheme)) == st["unstable_modes"][k]


def test_cli_trace_stability_is_written_only_when_asked(tmp_path, capsys):
    import h5py

    from rodmodel.cli import main
    base = ["trace", "--alpha", "87", "--gravity", "6.79", "--chi-max", "3000", "--quiet"]
    assert main(base + ["-o", str(tmp_path / "a.h5")]) == 0
    assert main(base + ["--stability", "--profile-stride", "4", "-o", str(tmp_path / "b.h5")]) == 0
    out = capsys.readouterr().out
    assert "unstable modes: 0 for chi 0.01 .. 3000" in out
    assert out.count("checked on 82 nodes inside") == 2
    with h5py.File(tmp_path / "a.h5") as a, h5py.File(tmp_path / "b.h5") as b:
        assert "stability" not in a["branches/connected"]
        # the default mesh's check estimates every fold: the estimates'
        # datasets are there on a branch with no fold too (campaign 17, D4)
        for f in (a, b):
            folds = [f[f"branches/{name}/folds"] for name in ("connected", "second")]
            assert [len(g["chi"]) for g in folds] == [0, 1]
            for g in folds:
                for k in ("chi", "z_end"):
                    assert g[f"{k}_error_estimate"].shape == g["chi"].shape
        # Richardson values are the box scheme's alone: a gauss3 branch
        # with no Hopf point got an empty one (campaign 17, D3)
        for name in ("connected", "second"):
            assert "chi" in b[f"branches/{name}/stability/hopf"]
            assert "chi_richardson" not in b[f"branches/{name}/stability/hopf"]
        st = b["branches/second/stability"]
        ck = st["check"]
        assert ck.attrs["nodes"] == 82 and len(ck["index"]) == 2
        assert np.array_equal(ck["unstable_modes_halved"][()],
                              st["unstable_modes"][()][np.searchsorted(st["index"][()],
                                                                       ck["index"][()])])
        assert np.array_equal(st["index"][()], b["branches/second/profiles/index"][()])
        assert np.array_equal(st["chi"][()], b["branches/second/chi"][()][st["index"][()]])
        index = st["index"][()]
        stable = b["branches/second/stable"][()][index]
        clear = clear_of_folds(b["branches/second/chi"][()], index,
                               b["branches/second/folds/chi"][()])
        assert np.array_equal((st["unstable_modes"][()] % 2 == 0)[clear], stable[clear])


def test_serial_blas_sets_one_thread_and_restores_the_count():
    # threaded OpenBLAS made trace --stability 4.5x slower on a loaded
    # 2-core machine (rodmodel/_blas.py)
    from rodmodel._blas import _loaded, serial_blas
    libs = _loaded()
    if not libs:
        pytest.skip("no OpenBLAS loaded (another BLAS, or no /proc)")
    before = [get() for get, _ in libs]
    with serial_blas():
        assert [get() for get, _ in libs] == [1] * len(libs)
    assert [get() for get, _ in libs] == before


def test_the_trace_figure_marks_whirls_the_fold_count_does_not_see(tmp_path, monkeypatch):
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from rodmodel.plots import plot_trace
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    chi = np.array([1e4, 5e3, 2e3, 1.9e3, 2.5e3, 5e3])
    b = dict(chi=chi, z_end=np.linspace(0.35, 0.8, 6), twist_held=-np.ones(6),
             stable=np.array([1, 1, 1, 0, 0, 0], bool), folds=dict(), label="folded",
             stability=dict(index=np.arange(6), unstable_modes=np.array([0, 2, 2, 1, 3, 3])))
    plot_trace(dict(), {"second": b}, tmp_path / "t.png")
    for ax in kept[0].axes:
        marks = [list(ln.get_xdata()) for ln in ax.lines if ln.get_marker() == "o"
                 and len(ln.get_xdata())]
        assert marks == [[5e3, 2e3]]  # the saddle's counts are its dashes already


def test_trace_locates_the_hopf_point_where_the_whirl_ends(paper_trace):
    """The folded state's complex pair crosses the imaginary axis between
    stored points 8634 and 7764: located by regula falsi on the trace's
    mesh (42 nodes, gauss3 states and so rates of order 6), and its error
    estimated from the halved mesh.  Checked against states solved
    afresh: on 42 nodes the pair's real part changes sign across the
    located chi; on 160 nodes the crossing, located here by secant on the
    pair's real part (from a state solved afresh, carried by Newton), lies
    within a factor 3 of the estimate (at 7603.68; the box rates put it at
    7702.3 on 42 nodes, Richardson 7603.0)."""
    from rodmodel.stability import COMPLEX_MIN, trace_stability
    rod, res = paper_trace
    if res.branches[1].stability is None:
        trace_stability(res)
    hopf = [h for h in res.branches[1].stability["hopf"] if h["unstable_modes"] == (0, 2)]
    (h,) = hopf
    assert "error" not in h and 7000.0 < h["chi"] < 8634.0
    assert "chi_richardson" not in h  # (box states only)
    err = h["chi_error_estimate"]
    assert 1e-9 * h["chi"] < err < 1e-6 * h["chi"]

    def pair_of(params, mesh, Y, scheme):
        lam = growth_rates(params, mesh, Y, scheme)
        pairs = lam[np.abs(lam.imag) > COMPLEX_MIN]
        return pairs[np.argmin(np.abs(pairs.real))]

    def pair(chi, nodes):
        s = solve(rod.replace(chi=chi), nodes=nodes, branch="second")
        return pair_of(s.params, s.mesh, s.state, s.scheme)
    d = 1e-6 * h["chi"]
    below, above = pair(h["chi"] - d, 40), pair(h["chi"] + d, 40)
    assert below.real > 0 > above.real
    assert abs(below.imag) == pytest.approx(h["frequency"], rel=1e-5)
    x0, x1 = h["chi"] - d, h["chi"] + d
    # on 160 nodes the states after the first are carried by Newton from
    # the last, at most 2e-6 away in chi: the states solved afresh there,
    # to 2e-14, in 0.01 s each instead of 1.1
    fine = solve(rod.replace(chi=x0), nodes=160, branch="second")
    Y = fine.state

    def pair_160(chi):
        nonlocal Y
        p = rod.replace(chi=chi)
        r = solve_at(p, fine.mesh, Y, fine.scheme)
        assert r.converged
        Y = r.y
        return pair_of(p, fine.mesh, Y, fine.scheme)
    g0 = pair_of(fine.params, fine.mesh, fine.state, fine.scheme).real
    g1 = pair_160(x1).real
    for _ in range(6):
        x0, g0, x1 = x1, g1, x1 - g1 * (x1 - x0) / (g1 - g0)
        g1 = pair_160(x1).real
        if abs(x1 - x0) < 1e-10 * x1:
            break
    assert abs(x1 - x0) < 1e-10 * x1
    assert err / 3 < abs(h["chi"] - x1) < 3 * err


SPIN_DRAG = dict(chi=1e5, alpha=math.pi / 2, G=0.0, kappa_r=0.01)


@pytest.fixture(scope="module")
def spin_drag():
    """The rod of SPIN_DRAG (the paper's l1) on the default mesh: a rod
    whose dynamics 42 nodes do not resolve."""
    import warnings
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the default mesh's own accuracy warning)
        return solve(RodParameters(chi=1000.0, alpha=np.radians(87), l1=2 / 3,
                                   G=6.79).replace(**SPIN_DRAG))


def test_solve_stability_checks_its_rates_on_the_halved_mesh(paper_rod, spin_drag):
    """With spin drag at chi 1e5 (kappa_r 0.01, alpha 90, G 0) 42 and 82
    nodes count 24 and 52 unstable modes, rates up to 4e4 that belong to
    no rod: the check warns.  With strong spin drag and a soft twist
    (kappa_r 1, Gamma 0.2, rho 3, chi 100), where the box rates counted
    11 and 8, the gauss3 rates (all of them: the box scheme has no steady
    state near these) count 6 on 42 and 162 nodes, leading rate 189.8 and
    191.87 (on 42 nodes the steady state itself is 30 % off in y_end),
    and the check is silent.  For the paper's
    rod, and with a soft twist (Gamma 0.3, rho 2), it is silent too, and
    rightly: the leading rate on 42 nodes is that on 160 to 1e-6 (the box
    rates: 0.1146 and 0.1062 on 42 nodes, within 3 % of those on 162)."""
    import warnings

    from rodmodel.stability import count_unstable, growth_rates_of
    spin = spin_drag
    with pytest.warns(RuntimeWarning, match="does not resolve the rod's dynamics: 24 unstable "
                                            "modes there and 52 on 82 nodes"):
        growth_rates_of(spin, check=True)
    rod = paper_rod.replace(chi=100.0, alpha=math.radians(87.09), G=0.0, kappa_r=1.0,
                            Gamma=0.2, rho=3.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the default mesh's own accuracy warning)
        drag = solve(rod)
        # (the 82-node state carried by Newton to 162 nodes: the state the
        # path on 162 nodes reaches, to 1e-15 in y_end, in 3.1 s instead of
        # 5.5; the 42-node one, 30 % off, is out of Newton's reach)
        half = solve(rod, nodes=80)
    fine = refine(half, rod_mesh(rod, 160))
    assert fine.mesh.nodes == 162
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lam, nodes = growth_rates_of(drag, check=True)
    lam_fine = growth_rates_of(fine)[0]
    assert nodes == 42 and count_unstable(lam) == count_unstable(lam_fine) == 6
    assert lam[0].real == pytest.approx(lam_fine[0].real, rel=0.02)
    for rod, lead in ((paper_rod.replace(chi=3000.0), 0.11499080),
                      (paper_rod.replace(chi=3000.0, Gamma=0.3, rho=2.0), None)):
        s = solve(rod, branch="second")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            lam, nodes = growth_rates_of(s, check=True)
        assert nodes == 42
        if lead is not None:
            assert lam[0].real == pytest.approx(lead, abs=1e-8)
        # (the second state carried by Newton to 162 nodes: the state solve's
        # path there reaches, to 1e-13, in 0.03 s instead of 2-4 s)
        fine = refine(s, rod_mesh(rod, 160))
        assert lam[0] == pytest.approx(growth_rates_of(fine)[0][0], rel=1e-6)


def test_the_check_says_when_more_nodes_cannot_help(spin_drag, monkeypatch):
    """A state on more nodes than STABILITY_NODES has its rates made on
    that many: where the check then warns, "ask for more --nodes" would
    send the user round in circles (campaign 6)."""
    import rodmodel.stability as st
    # (Newton's carry: solve's path there took 20 s)
    spin = refine(spin_drag, spin_drag.mesh.refined(2))
    assert spin.mesh.nodes == 82
    monkeypatch.setattr(st, "STABILITY_NODES", 40)  # so the 82-node state is carried to 42
    with pytest.warns(RuntimeWarning, match="at most 42 nodes, so more --nodes cannot help"):
        lam, nodes = st.growth_rates_of(spin, check=True)
    assert nodes == 42


def test_a_fold_between_two_stored_points_is_no_hopf_point():
    """Between two consecutive continuation points the stored values can
    be in order either side of a fold (the paper rod with kappa_r 1e-3:
    chi 2068.67 and 2063.54 across its fold at 2063.50, where a Hopf point
    was reported; campaign 7): the branch's folds say it, and neither the
    Hopf points nor the check look across one."""
    from rodmodel.stability import _checkable, _turn_between, hopf_along

    from rodmodel.stability import Path
    asked = []
    path = Path(lambda v: asked.append(v) or RodParameters(chi=float(v)), "gauss3")
    st = dict(index=np.array([0, 1]), unstable_modes=np.array([0, 2]))
    values = np.array([2068.67, 2063.54])
    mesh = rod_mesh(RodParameters(chi=1.0), 8)
    assert _turn_between([0], 0, 1) and not _turn_between([1], 0, 1)
    assert hopf_along(path, mesh, st, values, [None, None], turns=[0]) == []
    assert len(asked) == 1  # (the rates' mesh, at the first point: no crossing looked for)
    found = hopf_along(path, mesh, st, values, [np.zeros((mesh.nodes, 15))] * 2)
    assert len(asked) > 1 and len(found) == 1  # (looked for; zero states are no states)
    counts, index = np.array([1, 1, 1]), np.array([0, 1, 2])
    assert _checkable(counts, index, np.array([1.0, 2.0, 3.0])) == ([1], 0)
    assert _checkable(counts, index, np.array([1.0, 2.0, 3.0]), turns=[1]) == ([0], 0)


def test_either_rate_of_a_pair_may_lead_in_the_check():
    """Which rate of a conjugate pair comes first is round-off's: the
    check compared 0.02927+0.9511i with 0.02938-0.9511i and warned
    (campaign 7).  It compares |Im|, and still sees a real part off."""
    from rodmodel.stability import _disagree
    lam2 = np.array([0.02938 - 0.9511j, 0.02938 + 0.9511j])
    assert not _disagree(2, 0.02927 + 0.9511j, 2, lam2)
    assert _disagree(2, 0.0252 + 0.9511j, 2, lam2)
    assert _disagree(2, 0.02927 + 0.8j, 2, lam2)


def test_a_check_newton_could_not_make_is_not_called_unresolved():
    """Where Newton fails from a state carried onto the halved mesh the
    check is not made: the warning says so, and says the mesh does not
    resolve the dynamics only where a check made there disagrees."""
    from rodmodel.stability import check_warning
    st = dict(index=np.array([0, 2, 4]), unstable_modes=np.array([0, 2, 2]),
              growth_rate=np.array([-0.1 + 1j, 0.2 + 0.5j, 0.3 + 0.4j]), nodes=42,
              carried=False)
    values = np.array([10.0, 20.0, 30.0, 40.0, 50.0])

    def check(halved, bad):
        st["check"] = dict(index=np.array([0, 4]), unstable_modes_halved=np.array(halved),
                           growth_rate_halved=np.array([-0.1 + 1j, 0.3 + 0.4j]), nodes=82,
                           unresolved=np.array(bad), runs_unchecked=0)
        return check_warning(st, "branch 2", "chi", values)
    w = check([0, -1], [1])
    assert "could not be made" in w and "chi = 50" in w and "does not resolve" not in w
    w = check([1, -1], [0, 1])
    assert "does not resolve" in w and "0 unstable modes and 1" in w
    assert "could not be made along branch 2 at chi = 50:" in w
    assert check([0, 2], []) is None


def test_the_crossing_pair_is_the_same_pair_at_both_ends_of_a_bracket():
    """The spectra (Im > 0) at the ends of the bracket of the spin-drag
    (2.3e-4) paper rod's whirl end, chi 5952 (0 unstable) and 5250 (2):
    the stable pair nearest the axis at 5952 is a bystander at 0.995i,
    stable at both ends; the whirl's is the one at 0.70i.  Interpolating
    the bystander and the whirl gave trial references between the two,
    where inverse iteration cannot settle."""
    from rodmodel.stability import _crossing_pairs
    stable = np.array([-0.0051 + 0.9951j, -0.0080 + 0.7025j, -0.3241 + 0.7594j,
                       -4.4246 + 0.3157j, -3.0])
    unstable = np.array([0.0136 + 0.6643j, -0.0061 + 0.9944j, -0.3469 + 0.7382j,
                         -5.0628 + 0.3034j, 0.5])
    both = np.concatenate([stable, np.conj(stable)]), np.concatenate([unstable, np.conj(unstable)])
    assert _crossing_pairs(*both, True) == (-0.0080 + 0.7025j, 0.0136 + 0.6643j)
    # either end first
    assert _crossing_pairs(both[1], both[0], False) == (0.0136 + 0.6643j, -0.0080 + 0.7025j)
    # no unstable pair at the end with more modes (a real rate crossed)
    assert _crossing_pairs(both[0], np.array([0.5, -0.0061 + 0.9944j]), True) == (None, None)


def test_the_alpha_path_speaks_degrees():
    from rodmodel.stability import Path
    assert Path(None, "gauss3", "alpha", degrees=True).show(math.radians(72.597)) == \
        "alpha = 72.597 deg"
    assert Path(None, "gauss3").show(2063.54) == "chi = 2063.54"


def test_box_rates_are_made_at_the_box_schemes_own_steady_state(paper_rod):
    """From a gauss3 state the box rates are those of the box scheme's own
    steady state on the mesh (`box_equilibrium`), to round-off: made at
    the gauss3 state itself they were 6x off in the leading rate of a
    soft rod (test campaign 6; a deliberate fault, 2026-12-22, that the
    suite did not see).  The paper rod's whirl at chi 3000 on 42 nodes."""
    p = paper_rod.replace(chi=3000.0)
    g3 = solve(p, branch="second", nodes=40, scheme="gauss3")
    box = solve_at(p, g3.mesh, g3.state, "box")
    assert box.converged and np.abs(box.y - g3.state).max() > 1e-4
    from_g3 = growth_rates(p, g3.mesh, g3.state, "box")
    from_box = growth_rates(p, g3.mesh, box.y, "box", converged=True)
    assert len(from_g3) == len(from_box)
    assert np.abs(from_g3[:8] - from_box[:8]).max() < 1e-8 * np.abs(from_box[:8]).max()
    assert from_box[0].real > 0.1  # (the whirl)


def test_the_straight_rods_twist_rates_are_kept_to_four_nodes_a_wavelength():
    """Straight along z with weak spin drag (kappa_r 1e-5, chi 1000) the
    twist decouples: chi kappa_r theta_t = Gamma theta'', clamped and free,
    relaxes at the real rates -Gamma ((n - 1/2) pi)^2 / (chi kappa_r); the
    slowest two on box/40 within (pi h)^2 of them.  The twists the mesh
    resolves, four nodes a wavelength and more, are kept: `resolved_rate`
    with Gamma (pi/h) in place of Gamma (pi/h)^2 dropped 23 of them, and
    passed every test (a deliberate fault, 2026-12-22)."""
    rod = RodParameters(chi=1000.0, alpha=0.0, kappa_r=1e-5)
    mesh = rod_mesh(rod, 40)
    lam = growth_rates(rod, mesh, rest_state(rod, mesh))
    twist = np.sort(-lam[np.abs(lam.imag) < 1e-9 * np.abs(lam)].real)
    c = rod.Gamma / (rod.chi * rod.kappa_r)
    h = mesh.h.max()
    for n in (1, 2):
        assert twist[n - 1] == pytest.approx(c * ((n - 0.5) * math.pi) ** 2,
                                             rel=(math.pi * h) ** 2)
    assert twist[-1] >= c * (math.pi / (2 * h)) ** 2
