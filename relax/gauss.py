"""Gauss-Legendre collocation (implicit Runge-Kutta of order 2s) as a system.

`GaussSystem` has the interface of `BoxSystem` (residual and staircase
blocks of the node values only): the stage values of every interval are
solved for inside the interval (Newton to round-off, warm-started from the
last call) and condensed out, so each interval is still one block relation
between its two end nodes and the same staircase solve serves every scheme.
Gauss methods keep quadratic invariants exactly, like the box scheme (which
is the one-stage Gauss method).
"""
import numpy as np

from . import _gauss
from .problem import System, ends_and_interfaces, nodes_at

TABLEAUS = {}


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


class StageError(RuntimeError):
    """The stage equations of an interval did not converge."""


class GaussSystem(System):
    """The s-stage Gauss collocation scheme of a `BVProblem` on a `Mesh`.

    Residual rows come in staircase order, as for `BoxSystem`.
    """

    def __init__(self, problem, mesh, stages=3, stage_tol=1e-14, max_stage_iter=25):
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
        self._sp = np.empty((M - 1, s))
        self._F = np.empty((M - 1, s, n))
        self._J = np.empty((M - 1, s, n, n))
        self._Ys = None
        self._Ykey = None
        self._Wlu = np.empty((M - 1, s * n, s * n))
        self._piv = np.empty((M - 1, s * n), np.int64)
        self._have_lu = False

    def _eval(self, sp, Ys, p, want_jac):
        s = self.stages
        m = (self.M - 1) * s
        F = self._F.reshape(m, self.n)
        J = self._J.reshape(m, self.n, self.n)
        self.problem.rhs(sp.reshape(m), Ys.reshape(m, self.n), p, F, J, want_jac)

    def _stages(self, Y, p, h, sp):
        """Converged stage values for the node values Y."""
        if self._Ys is None or self._Ys.shape[0] != self.M - 1:
            Ys = Y[:-1, None, :] + self.c[None, :, None] * (Y[1:] - Y[:-1])[:, None, :]
        else:
            # warm start: the last converged stages, shifted with the nodes
            Ys = self._Ys + (Y[:-1] - self._Ykey)[:, None, :]
        Ys = np.ascontiguousarray(Ys)
        # chord steps with the W factored at the last converged stages; a
        # fresh factorization only when they contract slowly
        refactor = not self._have_lu
        prev = np.inf
        for _ in range(self.max_stage_iter):
            self._eval(sp, Ys, p, refactor)
            worst = _gauss.stage_newton(h, self.active, Y, Ys, self._F, self._J, self.A,
                                        self._Wlu, self._piv, refactor)
            if not np.isfinite(worst):
                self._have_lu = False
                raise StageError("stage equations singular or not finite")
            if worst <= self.stage_tol:
                break
            refactor = worst > 0.1 * prev
            prev = worst
        else:
            self._have_lu = False
            raise StageError(f"stage equations did not converge (last correction {worst:.1e})")
        self._have_lu = True
        self._Ys, self._Ykey = Ys, Y[:-1].copy()
        return Ys

    def _fill(self, Y, p, want_jac):
        pb, nl, n, M = self.problem, self.n_left, self.n, self.M
        s_nodes, h = nodes_at(pb, self.mesh, p)
        _gauss.stage_points(s_nodes, h, self.c, self.active, self._sp)
        R = np.empty(n * M)
        E = R[nl:nl + n * (M - 1)].reshape(M - 1, n)
        Lb = np.empty((nl, n))
        Rb = np.empty((n - nl, n))
        S = np.empty((M - 1, n, n)) if want_jac else np.empty((0, n, n))
        T = np.empty((M - 1, n, n)) if want_jac else np.empty((0, n, n))
        try:
            Ys = self._stages(Y, p, h, self._sp)
        except StageError:
            R[:] = np.nan
            return R, Lb, np.full((M - 1, n, n), np.nan), np.full((M - 1, n, n), np.nan), Rb
        self._eval(self._sp, Ys, p, want_jac)
        _gauss.gauss_pairs(h, self.active, Y, self._F, self._J, self.A, self.b, E, S, T,
                           want_jac, self._Wlu, self._piv)
        ends_and_interfaces(pb, self.mesh, Y, p, R, Lb, S, T, Rb, want_jac)
        return R, Lb, S, T, Rb
