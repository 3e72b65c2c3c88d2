"""Small dense LU with partial pivoting (numba), for blocks inside kernels."""
import numpy as np
from numba import njit


# Block lower-triangular matrices: the diagonal blocks are rows and columns
# starts[k]..starts[k+1]-1 and everything above them is zero.  Their LU keeps
# that shape when the pivots are sought inside each diagonal block only,
# which costs the sum of the blocks' cubes instead of the whole one's; the
# blocks below the diagonal stay as they are (row-swapped with their rows)
# and enter the solves as a product.  With starts = (0, m) they are the
# plain dense LU and solve (`_lu`, `_lu_solve`).


@njit(cache=True)
def _blu(W, piv, starts):
    for k in range(starts.shape[0] - 1):
        a, b = starts[k], starts[k + 1]
        for c in range(a, b):
            p = c
            amax = abs(W[c, c])
            for r in range(c + 1, b):
                if abs(W[r, c]) > amax:
                    amax = abs(W[r, c])
                    p = r
            piv[c] = p
            if amax == 0.0:
                return False
            if p != c:
                for q in range(b):
                    tmp = W[c, q]
                    W[c, q] = W[p, q]
                    W[p, q] = tmp
            inv = 1.0 / W[c, c]
            for r in range(c + 1, b):
                l = W[r, c] * inv
                W[r, c] = l
                if l != 0.0:
                    for q in range(c + 1, b):
                        W[r, q] -= l * W[c, q]
    return True


@njit(cache=True)
def _blu_solve(W, piv, starts, x):
    m = W.shape[0]
    for c in range(m):
        p = piv[c]
        if p != c:
            tmp = x[c]
            x[c] = x[p]
            x[p] = tmp
    for k in range(starts.shape[0] - 1):
        a, b = starts[k], starts[k + 1]
        # the blocks left of the diagonal act on the finished x[:a], then L
        for i in range(a, b):
            acc = x[i]
            for q in range(i):
                acc -= W[i, q] * x[q]
            x[i] = acc
        for i in range(b - 1, a - 1, -1):
            acc = x[i]
            for q in range(i + 1, b):
                acc -= W[i, q] * x[q]
            x[i] = acc / W[i, i]


@njit(cache=True)
def _blu_solve_many(W, piv, starts, X, lead):
    """`_blu_solve` for the columns of X (m x r), along the right-hand sides;
    row i of X (and of the solution) is zero beyond its first lead[i]
    columns, which rows of one block share and later blocks do not shrink
    (r everywhere: no such zeros)."""
    m = W.shape[0]
    for c in range(m):
        p = piv[c]
        if p != c:
            for k in range(lead[c]):
                tmp = X[c, k]
                X[c, k] = X[p, k]
                X[p, k] = tmp
    for kb in range(starts.shape[0] - 1):
        a, b = starts[kb], starts[kb + 1]
        for i in range(a, b):
            r = lead[i]
            for q in range(i):
                l = W[i, q]
                if l != 0.0:
                    for k in range(r):
                        X[i, k] -= l * X[q, k]
        for i in range(b - 1, a - 1, -1):
            r = lead[i]
            for q in range(i + 1, b):
                u = W[i, q]
                if u != 0.0:
                    for k in range(r):
                        X[i, k] -= u * X[q, k]
            inv = 1.0 / W[i, i]
            for k in range(r):
                X[i, k] *= inv


@njit(cache=True)
def _lu(W, piv):
    return _blu(W, piv, np.array((0, W.shape[0]), np.int64))


@njit(cache=True)
def _lu_solve(W, piv, x):
    _blu_solve(W, piv, np.array((0, W.shape[0]), np.int64), x)
