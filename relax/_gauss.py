"""Numba kernels of Gauss-Legendre collocation, one interval at a time.

For an interval of width h from node y_a, the s stage values Y_i solve

    G_i = Y_i - y_a - h sum_l a_il f(Y_l) = 0,

by Newton with W = I - h (a_il J_l) (sn x sn), and the interval gives the
one relation E = y_b - y_a - h sum_i b_i f(Y_i) between its two end nodes.
With the stages converged, dE/dy_a = -I - h [b_i J_i] W^-1 (1 x I) by the
implicit function theorem: the stages are condensed out and the interval is
one block row of the staircase, like a box interval.

W is laid out block lower-triangular: `widx[i, r]` is the row of stage i,
component r, and `starts` bounds the diagonal blocks (see `relax.gauss`):
where components feed nothing else (the rod's d1 and z), W factors as
several smaller blocks.
"""
import numpy as np
from numba import njit

from ._dense import _blu, _blu_solve, _blu_solve_many


@njit(cache=True)
def stage_points(s, h, c, active, sp):
    """Abscissae of the stages: sp[j, i] = s_j + c_i h_j (intervals only)."""
    M1 = h.shape[0]
    for j in range(M1):
        for i in range(c.shape[0]):
            sp[j, i] = s[j] + c[i] * h[j] if active[j] else s[j]


@njit(cache=True)
def _above(W, starts):
    """Whether W has an entry above its diagonal blocks: df/dy couples what
    the layout took as separate, and the blocked LU would drop it."""
    m = W.shape[0]
    for k in range(starts.shape[0] - 2):
        for r in range(starts[k], starts[k + 1]):
            for q in range(starts[k + 1], m):
                v = W[r, q]
                if v != 0.0 and v == v:  # (a nan fails later as it is)
                    return True
    return False


@njit(cache=True)
def _build_w(W, hj, A, J, j, widx):
    """W = I - h (a_il J_l) of interval j, in the layout of widx."""
    s = A.shape[0]
    n = J.shape[2]
    for i in range(s):
        for r in range(n):
            row = widx[i, r]
            for l in range(s):
                a = -hj * A[i, l]
                for q in range(n):
                    W[row, widx[l, q]] = a * J[j, l, r, q]
            W[row, row] += 1.0


@njit(cache=True)
def _minus_defect(Ys, Y, F, A, hj, j, g, widx):
    """g = -(Y_i - y_j - h sum_l a_il f(Y_l)) of interval j, g[widx[i, r]]."""
    s, n = Ys.shape[1], Ys.shape[2]
    for i in range(s):
        for r in range(n):
            acc = Ys[j, i, r] - Y[j, r]
            for l in range(s):
                acc -= hj * A[i, l] * F[j, l, r]
            g[widx[i, r]] = -acc


@njit(cache=True)
def stage_newton(h, active, Y, Ys, F, J, A, Wlu, piv, refactor, widx, starts):
    """One (simplified) Newton step on the stage equations of every active
    interval.

    Ys : (M-1, s, n) stage values, updated in place; F (M-1, s, n) is f at
    the current stages.  With `refactor`, W is built from J (M-1, s, n, n)
    at the current stages and factored into Wlu, piv; otherwise the factors
    already there are used (a chord step).  Returns the largest correction,
    relative to max(1, |Y_i|) per entry; inf if a W is singular or a
    correction not finite, -1 if one does not fit its layout (`_above`).
    """
    M1, s, n = Ys.shape
    m = s * n
    g = np.empty(m)
    worst = 0.0
    for j in range(M1):
        if not active[j]:
            continue
        hj = h[j]
        _minus_defect(Ys, Y, F, A, hj, j, g, widx)
        if refactor:
            _build_w(Wlu[j], hj, A, J, j, widx)
            if _above(Wlu[j], starts):
                return -1.0
            if not _blu(Wlu[j], piv[j], starts):
                return np.inf
        _blu_solve(Wlu[j], piv[j], starts, g)
        for i in range(s):
            for r in range(n):
                d = g[widx[i, r]]
                Ys[j, i, r] += d
                e = abs(d) / max(1.0, abs(Ys[j, i, r]))
                if e > worst:
                    worst = e
                elif e != e:
                    return np.inf  # (a nan passes every comparison by)
    return worst


@njit(cache=True)
def gauss_pairs(h, active, Y, F, J, A, b, E, S, T, want_jac, Wlu, piv, widx, starts,
                order, lead):
    """Interval rows E_j = y_{j+1} - y_j - h sum_i b_i f(Y_i) and, when
    `want_jac`, the condensed blocks S_j = -I - h [b_i J_i] W^-1 (1 x I),
    T_j = I; W (at the converged stages) is left factored in Wlu, piv for
    the chord steps of later calls.  Returns 0, or 1 if a W is singular
    there, or 2 if one does not fit its layout (`_above`)."""
    M1, s, n = F.shape
    m = s * n
    X = np.empty((m, n))
    for j in range(M1):
        if not active[j]:
            continue
        hj = h[j]
        for r in range(n):
            acc = Y[j + 1, r] - Y[j, r]
            for i in range(s):
                acc -= hj * b[i] * F[j, i, r]
            E[j, r] = acc
        if not want_jac:
            continue
        W = Wlu[j]
        _build_w(W, hj, A, J, j, widx)
        if _above(W, starts):
            return 2
        if not _blu(W, piv[j], starts):
            return 1
        for r in range(n):
            for q in range(n):
                S[j, r, q] = 0.0
                T[j, r, q] = 0.0
            S[j, r, r] = -1.0
            T[j, r, r] = 1.0
        # X = W^-1 (1 x I): the stages' response to y_j, all n columns at
        # once, column c for component order[c] (so that a block's rows
        # need only the first lead[row] columns)
        X[:] = 0.0
        for i in range(s):
            for c in range(n):
                X[widx[i, order[c]], c] = 1.0
        _blu_solve_many(W, piv[j], starts, X, lead)
        # S_j -= h sum_i b_i J_i X_i, along rows of X (contiguous) and past
        # the zeros of J (the rod's has 52 nonzeros of 225)
        for r in range(n):
            for i in range(s):
                cf = -hj * b[i]
                for t in range(n):
                    jv = J[j, i, r, t]
                    if jv != 0.0:
                        jv *= cf
                        row = widx[i, t]
                        for c in range(lead[row]):
                            S[j, r, order[c]] += jv * X[row, c]
    return 0


@njit(cache=True)
def split_factor(h, active, J, b, lam, Mlu, piv, cpos, cstarts):
    """Factor the blocks I - h lam_k Jbar of every active interval, with
    Jbar = sum_l b_l J_l the quadrature mean of the stage Jacobians: the
    simplified W = I - h A x Jbar, split by the eigenvectors of A into one
    n x n block per eigenvalue (one of each conjugate pair), laid out like
    W's component blocks (row cpos[r] for component r, blocks cstarts).
    Returns 0, or 1 when a block is singular, or 2 when one does not fit
    its layout."""
    M1, s, n = J.shape[0], J.shape[1], J.shape[2]
    nr = lam.shape[0]
    Jbar = np.empty((n, n))
    for j in range(M1):
        if not active[j]:
            continue
        for r in range(n):
            for q in range(n):
                acc = 0.0
                for l in range(s):
                    acc += b[l] * J[j, l, r, q]
                Jbar[r, q] = acc
        for k in range(nr):
            c = -h[j] * lam[k]
            B = Mlu[j, k]
            for r in range(n):
                for q in range(n):
                    B[cpos[r], cpos[q]] = c * Jbar[r, q]
                B[cpos[r], cpos[r]] += 1.0
            if _above(B, cstarts):
                return 2
            if not _blu(B, piv[j, k], cstarts):
                return 1
    return 0


@njit(cache=True)
def split_step(h, active, Y, Ys, F, A, Vl, Vr, Mlu, piv, widx, cpos, cstarts):
    """One simplified Newton step on the stage equations with the split
    factors of `split_factor`: the correction is V w, w_k solving
    (I - h lam_k Jbar) w_k = (V^-1 x I) (-G) block by block; Vl (nr, s)
    holds the rows of V^-1 and Vr (s, nr) the columns of V (doubled for a
    complex pair, whose partner contributes the conjugate), so that the
    real correction is Re(Vr w).  Returns the largest correction, relative
    to max(1, |Y_i|) per entry, inf if one is not finite."""
    M1, s, n = Ys.shape
    nr = Vl.shape[0]
    g = np.empty(s * n)
    w = np.empty(n, np.complex128)
    d = np.empty((s, n))
    worst = 0.0
    for j in range(M1):
        if not active[j]:
            continue
        _minus_defect(Ys, Y, F, A, h[j], j, g, widx)
        d[:] = 0.0
        for k in range(nr):
            for r in range(n):
                acc = 0.0 + 0.0j
                for i in range(s):
                    acc += Vl[k, i] * g[widx[i, r]]
                w[cpos[r]] = acc
            _blu_solve(Mlu[j, k], piv[j, k], cstarts, w)
            for i in range(s):
                v = Vr[i, k]
                for r in range(n):
                    d[i, r] += (v * w[cpos[r]]).real
        for i in range(s):
            for r in range(n):
                Ys[j, i, r] += d[i, r]
                e = abs(d[i, r]) / max(1.0, abs(Ys[j, i, r]))
                if e > worst:
                    worst = e
                elif e != e:
                    return np.inf
    return worst


@njit(cache=True)
def gauss_dp(h, active, F, Fq, J, A, b, Wlu, piv, widx, starts, E):
    """The first-order change of the interval rows when the parameters go
    from p to q at fixed node values, from the state a linearization at p
    left: F and J are f and df/dy at the converged stages, Fq is f at the
    same stages and q, and W is factored there.  The stages respond by
    W dY = h (A x I)(Fq - F), and E_j = -h sum_i b_i (Fq_i - F_i + J_i dY_i)
    (active intervals only: the rows of doubled nodes are left as they are)."""
    M1, s, n = F.shape
    g = np.empty(s * n)
    for j in range(M1):
        if not active[j]:
            continue
        hj = h[j]
        for i in range(s):
            for r in range(n):
                acc = 0.0
                for l in range(s):
                    acc += A[i, l] * (Fq[j, l, r] - F[j, l, r])
                g[widx[i, r]] = hj * acc
        _blu_solve(Wlu[j], piv[j], starts, g)
        for r in range(n):
            acc = 0.0
            for i in range(s):
                v = Fq[j, i, r] - F[j, i, r]
                for t in range(n):
                    jv = J[j, i, r, t]
                    if jv != 0.0:
                        v += jv * g[widx[i, t]]
                acc += b[i] * v
            E[j, r] = -hj * acc
