"""A boundary-value problem as numba kernels, and its box discretization.

The engine knows a problem only through four compiled kernels; parameters
reach them as one float array, so one compilation serves every value.

``rhs(s, y, p, f, J, want_jac)``
    y' = f(s, y) at m points: s (m,), y (m, n); writes f (m, n) and, when
    `want_jac`, J (m, n, n) = df/dy.
``interface(i, ya, yb, p, E, Ja, Jb, want_jac)``
    n conditions across doubled node i between ya (before) and yb (after);
    writes E (n,), Ja, Jb (n, n).
``left(y, p, E, J, want_jac)`` and ``right(y, p, E, J, want_jac)``
    The n_left (n - n_left) end conditions and their Jacobians.
"""
from dataclasses import dataclass

import numpy as np

from . import _box
from ._memory import small_pages


@dataclass(frozen=True)
class BVProblem:
    """Kernels and sizes of a two-point boundary-value problem with interfaces.

    Parameters
    ----------
    n : int
        Unknowns per node.
    n_left : int
        Number of conditions at the left end (``n - n_left`` at the right).
    rhs, interface, left, right : numba dispatchers
        The kernels described in the module docstring.
    name : str
        For messages.
    breaks : callable, optional
        ``breaks(p)``: segment ends as a function of the parameters, when
        interface positions are parameters (the mesh then moves with them).
    """
    n: int
    n_left: int
    rhs: object
    interface: object
    left: object
    right: object
    name: str = "problem"
    breaks: object = None


def nodes_at(problem, mesh, p):
    """Node positions and pair widths of `mesh` with its breaks where the
    parameters put them (for problems whose interface positions move)."""
    if problem.breaks is not None:
        b = problem.breaks(p)
        if not np.array_equal(b, mesh.breaks):
            return mesh.at(b)
    return mesh.s, mesh.h


def ends_and_interfaces(problem, mesh, Y, p, R, Lb, S, T, Rb, want_jac):
    """The end conditions and the conditions across the doubled nodes, into
    their rows of R (and blocks), whatever the scheme of the intervals."""
    nl, n, M = problem.n_left, problem.n, mesh.nodes
    E = R[nl:nl + n * (M - 1)].reshape(M - 1, n)
    problem.left(Y[0], p, R[:nl], Lb, want_jac)
    problem.right(Y[-1], p, R[nl + n * (M - 1):], Rb, want_jac)
    dummy = np.empty((n, n))
    for i, j in enumerate(mesh.interfaces):
        if want_jac:
            problem.interface(i, Y[j], Y[j + 1], p, E[j], S[j], T[j], True)
        else:
            problem.interface(i, Y[j], Y[j + 1], p, E[j], dummy, dummy, False)


class System:
    """What every discretization offers the engine: `residual` and
    `linearize` of the node values, assembled by its `_fill`."""

    @property
    def size(self):
        return self.n * self.M

    @small_pages
    def residual(self, Y, p):
        """Residual vector (n*M,) in staircase row order."""
        return self._fill(np.ascontiguousarray(Y, dtype=float), p, False)[0]

    @small_pages
    def linearize(self, Y, p, reuse=False):
        """Residual and staircase blocks ``(R, Lb, S, T, Rb)``.

        With `reuse`, S and T are the system's own buffers, overwritten by
        the next ``linearize(..., reuse=True)``: for a caller (Newton) that
        is done with one Jacobian before it asks for the next, and may then
        factor it in place.  Otherwise they are new arrays.
        """
        return self._fill(np.ascontiguousarray(Y, dtype=float), p, True, reuse)

    @property
    def workspace(self):
        """Factor arrays for solvers that factor this system's Jacobians one
        at a time (Newton), kept with the system like its blocks."""
        if getattr(self, "_workspace", None) is None:
            from .staircase import Workspace
            self._workspace = Workspace()
        return self._workspace

    def _blocks(self, reuse):
        M, n = self.M, self.n
        if not reuse:
            return np.empty((M - 1, n, n)), np.empty((M - 1, n, n))
        if getattr(self, "_ST", None) is None:
            self._ST = (np.empty((M - 1, n, n)), np.empty((M - 1, n, n)))
        return self._ST


BOX_CHUNK = 256  # intervals per rhs call when the Jacobian is wanted (15x15: 460 kB)


class BoxSystem(System):
    """The box (implicit midpoint) scheme of a `BVProblem` on a `Mesh`.

    Residual rows come in staircase order: n_left left conditions, n rows per
    pair (interval or doubled node), n - n_left right conditions.
    """

    order = 2

    def __init__(self, problem, mesh):
        self.problem = problem
        self.mesh = mesh
        n, M = problem.n, mesh.nodes
        self.n, self.n_left, self.M = n, problem.n_left, M
        self._sm = np.empty(M - 1)
        self._Ym = np.empty((M - 1, n))
        self._f = np.empty((M - 1, n))
        self._noJ = np.empty((0, n, n))
        self._Jc = np.empty((min(BOX_CHUNK, M - 1), n, n))

    def _fill(self, Y, p, want_jac, reuse=False):
        pb, nl, n, M = self.problem, self.n_left, self.n, self.M
        R = np.empty(n * M)
        E = R[nl:nl + n * (M - 1)].reshape(M - 1, n)
        Lb = np.empty((nl, n))
        Rb = np.empty((n - nl, n))
        s, h = nodes_at(pb, self.mesh, p)
        _box.midpoints(s, Y, self._sm, self._Ym)
        if want_jac:
            S, T = self._blocks(reuse)
            # df/dy a chunk at a time, turned into S and T while it is in
            # cache: at 1e5 nodes the blocks are 360 MB, and a whole-mesh
            # Jacobian array would be one more pass through memory
            Jc = self._Jc
            for a in range(0, M - 1, BOX_CHUNK):
                b = min(a + BOX_CHUNK, M - 1)
                J = Jc[:b - a]
                pb.rhs(self._sm[a:b], self._Ym[a:b], p, self._f[a:b], J, True)
                _box.box_pairs(h[a:b], Y[a:b + 1], self._f[a:b], J, E[a:b], S[a:b], T[a:b],
                               True)
        else:
            S = T = self._noJ
            pb.rhs(self._sm, self._Ym, p, self._f, S, False)
            _box.box_pairs(h, Y, self._f, S, E, S, T, False)
        ends_and_interfaces(pb, self.mesh, Y, p, R, Lb, S, T, Rb, want_jac)
        return R, Lb, S, T, Rb


SCHEMES = ("box", "gauss2", "gauss3")


def make_system(problem, mesh, scheme="box"):
    """The discretization of `problem` on `mesh` by `scheme`: ``box``
    (implicit midpoint, order 2), ``gauss2`` (order 4) or ``gauss3`` (order 6)."""
    if scheme == "box":
        return BoxSystem(problem, mesh)
    if scheme in ("gauss2", "gauss3"):
        from .gauss import GaussSystem
        return GaussSystem(problem, mesh, int(scheme[-1]))
    raise ValueError(f"scheme = {scheme!r} is not one of {SCHEMES}")
