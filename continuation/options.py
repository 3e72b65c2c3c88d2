"""Settings of pseudo-arclength continuation, with documented defaults."""
from dataclasses import dataclass


@dataclass(frozen=True)
class ContinuationOptions:
    """Settings of `continuation.continuation`.

    Attributes
    ----------
    ds : float
        First step in the weighted arclength
        ``||(dY, dlam)||^2 = theta^2 mean(dY^2) + dlam^2``.
    ds_min, ds_max : float
        Step bounds; the trace stops (reason "minimum step") when a step of
        ds_min fails.
    dlam_max : float
        Largest change of lam in one step (resolution of the stored branch
        in the parameter).
    theta : float
        Weight of the state against the parameter in the arclength.
    lam_min, lam_max : float
        Bounds of the continuation variable; the last point lands on the
        bound it reaches.
    max_steps : int
        Step budget (accepted and rejected steps).
    xtol, ftol : float
        Corrector convergence, as in relax.newton.
    max_corrector : int
        Newton iterations per corrector.
    chord_below : float
        Corrections below this keep the factorization (chord steps).
    grow, shrink : float
        Step factors after an easy (<= 3 iterations) and a failed corrector.
    min_cos : float
        Smallest cosine between consecutive tangents; a sharper turn is
        rejected as a possible jump to another branch.
    fold_tol : float
        Folds are located until |dlam/ds| at the fold is below this.
    locate_folds : bool
        Locate folds (otherwise only detect them).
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
