"""Numba kernel of the box (implicit midpoint) difference equations."""
from numba import njit


@njit(cache=True)
def midpoints(s, Y, sm, Ym):
    """Midpoint of every pair: sm[j] = (s_j + s_{j+1})/2, same for Y."""
    M1, n = Ym.shape
    for j in range(M1):
        sm[j] = 0.5 * (s[j] + s[j + 1])
        for i in range(n):
            Ym[j, i] = 0.5 * (Y[j, i] + Y[j + 1, i])


@njit(cache=True)
def box_pairs(h, Y, f, J, E, S, T, want_jac):
    """E_j = y_{j+1} - y_j - h_j f(y_mid); S_j, T_j = -/+ I - h_j/2 df/dy.

    h : (M-1,) widths; f : (M-1, n) and J : (M-1, n, n) at the midpoints;
    E : (M-1, n) written; S, T : (M-1, n, n) written when `want_jac`.
    """
    M1, n = f.shape
    for j in range(M1):
        hj = h[j]
        for i in range(n):
            E[j, i] = Y[j + 1, i] - Y[j, i] - hj * f[j, i]
        if want_jac:
            for i in range(n):
                for q in range(n):
                    a = -0.5 * hj * J[j, i, q]
                    S[j, i, q] = a
                    T[j, i, q] = a
                S[j, i, i] -= 1.0
                T[j, i, i] += 1.0
