"""The staircase LU against scipy's sparse LU, with and without borders."""
import numpy as np
import pytest
from scipy.sparse.linalg import spsolve

from relax import SingularMatrixError, StaircaseLU, staircase_to_sparse
from rodmodel import rod_system, solve


def random_staircase(rng, n, nl, M, k):
    """Random staircase shaped like a discretized ODE (S ~ -I, T ~ I) with the
    rows of every pair shuffled and tiny leading entries, so that GEPP must
    exchange rows, yet the matrix stays well conditioned."""
    Lb = rng.standard_normal((nl, n))
    Lb[:, 0] *= 1e-6
    S = -np.eye(n) + (0.2 / np.sqrt(n)) * rng.standard_normal((M - 1, n, n))
    T = np.eye(n) + (0.2 / np.sqrt(n)) * rng.standard_normal((M - 1, n, n))
    for j in range(M - 1):
        order = rng.permutation(n)
        S[j], T[j] = S[j][order], T[j][order]
    Rb = rng.standard_normal((n - nl, n))
    B = rng.standard_normal((n * M, k))
    C = rng.standard_normal((k, n * M))
    D = rng.standard_normal((k, k))
    return Lb, S, T, Rb, B, C, D


def rel_err(x, xr):
    return np.linalg.norm(x - xr) / np.linalg.norm(xr)


@pytest.mark.parametrize("n,nl,M,k", [(3, 1, 4, 0), (6, 3, 30, 0), (15, 9, 60, 0),
                                      (15, 9, 60, 1), (15, 9, 60, 2), (5, 4, 25, 3),
                                      (4, 1, 10, 1), (4, 3, 10, 2)])
def test_random_against_spsolve(n, nl, M, k):
    rng = np.random.default_rng(n * 1000 + M + k)
    blocks = random_staircase(rng, n, nl, M, k)
    lu = StaircaseLU(*blocks)
    A = staircase_to_sparse(*blocks).tocsc()
    # accuracy of the bordered solve follows the conditioning of the
    # staircase panels (as for every bordering by elimination); these draws
    # are well conditioned, the singular case has its own test below
    assert np.linalg.cond(staircase_to_sparse(*blocks[:4]).toarray()) < 1e6
    b = rng.standard_normal((A.shape[0], 3))
    x = lu.solve(b)
    for c in range(3):
        assert rel_err(x[:, c], spsolve(A, b[:, c])) < 1e-10
    assert rel_err(lu.solve(b[:, 0]), x[:, 0]) < 1e-15
    sign, logdet = np.linalg.slogdet(A.toarray())
    assert lu.sign == sign
    assert abs(lu.logabsdet - logdet) < 1e-9 * max(1.0, abs(logdet))
    sign, logdet = np.linalg.slogdet(staircase_to_sparse(*blocks[:4]).toarray())
    assert lu.inner_sign == sign
    assert abs(lu.inner_logabsdet - logdet) < 1e-9 * max(1.0, abs(logdet))


def test_row_exchanges_happen():
    rng = np.random.default_rng(1)
    lu = StaircaseLU(*random_staircase(rng, 15, 9, 20, 0))
    assert np.any(lu._piv != np.arange(15)[None, :])


def test_singular_staircase_bordered_is_solved():
    """A staircase made exactly singular in its last rows (as at a fold) is
    still solved once bordered, because the deficiency lands in the final block."""
    rng = np.random.default_rng(7)
    n, nl, M = 15, 9, 40
    Lb, S, T, Rb, B, C, D = random_staircase(rng, n, nl, M, 1)
    A = staircase_to_sparse(Lb, S, T, Rb).tocsc()
    a = spsolve(A, np.eye(A.shape[0])[:, -1])[-n:]
    # determinant lemma: replacing the last row r by r - (r.a / a.a) a zeros det
    Rb[-1] -= (Rb[-1] @ a) / (a @ a) * a
    A = staircase_to_sparse(Lb, S, T, Rb).toarray()
    assert np.linalg.svd(A, compute_uv=False)[-1] < 1e-12 * np.linalg.norm(A, 2)
    lu = StaircaseLU(Lb, S, T, Rb, B, C, D)
    Ab = staircase_to_sparse(Lb, S, T, Rb, B, C, D).toarray()
    b = rng.standard_normal(Ab.shape[0])
    x = lu.solve(b)
    assert np.linalg.norm(Ab @ x - b) / np.linalg.norm(b) < 1e-10
    assert rel_err(x, np.linalg.solve(Ab, b)) < 1e-8


def test_zero_column_is_reported():
    rng = np.random.default_rng(3)
    Lb, S, T, Rb, *_ = random_staircase(rng, 4, 2, 5, 0)
    S[0][:, 1] = 0.0
    Lb[:, 1] = 0.0
    with pytest.raises(SingularMatrixError):
        StaircaseLU(Lb, S, T, Rb)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_rod_jacobian_against_spsolve(k, paper_rod):
    sol = solve(paper_rod, nodes=200, scheme="box")
    R, Lb, S, T, Rb = rod_system(paper_rod, sol.mesh).linearize(sol.state, paper_rod.as_array())
    rng = np.random.default_rng(k)
    N = R.size
    B, C, D = rng.standard_normal((N, k)), rng.standard_normal((k, N)), rng.standard_normal((k, k))
    lu = StaircaseLU(Lb, S, T, Rb, B, C, D)
    A = staircase_to_sparse(Lb, S, T, Rb, B, C, D).tocsc()
    b = rng.standard_normal(N + k)
    assert rel_err(lu.solve(b), spsolve(A, b)) < 1e-10


@pytest.mark.parametrize("k", [0, 2])
def test_factoring_in_place_is_the_same_factorization(k):
    """overwrite=True keeps the factors in the blocks' own memory: same
    solution and determinant as the factorization into separate arrays, and
    the blocks are really used up (so no second copy exists)."""
    rng = np.random.default_rng(7 + k)
    blocks = random_staircase(rng, 15, 9, 40, k)
    ref = StaircaseLU(*[b.copy() for b in blocks])
    Lb, S, T, Rb, B, C, D = [b.copy() for b in blocks]
    lu = StaircaseLU(Lb, S, T, Rb, B, C, D, overwrite=True)
    assert not np.array_equal(S, blocks[1]) and not np.array_equal(T, blocks[2])
    b = rng.standard_normal(ref.shape[0])
    assert np.array_equal(lu.solve(b), ref.solve(b))
    assert (lu.sign, lu.logabsdet) == (ref.sign, ref.logabsdet)
    A = staircase_to_sparse(*blocks).tocsc()
    assert rel_err(lu.solve(b), spsolve(A, b)) < 1e-10
