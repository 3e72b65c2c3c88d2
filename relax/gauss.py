"""Gauss-Legendre collocation (implicit Runge-Kutta of order 2s) as a system.

`GaussSystem` has the interface of `BoxSystem` (residual and staircase
blocks of the node values only): the stage values of every interval are
solved for inside the interval (simplified Newton to round-off, warm-started
from the last call) and condensed out, so each interval is still one block relation
between its two end nodes and the same staircase solve serves every scheme.
Gauss methods keep quadratic invariants exactly, like the box scheme (which
is the one-stage Gauss method).
"""
import numpy as np

from . import _gauss
from .layout import WLayout
from .problem import ChunkError, System

TABLEAUS = {}
SPLITS = {}
# WLayout is a pure function of (pattern, s) and took about 0.5 ms to build,
# a seventh of a coarse gauss3 solve, paid by every new system (every single
# solve).  Shared, so never modified in place; a problem has a few patterns
# (one per set of terms switched on), so the dict stays small.
LAYOUTS = {}
# sampled df/dy patterns by (problem, mesh ends, p): see `_sample_pattern`
PATTERNS = {}


def layout(pattern, s):
    """The (shared) `WLayout` of a df/dy pattern for s stages."""
    pattern = np.asarray(pattern, dtype=bool)
    key = (pattern.shape, pattern.tobytes(), int(s))
    if key not in LAYOUTS:
        LAYOUTS[key] = WLayout(pattern, s)
    return LAYOUTS[key]


def tableau(s):
    """Gauss-Legendre nodes c, matrix A and weights b of s stages."""
    if s not in TABLEAUS:
        x, w = np.polynomial.legendre.leggauss(s)
        c = 0.5 * (x + 1.0)
        b = 0.5 * w
        # a_il = int_0^{c_i} L_l(t) dt, L_l the Lagrange basis on the nodes c
        A = np.empty((s, s))
        for l in range(s):
            others = np.delete(c, l)
            coef = np.atleast_1d(np.poly(others)) / np.prod(c[l] - others)
            prim = np.polyint(coef)
            A[:, l] = np.polyval(prim, c) - np.polyval(prim, 0.0)
        TABLEAUS[s] = (c, A, b)
    return TABLEAUS[s]


def split(s):
    """A = V diag(lam) V^-1 for the s-stage tableau, one eigenvalue of each
    conjugate pair kept: lam (nr,), the rows of V^-1 (nr, s) and the columns
    of V (s, nr), a complex pair's doubled (its partner adds the conjugate)."""
    if s in SPLITS:
        return SPLITS[s]
    A = tableau(s)[1]
    ev, vecs = np.linalg.eig(A)
    lam, cols = [], []
    for k in range(s):
        if ev[k].imag < -1e-14:
            continue
        v = vecs[:, k]
        if abs(ev[k].imag) <= 1e-14:
            lam.append(complex(ev[k].real))
            cols.append([v.real / np.linalg.norm(v.real)])
        else:
            lam.append(ev[k])
            cols.append([v, v.conj()])
    V = np.column_stack([c for pair in cols for c in pair]).astype(complex)
    Vinv = np.linalg.inv(V)
    first = np.cumsum([0] + [len(pair) for pair in cols])[:-1]
    Vl = np.ascontiguousarray(Vinv[first])
    Vr = np.ascontiguousarray(np.column_stack([V[:, i] * len(pair)
                                               for i, pair in zip(first, cols)]))
    SPLITS[s] = (np.array(lam, complex), Vl, Vr)
    return SPLITS[s]


class StageError(ChunkError):
    """The stage equations of an interval did not converge."""


# A stage correction below this that no longer contracts is round-off.
STAGE_FLOOR = 1e-12
# Intervals handled per kernel call: bounds the stage Jacobians (s n^2 per
# interval) and W's ((s n)^2) held at once, whatever the mesh size.
CHUNK = 256
# W stays factored between calls (for chord steps) only while it fits here;
# beyond, each call factors it afresh per chunk.
W_CACHE_BYTES = 64 * 2 ** 20


class GaussSystem(System):
    """The s-stage Gauss collocation scheme of a `BVProblem` on a `Mesh`.

    Residual rows come in staircase order, as for `BoxSystem`.
    """

    def __init__(self, problem, mesh, stages=3, stage_tol=1e-14, max_stage_iter=25,
                 chunk=CHUNK):
        self.problem = problem
        self.mesh = mesh
        self.stages = int(stages)
        self.order = 2 * self.stages
        n, M = problem.n, mesh.nodes
        self.n, self.n_left, self.M = n, problem.n_left, M
        self.c, self.A, self.b = tableau(self.stages)
        self.active = mesh.h > 0
        self.stage_tol = stage_tol
        self.max_stage_iter = max_stage_iter
        s = self.stages
        sn = s * n
        self.chunk = int(max(1, min(chunk, M - 1)))
        C = self.chunk
        self._sp = np.empty((M - 1, s))
        self._sp_of = None
        self._F = np.empty((C, s, n))
        self._J = np.empty((C, s, n, n))
        self._Ys = None
        self._Ykey = None
        self._lin = None  # (Y, p bytes) of a linearization whose stages, f, J and W are kept
        self._cache_w = (M - 1) * sn * sn * 8 <= W_CACHE_BYTES
        W = M - 1 if self._cache_w else C
        self._Wlu = np.empty((W, sn, sn))
        self._piv = np.empty((W, sn), np.int64)
        self._have_lu = False
        self._lam, self._Vl, self._Vr = split(self.stages)
        self._Mlu = np.empty((C, len(self._lam), n, n), complex)
        self._Mpiv = np.empty((C, len(self._lam), n), np.int64)
        self._pattern = None
        self._relaid = False

    def _sample_pattern(self, p):
        """Where df/dy may be nonzero at these parameters: J at random
        states (an entry zero at all of them is taken as structural; the
        kernels check every W as it is built, and `_widen` the layout where
        one is not)."""
        s0, s1 = float(self.mesh.s[0]), float(self.mesh.s[-1])
        # a pure function of these (a fixed seed), and 0.2 ms, a fifteenth
        # of a coarse solve, that every new system (every single solve) paid
        key = (id(self.problem), s0, s1, np.asarray(p, dtype=float).tobytes())
        hit = PATTERNS.get(key)
        if hit is not None and hit[0] is self.problem:
            return hit[1]
        if len(PATTERNS) >= 256:
            PATTERNS.clear()
        pattern = self._sample_pattern_at(p, s0, s1)
        pattern.setflags(write=False)
        PATTERNS[key] = (self.problem, pattern)
        return pattern

    def _sample_pattern_at(self, p, s0, s1):
        n, m = self.n, 3
        rng = np.random.default_rng(2000)
        sp = s0 + (s1 - s0) * rng.random(m)
        f, J = np.empty((m, n)), np.zeros((m, n, n))
        try:
            self.problem.rhs(sp, rng.standard_normal((m, n)), p, f, J, True)
        except Exception:  # a kernel that rejects random states: no layout
            return np.ones((n, n), bool)
        return np.any((J != 0) | ~np.isfinite(J), axis=0)

    def _set_layout(self, pattern):
        self._pattern = pattern
        self._layout = layout(pattern, self.stages)
        self._widx, self._starts = self._layout.widx, self._layout.starts

    def _eval(self, sp, Ys, p, want_jac):
        m, n = Ys.shape[0] * self.stages, self.n
        F = self._F[:Ys.shape[0]]
        J = self._J[:Ys.shape[0]]
        self.problem.rhs(sp.reshape(m), Ys.reshape(m, n), p, F.reshape(m, n),
                         J.reshape(m, n, n), want_jac)
        return F, J

    def _widen(self, J):
        """df/dy (J, of the current chunk) couples blocks of the layout that
        the sampled pattern kept apart: widen the layout, and factor every
        W afresh in it."""
        seen = np.any((J != 0.0) & np.isfinite(J), axis=(0, 1))
        self._set_layout(self._pattern | seen)
        self._have_lu = False
        self._relaid = True

    def _w(self, a, b):
        if self._cache_w:
            return self._Wlu[a:b], self._piv[a:b]
        return self._Wlu[:b - a], self._piv[:b - a]

    def _linear_stages(self, Ya):
        """Stages on the chord between the end nodes of each interval."""
        return Ya[:-1, None, :] + self.c[None, :, None] * (Ya[1:] - Ya[:-1])[:, None, :]

    def _hermite_stages(self, Ya, p, h, a, b):
        """Stages on the cubic through the end nodes of each interval with
        the slopes f there: of order 4 at a solution, where the chord is of
        order 2."""
        s_nodes = self._nodes(p)[0]
        m, n = Ya.shape[0], self.n
        F, J = np.empty((m, n)), np.empty((m, n, n))
        self.problem.rhs(np.ascontiguousarray(s_nodes[a:b + 1]), np.ascontiguousarray(Ya), p,
                         F, J, False)
        c = self.c[None, :, None]
        hh = h[a:b, None, None]
        h00, h10 = 2 * c ** 3 - 3 * c ** 2 + 1, c ** 3 - 2 * c ** 2 + c
        h01, h11 = -2 * c ** 3 + 3 * c ** 2, c ** 3 - c ** 2
        return (h00 * Ya[:-1, None] + h10 * hh * F[:-1, None] + h01 * Ya[1:, None]
                + h11 * hh * F[1:, None])

    def _stages(self, Y, p, h, sp, a, b):
        """Converged stage values of intervals a..b-1 for the node values Y."""
        Ya = Y[a:b + 1]
        Ys = self._Ys[a:b]
        if self._warm:
            # warm start: the last converged stages, shifted with the nodes
            Ys += (Ya[:-1] - self._Ykey[a:b])[:, None, :]
            # (_Ykey is the caller's last Y itself, not a copy: only a warm
            # start depends on it, and the engine's callers make new arrays)
            return self._solve_stages(Y, p, h, sp, a, b)
        Ys[:] = self._linear_stages(Ya)
        try:
            return self._solve_stages(Y, p, h, sp, a, b)
        except StageError:
            # A cold start from the chord can miss the stages of intervals
            # the mesh does not resolve, at a state that is a solution of
            # the scheme itself (gauss3/8 at chi 1e4, soft twist: the
            # second branch's start, converged by continuation in alpha on
            # warm stages, had no residual on a fresh system, and the
            # trace crashed); the cubic through both nodes is nearer
            start = self._hermite_stages(Ya, p, h, a, b)
            if not np.all(np.isfinite(start)):
                raise
            Ys[:] = start
            self._have_lu = False
            return self._solve_stages(Y, p, h, sp, a, b, start)

    def _solve_stages(self, Y, p, h, sp, a, b, start=None):
        """`_stages` from the values in self._Ys (a split step that blows up
        restarts on the exact W from `start`, default the chord)."""
        Ya = Y[a:b + 1]
        Ys = self._Ys[a:b]
        Wlu, piv = self._w(a, b)
        # With W kept from the last call (factored at the last converged
        # stages): chord steps on it, refactored only when they contract
        # slowly.  Without (the first call, or meshes too large to keep W):
        # simplified steps on W ~ I - h A x Jbar, split by A's eigenvectors
        # into s/2 complex n x n blocks (Hairer & Wanner's device for
        # implicit Runge-Kutta), about a fifth of the flops of factoring W;
        # exact W only if those fail to contract.
        exact = self._have_lu and self._cache_w
        refactor = not exact
        prev = np.inf
        for _ in range(self.max_stage_iter):
            F, J = self._eval(sp[a:b], Ys, p, refactor)
            if exact:
                worst = _gauss.stage_newton(h[a:b], self.active[a:b], Ya, Ys, F, J, self.A,
                                            Wlu, piv, refactor, self._widx, self._starts)
                if worst < 0.0:
                    self._widen(J)
                    refactor = True
                    continue
            else:
                Mlu, Mpiv = self._Mlu[:b - a], self._Mpiv[:b - a]
                lay = self._layout
                code = 0
                if refactor:
                    code = _gauss.split_factor(h[a:b], self.active[a:b], J, self.b, self._lam,
                                               Mlu, Mpiv, lay.cpos, lay.cstarts)
                    if code == 2:
                        self._widen(J)
                        continue
                if code:
                    worst = np.inf
                else:
                    worst = _gauss.split_step(h[a:b], self.active[a:b], Ya, Ys, F, self.A,
                                              self._Vl, self._Vr, Mlu, Mpiv, self._widx,
                                              lay.cpos, lay.cstarts)
            if not np.isfinite(worst):
                if exact:
                    raise StageError("stage equations singular or not finite")
                # the split step blew up (a coarse interval where Jbar is
                # far from the stage Jacobians): restart with exact W
                Ys[:] = self._linear_stages(Ya) if start is None else start
                exact, refactor, prev = True, True, np.inf
                continue
            if worst <= self.stage_tol or (worst <= STAGE_FLOOR and worst > 0.5 * prev):
                # converged, or at the floor that round-off in the defect
                # sets (a few 1e-14 where h f is large against Y): further
                # steps only move the stages by noise
                return Ys
            if not exact and refactor and worst > 0.5 * prev:
                exact = refactor = True  # fresh split factors did not help: exact W
            else:
                refactor = worst > 0.1 * prev
            prev = worst
        raise StageError(f"stage equations did not converge (last correction {worst:.1e})")

    def _prepare(self, Y, p):
        s_nodes, h = self._nodes(p)
        if self._sp_of is None or self._sp_of[0] is not s_nodes or self._sp_of[1] is not h:
            # (the same arrays while the breaks stay where they are: the
            # mesh's own, whatever else of p changes)
            _gauss.stage_points(s_nodes, h, self.c, self.active, self._sp)
            self._sp_of = (s_nodes, h)
        if self._pattern is None:
            self._set_layout(self._sample_pattern(p))
        self._relaid = False
        self._lin = None  # (this call overwrites what it kept)
        self._warm = self._Ys is not None
        if not self._warm:
            self._Ys = np.empty((self.M - 1, self.stages, self.n))
        return h

    def _ranges(self, want_jac):
        M1 = self.M - 1
        return [(a, min(a + self.chunk, M1)) for a in range(0, M1, self.chunk)]

    def _chunk(self, Y, p, h, a, b, E, S, T, want_jac):
        Ys = self._stages(Y, p, h, self._sp, a, b)
        F, J = self._eval(self._sp[a:b], Ys, p, want_jac)
        Wlu, piv = self._w(a, b)
        for _ in range(2):
            code = _gauss.gauss_pairs(h[a:b], self.active[a:b], Y[a:b + 1], F, J, self.A,
                                      self.b, E[a:b], S, T, want_jac, Wlu, piv, self._widx,
                                      self._starts, self._layout.order, self._layout.lead)
            if code != 2:
                break
            self._widen(J)  # then once more: the layout now has all of J
        if code:
            raise StageError("W singular at the converged stages")

    def _failed(self):
        self._have_lu = False
        self._Ys = None

    def _finish(self, Y, want_jac):
        # W is factored at converged stages for every interval only by a
        # linearization (a residual call may solve its stages on the split
        # W and leave W as it was, or a failed call half-factored)
        if want_jac:
            # (a layout widened during this call left the first chunks' W
            # in the old one)
            self._have_lu = not self._relaid
            if self._have_lu and self._cache_w and self.chunk == self.M - 1:
                self._lin = (Y, self._nodes_key)
        self._Ykey = Y

    def parameter_step(self, Y, p, q, R):
        """R(Y, q) - R(Y, p) to first order in q - p, right after
        ``linearize(Y, p)`` returned R: from the stages, f, df/dy and W
        that it left, so without solving the stage equations at q again
        (a forward difference of residuals re-solved them, about 15 % of a
        trace).  None where they are not all kept (a mesh of more than one
        chunk, another call in between) or q moves the breaks; the caller
        then differences residuals."""
        lin = self._lin
        p = np.asarray(p, dtype=float)
        q = np.ascontiguousarray(q, dtype=float)
        if lin is None or lin[0] is not Y or lin[1] != p.tobytes():
            return None
        pb = self.problem
        if pb.breaks is not None and not np.array_equal(pb.breaks(q), pb.breaks(p)):
            return None
        M1 = self.M - 1
        F, J = self._F[:M1], self._J[:M1]
        Fq = np.empty_like(F)
        m, n = M1 * self.stages, self.n
        pb.rhs(self._sp.reshape(m), self._Ys.reshape(m, n), q, Fq.reshape(m, n),
               self._J[:0].reshape(0, n, n), False)
        out = self.with_edges(R, Y, q) - R
        nl = self.n_left
        E = np.empty((M1, n))
        _gauss.gauss_dp(self._nodes(p)[1], self.active, F, Fq, J, self.A, self.b, self._Wlu,
                        self._piv, self._widx, self._starts, E)
        rows = out[nl:nl + n * M1].reshape(M1, n)
        act = self.active
        rows[act] = E[act]  # (the doubled nodes' rows are with_edges')
        return out

    def transfer(self, Y, p, other):
        """Node values Y on this mesh carried onto the mesh `other` (same
        segments) by the scheme's own interpolant: on each interval the
        collocation polynomial, through the left node and the stage values
        solved from it, of order s + 1 between the nodes where linear
        interpolation is of order 2.  A fold of gauss4 on 10 nodes (l1 0.5,
        G 20, chi 5169) was not found again on the halved mesh from its
        linear interpolant, 8.8 off the polynomial's in a moment, and is
        found from this one in 4 Newton steps.  Linear where the stages
        cannot be solved at Y."""
        Y = np.ascontiguousarray(Y, dtype=float)
        if other.segments != self.mesh.segments:
            raise ValueError("meshes must have the same segments")
        R = self.residual(Y, p)  # (solves the stages of every interval)
        if not np.all(np.isfinite(R)):
            return self.mesh.transfer(Y, other)
        knots = np.concatenate([[0.0], self.c])
        out = np.empty((other.nodes, Y.shape[1]))
        for a, b in zip(self.mesh.segment_nodes, other.segment_nodes):
            ta, tb = self.mesh._t[a], other._t[b]
            i = np.clip(np.searchsorted(ta, tb, side="right") - 1, 0, len(ta) - 2)
            x = (tb - ta[i]) / (ta[i + 1] - ta[i])
            # Lagrange weights of the knots (0, c_1 .. c_s) at x
            L = np.ones((len(x), len(knots)))
            for l, kl in enumerate(knots):
                for m, km in enumerate(knots):
                    if m != l:
                        L[:, l] *= (x - km) / (kl - km)
            k = a.start + i
            pts = np.concatenate([Y[k][:, None], self._Ys[k]], axis=1)
            out[b] = np.einsum("fl,fln->fn", L, pts)
            # (the segment's last node is a node of this mesh: its value)
            out[b.stop - 1] = Y[a.stop - 1]
        return out

    def uncondensed(self, Y, p, banded=False):
        """``(A, stages)`` of `uncondensed_entries`, A the CSR Jacobian."""
        (rows, cols, vals, N), stages = self.uncondensed_entries(Y, p, banded)
        import scipy.sparse as sparse
        return sparse.coo_matrix((vals, (rows, cols)), shape=(N, N)).tocsr(), stages

    def uncondensed_entries(self, Y, p, banded=False):
        """The collocation equations before condensation, linearized at the
        node values Y with their stages solved: for a caller that needs the
        stages as unknowns of their own (the rates of a time-dependent
        problem that this one is the steady state of act at the stage
        points, and condensing them out would make the eigenvalue problem
        nonlinear in the rate).

        Unknowns: the node values (n per node, as in the staircase), then
        the stage values of every interval of nonzero width in order (s n
        each).  Rows: the staircase's, with an interval's condensed block
        relation replaced by Y_{j+1} - Y_j - h sum_i b_i f(Y_ji), then the
        stage equations Y_ji - Y_j - h sum_l a_il f(Y_jl), in the order of
        the stage unknowns (so a stage's row and column offsets agree).
        Returns ``(A, stages)``: A the CSR Jacobian (`uncondensed`; its
        entries, ``(rows, cols, values, size)`` with repeats to be summed,
        from `uncondensed_entries`, in an order that depends on the mesh
        alone), and `stages` a dict of
        `offset` (the first row and column of each interval's stages, -1 at
        a doubled node), `h`, `values` (M - 1, s, n) and `points`
        (M - 1, s) of the stages, the tableau `A`, `b`, and `banded`, the
        unknowns in mesh order (each node, then its interval's stages;
        `position`, the inverse, where each unknown goes in it): A
        permuted so is banded, which a sparse LU in its natural order
        factors with little fill (the order above, node values first, fills
        in under any of SuperLU's orderings: 4 ms against 18 to 900 ms on
        42 nodes and 3 stages).  With `banded`, A comes with its rows and
        columns in that order already (A[banded][:, banded], which took
        2.4 ms to permute on 42 nodes; `stages` is unchanged)."""
        Y = np.ascontiguousarray(Y, dtype=float)
        R = self.residual(Y, p)  # (solves the stages of every interval)
        if not np.all(np.isfinite(R)):
            raise StageError("the stage equations could not be solved at Y")
        n, M, s, nl = self.n, self.M, self.stages, self.n_left
        h = self._nodes(p)[1]
        act = np.flatnonzero(self.active)
        Ys = self._Ys.copy()
        sp = self._sp.copy()
        m = len(act) * s
        J = np.empty((m, n, n))
        self.problem.rhs(sp[act].reshape(m), Ys[act].reshape(m, n), p, np.empty((m, n)), J,
                         True)
        J = J.reshape(len(act), s, n, n)
        offset = np.full(M - 1, -1, dtype=np.int64)
        offset[act] = n * M + s * n * np.arange(len(act))
        rows, cols, vals = [], [], []

        def put(r0, c0, blk):
            # blk (..., a, b) at rows r0 + (0..a) and columns c0 + (0..b),
            # r0 and c0 arrays of the leading shape
            r0, c0 = np.asarray(r0), np.asarray(c0)
            a, b = blk.shape[-2:]
            rows.append(np.broadcast_to(r0[..., None, None] + np.arange(a)[:, None],
                                        blk.shape).ravel())
            cols.append(np.broadcast_to(c0[..., None, None] + np.arange(b), blk.shape).ravel())
            vals.append(blk.ravel())

        El, Lb, Er, Rb, pairs = self.edges(Y, p)
        put(0, 0, Lb)
        put(nl + n * (M - 1), n * (M - 1), Rb)
        for j, _, S, T in pairs:
            put(nl + n * j, n * j, S)
            put(nl + n * j, n * (j + 1), T)
        eye = np.broadcast_to(np.eye(n), (len(act), n, n))
        r, o, hj = nl + n * act, offset[act], h[act]
        put(r, n * act, -eye)
        put(r, n * (act + 1), eye)
        # (k, i): interval k's node relation on its stage i, and stage i's
        # rows on node j; (k, i, q): stage i's rows on stage q
        iq = np.arange(s)
        put(r[:, None], o[:, None] + n * iq, -hj[:, None, None, None] * self.b[:, None, None] * J)
        put(o[:, None] + n * iq, np.broadcast_to((n * act)[:, None], (len(act), s)),
            np.broadcast_to(-np.eye(n), (len(act), s, n, n)))
        blk = -hj[:, None, None, None, None] * self.A[None, :, :, None, None] * J[:, None]
        blk[:, iq, iq] += np.eye(n)
        put(o[:, None, None] + n * iq[:, None], o[:, None, None] + n * iq[None, :], blk)
        N = n * M + m * n
        # mesh order: node j's values at pos[j], its interval's stages
        # after them
        before = np.concatenate([[0], np.cumsum(self.active)])[:M]
        pos = n * np.arange(M) + s * n * before
        where = np.empty(N, dtype=np.int64)
        where[:n * M] = (pos[:, None] + np.arange(n)).ravel()
        where[n * M:] = (pos[act][:, None] + n + np.arange(s * n)).ravel()
        order = np.empty(N, dtype=np.int64)
        order[where] = np.arange(N)
        rows, cols = np.concatenate(rows), np.concatenate(cols)
        if banded:
            rows, cols = where[rows], where[cols]
        return (rows, cols, np.concatenate(vals), N), dict(offset=offset, h=h, values=Ys,
                                                          points=sp, A=self.A, b=self.b,
                                                          banded=order, position=where)
