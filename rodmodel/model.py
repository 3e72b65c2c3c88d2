"""The kinked rod as a relax problem: mesh, rest state, observables."""
import math

import numpy as np
from numpy.polynomial import polynomial as _poly

from relax import BVProblem, Mesh, make_system

from . import _kernels
from .parameters import KINK0, NKINKS, _rest_frames

def _breaks(p):
    """Segment ends [0, kink positions..., 1] from the parameter array."""
    nk = int(p[NKINKS])
    return np.concatenate([[0.0], p[KINK0:KINK0 + 2 * nk:2], [1.0]])


def _angles(p):
    """The kink angles: only the kink kernel reads them."""
    nk = int(p[NKINKS])
    return range(KINK0 + 1, KINK0 + 2 * nk, 2)


def _n_params(p):
    """(chi, G, Gamma, rho, kappa_r, number of kinks) and two per kink."""
    return KINK0 + 2 * int(p[NKINKS]) if len(p) > NKINKS else KINK0


ROD = BVProblem(n=_kernels.N_STATE, n_left=_kernels.N_LEFT, rhs=_kernels.rhs,
                interface=_kernels.kink, left=_kernels.clamp, right=_kernels.free_end,
                name="kinked rod", breaks=_breaks, boundary_only=_angles,
                n_params=_n_params)

OBSERVABLES = ("z_end", "x_end", "y_end", "twist_held", "twist_free", "moment_held",
               "r_perp_max")


def rod_mesh(params, nodes):
    """A mesh with spacing about 1/nodes and a doubled node at every kink."""
    return Mesh.uniform(params.breaks, nodes)


def rod_system(params, mesh, scheme="box"):
    """The discretization of the rod on `mesh` by `scheme` (box, gauss2, gauss3)."""
    return make_system(ROD, mesh, scheme)


def carried(p, mesh, Y, scheme, to):
    """Starting guesses on the mesh `to` (same segments) for the state Y on
    `mesh` (by `scheme`, at the parameter array p), for Newton to try in
    turn: the scheme's own interpolant (`relax.System.transfer`: of order
    s + 1 between the nodes for gauss schemes, where the linear one is of
    order 2), then the linear one.  Where the mesh does not resolve the
    state its collocation polynomials can swing between the nodes
    (gauss3/42 at chi 1e5 with kappa_r 0.01, 1.5 off the linear
    interpolant in d1): Newton then failed from them and converged from
    the linear one."""
    if to is mesh:
        return (Y,)
    linear = mesh.transfer(Y, to)
    if scheme == "box":
        return (linear,)
    return make_system(ROD, mesh, scheme).transfer(Y, p, to), linear


def rest_state(params, mesh):
    """The undeformed rod (the exact solution at chi = 0), shape (M, 15)."""
    Y = np.zeros((mesh.nodes, _kernels.N_STATE))
    r0 = np.zeros(3)
    for (t, d), sl in zip(_rest_frames(params.kinks), mesh.segment_nodes):
        s = mesh.s[sl]
        Y[sl, 0:3] = r0 + np.outer(s - s[0], t)
        Y[sl, 3:6] = t
        Y[sl, 6:9] = d
        r0 = Y[sl, 0:3][-1]
    return Y


def _leg_mean(s, q, dq=None, d2q=None):
    """Arclength mean of q over one leg from its node values, and when its
    first two derivatives are given, by the two-point Hermite rule of
    each interval (h/2 (q_a + q_b) + h^2/10 (q'_a - q'_b) + h^3/120
    (q''_a + q''_b), exact for quintics): sixth order, so that the mean is
    as accurate as the node values of the sixth-order scheme, where the
    trapezoid rule alone would be second order."""
    h = np.diff(s)
    total = np.sum(0.5 * h * (q[1:] + q[:-1]))
    if dq is not None:
        total += np.sum(h * h / 10.0 * (dq[:-1] - dq[1:]) + h ** 3 / 120.0 * (d2q[:-1] + d2q[1:]))
    return float(total / (s[-1] - s[0]))


def _dot(a, b):
    return np.einsum("ij,ij->i", a, b)


def _twist_moment_derivatives(params, mesh, Y):
    """(M.d3)' and (M.d3)'' at the nodes, from y' = f(y) and its
    derivative along the solution (MODEL.md's equations; no explicit s)."""
    f = np.empty_like(Y)
    _kernels.rhs(mesh.s, Y, params.as_array(), f, np.empty((0, 15, 15)), False)
    d3, F, M = Y[:, 3:6], Y[:, 9:12], Y[:, 12:15]
    d3p, Fp, Mp = f[:, 3:6], f[:, 9:12], f[:, 12:15]
    kap = params.chi * params.kappa_r
    # d3' = M x d3 for every Gamma (the twist part of Omega is along d3);
    # M' = -d3 x F + kap d3 (d3.z)
    d3pp = np.cross(Mp, d3) + np.cross(M, d3p)
    Mpp = -(np.cross(d3p, F) + np.cross(d3, Fp)) + kap * (d3p * d3[:, 2:3] + d3 * d3p[:, 2:3])
    mup = _dot(Mp, d3) + _dot(M, d3p)
    mupp = _dot(Mpp, d3) + 2.0 * _dot(Mp, d3p) + _dot(M, d3pp)
    return mup, mupp


def _quintic(h, v0, v1, d0, d1, c0, c1):
    """Coefficients (low first, in t = (s - s0)/h on [0, 1]) of the quintic
    with the given values, first and second derivatives (in s) at both ends."""
    return _HERMITE5_INV @ np.array([v0, h * d0, h * h * c0, v1, h * d1, h * h * c1])


# rows: p(0), p'(0), p''(0), p(1), p'(1), p''(1) of t^k, k = 0..5
_HERMITE5_INV = np.linalg.inv(np.array([
    [1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
    [1, 1, 1, 1, 1, 1], [0, 1, 2, 3, 4, 5], [0, 0, 2, 6, 12, 20]], float))
_DEG10 = np.arange(1.0, 11.0)


def _r_perp_max(mesh, Y):
    """Largest distance from the axis: the largest node value, improved in
    the intervals beside that node by the quintic Hermite interpolant of
    x and y (r' = d3 and r'' = d3' = M x d3 from the state), whose maximum
    is as accurate as the sixth-order node values; the node maximum alone
    is second order where the largest distance is reached between nodes."""
    rp2 = Y[:, 0] ** 2 + Y[:, 1] ** 2
    j = int(np.argmax(rp2))
    best = rp2[j]
    s, M = mesh.s, len(mesh.s)
    near = {j}
    for k in (j - 1, j + 1):  # the other copy of a doubled node
        if 0 <= k < M and s[k] == s[j]:
            near.add(k)
    intervals = {(a, a + 1) for k in near for a in (k - 1, k)
                 if 0 <= a and a + 1 < M and s[a + 1] > s[a]}
    for a, b in intervals:
        h = s[b] - s[a]
        Ma, Mb, ta, tb = Y[a, 12:15], Y[b, 12:15], Y[a, 3:6], Y[b, 3:6]
        d2 = ((Ma[1] * ta[2] - Ma[2] * ta[1], Ma[2] * ta[0] - Ma[0] * ta[2]),
              (Mb[1] * tb[2] - Mb[2] * tb[1], Mb[2] * tb[0] - Mb[0] * tb[2]))
        x = _quintic(h, Y[a, 0], Y[b, 0], Y[a, 3], Y[b, 3], d2[0][0], d2[1][0])
        y = _quintic(h, Y[a, 1], Y[b, 1], Y[a, 4], Y[b, 4], d2[0][1], d2[1][1])
        P = np.convolve(x, x) + np.convolve(y, y)  # low order first
        dP = P[1:] * _DEG10
        for t in np.roots(dP[::-1]):
            if abs(t.imag) < 1e-12 and 0.0 < t.real < 1.0:
                best = max(best, float(_poly.polyval(t.real, P)))
    return math.sqrt(best)


def observables(params, mesh, Y):
    """The observables of MODEL.md from a state on `mesh`.

    `twist_held` and `moment_held` are arclength means over the held leg
    (s < first kink), `twist_free` over the free leg (after the last kink):
    with kappa_r = 0 these quantities are constant on each leg, so the mean
    is the value (the trapezoid rule gives it), and with kappa_r > 0 it is
    the leg average, by a sixth-order rule (`_leg_mean`).
    """
    mu = _dot(Y[:, 12:15], Y[:, 3:6])
    held, free = mesh.segment_nodes[0], mesh.segment_nodes[-1]
    if params.kappa_r != 0.0 and params.chi != 0.0:
        mup, mupp = _twist_moment_derivatives(params, mesh, Y)
        m_held = _leg_mean(mesh.s[held], mu[held], mup[held], mupp[held])
        m_free = _leg_mean(mesh.s[free], mu[free], mup[free], mupp[free])
    else:
        m_held = _leg_mean(mesh.s[held], mu[held])
        m_free = _leg_mean(mesh.s[free], mu[free])
    return dict(
        z_end=float(Y[-1, 2]), x_end=float(Y[-1, 0]), y_end=float(Y[-1, 1]),
        twist_held=m_held / params.Gamma, twist_free=m_free / params.Gamma,
        moment_held=m_held,
        r_perp_max=_r_perp_max(mesh, Y),
    )
