"""Numba kernels of Gauss-Legendre collocation, one interval at a time.

For an interval of width h from node y_a, the s stage values Y_i solve

    G_i = Y_i - y_a - h sum_l a_il f(Y_l) = 0,

by Newton with W = I - h (a_il J_l) (sn x sn), and the interval gives the
one relation E = y_b - y_a - h sum_i b_i f(Y_i) between its two end nodes.
With the stages converged, dE/dy_a = -I - h [b_i J_i] W^-1 (1 x I) by the
implicit function theorem: the stages are condensed out and the interval is
one block row of the staircase, like a box interval.
"""
import numpy as np
from numba import njit


@njit(cache=True)
def _lu(W, piv):
    m = W.shape[0]
    for c in range(m):
        p = c
        amax = abs(W[c, c])
        for r in range(c + 1, m):
            if abs(W[r, c]) > amax:
                amax = abs(W[r, c])
                p = r
        piv[c] = p
        if amax == 0.0:
            return False
        if p != c:
            for q in range(m):
                tmp = W[c, q]
                W[c, q] = W[p, q]
                W[p, q] = tmp
        inv = 1.0 / W[c, c]
        for r in range(c + 1, m):
            l = W[r, c] * inv
            W[r, c] = l
            if l != 0.0:
                for q in range(c + 1, m):
                    W[r, q] -= l * W[c, q]
    return True


@njit(cache=True)
def _lu_solve(W, piv, x):
    m = W.shape[0]
    for c in range(m):
        p = piv[c]
        if p != c:
            tmp = x[c]
            x[c] = x[p]
            x[p] = tmp
    for i in range(1, m):
        acc = x[i]
        for q in range(i):
            acc -= W[i, q] * x[q]
        x[i] = acc
    for i in range(m - 1, -1, -1):
        acc = x[i]
        for q in range(i + 1, m):
            acc -= W[i, q] * x[q]
        x[i] = acc / W[i, i]


@njit(cache=True)
def stage_points(s, h, c, active, sp):
    """Abscissae of the stages: sp[j, i] = s_j + c_i h_j (intervals only)."""
    M1 = h.shape[0]
    for j in range(M1):
        for i in range(c.shape[0]):
            sp[j, i] = s[j] + c[i] * h[j] if active[j] else s[j]


@njit(cache=True)
def stage_newton(h, active, Y, Ys, F, J, A):
    """One Newton step on the stage equations of every active interval.

    Ys : (M-1, s, n) stage values, updated in place; F (M-1, s, n) and
    J (M-1, s, n, n) are f and df/dy at the current stages.  Returns the
    largest correction, relative to max(1, |Y_i|) per entry.
    """
    M1, s, n = Ys.shape
    m = s * n
    W = np.empty((m, m))
    g = np.empty(m)
    piv = np.empty(m, np.int64)
    worst = 0.0
    for j in range(M1):
        if not active[j]:
            continue
        hj = h[j]
        for i in range(s):
            for r in range(n):
                acc = Ys[j, i, r] - Y[j, r]
                for l in range(s):
                    acc -= hj * A[i, l] * F[j, l, r]
                g[i * n + r] = -acc
                for l in range(s):
                    a = -hj * A[i, l]
                    for q in range(n):
                        W[i * n + r, l * n + q] = a * J[j, l, r, q]
                W[i * n + r, i * n + r] += 1.0
        if not _lu(W, piv):
            return np.inf
        _lu_solve(W, piv, g)
        for i in range(s):
            for r in range(n):
                d = g[i * n + r]
                Ys[j, i, r] += d
                e = abs(d) / max(1.0, abs(Ys[j, i, r]))
                if e > worst:
                    worst = e
    return worst


@njit(cache=True)
def gauss_pairs(h, active, Y, F, J, A, b, E, S, T, want_jac):
    """Interval rows E_j = y_{j+1} - y_j - h sum_i b_i f(Y_i) and, when
    `want_jac`, the condensed blocks S_j = -I - h [b_i J_i] W^-1 (1 x I), T_j = I."""
    M1, s, n = F.shape
    m = s * n
    W = np.empty((m, m))
    piv = np.empty(m, np.int64)
    X = np.empty(m)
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
        for i in range(s):
            for r in range(n):
                for l in range(s):
                    a = -hj * A[i, l]
                    for q in range(n):
                        W[i * n + r, l * n + q] = a * J[j, l, r, q]
                W[i * n + r, i * n + r] += 1.0
        _lu(W, piv)
        for r in range(n):
            for q in range(n):
                S[j, r, q] = 0.0
                T[j, r, q] = 0.0
            S[j, r, r] = -1.0
            T[j, r, r] = 1.0
        for q in range(n):
            # column q of W^-1 (1 x e_q): the stages' response to y_j
            for i in range(s):
                for r in range(n):
                    X[i * n + r] = 1.0 if r == q else 0.0
            _lu_solve(W, piv, X)
            for r in range(n):
                acc = 0.0
                for i in range(s):
                    bi = b[i]
                    for t in range(n):
                        acc += bi * J[j, i, r, t] * X[i * n + t]
                S[j, r, q] -= hj * acc
