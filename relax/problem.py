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

A kernel writes every entry of J, zeros included: the engine reuses its
buffers and does not clear them.  `relax.check_jacobians` compares each
Jacobian with central differences of its kernel (and shows an entry left
unwritten).
"""
from dataclasses import dataclass

import numpy as np

from . import _box
from ._check import integer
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
    boundary_only : callable, optional
        ``boundary_only(p)``: indices of the parameters that only the
        interface and end kernels read (not `rhs`, not `breaks`), such as
        the angle of a kink.  A derivative in one of them needs those
        kernels alone (`System.edges`), not the whole discretization.
    n_params : int or callable, optional
        How many parameters the kernels read (or ``n_params(p)``, when that
        depends on p): a shorter p is refused before a kernel reads past
        its end, which compiled code does not check.
    """
    n: int
    n_left: int
    rhs: object
    interface: object
    left: object
    right: object
    name: str = "problem"
    breaks: object = None
    boundary_only: object = None
    n_params: object = None

    def __post_init__(self):
        object.__setattr__(self, "n", integer("n", self.n, 1))
        if self.n_params is not None and not callable(self.n_params):
            object.__setattr__(self, "n_params", integer("n_params", self.n_params, 0))
        object.__setattr__(self, "n_left", integer("n_left", self.n_left, 0))
        if self.n_left > self.n:
            raise ValueError(f"n_left = {self.n_left!r} is out of range: allowed "
                             f"0 <= n_left <= n = {self.n}")

    def check_state(self, Y, nodes):
        """Y as a contiguous float array, or ValueError where it is not
        (nodes, n): the compiled kernels index it without bounds checks (a
        state one node short read past its end)."""
        Y = np.ascontiguousarray(Y, dtype=float)
        if Y.shape != (nodes, self.n):
            raise ValueError(f"the state has shape {Y.shape}: allowed (nodes, unknowns) = "
                             f"({nodes}, {self.n}) on this mesh")
        return Y

    def check_params(self, p):
        """p as a contiguous float array, or ValueError where it is shorter
        than `n_params` says the kernels read."""
        p = np.ascontiguousarray(p, dtype=float)
        need = self.n_params
        if need is not None:
            need = need(p) if callable(need) else need
            if p.ndim != 1 or len(p) < need:
                raise ValueError(f"the parameters p have shape {p.shape}: allowed at least "
                                 f"({need},), what the kernels of {self.name} read")
        return p

    def reads_only_edges(self, p, i):
        """Whether parameter i reaches only the interface and end kernels."""
        return self.boundary_only is not None and int(i) in set(self.boundary_only(p))


def nodes_at(problem, mesh, p):
    """Node positions and pair widths of `mesh` with its breaks where the
    parameters put them (for problems whose interface positions move)."""
    if problem.breaks is not None:
        b = problem.breaks(p)
        if not np.array_equal(b, mesh.breaks):
            return mesh.at(b)
    return mesh.s, mesh.h


class ChunkError(RuntimeError):
    """A chunk of pairs could not be formed (e.g. the stage equations of a
    collocation interval did not converge): the residual is not defined."""


class System:
    """What every discretization offers the engine: `residual`, `linearize`
    and `stream` of the node values.

    A scheme supplies `_prepare(Y, p)` (per-call setup; returns the pair
    widths), `_ranges(want_jac)` (the chunks of pairs it works in) and
    `_chunk(Y, p, h, a, b, E, S, T, want_jac)`, which writes the rows of
    pairs a..b-1 into E[a:b] and their blocks into S, T (indexed from a);
    the conditions at the ends and across the doubled nodes are added here,
    whatever the scheme.
    """

    @property
    def size(self):
        return self.n * self.M

    def _state(self, Y):
        return self.problem.check_state(Y, self.M)

    def _params(self, p):
        return self.problem.check_params(p)

    @small_pages
    def residual(self, Y, p):
        """Residual vector (n*M,) in staircase row order."""
        return self._fill(self._state(Y), self._params(p), False)[0]

    def reset(self):
        """Forget what the last calls left to start the next from (a Gauss
        system's stages and W): the next call is as on a fresh system.
        For a caller that moves far from the last state, where a warm start
        from it can fail that a cold one would not."""
        self._failed()

    def transfer(self, Y, p, other):
        """Node values Y on this mesh carried onto the mesh `other` (same
        segments) by the scheme's own interpolant: a starting guess there.
        The box scheme's is linear between nodes (`Mesh.transfer`)."""
        return self.mesh.transfer(Y, other)

    @small_pages
    def linearize(self, Y, p, reuse=False):
        """Residual and staircase blocks ``(R, Lb, S, T, Rb)``.

        With `reuse`, S and T are the system's own buffers, overwritten by
        the next ``linearize(..., reuse=True)``: for a caller (Newton) that
        is done with one Jacobian before it asks for the next, and may then
        factor it in place.  Otherwise they are new arrays.
        """
        return self._fill(self._state(Y), self._params(p), True, reuse)

    def stream(self, Y, p):
        """The linearization a chunk of pairs at a time, for solvers that
        never hold the whole Jacobian (see `relax.stream`).

        A generator: it first yields ``(R, Lb, Rb)``, R with its end rows
        filled and its pair rows still to come, then ``(a, b, S, T)`` for
        every chunk of pairs in order, once R's rows of pairs a..b-1 are
        filled; S and T, shape (b - a, n, n), are buffers that the next
        chunk overwrites.  Raises ChunkError where `linearize` would give
        a residual of nans.
        """
        Y, p = self._state(Y), self._params(p)
        R, E, Lb, Rb = self._ends(Y, p, True)
        h = self._prepare(Y, p)
        yield R, Lb, Rb
        ranges = self._ranges(True)
        C = max(b - a for a, b in ranges)
        if getattr(self, "_STc", None) is None or self._STc[0].shape[0] < C:
            self._STc = (np.empty((C, self.n, self.n)), np.empty((C, self.n, self.n)))
        try:
            for a, b in ranges:
                S, T = self._STc[0][:b - a], self._STc[1][:b - a]
                self._chunk(Y, p, h, a, b, E, S, T, True)
                self._interfaces(Y, p, E, S, T, a, b, True)
                yield a, b, S, T
        except ChunkError:
            self._failed()
            raise
        self._finish(Y, True)

    def edges(self, Y, p):
        """The rows that the end and interface kernels write, with their
        blocks: ``(El, Lb, Er, Rb, [(j, E_j, S_j, T_j), ...])``, one entry
        per doubled node j (pair j), and nothing of the scheme's own pairs.
        What a change of a `BVProblem.boundary_only` parameter changes."""
        pb, nl, n = self.problem, self.n_left, self.n
        Y, p = self._state(Y), self._params(p)
        El, Lb = np.empty(nl), np.empty((nl, n))
        Er, Rb = np.empty(n - nl), np.empty((n - nl, n))
        pb.left(Y[0], p, El, Lb, True)
        pb.right(Y[-1], p, Er, Rb, True)
        pairs = []
        for i, j in enumerate(self.mesh.interfaces):
            E, S, T = np.empty(n), np.empty((n, n)), np.empty((n, n))
            pb.interface(i, Y[j], Y[j + 1], p, E, S, T, True)
            pairs.append((j, E, S, T))
        return El, Lb, Er, Rb, pairs

    def with_edges(self, R, Y, p):
        """R with the rows of the end and interface kernels made again at p:
        the residual at p when only `BVProblem.boundary_only` parameters
        changed since R was made."""
        nl, n = self.n_left, self.n
        El, _, Er, _, pairs = self.edges(Y, p)
        out = np.array(R, dtype=float)
        out[:nl] = El
        out[len(out) - (n - nl):] = Er
        for j, E, _, _ in pairs:
            out[nl + n * j:nl + n * (j + 1)] = E
        return out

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

    def _nodes(self, p):
        """`nodes_at` for this mesh, kept for the last parameters: Newton
        asks for it several times per iteration at one p, and the
        problem's breaks(p) with the comparison cost a tenth of a fill on
        a coarse mesh."""
        key = np.asarray(p, dtype=float).tobytes()
        if key != getattr(self, "_nodes_key", None):
            self._nodes_val = nodes_at(self.problem, self.mesh, p)
            self._nodes_key = key
        return self._nodes_val

    def _ends(self, Y, p, want_jac):
        pb, nl, n, M = self.problem, self.n_left, self.n, self.M
        R = np.empty(n * M)
        E = R[nl:nl + n * (M - 1)].reshape(M - 1, n)
        Lb = np.empty((nl, n))
        Rb = np.empty((n - nl, n))
        pb.left(Y[0], p, R[:nl], Lb, want_jac)
        pb.right(Y[-1], p, R[nl + n * (M - 1):], Rb, want_jac)
        return R, E, Lb, Rb

    def _interfaces(self, Y, p, E, S, T, a, b, want_jac):
        """Conditions across the doubled nodes among pairs a..b-1 (S, T
        indexed from a), over what the scheme wrote there."""
        for i, j in enumerate(self.mesh.interfaces):
            if a <= j < b:
                if want_jac:
                    self.problem.interface(i, Y[j], Y[j + 1], p, E[j], S[j - a], T[j - a], True)
                else:
                    d = np.empty((self.n, self.n))
                    self.problem.interface(i, Y[j], Y[j + 1], p, E[j], d, d, False)

    def _fill(self, Y, p, want_jac, reuse=False):
        n = self.n
        R, E, Lb, Rb = self._ends(Y, p, want_jac)
        S, T = self._blocks(reuse) if want_jac else (np.empty((0, n, n)),) * 2
        h = self._prepare(Y, p)
        try:
            for a, b in self._ranges(want_jac):
                Sa, Ta = (S[a:b], T[a:b]) if want_jac else (S, T)
                self._chunk(Y, p, h, a, b, E, Sa, Ta, want_jac)
                self._interfaces(Y, p, E, Sa, Ta, a, b, want_jac)
        except ChunkError:
            self._failed()
            R[:] = np.nan
            if want_jac:
                S[:] = np.nan
                T[:] = np.nan
            return R, Lb, S, T, Rb
        self._finish(Y, want_jac)
        return R, Lb, S, T, Rb

    def _failed(self):
        pass

    def _finish(self, Y, want_jac):
        pass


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

    def _prepare(self, Y, p):
        s, h = self._nodes(p)
        _box.midpoints(s, Y, self._sm, self._Ym)
        return h

    def _ranges(self, want_jac):
        # df/dy a chunk at a time, turned into S and T while it is in cache:
        # at 1e5 nodes the blocks are 360 MB, and a whole-mesh array of df/dy
        # would be one more pass through memory; without it, one call
        M1 = self.M - 1
        step = BOX_CHUNK if want_jac else M1
        return [(a, min(a + step, M1)) for a in range(0, M1, step)]

    def _chunk(self, Y, p, h, a, b, E, S, T, want_jac):
        J = self._Jc[:b - a] if want_jac else self._noJ
        self.problem.rhs(self._sm[a:b], self._Ym[a:b], p, self._f[a:b], J, want_jac)
        _box.box_pairs(h[a:b], Y[a:b + 1], self._f[a:b], J, E[a:b], S, T, want_jac)


SCHEMES = ("box", "gauss2", "gauss3", "gauss4")


def make_system(problem, mesh, scheme="box"):
    """The discretization of `problem` on `mesh` by `scheme`: ``box``
    (implicit midpoint, order 2), ``gauss2`` (order 4), ``gauss3`` (order 6)
    or ``gauss4`` (order 8, AUTO-07p's default collocation)."""
    if scheme == "box":
        return BoxSystem(problem, mesh)
    if scheme in SCHEMES:
        from .gauss import GaussSystem
        return GaussSystem(problem, mesh, int(scheme[-1]))
    raise ValueError(f"scheme = {scheme!r} is not one of {SCHEMES}")
