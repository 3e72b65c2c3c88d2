"""Settings of pseudo-arclength continuation, with documented defaults."""
from dataclasses import dataclass

import numpy as np

from relax._check import integer, real


@dataclass(frozen=True)
class ContinuationOptions:
    """Settings of `continuation.continuation`.

    Every setting is checked when the options are made: a ValueError names
    the first out of range and the range allowed.

    Attributes
    ----------
    ds : float
        First step (> 0; at most ds_max) in the weighted arclength
        ``||(dY, dlam)||^2 = theta^2 mean(dY^2) + dlam^2``.
    ds_min, ds_max : float
        Step bounds; the trace stops (reason "minimum step: " and why: the
        corrector failed, the tangent turned past min_cos, or an interface
        left the domain) when a step of ds_min fails.
    dlam_max : float
        Largest change of lam (the continued variable `index`) in one
        step (resolution of the stored branch in the parameter): the
        predictor aims at it at most, and a corrected step that moved lam
        more than 1.1 dlam_max is made again shorter (down to ds_min).
    theta : float
        Weight of the state against the parameter in the arclength.
    lam_min, lam_max : float, or one per variable
        Bounds of the continuation variables (lam_min <= lam_max, the start
        within them); the last point lands on the bound it reaches (at
        once where lam_min = lam_max).
    max_steps : int
        Step budget (accepted and rejected steps).
    xtol, ftol : float
        Corrector convergence, as in relax.newton.
    max_corrector : int
        Newton iterations per corrector.
    chord_below : float
        Corrections below this keep the factorization (chord steps).
    grow, shrink : float
        Step factors after an easy (<= 3 iterations) and a failed corrector
        (grow >= 1, 0 < shrink < 1).
    min_cos : float
        Smallest cosine between consecutive tangents; a sharper turn is
        rejected as a possible jump to another branch.
    fold_tol : float
        Folds are located until |dlam/ds| at the fold is below this.
    locate_folds : bool
        Locate folds (otherwise only detect them).
    bent_start : bool
        Start each corrector from the tangent predictor bent by the
        curvature of the last step, and plan no step to turn the tangent
        by more than TURN_SHARE of what min_cos allows.  The points are
        those of the tangent's hyperplanes, but the corrector takes fewer
        iterations, so steps grow longer where the curve bends throughout
        (a rod with spin drag, whose d1 winds round at every node: on the
        way to chi = 1e5 with kappa_r 0.01, 737 points where there were
        1349 and half the iterations on 42 nodes at alpha 90; at alpha 45,
        l1 0.4 on 68 nodes, 471 where there were 1250 and a third).
        Longer steps step over a narrow fold pair more easily (two folds
        within one step are not seen), and on a branch that folds many
        times they can land on another stretch of it: so it is for paths
        whose end alone is wanted, not for branches whose folds are the
        result (a diagram's seed trace with it missed the pair 0.03 deg
        from a cusp that starts one of its fold curves), and a path that
        does not arrive is best followed again without it (as
        `rodmodel.solve` does).
    """
    ds: float = 0.05
    ds_min: float = 1e-7
    ds_max: float = 0.5
    dlam_max: float = float("inf")
    theta: float = 1.0
    lam_min: float = -float("inf")
    lam_max: float = float("inf")
    max_steps: int = 2000
    xtol: float = 1e-10
    ftol: float = 1e-9
    max_corrector: int = 8
    chord_below: float = 1e-4
    grow: float = 1.6
    shrink: float = 0.5
    min_cos: float = 0.95
    fold_tol: float = 1e-9
    locate_folds: bool = True
    bent_start: bool = False

    def __post_init__(self):
        # (each kept as the plain number checked: a 0-d array or 8.0 for
        # max_corrector would not serve as a count)
        put = lambda name, v: object.__setattr__(self, name, v)
        put("ds", real("ds", self.ds, 0.0, lo_open=True))
        put("ds_min", real("ds_min", self.ds_min, 0.0, lo_open=True))
        put("ds_max", real("ds_max", self.ds_max, self.ds_min, inf=True, lo_name="ds_min"))
        put("dlam_max", real("dlam_max", self.dlam_max, 0.0, lo_open=True, inf=True))
        put("theta", real("theta", self.theta, 0.0, lo_open=True))
        for name in ("lam_min", "lam_max"):
            v = np.asarray(getattr(self, name))
            if v.ndim > 1 or v.dtype.kind not in "iuf" or np.any(np.isnan(v)):
                raise ValueError(f"{name} = {getattr(self, name)!r} is out of range: allowed "
                                 f"a real number or one per variable")
        try:
            lo, hi = np.broadcast_arrays(np.asarray(self.lam_min, float),
                                         np.asarray(self.lam_max, float))
        except ValueError:
            raise ValueError(f"lam_min = {self.lam_min!r}, lam_max = {self.lam_max!r}: allowed "
                             f"a number each or one per variable each") from None
        if np.any(lo > hi):
            raise ValueError(f"lam_min = {self.lam_min!r}, lam_max = {self.lam_max!r}: "
                             f"allowed lam_min <= lam_max")
        put("max_steps", integer("max_steps", self.max_steps, 1))
        put("max_corrector", integer("max_corrector", self.max_corrector, 1))
        put("xtol", real("xtol", self.xtol, 0.0))
        put("ftol", real("ftol", self.ftol, 0.0))
        put("chord_below", real("chord_below", self.chord_below, 0.0))
        put("grow", real("grow", self.grow, 1.0))
        put("shrink", real("shrink", self.shrink, 0.0, 1.0, lo_open=True, hi_open=True))
        put("min_cos", real("min_cos", self.min_cos, -1.0, 1.0))
        put("fold_tol", real("fold_tol", self.fold_tol, 0.0, lo_open=True))
        for name in ("locate_folds", "bent_start"):
            v = getattr(self, name)
            if not isinstance(v, (bool, np.bool_)):
                raise ValueError(f"{name} = {v!r} is out of range: allowed True or False")
            put(name, bool(v))
