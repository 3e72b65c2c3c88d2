"""Numba kernels of the staircase solve that never holds the matrix.

The panels are those of `_staircase` (GEPP by columns, never reaching
beyond one panel), but the right-hand side is eliminated with them, and the
pivot rows of panel j are then reduced to the identity in y_j (Gauss-Jordan
within the panel), so that all that is kept of pair j is

    y_j = d_j - C_j y_{j+1},        C_j (n x n), d_j (n,),

n (n + 1) numbers instead of the (n_l + 2n) n of a reusable factorization.
The blocks of a chunk of pairs are consumed as they are made.
"""
import numpy as np
from numba import njit


@njit(cache=True)
def eliminate(ntup, nltup, S, T, b, left, C, d):
    """Eliminate the pairs of one chunk.

    S, T : (m, n, n) blocks; b : (m, n) right-hand sides of the m pairs.
    left : (n_l, n + 1) rows carried in from the last panel (coefficients of
        the first node of the chunk, right-hand side last); updated to those
        carried out of this chunk.
    C, d : (m, n, n), (m, n) written.
    Returns False at a zero pivot.
    """
    n = len(ntup)
    nl = len(nltup)
    m = S.shape[0]
    P = nl + n
    W = 2 * n + 1
    panel = np.empty((P, W))
    tz = np.empty(P, np.bool_)
    for j in range(m):
        for i in range(nl):
            tz[i] = True
            for q in range(n):
                panel[i, q] = left[i, q]
                panel[i, n + q] = 0.0
            panel[i, 2 * n] = left[i, n]
        for i in range(n):
            tz[nl + i] = False
            for q in range(n):
                panel[nl + i, q] = S[j, i, q]
                panel[nl + i, n + q] = T[j, i, q]
            panel[nl + i, 2 * n] = b[j, i]
        # the pivot step is that of _staircase.staircase_factor, written out
        # again: through one shared (inlined) helper this kernel measured 35 %
        # slower and the factorization 8 % (n no longer a constant there)
        for c in range(n):
            p = c
            amax = abs(panel[c, c])
            for r in range(c + 1, P):
                a = abs(panel[r, c])
                if a > amax:
                    amax = a
                    p = r
            if amax == 0.0:
                return False
            if p != c:
                for q in range(W):
                    tmp = panel[c, q]
                    panel[c, q] = panel[p, q]
                    panel[p, q] = tmp
                t = tz[c]
                tz[c] = tz[p]
                tz[p] = t
            inv = 1.0 / panel[c, c]
            filled = not tz[c]
            for r in range(c + 1, P):
                l = panel[r, c] * inv
                if l != 0.0:
                    for q in range(c + 1, n):
                        panel[r, q] -= l * panel[c, q]
                    if filled:
                        tz[r] = False
                        for q in range(n):
                            panel[r, n + q] -= l * panel[c, n + q]
                    panel[r, 2 * n] -= l * panel[c, 2 * n]
        # back substitution in the pivot rows: y_j = d_j - C_j y_{j+1}
        for i in range(n - 1, -1, -1):
            for q in range(i + 1, n):
                u = panel[i, q]
                if u != 0.0:
                    for t in range(n, W):
                        panel[i, t] -= u * panel[q, t]
            inv = 1.0 / panel[i, i]
            for t in range(n, W):
                panel[i, t] *= inv
            for q in range(n):
                C[j, i, q] = panel[i, n + q]
            d[j, i] = panel[i, 2 * n]
        for i in range(nl):
            for q in range(n):
                left[i, q] = panel[n + i, n + q]
            left[i, n] = panel[n + i, 2 * n]
    return True


@njit(cache=True)
def back_substitute(C, d, ylast, x):
    """x (M, n): x[M-1] = ylast, then x_j = d_j - C_j x_{j+1} downward
    (d: its first M - 1 rows; x may be d itself)."""
    M1, n = C.shape[0], C.shape[1]
    for i in range(n):
        x[M1, i] = ylast[i]
    for j in range(M1 - 1, -1, -1):
        for i in range(n):
            acc = d[j, i]
            for q in range(n):
                acc -= C[j, i, q] * x[j + 1, q]
            x[j, i] = acc
