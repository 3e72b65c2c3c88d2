"""The block lower-triangular layout of the collocation W: which components
separate, that the blocked LU solves what the dense one does, and that a
coupling the sampled pattern missed widens the layout instead of giving a
wrong Jacobian."""
import math

import numpy as np
import pytest
from numba import njit

from relax import BVProblem, Mesh
from relax._dense import _blu, _blu_solve, _blu_solve_many
from relax.gauss import GaussSystem
from relax.layout import WLayout, component_blocks
from rodmodel import RodParameters, rod_system, solve


def test_rod_components_separate_into_core_z_and_d1():
    """r_z and d1 feed no other component of MODEL.md's equations, with every
    term on (twist, anisotropic and rotational drag): they are blocks of
    their own after the other eleven."""
    p = RodParameters(chi=1e3, alpha=math.radians(60), l1=0.4, G=3.0, Gamma=1.4, rho=0.6,
                      kappa_r=0.01)
    sy = rod_system(p, solve(p, nodes=20, scheme="gauss3").mesh, "gauss3")
    blocks = component_blocks(sy._sample_pattern(p.as_array()))
    assert blocks == [[0, 1, 3, 4, 5, 9, 10, 11, 12, 13, 14], [2], [6, 7, 8]]
    lay = WLayout(sy._sample_pattern(p.as_array()), 3)
    upper = lay.upper
    assert lay.starts.tolist() == [0, 33, 36, 45]
    assert sorted(lay.widx.ravel().tolist()) == list(range(45))
    assert lay.lead.tolist() == [11] * 33 + [12] * 3 + [15] * 9
    assert lay.order.tolist() == blocks[0] + blocks[1] + blocks[2]
    # every pair that must vanish does, at a solution with all terms on
    sol = solve(p, nodes=20, scheme="gauss3")
    sy.linearize(sol.state, p.as_array())
    J = sy._J
    assert np.all(J[:, :, upper[:, 0], upper[:, 1]] == 0.0)
    assert np.any(J[:, :, 9, 0] != 0.0) and np.any(J[:, :, 6, 12] != 0.0)


def test_component_blocks_of_random_patterns():
    """The groups are scipy's strongly connected components (an independent
    implementation), and in their order no row of a group reads a column of
    a later one."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components
    rng = np.random.default_rng(3)
    for _ in range(400):
        n = int(rng.integers(1, 30))
        P = rng.random((n, n)) < rng.uniform(0.02, 0.25)
        blocks = component_blocks(P)
        k, label = connected_components(csr_matrix(P), directed=True, connection="strong")
        assert len(blocks) == k
        assert sorted(sorted(b) for b in blocks) == sorted(
            np.flatnonzero(label == g).tolist() for g in range(k))
        where = np.empty(n, int)
        for kb, comps in enumerate(blocks):
            where[comps] = kb
        r, q = np.nonzero(P)
        assert np.all(where[r] >= where[q])
        assert np.array_equal(np.sort(WLayout(P, 2).widx.ravel()), np.arange(2 * n))


@pytest.mark.parametrize("starts", [[0, 12], [0, 5, 6, 12], [0, 1, 4, 12]])
def test_blocked_lu_solves_block_lower_triangular_systems(starts):
    """Against numpy's dense solve, with pivots needed inside the blocks
    (tiny diagonal entries) and dense blocks below the diagonal."""
    rng = np.random.default_rng(len(starts))
    m = 12
    st = np.array(starts, np.int64)
    W = rng.standard_normal((m, m))
    for a, b in zip(starts, starts[1:]):
        W[a:b, b:] = 0.0
        if b - a > 1:
            W[range(a, b), range(a, b)] *= 1e-8  # partial pivoting must swap
    x = rng.standard_normal(m)
    X = rng.standard_normal((m, 5))
    ref, REF = np.linalg.solve(W, x), np.linalg.solve(W, X)
    F, piv = W.copy(), np.empty(m, np.int64)
    assert _blu(F, piv, st)
    assert np.any(piv != np.arange(m))
    for a, b in zip(starts, starts[1:]):
        assert np.all((piv[a:b] >= a) & (piv[a:b] < b))
        assert np.all(F[a:b, b:] == 0.0)
    y, Y = x.copy(), X.copy()
    _blu_solve(F, piv, st, y)
    _blu_solve_many(F, piv, st, Y, np.full(m, 5, np.int64))
    assert np.max(np.abs(y - ref)) < 1e-10 * np.max(np.abs(ref))
    assert np.max(np.abs(Y - REF)) < 1e-10 * np.max(np.abs(REF))


@njit(cache=False)
def _rhs(s, y, p, f, J, want_jac):
    # a' = b, b' = -a + p0 c^2, c' = a + s: c feeds a and b only while p0 != 0
    for k in range(y.shape[0]):
        a, b, c = y[k, 0], y[k, 1], y[k, 2]
        f[k, 0] = b
        f[k, 1] = -a + p[0] * c * c
        f[k, 2] = a + s[k]
        if want_jac:
            J[k, :, :] = 0.0
            J[k, 0, 1] = 1.0
            J[k, 1, 0] = -1.0
            J[k, 1, 2] = 2.0 * p[0] * c
            J[k, 2, 0] = 1.0


@njit(cache=False)
def _left(y, p, E, J, want_jac):
    E[0] = y[0]
    E[1] = y[2] - 0.5
    if want_jac:
        J[:, :] = 0.0
        J[0, 0] = 1.0
        J[1, 2] = 1.0


@njit(cache=False)
def _right(y, p, E, J, want_jac):
    E[0] = y[1] - 1.0
    if want_jac:
        J[:, :] = 0.0
        J[0, 1] = 1.0


@njit(cache=False)
def _none(i, ya, yb, p, E, Ja, Jb, want_jac):
    pass


def test_a_coupling_the_sample_missed_widens_the_layout():
    """The layout is sampled at the first parameters (p0 = 0: c is a sink).
    At p0 = 0.7 c feeds b: the check widens the layout to one block, and
    residual and blocks equal those of a system that saw p0 = 0.7 first;
    at p0 = 0 the blocked layout equals the dense one."""
    pb = BVProblem(3, 2, _rhs, _none, _left, _right, name="toy")
    mesh = Mesh([0.0, 1.0], [8])
    Y = np.column_stack([np.sin(mesh.s), np.cos(mesh.s), 0.5 + mesh.s ** 2])
    p0, p1 = np.array([0.0]), np.array([0.7])
    sy = GaussSystem(pb, mesh, 3)
    R0, *B0 = sy.linearize(Y, p0)
    assert sy._starts.tolist() == [0, 6, 9]
    R0_layout = sy._layout
    dense = GaussSystem(pb, mesh, 3)
    dense._set_layout(np.ones((3, 3), bool))
    D0 = dense.linearize(Y, p0)
    for a, b in zip((R0, *B0), D0):
        assert np.max(np.abs(a - b)) < 1e-13 * max(1.0, np.max(np.abs(b)))
    for call in range(2):  # the widening call, then chord steps in the new layout
        R1, *B1 = sy.linearize(Y * (1 + 1e-3 * call), p1)
        assert sy._starts.tolist() == [0, 9]
        fresh = GaussSystem(pb, mesh, 3).linearize(Y * (1 + 1e-3 * call), p1)
        for a, b in zip((R1, *B1), fresh):
            assert np.max(np.abs(a - b)) < 1e-13 * max(1.0, np.max(np.abs(b)))
    assert np.max(np.abs(B1[1] - B0[1])) > 1e-3  # p0 does reach the blocks
    # the same found by the split stage solve (no W kept yet: a residual
    # call leaves none), whose n x n blocks share the layout
    sy2 = GaussSystem(pb, mesh, 3)
    sy2.residual(Y, p0)
    assert sy2._starts.tolist() == [0, 6, 9] and not sy2._have_lu
    R2 = sy2.residual(Y, p1)
    assert sy2._starts.tolist() == [0, 9]
    ref = GaussSystem(pb, mesh, 3).residual(Y, p1)
    assert np.max(np.abs(R2 - ref)) < 1e-13 * max(1.0, np.max(np.abs(ref)))
    R2, *B2 = sy2.linearize(Y, p1)
    assert sy2._starts.tolist() == [0, 9]
    fresh = GaussSystem(pb, mesh, 3).linearize(Y, p1)
    for a, b in zip((R2, *B2), fresh):
        assert np.max(np.abs(a - b)) < 1e-13 * max(1.0, np.max(np.abs(b)))
    # systems share the layout of one pattern (relax.gauss.layout): the
    # widening of sy and sy2 left that of a later system at p0 as it was
    later = GaussSystem(pb, mesh, 3)
    later.residual(Y, p0)
    assert later._starts.tolist() == [0, 6, 9] and later._layout is R0_layout
    assert sy._layout is sy2._layout and sy._layout is not R0_layout


def test_a_new_system_shares_the_sampled_pattern_and_a_widening_leaves_it():
    """Sampling df/dy took a fifteenth of a coarse solve, paid by every new
    system: systems of one problem, mesh span and p share the sample, and a
    widening of one system's layout makes a new pattern, not a changed one."""
    from relax.gauss import PATTERNS
    pb = BVProblem(3, 2, _rhs, _none, _left, _right, name="toy")
    mesh = Mesh([0.0, 1.0], [8])
    Y = np.column_stack([np.sin(mesh.s), np.cos(mesh.s), 0.5 + mesh.s ** 2])
    p0, p1 = np.array([0.0]), np.array([0.7])
    PATTERNS.clear()
    a = GaussSystem(pb, mesh, 3)
    a.residual(Y, p0)
    b = GaussSystem(pb, mesh, 3)
    b.residual(Y, p0)
    assert b._pattern is a._pattern and not a._pattern.flags.writeable
    assert np.array_equal(a._pattern, a._sample_pattern_at(p0, 0.0, 1.0))
    assert a._pattern.tolist() == [[False, True, False], [True, False, False],
                                   [True, False, False]]
    a.linearize(Y, p1)  # c feeds b at p0 = 0.7: a's layout widens
    assert a._starts.tolist() == [0, 9] and a._pattern is not b._pattern
    c = GaussSystem(pb, mesh, 3)
    c.residual(Y, p0)
    assert c._pattern is b._pattern and c._starts.tolist() == [0, 6, 9]
    assert b._pattern.tolist() == [[False, True, False], [True, False, False],
                                   [True, False, False]]
    # another p is another sample (the pattern is a function of p)
    d = GaussSystem(pb, mesh, 3)
    d.residual(Y, p1)
    assert d._pattern is not b._pattern and d._pattern[1, 2]

