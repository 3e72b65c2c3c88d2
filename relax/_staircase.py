"""Numba kernels of the staircase (almost-block-diagonal) LU with borders.

The matrix, for M nodes of n unknowns, n_l left and n_r = n - n_l right end
conditions and k bordering rows and columns (rows in this order)::

         y_0    y_1    y_2   ...  y_{M-1}   lam
       +------+------+------+-----+-------+-----+
       | Lb   |      |      |     |       | B_L |   n_l rows, left end
       | S_0  | T_0  |      |     |       | B_0 |   n rows, pair (0, 1)
       |      | S_1  | T_1  |     |       | B_1 |   n rows, pair (1, 2)
       |      |      |  ..  | ..  |       | ..  |
       |      |      |      | S   | T     | B   |   n rows, pair (M-2, M-1)
       |      |      |      |     | Rb    | B_R |   n_r rows, right end
       +------+------+------+-----+-------+-----+
       | C_0  | C_1  | C_2  | ... | C_M-1 | D   |   k dense bordering rows
       +------+------+------+-----+-------+-----+

A "pair" is either a difference equation on a mesh interval or the
conditions across a doubled (interface) node: the engine does not care which.

Elimination is Gaussian elimination with partial pivoting by columns, which
for this pattern never reaches beyond one panel: eliminating the n columns of
y_j only involves the n_l rows left over from the previous panel and the n
rows of pair j.  So panel j is an (n_l + n) x (2n + k) dense block; after n
pivot steps its first n rows are the pivot rows (an upper triangle U_jj, the
coupling U_j,j+1 to y_{j+1} and the border part), and its last n_l rows carry
on into panel j+1.  The border rows C are never pivot candidates: they are
reduced against the pivot rows of each panel, and meet the last n_l left-over
rows and the right end conditions in one final (n + k) x (n + k) block, which
is factored with complete pivoting.  That last block is where a singular
staircase (a fold) shows up, so a bordered system that is regular stays
solvable when the staircase alone is not.  Row exchanges are exactly those
of GEPP on the whole matrix, so the sign of the determinant is exact.

Work and storage are O(M n^2 (n + k)); the kernels are serial loops over
small dense blocks, which is where numba beats a general band LU.  The
sizes n, n_l and k reach the kernels as the lengths of tuples (`dims`), so
each problem size is compiled once with constant loop bounds, and stays
cacheable.  Two kinds of zeros are skipped: zero multipliers (the blocks of
a discretized ODE are sparse), and the y_{j+1} part of a pivot row that has
not been filled yet (left-over rows enter a panel with zeros there).
"""
import numpy as np
from numba import njit

from ._dense import _lu, _lu_solve

OK = 0
SINGULAR_PANEL = 1
SINGULAR_FINAL = 2


def dims(n, n_left, k):
    """The size tuples the kernels take: lengths n, n_left and k."""
    return (0,) * n, (0,) * n_left, (0,) * k


def allocate(n, n_left, k, pairs, blocks=True):
    """Output arrays of `staircase_factor` for a given size (reusable):
    FS, FT (None without `blocks`: the factors then overwrite S and T),
    Lx, Ub, piv, Wc."""
    FS = np.empty((pairs, n, n)) if blocks else None
    FT = np.empty((pairs, n, n)) if blocks else None
    return (FS, FT, np.empty((pairs, n_left, n)), np.empty((pairs, n, k)),
            np.empty((pairs, n), np.int64), np.zeros((pairs, k, n)))


@njit(cache=True)
def staircase_factor(ntup, nltup, ktup, Lb, S, T, Rb, B, C, D, FS, FT, Lx, Ub, piv, Wc):
    """Factor the bordered staircase matrix into FS, FT, Lx, Ub, piv, Wc.

    Parameters
    ----------
    ntup, nltup, ktup : tuples of lengths n, n_l, k (see `dims`).
    Lb : (n_l, n) left end block.
    S, T : (M-1, n, n) blocks of pair j with respect to y_j and y_{j+1}.
    Rb : (n_r, n) right end block.
    B : (n*M, k) border columns, rows in the order of the picture.
    C : (k, n*M) border rows, columns node by node.
    D : (k, k) corner.
    FS : (M-1, n, n) written: the pivot rows' part in y_j, upper triangle
        U_jj and, below the diagonal, the multipliers among them.
    FT : (M-1, n, n) written: the pivot rows' coupling to y_{j+1}.
        FS and FT may be S and T themselves: pair j is read before its
        factors are written, so the factorization can overwrite the blocks
        and a large system needs no second copy of them.
    Lx : (M-1, n_l, n) written: multipliers of the rows carried on.
    Ub : (M-1, n, k) written: the pivot rows' border part.
    piv : (M-1, n) written: row exchanged with row c of panel j.
    Wc : (M-1, k, n) written: multipliers reducing the border rows, C_j U_jj^-1.

    Returns
    -------
    Fm : (n + k, n + k) final block, LU in place (complete pivoting).
    rp, cp : (n + k,) row and column exchanges of the final block.
    status : 0, or 1 (zero pivot in a panel) or 2 (final block singular).
    sign, logabsdet : sign and log|det| of the whole matrix.
    inner_sign, inner_logabsdet : the same for the staircase without borders
        (the Jacobian itself when the borders are continuation rows).
    """
    n = len(ntup)
    nl = len(nltup)
    k = len(ktup)
    M1 = S.shape[0]
    P = nl + n
    W = 2 * n + k
    panel = np.empty((P, W))
    tz = np.empty(P, np.bool_)
    left = np.empty((nl, n + k))
    for i in range(nl):
        for q in range(n):
            left[i, q] = Lb[i, q]
        for q in range(k):
            left[i, n + q] = B[i, q]
    cc = np.empty((k, n))
    for i in range(k):
        for q in range(n):
            cc[i, q] = C[i, q]
    Dc = D.copy()
    status = OK
    sign = 1.0
    logabsdet = 0.0
    for j in range(M1):
        for i in range(nl):
            tz[i] = True
            for q in range(n):
                panel[i, q] = left[i, q]
                panel[i, n + q] = 0.0
            for q in range(k):
                panel[i, 2 * n + q] = left[i, n + q]
        r0 = nl + n * j
        for i in range(n):
            tz[nl + i] = False
            for q in range(n):
                panel[nl + i, q] = S[j, i, q]
                panel[nl + i, n + q] = T[j, i, q]
            for q in range(k):
                panel[nl + i, 2 * n + q] = B[r0 + i, q]
        for c in range(n):
            p = c
            amax = abs(panel[c, c])
            for r in range(c + 1, P):
                a = abs(panel[r, c])
                if a > amax:
                    amax = a
                    p = r
            piv[j, c] = p
            if amax == 0.0:
                status = SINGULAR_PANEL
                sign = 0.0
                continue
            if p != c:
                sign = -sign
                for q in range(W):
                    tmp = panel[c, q]
                    panel[c, q] = panel[p, q]
                    panel[p, q] = tmp
                t = tz[c]
                tz[c] = tz[p]
                tz[p] = t
            d = panel[c, c]
            if d < 0.0:
                sign = -sign
            logabsdet += np.log(abs(d))
            inv = 1.0 / d
            filled = not tz[c]
            for r in range(c + 1, P):
                l = panel[r, c] * inv
                panel[r, c] = l
                if l != 0.0:
                    for q in range(c + 1, n):
                        panel[r, q] -= l * panel[c, q]
                    if filled:
                        tz[r] = False
                        for q in range(n):
                            panel[r, n + q] -= l * panel[c, n + q]
                    for q in range(k):
                        panel[r, 2 * n + q] -= l * panel[c, 2 * n + q]
        for i in range(n):
            for q in range(n):
                FS[j, i, q] = panel[i, q]
                FT[j, i, q] = panel[i, n + q]
            for q in range(k):
                Ub[j, i, q] = panel[i, 2 * n + q]
        for i in range(nl):
            for q in range(n):
                Lx[j, i, q] = panel[n + i, q]
        for i in range(nl):
            for q in range(n + k):
                left[i, q] = panel[n + i, n + q]
        if k > 0:
            # w U_jj = cc, solved row by row forward in the columns
            c0 = n * (j + 1)
            for i in range(k):
                for q in range(n):
                    acc = cc[i, q]
                    for t in range(q):
                        acc -= Wc[j, i, t] * panel[t, q]
                    d = panel[q, q]
                    Wc[j, i, q] = acc / d if d != 0.0 else 0.0
                for q in range(n):
                    acc = C[i, c0 + q]
                    for t in range(n):
                        acc -= Wc[j, i, t] * panel[t, n + q]
                    cc[i, q] = acc
                for q in range(k):
                    acc = Dc[i, q]
                    for t in range(n):
                        acc -= Wc[j, i, t] * panel[t, 2 * n + q]
                    Dc[i, q] = acc
    m = n + k
    Fm = np.empty((m, m))
    for i in range(nl):
        for q in range(n + k):
            Fm[i, q] = left[i, q]
    rb0 = nl + n * M1
    for i in range(n - nl):
        for q in range(n):
            Fm[nl + i, q] = Rb[i, q]
        for q in range(k):
            Fm[nl + i, n + q] = B[rb0 + i, q]
    for i in range(k):
        for q in range(n):
            Fm[n + i, q] = cc[i, q]
        for q in range(k):
            Fm[n + i, n + q] = Dc[i, q]
    # sign and log|det| of the staircase alone (the borders dropped): its
    # panels are the same, only the final block loses its border part
    inner_sign = sign
    inner_logabsdet = logabsdet
    if k > 0:
        inner_sign, inner_logabsdet = _dense_slogdet(Fm[:n, :n].copy(), inner_sign,
                                                     inner_logabsdet)
    rp = np.empty(m, np.int64)
    cp = np.empty(m, np.int64)
    for c in range(m):
        pr = c
        pc = c
        amax = -1.0
        for r in range(c, m):
            for q in range(c, m):
                a = abs(Fm[r, q])
                if a > amax:
                    amax = a
                    pr = r
                    pc = q
        rp[c] = pr
        cp[c] = pc
        if pr != c:
            sign = -sign
            for q in range(m):
                tmp = Fm[c, q]
                Fm[c, q] = Fm[pr, q]
                Fm[pr, q] = tmp
        if pc != c:
            sign = -sign
            for r in range(m):
                tmp = Fm[r, c]
                Fm[r, c] = Fm[r, pc]
                Fm[r, pc] = tmp
        d = Fm[c, c]
        if d == 0.0:
            if status == OK:
                status = SINGULAR_FINAL
            sign = 0.0
            continue
        if d < 0.0:
            sign = -sign
        logabsdet += np.log(abs(d))
        for r in range(c + 1, m):
            l = Fm[r, c] / d
            Fm[r, c] = l
            if l != 0.0:
                for q in range(c + 1, m):
                    Fm[r, q] -= l * Fm[c, q]
    if k == 0:
        inner_sign, inner_logabsdet = sign, logabsdet
    return Fm, rp, cp, status, sign, logabsdet, inner_sign, inner_logabsdet


@njit(cache=True)
def _dense_slogdet(A, sign, logabsdet):
    """Multiply (sign, log|det|) by those of the square A (overwritten)."""
    m = A.shape[0]
    piv = np.empty(m, np.int64)
    if not _lu(A, piv):
        return 0.0, -np.inf
    for c in range(m):
        if piv[c] != c:
            sign = -sign
        if A[c, c] < 0.0:
            sign = -sign
        logabsdet += np.log(abs(A[c, c]))
    return sign, logabsdet


@njit(cache=True)
def staircase_solve(ntup, nltup, ktup, FS, FT, Lx, Ub, piv, Wc, Fm, rp, cp, b):
    """Solve with the factors of `staircase_factor`, one right-hand side.

    b : (n*M + k,) rows in the order of the picture (border rows last).
    Returns x (n*M + k,): node unknowns, then border unknowns.
    """
    n = len(ntup)
    nl = len(nltup)
    k = len(ktup)
    M1 = FS.shape[0]
    P = nl + n
    N = n * (M1 + 1)
    r = np.empty((M1, n))
    work = np.empty(P)
    g = np.empty(k)
    for i in range(k):
        g[i] = b[N + i]
    for i in range(nl):
        work[i] = b[i]
    for j in range(M1):
        r0 = nl + n * j
        for i in range(n):
            work[nl + i] = b[r0 + i]
        # rows were exchanged whole in the factorization (P A = L U), so all
        # exchanges come first; then L by rows, contiguous in FS[j, i, :] and Lx[j, i, :]
        for q in range(n):
            p = piv[j, q]
            if p != q:
                tmp = work[q]
                work[q] = work[p]
                work[p] = tmp
        for i in range(1, n):
            acc = work[i]
            for q in range(i):
                acc -= FS[j, i, q] * work[q]
            work[i] = acc
        for i in range(nl):
            acc = work[n + i]
            for q in range(n):
                acc -= Lx[j, i, q] * work[q]
            work[n + i] = acc
        for i in range(n):
            r[j, i] = work[i]
        for i in range(k):
            acc = g[i]
            for t in range(n):
                acc -= Wc[j, i, t] * work[t]
            g[i] = acc
        for i in range(nl):
            work[i] = work[n + i]
    m = n + k
    z = np.empty(m)
    for i in range(nl):
        z[i] = work[i]
    rb0 = nl + n * M1
    for i in range(n - nl):
        z[nl + i] = b[rb0 + i]
    for i in range(k):
        z[n + i] = g[i]
    # row exchanges and both triangles as for any dense LU; then the column
    # exchanges of the complete pivoting, undone in reverse
    _lu_solve(Fm, rp, z)
    for q in range(m - 1, -1, -1):
        p = cp[q]
        if p != q:
            tmp = z[q]
            z[q] = z[p]
            z[p] = tmp
    x = np.empty(N + k)
    for i in range(n):
        x[N - n + i] = z[i]
    for i in range(k):
        x[N + i] = z[n + i]
    for j in range(M1 - 1, -1, -1):
        x0 = n * j
        x1 = n * (j + 1)
        for i in range(n - 1, -1, -1):
            acc = r[j, i]
            for t in range(n):
                acc -= FT[j, i, t] * x[x1 + t]
            for t in range(k):
                acc -= Ub[j, i, t] * x[N + t]
            for t in range(i + 1, n):
                acc -= FS[j, i, t] * x[x0 + t]
            x[x0 + i] = acc / FS[j, i, i]
    return x
