"""The kinked rod as a relax problem: mesh, rest state, observables."""
import numpy as np

from relax import BVProblem, Mesh, make_system

from . import _kernels
from .parameters import KINK0, NKINKS, _rest_frames

def _breaks(p):
    """Segment ends [0, kink positions..., 1] from the parameter array."""
    nk = int(p[NKINKS])
    return np.concatenate([[0.0], p[KINK0:KINK0 + 2 * nk:2], [1.0]])


ROD = BVProblem(n=_kernels.N_STATE, n_left=_kernels.N_LEFT, rhs=_kernels.rhs,
                interface=_kernels.kink, left=_kernels.clamp, right=_kernels.free_end,
                name="kinked rod", breaks=_breaks)

OBSERVABLES = ("z_end", "x_end", "y_end", "twist_held", "twist_free", "moment_held",
               "r_perp_max")


def rod_mesh(params, nodes):
    """A mesh with spacing about 1/nodes and a doubled node at every kink."""
    return Mesh.uniform(params.breaks, nodes)


def rod_system(params, mesh, scheme="box"):
    """The discretization of the rod on `mesh` by `scheme` (box, gauss2, gauss3)."""
    return make_system(ROD, mesh, scheme)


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


def _leg_mean(s, q):
    L = s[-1] - s[0]
    return float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(s)) / L)


def observables(params, mesh, Y):
    """The observables of MODEL.md from a state on `mesh`.

    `twist_held` and `moment_held` are arclength means over the held leg
    (s < first kink), `twist_free` over the free leg (after the last kink):
    with kappa_r = 0 these quantities are constant on each leg, so the mean
    is the value, and with kappa_r > 0 it is the leg average.
    """
    mu = np.einsum("ij,ij->i", Y[:, 12:15], Y[:, 3:6])
    held, free = mesh.segment_nodes[0], mesh.segment_nodes[-1]
    m_held = _leg_mean(mesh.s[held], mu[held])
    m_free = _leg_mean(mesh.s[free], mu[free])
    return dict(
        z_end=float(Y[-1, 2]), x_end=float(Y[-1, 0]), y_end=float(Y[-1, 1]),
        twist_held=m_held / params.Gamma, twist_free=m_free / params.Gamma,
        moment_held=m_held,
        r_perp_max=float(np.max(np.hypot(Y[:, 0], Y[:, 1]))),
    )
