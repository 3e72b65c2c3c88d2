"""Fold curves in two parameters: the Moore-Spence extended system.

A fold of F(Y, p) = 0 is a solution with a null vector V of F_Y.  The
extended system in Z = (Y, V) with two free parameters lam = (lam_1, lam_2)::

    F(Y, lam)          = 0        n rows per pair, n_l + n_r end rows
    F_Y(Y, lam) V      = 0        the same again
    <ell, V> - 1       = 0        one extra scalar equation

has one more unknown than equations, so its solutions form a curve: the fold
curve, followed by the same pseudo-arclength code as a branch.  We chose it
over a minimally augmented system because its Jacobian keeps the staircase
(node unknowns (y_j, v_j), twice as many per node), so the engine's bordered
staircase solve serves it unchanged, and because the one second derivative
it needs is the directional derivative of the analytic Jacobian,

    d/dY [F_Y(Y) V] = d/de F_Y(Y + e V) at e = 0,

taken as a central difference of the system's own (analytic) blocks: no
transposed solve and no new kernel.  Its Jacobian blocks are, per pair,
``[[S, 0], [dS, S]]`` and ``[[T, 0], [dT, T]]``.  A cusp, where two folds
merge, is a regular point of this curve where it turns back in one
parameter (and the other parameter's rate vanishes too); it is located like
a fold, by the sign change of that parameter's tangent component.
"""

import numpy as np

from relax import Workspace

from .problem import exp_of


# Relative steps of the central differences (of the blocks along V, and of
# [F; F_Y V] in each parameter).  A cusp is located where a component of
# the tangent vanishes, and the tangent carries their errors: round-off,
# eps_mach / step, as noise, which sets the smallest component the locator
# reaches before its bracket collapses (over gauss3/16..24: 1.3e-11 to
# 2.1e-10 at step 1e-6, 8e-13 to 1.1e-11 at 1e-5, 5e-13 to 3.5e-12 at
# 3e-5), and truncation, step^2, as a bias that moves the located cusp
# along the curve (its z_end by 6e-12 at 3e-5, 8e-11 at 1e-4; alpha and
# chi, stationary there, stay the same to 1e-15).  3e-5 balances the two,
# far below the default mesh's own error (1e-10 in the cusp's z_end).
EPS_V = 3e-5
EPS_LAM = 3e-5


class FoldProblem:
    """The extended system of a relax system for fold-curve continuation.

    Parameters
    ----------
    system : object
        A relax system (``residual``, ``linearize``, ``n``, ``n_left``, ``M``).
    p : array_like
        Parameters; ``p[indices[0]]`` and ``p[indices[1]]`` become unknowns.
    indices : (int, int)
    log : (bool, bool)
        Which of the two is continued in its logarithm.
    names : (str, str)
    ell : ndarray, shape (M, n)
        Normalization: <ell, V> = 1 (plain dot product).

    The state is Z = (Y, V), shape (M, 2n).
    """

    k = 2

    def __init__(self, system, p, indices, log=(False, False), names=None, ell=None):
        self.system = system
        self.p = np.array(p, dtype=float)
        self.indices = tuple(int(i) for i in indices)
        self.logs = tuple(bool(x) for x in log)
        self.names = list(names or [f"p[{i}]" for i in self.indices])
        self.name = "/".join(self.names)
        self.n = system.n
        self.n_left = system.n_left
        self.M = system.M
        self.size = 2 * system.size
        self.ell = None if ell is None else np.asarray(ell, dtype=float)
        self.workspace = Workspace()

    @staticmethod
    def start(Y, V):
        """Z from a fold state Y and a null vector V (scaled to max |V| = 1),
        and the normalization vector that V satisfies."""
        V = V / np.max(np.abs(V))
        return np.hstack([Y, V]), V / float(np.sum(V * V))

    def renormalize(self, Z, tZ):
        """Move the normalization to the current null vector.

        The null vector turns along the fold curve; with a fixed ell it would
        grow without bound where it turns orthogonal to ell.  So after every
        accepted point V is scaled to max |V| = 1 and ell = V / |V|^2; the
        tangent is mapped to the new normalization (its V part made
        orthogonal to the new ell).  Returns (Z, tZ).
        """
        Y, V = self.split(Z)
        c = float(np.max(np.abs(V)))
        Vn = V / c
        self.ell = Vn / float(np.sum(Vn * Vn))
        tY, tV = self.split(tZ)
        tVn = tV / c
        tVn = tVn - Vn * float(np.sum(self.ell * tVn))
        return np.hstack([Y, Vn]), np.hstack([tY, tVn])

    def value_of(self, lam):
        lam = np.asarray(lam, dtype=float)
        return np.array([exp_of(x) if lg else float(x) for x, lg in zip(lam, self.logs)])

    def params(self, lam):
        p = self.p.copy()
        for i, v in zip(self.indices, self.value_of(lam)):
            p[i] = v
        return p

    def split(self, Z):
        return Z[:, :self.n], Z[:, self.n:]

    def _apply(self, blocks, V):
        """F_Y V in staircase row order, by blocks."""
        Lb, S, T, Rb = blocks
        nl, n, M = self.n_left, self.n, self.M
        out = np.empty(n * M)
        out[:nl] = Lb @ V[0]
        pairs = np.einsum("jik,jk->ji", S, V[:-1]) + np.einsum("jik,jk->ji", T, V[1:])
        out[nl:nl + n * (M - 1)] = pairs.ravel()
        out[nl + n * (M - 1):] = Rb @ V[-1]
        return out

    def _interleave(self, R, RV):
        """Rows of F and of F_Y V merged into the extended staircase order."""
        nl, n, M = self.n_left, self.n, self.M
        nr = n - nl
        out = np.empty(2 * n * M, dtype=R.dtype)
        out[:nl] = R[:nl]
        out[nl:2 * nl] = RV[:nl]
        a = R[nl:nl + n * (M - 1)].reshape(M - 1, n)
        b = RV[nl:nl + n * (M - 1)].reshape(M - 1, n)
        out[2 * nl:2 * nl + 2 * n * (M - 1)] = np.hstack([a, b]).ravel()
        out[2 * nl + 2 * n * (M - 1):2 * nl + 2 * n * (M - 1) + nr] = R[-nr:] if nr else []
        out[2 * nl + 2 * n * (M - 1) + nr:] = RV[-nr:] if nr else []
        return out

    @staticmethod
    def _lower_block(A, dA):
        """[[A, 0], [dA, A]] on the last two axes."""
        r, c = A.shape[-2:]
        out = np.zeros(A.shape[:-2] + (2 * r, 2 * c))
        out[..., :r, :c] = A
        out[..., r:, :c] = dA
        out[..., r:, c:] = A
        return out

    def _edges_only(self, c):
        pb = getattr(self.system, "problem", None)
        return (pb is not None and hasattr(self.system, "edges")
                and pb.reads_only_edges(self.p, self.indices[c]))

    def _edge_rows(self, Y, V, p):
        """[F; F_Y V] in its rows that the end and interface kernels write,
        zero elsewhere: where a parameter that reaches only those kernels
        changes it (the other rows of its difference vanish identically)."""
        nl, n, M = self.n_left, self.n, self.M
        El, Lb, Er, Rb, pairs = self.system.edges(Y, p)
        R, RV = np.zeros(n * M), np.zeros(n * M)
        R[:nl], RV[:nl] = El, Lb @ V[0]
        R[nl + n * (M - 1):], RV[nl + n * (M - 1):] = Er, Rb @ V[-1]
        for j, E, S, T in pairs:
            rows = slice(nl + n * j, nl + n * (j + 1))
            R[rows], RV[rows] = E, S @ V[j] + T @ V[j + 1]
        return self._interleave(R, RV)

    def _g(self, V):
        if self.ell is None:
            raise ValueError("ell = None: a FoldProblem needs its normalization, ell (shape "
                             f"({self.M}, {self.n})), as `FoldProblem.start` gives it")
        return np.array([float(np.sum(self.ell * V)) - 1.0])

    def residual(self, Z, lam):
        Y, V = self.split(Z)
        R, *blocks = self.system.linearize(np.ascontiguousarray(Y), self.params(lam))
        return self._interleave(R, self._apply(blocks, V)), self._g(V)

    def linearize(self, Z, lam):
        """Residual, extended staircase blocks, and the borders."""
        Y, V = self.split(Z)
        Y = np.ascontiguousarray(Y)
        p = self.params(lam)
        R, Lb, S, T, Rb = self.system.linearize(Y, p)
        RV = self._apply((Lb, S, T, Rb), V)
        # directional derivative of the blocks along V
        eps = EPS_V * (1.0 + np.max(np.abs(Y))) / max(np.max(np.abs(V)), 1e-300)
        _, Lp, Sp, Tp, Rp = self.system.linearize(Y + eps * V, p)
        _, Lm, Sm, Tm, Rm = self.system.linearize(Y - eps * V, p)
        dL, dS, dT, dR = [(a - b) / (2 * eps) for a, b in ((Lp, Lm), (Sp, Sm), (Tp, Tm),
                                                            (Rp, Rm))]
        Lb2, S2, T2, Rb2 = [self._lower_block(a, b) for a, b in ((Lb, dL), (S, dS), (T, dT),
                                                                 (Rb, dR))]
        Rl = np.empty((self.size, 2))
        lam = np.asarray(lam, dtype=float)
        for c in range(2):
            d = EPS_LAM * max(1.0, abs(lam[c]))
            edges = self._edges_only(c)
            cols = []
            for sgn in (1.0, -1.0):
                lp = lam.copy()
                lp[c] += sgn * d
                if edges:
                    cols.append(self._edge_rows(Y, V, self.params(lp)))
                else:
                    Rs, *bl = self.system.linearize(Y, self.params(lp))
                    cols.append(self._interleave(Rs, self._apply(bl, V)))
            Rl[:, c] = (cols[0] - cols[1]) / (2 * d)
        gY = np.zeros((1, self.M, 2 * self.n))
        gY[0, :, self.n:] = self.ell
        return (self._interleave(R, RV), Lb2, S2, T2, Rb2, Rl, self._g(V),
                gY.reshape(1, -1), np.zeros((1, 2)))
