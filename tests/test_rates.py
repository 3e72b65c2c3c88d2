"""Growth rates of the collocation schemes' own linearization (rodmodel/rates.py)
and the uncondensed collocation equations they come from (relax/gauss.py)."""
import math

import numpy as np
import pytest

from relax import Mesh
from relax.gauss import GaussSystem
from rodmodel import RodParameters, solve
from rodmodel.model import ROD, rest_state, rod_mesh, rod_system
from rodmodel.rates import _Pencil, refine, targets
from rodmodel.solve import solve_at
from rodmodel.stability import _resolved, count_unstable, growth_rates

BETA = (1.875104068711961, 4.694091132974175)  # cos(b) cosh(b) = -1
PAPER = RodParameters(chi=3000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)


def test_the_uncondensed_jacobian_is_that_of_its_equations():
    """`GaussSystem.uncondensed` against central differences of the
    collocation equations it stands for (node relations, stage equations,
    the edges' rows), at a converged state with its stages: the residual
    is zero there, and J d matches to the differences' error."""
    p = PAPER.replace(kappa_r=1e-3, Gamma=0.7, rho=1.5)
    s = solve(p, nodes=22, scheme="gauss3", branch="second")
    system = rod_system(p, s.mesh, "gauss3")
    pa = p.as_array()
    A, st = system.uncondensed(s.state, pa)
    n, M, nl, q = ROD.n, s.mesh.nodes, ROD.n_left, 3
    act = np.flatnonzero(st["offset"] >= 0)
    assert A.shape == (n * M + len(act) * q * n,) * 2
    assert sorted(st["banded"]) == list(range(A.shape[0]))

    def equations(x):
        Y = x[:n * M].reshape(M, n)
        R = np.zeros(A.shape[0])
        El, _, Er, _, pairs = system.edges(Y, pa)
        R[:nl], R[nl + n * (M - 1):n * M] = El, Er
        for j, E, _, _ in pairs:
            R[nl + n * j:nl + n * (j + 1)] = E
        for j in act:
            o, h = st["offset"][j], st["h"][j]
            W = x[o:o + q * n].reshape(q, n)
            f = np.empty((q, n))
            ROD.rhs(st["points"][j], W, pa, f, np.empty((q, n, n)), False)
            R[nl + n * j:nl + n * (j + 1)] = Y[j + 1] - Y[j] - h * st["b"] @ f
            R[o:o + q * n] = (W - Y[j] - h * st["A"] @ f).ravel()
        return R

    x0 = np.concatenate([s.state.ravel()] + [st["values"][j].ravel() for j in act])
    assert np.abs(equations(x0)).max() < 1e-12
    d = np.random.default_rng(1).standard_normal(x0.size)
    e = 1e-6
    fd = (equations(x0 + e * d) - equations(x0 - e * d)) / (2 * e)
    assert np.abs(A @ d - fd).max() < 1e-7 * np.abs(fd).max()


def test_the_pencil_is_the_uncondensed_jacobian_and_drag_in_mesh_order():
    """J + sigma C of `_Pencil` (entries summed into a pattern kept from
    pencil to pencil) is the uncondensed Jacobian and the drag on the stage
    rates, permuted to mesh order (`banded`), on two meshes in turn, with
    and without spin drag (which changes C's pattern, not the mesh's)."""
    import rodmodel.rates as rates
    from rodmodel.rates import collocation_factors
    sigma = 0.3 + 0.7j
    rates._PATTERNS.clear()
    for kappa_r, nodes in ((0.0, 12), (1e-3, 12), (0.0, 22), (0.0, 12), (1e-3, 22)):
        p = PAPER.replace(kappa_r=kappa_r)
        s = solve(p, nodes=nodes, scheme="gauss3", branch="second")
        system = rod_system(p, s.mesh, "gauss3")
        A, st = system.uncondensed(s.state, p.as_array())
        perm = st["banded"]
        U, Wt = collocation_factors(p, A.shape[0], st)
        want = (A + sigma * (U @ Wt)).toarray()[np.ix_(perm, perm)]
        banded, _ = system.uncondensed(s.state, p.as_array(), banded=True)
        Ap = A.toarray()[np.ix_(perm, perm)]
        assert np.abs(banded.toarray() - Ap).max() <= 1e-15 * np.abs(Ap).max()
        rows, cols = banded.nonzero()
        assert np.abs(rows - cols).max() < 5 * ROD.n  # (banded indeed)
        pencil = _Pencil(p, s.mesh, s.state, "gauss3", converged=True)
        P = pencil.pattern.copy()
        P.data = pencil.J + sigma * pencil.C
        assert np.abs(P.toarray() - want).max() <= 1e-12 * np.abs(want).max()
    assert len(rates._PATTERNS) == 3


def test_one_stage_is_the_box_scheme():
    """The box scheme is the one-stage Gauss method: the pencil of
    GaussSystem(stages=1) at a box steady state has the box scheme's rates
    (`rate_factors` at the interval midpoints) to round-off."""
    s = solve(PAPER, nodes=42, scheme="box", branch="second")
    box = growth_rates(s.params, s.mesh, s.state)
    one = _resolved(s.params, s.mesh, _Pencil(s.params, s.mesh, s.state, "box").all_rates())
    assert len(one) == len(box) and np.allclose(one, box, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("scheme,order", [("gauss2", 4), ("gauss3", 6)])
def test_the_straight_rod_relaxes_as_the_cantilever_at_the_order_of_the_scheme(scheme, order):
    """Straight along z the rod's transverse w = x + i y obeys w_t =
    -w''''/chi - i w: lambda = -beta_k^4 / chi -+ i.  The first two pairs
    (shown, so carried by inverse iteration, or all rates made where it
    cannot) converge at order 2s on 6, 12 and 24 intervals a leg; the box
    rates they start from at order 2."""
    chi = 10.0
    rod = RodParameters(chi=chi, alpha=0.0)
    errs = []
    for nodes in (12, 24, 48):
        mesh = rod_mesh(rod, nodes)
        lam = growth_rates(rod, mesh, rest_state(rod, mesh), scheme, leading=4)
        assert np.allclose(np.abs(lam[:4].imag), 1.0, atol=1e-12)
        errs.append([abs(lam[2 * k].real + b ** 4 / chi) / (b ** 4 / chi)
                     for k, b in enumerate(BETA)])
    errs = np.array(errs)
    seen = np.log2(errs[:-1] / errs[1:])
    assert np.all(np.abs(seen[-1] - order) < 0.1), seen
    assert np.all(errs[-1] < 10.0 ** (-order / 2 - 1)), errs


@pytest.fixture(scope="module")
def folded_paper():
    """The paper rod's folded state at chi 3000 on the default mesh: Newton's
    start on every mesh below, where it reaches the states that gauss4 on
    202 nodes leads to (to 1e-13, the rates to 3e-14), in 0.7 s instead
    of 4.8."""
    return solve(PAPER, branch="second")


@pytest.mark.parametrize("scheme,order", [("gauss2", 4), ("gauss3", 6)])
def test_the_whirl_rate_converges_at_the_order_of_the_scheme(scheme, order, folded_paper):
    """The paper rod folded at chi 3000: the leading rate (the whirl's
    pair, 0.1149908 + 0.5144062i) on 12, 24, 48 and 96 intervals; the
    finest pair's observed order within 0.2 of 2s (gauss2: 3.6, 3.9;
    gauss3: 5.7, 6.0), where the box rates on the same meshes would be
    second order."""
    ref = folded_paper
    lead = []
    for k in (4, 8, 16, 32):
        m = Mesh(PAPER.breaks, [2, 1]).refined(k)
        Y = solve_at(PAPER, m, ref.mesh.transfer(ref.state, m), scheme)
        assert Y.converged
        lead.append(growth_rates(PAPER, m, Y.y, scheme)[0])
    d = np.abs(np.diff(lead))
    seen = np.log2(d[:-1] / d[1:])
    assert abs(seen[-1] - order) < 0.2, seen
    assert lead[-1] == pytest.approx(0.1149908 + 0.5144062j, abs=2e-7)


def test_the_carried_rates_are_the_dense_ones():
    """`refine` carries the box rates that matter (`targets`) by inverse
    iteration: they equal the nearest of all of the pencil's rates
    (dense), for the paper rod's folded state and a rod with spin drag,
    anisotropic drag and a soft twist, and the count is the dense one."""
    for p, branch in ((PAPER, "second"),
                      (PAPER.replace(kappa_r=1e-3, Gamma=0.8, rho=1.3), "second"),
                      (PAPER.replace(chi=1000.0), "connected")):
        s = solve(p, branch=branch)
        lam = growth_rates(s.params, s.mesh, s.state, s.scheme)
        dense = _resolved(p, s.mesh, _Pencil(p, s.mesh, s.state, s.scheme).all_rates())
        box = growth_rates(s.params, s.mesh, s.state)
        assert count_unstable(lam) == count_unstable(dense)
        ks = targets(box)
        assert 0 in ks or 1 in ks
        for k in ks:
            near = dense[np.argmin(np.abs(dense - box[k]))]
            assert np.min(np.abs(lam - near)) <= 1e-9 * abs(near)
        assert lam[0] == pytest.approx(dense[0], rel=1e-9)


def test_where_the_box_scheme_has_no_steady_state_all_the_rates_are_the_schemes():
    """Within about 1 % of the paper rod's second fold (chi 1934.16) on 42
    nodes the box scheme has no steady state (its own fold lies above; at
    chi 1934.37 its rates at the gauss3 state itself showed a complex pair
    0.036 +- 0.081i where gauss3 has two real rates, 0.0897 and -0.0312):
    there the rates are all of gauss3's (`refine` without box rates),
    silently, with the count that the halved mesh gives too, and the
    leading rate to 1e-4."""
    import warnings

    from relax import newton
    from rodmodel.trace import trace
    rod = PAPER.replace(chi=0.0)
    res = trace(rod, 2000.0, profile_stride=1)
    b = res.branches[1].branch
    fold = b.folds[0].value
    k = int(np.argmin([abs(b.value[i] - fold) for i in b.state_index]))
    p = rod.replace(chi=b.value[b.state_index[k]])
    assert abs(p.chi - fold) < 0.01 * fold
    assert not newton(rod_system(p, res.mesh, "box"), b.states[k], p.as_array()).converged
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        lam = growth_rates(p, res.mesh, b.states[k], res.scheme)
    fine = res.mesh.refined(2)
    Y = solve_at(p, fine, res.mesh.transfer(b.states[k], fine), res.scheme)
    lam2 = growth_rates(p, fine, Y.y, res.scheme)
    assert count_unstable(lam) == count_unstable(lam2)
    assert lam[0] == pytest.approx(lam2[0], rel=1e-4)
    assert len(refine(p, res.mesh, b.states[k], res.scheme, None)) >= len(lam)


def test_gauss_system_of_one_stage_solves_the_box_equations():
    """(What the one-stage pencil rests on.)  GaussSystem(stages=1) and
    the box scheme have the same steady state."""
    s = solve(PAPER, nodes=22, scheme="box", branch="second")
    r = GaussSystem(ROD, s.mesh, 1).residual(s.state, PAPER.as_array())
    assert np.abs(r).max() < 1e-10


def test_a_box_spectrum_far_from_the_schemes_gives_way_to_all_of_its_rates():
    """Where a box rate is carried more than 10 % of itself, or a pair to a
    real rate, the box spectrum is not the scheme's, nor its count (soft
    twist and spin drag at chi 100 on 42 nodes: the box pair 200.9 +-
    41.6i is gauss3's real 189.8, and the box scheme counted 2 unstable
    modes where gauss3 has 6): all of the scheme's rates are made instead.
    Here the paper rod's box rates with the leading pair put 20 % off."""
    s = solve(PAPER, branch="second")
    box = growth_rates(s.params, s.mesh, s.state)
    pencil = _Pencil(PAPER, s.mesh, s.state, s.scheme)
    dense = np.sort_complex(pencil.all_rates())
    off = box.copy()
    off[:2] *= 1.2
    got = np.sort_complex(refine(PAPER, s.mesh, s.state, s.scheme, off))
    assert len(got) == len(dense) and np.allclose(got, dense, rtol=1e-9, atol=1e-12)
    kept = refine(PAPER, s.mesh, s.state, s.scheme, box)
    assert len(kept) == len(box)  # (near enough: carried, not all made)


def test_a_soft_twist_is_stable_where_the_box_state_is_out_of_reach():
    """Gamma 0.1 at chi 1000 (alpha 90, G 0; no fold near): the box
    scheme's state is turned about z so far from gauss3's that Newton
    cannot carry one to the other, and the box rates made at the gauss3
    state counted a real 0.885 that belongs to no state (campaign 7, H6;
    the box scheme's own state, reached by continuation, is stable,
    -0.0164 +- 0.9858i).  gauss3's own rates: stable, the same on 42 and
    82 nodes."""
    import warnings

    from rodmodel.stability import growth_rates_of
    rod = RodParameters(chi=1000.0, alpha=math.pi / 2, G=0.0, Gamma=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the default mesh's own accuracy warning)
        coarse, fine = solve(rod), solve(rod, nodes=80)
    lam, lam2 = growth_rates_of(coarse)[0], growth_rates_of(fine)[0]
    assert count_unstable(lam) == count_unstable(lam2) == 0
    assert lam[0] == pytest.approx(-0.01631 + 0.9858j, abs=1e-4)
    assert lam[0] == pytest.approx(lam2[0], rel=1e-5)


def test_targets_are_the_leading_rate_the_pairs_near_the_axis_and_the_real_rate_nearest_0():
    """`targets`' rules, on spectra made for them: the leading rate; the
    complex pair nearest the axis, and every pair with |Re| <= NEAR |lambda|;
    the real rate nearest 0 where there is no pair (a fold moves a real
    rate through 0: a deliberate fault that dropped it when the spectrum has
    no pair passed every test, 2026-12-22) or it is within NEAR |lambda|
    of the nearest pair."""
    real = np.array([3.0, -0.1, -5.0, -40.0], complex)
    assert targets(real) == [0, 1]
    # a pair far from the axis, |lambda| 10: the real rate -0.5 is within
    # 0.1 * 10 of it, -2 is not
    for r, with_r in ((-0.5, True), (-2.0, False)):
        lam = np.array([3.0, -6 + 8j, -6 - 8j, r, -30.0], complex)
        lam = lam[np.argsort(-lam.real, kind="stable")]
        ks = targets(lam)
        assert lam[ks[0]] == 3.0 and any(lam[k] == -6 + 8j for k in ks)
        assert all(lam[k].imag >= 0 for k in ks)  # (one of each pair)
        assert (any(lam[k] == r for k in ks)) is with_r
        assert not any(lam[k] == -30.0 for k in ks)
    # pairs near the axis are all carried, one far from it only if nearest
    lam = np.array([-0.01 + 1j, -0.01 - 1j, -0.2 + 3j, -0.2 - 3j, -5 + 6j, -5 - 6j, -9.0],
                   complex)
    assert [lam[k] for k in targets(lam)] == [-0.01 + 1j, -0.2 + 3j]


def test_a_target_inverse_iteration_cannot_carry_is_skipped_only_if_surely_stable(monkeypatch):
    """Where inverse iteration does not settle on a target, `refine` keeps
    that box rate only if it is stable beyond its error (Re < -0.1
    |lambda|), and takes all of the scheme's rates otherwise: a rate near
    the axis decides the count and the crossings (a fault taking every
    stable rate as sure passed every test, 2026-12-22)."""
    s = solve(PAPER.replace(chi=1000.0), nodes=22)
    box = growth_rates(s.params, s.mesh, s.state)
    dense = _Pencil(s.params, s.mesh, s.state, s.scheme).all_rates()
    real_nearest = _Pencil.nearest
    # behind the leading pair -0.030 +- 0.987i: a real rate nearest 0 (a
    # target; real and negative, so surely stable), or a pair near the axis
    # (a target, Re -0.05 |lambda|: not sure)
    for added, sure in (([-0.05], True), ([-0.1 + 2j, -0.1 - 2j], False)):
        fake = np.concatenate([box, np.array(added, complex)])
        fake = fake[np.argsort(-fake.real, kind="stable")]
        k = int(np.flatnonzero(fake == added[0])[0])
        assert k in targets(fake) and k > 0
        monkeypatch.setattr(_Pencil, "nearest", lambda self, sigma, x=added[0]: None
                            if sigma == x else real_nearest(self, sigma))
        out = refine(s.params, s.mesh, s.state, s.scheme, fake)
        monkeypatch.undo()
        if sure:
            assert len(out) == len(fake) and out[k] == fake[k]
            assert len(out) != len(dense)
        else:
            assert len(out) == len(dense) and np.allclose(np.sort_complex(out),
                                                          np.sort_complex(dense))
