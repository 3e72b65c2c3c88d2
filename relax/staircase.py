"""The bordered staircase matrix: factor once, solve many right-hand sides."""
import numpy as np

from . import _staircase
from ._memory import small_pages


class SingularMatrixError(np.linalg.LinAlgError):
    """The staircase (with its borders) has a zero pivot."""


def _as_border(B, C, D, rows, cols):
    if B is None:
        B = np.zeros((rows, 0))
    B = np.ascontiguousarray(B, dtype=float)
    if B.ndim == 1:
        B = B[:, None]
    k = B.shape[1]
    C = np.zeros((k, cols)) if C is None else np.ascontiguousarray(C, dtype=float)
    if C.ndim == 1:
        C = C[None, :]
    D = np.zeros((k, k)) if D is None else np.ascontiguousarray(D, dtype=float).reshape(k, k)
    if B.shape[0] != rows or C.shape != (k, cols):
        raise ValueError(f"border shapes B {B.shape}, C {C.shape} do not fit "
                         f"a staircase of {rows} rows")
    return B, C, D


class Workspace:
    """Factor arrays kept between factorizations of one size.

    A Newton or continuation loop that is done with one factorization before
    it makes the next passes the same Workspace each time, which saves
    allocating (and touching fresh pages of) O(M n^2) memory per iteration.
    A factorization made with a workspace is invalidated by the next one.
    """

    def __init__(self):
        self._key = None
        self.arrays = None

    def get(self, n, n_left, k, pairs, blocks=True):
        key = (n, n_left, k, pairs, blocks)
        if key != self._key:
            self.arrays = None  # let the old arrays go before the new ones arrive
            self.arrays = _staircase.allocate(n, n_left, k, pairs, blocks)
            self._key = key
        return self.arrays


class StaircaseLU:
    """LU factorization of a bordered staircase matrix (see `_staircase`).

    Parameters
    ----------
    Lb : ndarray, shape (n_l, n)
        Left end conditions with respect to y_0.
    S, T : ndarray, shape (M-1, n, n)
        Rows of pair j (interval or doubled node) with respect to y_j, y_{j+1}.
    Rb : ndarray, shape (n - n_l, n)
        Right end conditions with respect to y_{M-1}.
    B : ndarray, shape (n*M, k), optional
        Bordering columns (rows in staircase order: left, pairs, right).
    C : ndarray, shape (k, n*M), optional
        Bordering rows (columns node by node).
    D : ndarray, shape (k, k), optional
        Corner block.
    workspace : Workspace, optional
        Reuse its arrays (see `Workspace`).
    overwrite : bool
        Factor in place of S and T (which must then be C-contiguous float
        arrays the caller no longer needs): saves 2 n^2 M doubles, which is
        most of the memory of a large solve.

    Attributes
    ----------
    sign, logabsdet : float
        Sign and log of the absolute value of the determinant of the whole
        bordered matrix (rows in the order above, border rows last).
    inner_sign, inner_logabsdet : float
        The same for the staircase without its borders, at no extra cost:
        the sign of det(F_y) that changes at a fold.
    """

    @small_pages
    def __init__(self, Lb, S, T, Rb, B=None, C=None, D=None, workspace=None, overwrite=False):
        Lb = np.ascontiguousarray(Lb, dtype=float)
        Rb = np.ascontiguousarray(Rb, dtype=float)
        S = np.ascontiguousarray(S, dtype=float)
        T = np.ascontiguousarray(T, dtype=float)
        self.n_left, self.n = Lb.shape
        self.nodes = S.shape[0] + 1
        rows = self.n * self.nodes
        B, C, D = _as_border(B, C, D, rows, rows)
        self.k = B.shape[1]
        self._dims = _staircase.dims(self.n, self.n_left, self.k)
        pairs = self.nodes - 1
        blocks = not overwrite
        arrays = (workspace.get(self.n, self.n_left, self.k, pairs, blocks)
                  if workspace is not None
                  else _staircase.allocate(self.n, self.n_left, self.k, pairs, blocks))
        if overwrite:
            arrays = (S, T) + tuple(arrays[2:])
        self._factors = arrays
        self._piv = arrays[4]
        (self._Fm, self._rp, self._cp, status, self.sign, self.logabsdet, self.inner_sign,
         self.inner_logabsdet) = _staircase.staircase_factor(*self._dims, Lb, S, T, Rb, B, C, D,
                                                             *arrays)
        if status != _staircase.OK:
            where = "a panel" if status == _staircase.SINGULAR_PANEL else "the final block"
            raise SingularMatrixError(f"staircase matrix is singular (zero pivot in {where})")

    @property
    def shape(self):
        m = self.n * self.nodes + self.k
        return (m, m)

    @small_pages
    def solve(self, b):
        """Solve A x = b; b of shape (n*M + k,) or (n*M + k, m)."""
        b = np.asarray(b, dtype=float)
        if b.ndim == 1:
            return self._solve1(np.ascontiguousarray(b))
        return np.stack([self._solve1(np.ascontiguousarray(b[:, c]))
                         for c in range(b.shape[1])], axis=1)

    def _solve1(self, b):
        return _staircase.staircase_solve(*self._dims, *self._factors,
                                          self._Fm, self._rp, self._cp, b)


def staircase_to_sparse(Lb, S, T, Rb, B=None, C=None, D=None):
    """The same matrix as a scipy CSR matrix (for tests and peers)."""
    import scipy.sparse as sp
    nl, n = Lb.shape
    M = S.shape[0] + 1
    N = n * M
    B, C, D = _as_border(B, C, D, N, N)
    k = B.shape[1]
    rows, cols, vals = [], [], []

    def put(r0, c0, blk):
        r, c = np.nonzero(np.ones_like(blk, dtype=bool))
        rows.append(r + r0)
        cols.append(c + c0)
        vals.append(blk.ravel())

    put(0, 0, Lb)
    for j in range(M - 1):
        put(nl + n * j, n * j, S[j])
        put(nl + n * j, n * (j + 1), T[j])
    put(nl + n * (M - 1), n * (M - 1), Rb)
    if k:
        put(0, N, B)
        put(N, 0, C)
        put(N, N, D)
    A = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=(N + k, N + k))
    return A.tocsr()
