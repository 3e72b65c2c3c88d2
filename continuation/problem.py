"""Parameters of a relax system made unknowns of a continuation problem.

A continuation problem has `k` free variables lam and ``k - 1`` extra
scalar equations g besides the system's own F = 0.  Its interface, used by
`palc`:

``residual(Y, lam) -> (R, g)``
``linearize(Y, lam) -> (R, Lb, S, T, Rb, R_lam, g, g_Y, g_lam)``
    R_lam (N, k), g_Y (k - 1, N), g_lam (k - 1, k).
``value_of(lam)``, ``params(lam)``, ``k``, ``name``, ``workspace``.
"""
import math
import sys

import numpy as np

from relax import Workspace


# the log of the largest double: a corrector that diverges can send a log
# parameter past it, where math.exp raised OverflowError out of the trace
# (a fold located again on the halved mesh, gauss4/16 with spin drag);
# inf instead makes the residual non-finite, which a corrector takes as a
# failed step
LOG_MAX = math.log(sys.float_info.max)


def exp_of(lam):
    """exp(lam), inf where it would overflow."""
    return math.exp(lam) if lam < LOG_MAX else math.inf


class ContinuationProblem:
    """A relax system whose parameter ``p[index]`` becomes the unknown lam.

    Parameters
    ----------
    system : object
        With ``residual(Y, p)`` and ``linearize(Y, p)`` (e.g. relax.BoxSystem).
    p : array_like
        All parameters; ``p[index]`` is replaced by the continued value.
    index : int
        Which parameter is continued.
    log : bool
        Continue in lam = log(p[index]) (p[index] > 0), for parameters that
        span decades such as a rotation rate.
    name : str
        For messages.

    The derivative dR/dlam is a forward difference from the residual the
    linearization makes anyway: one more residual call (O(N)), exact for
    parameters that enter linearly and accurate to about 1e-6 otherwise.
    A system with ``parameter_step`` (Gauss collocation on one chunk of
    intervals) gives that difference from its last linearization, without
    solving its stage equations again (4-7 % of a gauss4 trace).
    That affects only the predictor and the rate of the corrector, never
    the converged points (they solve R = 0) nor the folds (dlam/ds
    vanishes where F_Y is singular, whatever R_lam is); a central
    difference, twice the calls, cost 15 % more per trace.  A parameter
    that only the interface and end kernels read (`BVProblem.boundary_only`,
    such as a kink angle) changes those rows alone, which are all the
    difference takes then.
    """

    k = 1

    def __init__(self, system, p, index, log=False, name=None):
        self.system = system
        self.p = np.array(p, dtype=float)
        if self.p.ndim != 1 or not (isinstance(index, (int, np.integer)) and
                                    not isinstance(index, (bool, np.bool_)) and
                                    -self.p.size <= index < self.p.size):
            raise ValueError(f"index = {index!r} is out of range: allowed an integer, "
                             f"-{self.p.size} <= index < {self.p.size} (the parameters' "
                             f"number; negative from the end)")
        self.index = int(index) % self.p.size
        self.log = bool(log)
        self.name = name or f"p[{self.index}]"
        self.names = [self.name]
        # the corrector is done with one factorization before the next
        self.workspace = Workspace()
        self._no_g = (np.zeros(0), np.zeros((0, system.size)), np.zeros((0, 1)))
        pb = getattr(system, "problem", None)
        self._edges_only = (pb is not None and hasattr(system, "with_edges")
                            and pb.reads_only_edges(self.p, self.index))

    def lam_of(self, value):
        """Continuation variable of a parameter value."""
        if self.log:
            if value <= 0:
                raise ValueError(f"{self.name} must be > 0 for continuation in its log")
            return math.log(value)
        return float(value)

    def value_of(self, lam):
        """Parameter value of a continuation variable (scalar or (1,) array)."""
        lam = float(np.asarray(lam).reshape(-1)[0])
        return exp_of(lam) if self.log else lam

    def params(self, lam):
        p = self.p.copy()
        p[self.index] = self.value_of(lam)
        return p

    def residual(self, Y, lam):
        return self.system.residual(Y, self.params(lam)), self._no_g[0]

    def linearize(self, Y, lam):
        """``(R, Lb, S, T, Rb, R_lam, g, g_Y, g_lam)`` with no extra equations."""
        R, Lb, S, T, Rb = self.system.linearize(Y, self.params(lam))
        return (R, Lb, S, T, Rb, self.dresidual(Y, lam, R).reshape(-1, 1)) + self._no_g

    def dresidual(self, Y, lam, R):
        """dR/dlam at (Y, lam) by a forward difference from R = R(Y, lam)."""
        lam = float(np.asarray(lam).reshape(-1)[0])
        d = 1e-6 * max(1.0, abs(lam))
        q = self.params(lam + d)
        if self._edges_only:
            return (self.system.with_edges(R, Y, q) - R) / d
        # a system that can take the difference from its last linearization
        # (collocation: the stages' linear response instead of solving
        # them again at q) offers parameter_step
        step = getattr(self.system, "parameter_step", None)
        diff = step(Y, self.params(lam), q, R) if step is not None else None
        if diff is None:
            diff = self.system.residual(Y, q) - R
        return diff / d
