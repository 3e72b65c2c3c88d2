"""One parameter of a relax system made an unknown."""
import math

import numpy as np

from relax import Workspace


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

    The derivative dR/dlam is a central difference of the residual: each
    evaluation is one residual call (O(N)), exact for parameters that enter
    linearly, and accurate to about 1e-10 otherwise, which only affects the
    predictor and the rate of the corrector, never the converged points.
    """

    def __init__(self, system, p, index, log=False, name=None):
        self.system = system
        self.p = np.array(p, dtype=float)
        self.index = int(index)
        self.log = bool(log)
        self.name = name or f"p[{index}]"
        # the corrector is done with one factorization before the next
        self.workspace = Workspace()

    def lam_of(self, value):
        """Continuation variable of a parameter value."""
        if self.log:
            if value <= 0:
                raise ValueError(f"{self.name} must be > 0 for continuation in its log")
            return math.log(value)
        return float(value)

    def value_of(self, lam):
        """Parameter value of a continuation variable."""
        return math.exp(lam) if self.log else float(lam)

    def params(self, lam):
        p = self.p.copy()
        p[self.index] = self.value_of(lam)
        return p

    def residual(self, Y, lam):
        return self.system.residual(Y, self.params(lam))

    def linearize(self, Y, lam):
        """``(R, Lb, S, T, Rb, R_lam)``: residual, staircase blocks, dR/dlam."""
        R, Lb, S, T, Rb = self.system.linearize(Y, self.params(lam))
        return R, Lb, S, T, Rb, self.dresidual(Y, lam)

    def dresidual(self, Y, lam):
        d = 1e-6 * max(1.0, abs(lam))
        return (self.residual(Y, lam + d) - self.residual(Y, lam - d)) / (2.0 * d)
