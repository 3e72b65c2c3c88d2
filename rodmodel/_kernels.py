"""The equations of MODEL.md as relax kernels (numba, cache=True).

State per node: y = (r, d3, d1, F, M), 15 components.  Parameter array:
see `parameters.py` (chi, G, Gamma, rho, kappa_r, number of kinks, then
position and angle of each kink).

Omega is written M + (1/Gamma - 1)(M.d3) d3, which equals MODEL.md's form
on an orthonormal frame; with it the box scheme keeps M.d3 constant along a
leg to round-off for any Gamma.  Since (M.d3) d3 x d3 = 0, the twist term
changes d1' only.  Terms whose parameter is zero (Gamma = 1, rho = 1,
kappa_r = 0) are skipped, not multiplied by zero.
"""
import math

from numba import njit

from relax import jit

N_STATE = 15
N_LEFT = 9


@njit(cache=True, inline="always")
def _cross_add(J, k, r0, c0, a0, a1, a2, w):
    """J[k, r0:r0+3, c0:c0+3] += w [a]x, where [a]x b = a x b."""
    J[k, r0, c0 + 1] -= w * a2
    J[k, r0, c0 + 2] += w * a1
    J[k, r0 + 1, c0] += w * a2
    J[k, r0 + 1, c0 + 2] -= w * a0
    J[k, r0 + 2, c0] -= w * a1
    J[k, r0 + 2, c0 + 1] += w * a0


@njit(cache=True)
def rhs(s, y, p, f, J, want_jac):
    """y' = f(y) of MODEL.md at every row of y; J = df/dy when want_jac."""
    chi = p[0]
    G = p[1]
    c = 1.0 / p[2] - 1.0
    rm1 = p[3] - 1.0
    kap = chi * p[4]
    twist = c != 0.0
    aniso = rm1 != 0.0
    rot = kap != 0.0
    for k in range(y.shape[0]):
        rx, ry = y[k, 0], y[k, 1]
        t0, t1, t2 = y[k, 3], y[k, 4], y[k, 5]
        d0, d1, d2 = y[k, 6], y[k, 7], y[k, 8]
        F0, F1, F2 = y[k, 9], y[k, 10], y[k, 11]
        M0, M1, M2 = y[k, 12], y[k, 13], y[k, 14]
        # r' = d3
        f[k, 0] = t0
        f[k, 1] = t1
        f[k, 2] = t2
        # d3' = Omega x d3 = M x d3
        f[k, 3] = M1 * t2 - M2 * t1
        f[k, 4] = M2 * t0 - M0 * t2
        f[k, 5] = M0 * t1 - M1 * t0
        # d1' = Omega x d1 = M x d1 + c (M.d3) d3 x d1
        f[k, 6] = M1 * d2 - M2 * d1
        f[k, 7] = M2 * d0 - M0 * d2
        f[k, 8] = M0 * d1 - M1 * d0
        if twist:
            mu = M0 * t0 + M1 * t1 + M2 * t2
            w0 = t1 * d2 - t2 * d1
            w1 = t2 * d0 - t0 * d2
            w2 = t0 * d1 - t1 * d0
            f[k, 6] += c * mu * w0
            f[k, 7] += c * mu * w1
            f[k, 8] += c * mu * w2
        # F' = chi [v + (rho - 1) d3 (d3.v)] - G z,  v = z x r
        v0 = -ry
        v1 = rx
        f[k, 9] = chi * v0
        f[k, 10] = chi * v1
        f[k, 11] = -G
        if aniso:
            tv = t0 * v0 + t1 * v1
            a = chi * rm1 * tv
            f[k, 9] += a * t0
            f[k, 10] += a * t1
            f[k, 11] += a * t2
        # M' = -d3 x F + chi kappa_r d3 (d3.z)
        f[k, 12] = -(t1 * F2 - t2 * F1)
        f[k, 13] = -(t2 * F0 - t0 * F2)
        f[k, 14] = -(t0 * F1 - t1 * F0)
        if rot:
            f[k, 12] += kap * t0 * t2
            f[k, 13] += kap * t1 * t2
            f[k, 14] += kap * t2 * t2
        if not want_jac:
            continue
        for i in range(N_STATE):
            for q in range(N_STATE):
                J[k, i, q] = 0.0
        J[k, 0, 3] = 1.0
        J[k, 1, 4] = 1.0
        J[k, 2, 5] = 1.0
        _cross_add(J, k, 3, 3, M0, M1, M2, 1.0)
        _cross_add(J, k, 3, 12, t0, t1, t2, -1.0)
        _cross_add(J, k, 6, 6, M0, M1, M2, 1.0)
        _cross_add(J, k, 6, 12, d0, d1, d2, -1.0)
        if twist:
            _cross_add(J, k, 6, 6, t0, t1, t2, c * mu)
            _cross_add(J, k, 6, 3, d0, d1, d2, -c * mu)
            w = (w0, w1, w2)
            for i in range(3):
                J[k, 6 + i, 12] += c * w[i] * t0
                J[k, 6 + i, 13] += c * w[i] * t1
                J[k, 6 + i, 14] += c * w[i] * t2
                J[k, 6 + i, 3] += c * w[i] * M0
                J[k, 6 + i, 4] += c * w[i] * M1
                J[k, 6 + i, 5] += c * w[i] * M2
        J[k, 9, 1] = -chi
        J[k, 10, 0] = chi
        if aniso:
            a = chi * rm1
            tt = (t0, t1, t2)
            vv = (v0, v1, 0.0)
            for i in range(3):
                # d/dr of a d3 (d3 . z x r): d3.v = t0 (-ry) + t1 rx
                J[k, 9 + i, 0] += a * tt[i] * t1
                J[k, 9 + i, 1] -= a * tt[i] * t0
                for q in range(3):
                    J[k, 9 + i, 3 + q] += a * tt[i] * vv[q]
                J[k, 9 + i, 3 + i] += a * tv
        _cross_add(J, k, 12, 3, F0, F1, F2, 1.0)
        _cross_add(J, k, 12, 9, t0, t1, t2, -1.0)
        if rot:
            tt = (t0, t1, t2)
            for i in range(3):
                J[k, 12 + i, 3 + i] += kap * t2
                J[k, 12 + i, 5] += kap * tt[i]


@njit(cache=True)
def kink(i, ya, yb, p, E, Ja, Jb, want_jac):
    """Kink i: r, F, M continuous; the frame turns by the angle about d2."""
    a = p[6 + 2 * i + 1]
    ca = math.cos(a)
    sa = math.sin(a)
    for q in range(3):
        E[q] = yb[q] - ya[q]
        E[3 + q] = yb[3 + q] - (ca * ya[3 + q] + sa * ya[6 + q])
        E[6 + q] = yb[6 + q] - (-sa * ya[3 + q] + ca * ya[6 + q])
        E[9 + q] = yb[9 + q] - ya[9 + q]
        E[12 + q] = yb[12 + q] - ya[12 + q]
    if want_jac:
        for r in range(N_STATE):
            for q in range(N_STATE):
                Ja[r, q] = 0.0
                Jb[r, q] = 0.0
            Jb[r, r] = 1.0
        for q in range(3):
            Ja[q, q] = -1.0
            Ja[3 + q, 3 + q] = -ca
            Ja[3 + q, 6 + q] = -sa
            Ja[6 + q, 3 + q] = sa
            Ja[6 + q, 6 + q] = -ca
            Ja[9 + q, 9 + q] = -1.0
            Ja[12 + q, 12 + q] = -1.0


@njit(cache=True)
def clamp(y, p, E, J, want_jac):
    """Held end: r = 0, d3 = z, d1 = x."""
    for q in range(9):
        E[q] = y[q]
    E[5] -= 1.0
    E[6] -= 1.0
    if want_jac:
        for r in range(9):
            for q in range(N_STATE):
                J[r, q] = 0.0
            J[r, r] = 1.0


@njit(cache=True)
def free_end(y, p, E, J, want_jac):
    """Free end: F = 0, M = 0."""
    for q in range(6):
        E[q] = y[9 + q]
    if want_jac:
        for r in range(6):
            for q in range(N_STATE):
                J[r, q] = 0.0
            J[r, 9 + r] = 1.0


jit.register(__name__)  # (below the last kernel: it locks their cache)
