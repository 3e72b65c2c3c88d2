"""What a continuation run keeps: points, folds, and why it stopped."""
from dataclasses import dataclass, field

import numpy as np


@dataclass
class Fold:
    """A located saddle-node (fold) of the branch.

    Attributes
    ----------
    lam : float
        Continuation variable at the fold (log of the parameter for a
        log continuation); `value` is the parameter itself.
    value : float
    values : dict
        Observables at the fold.
    state : ndarray
        Node unknowns at the fold.
    after_point : int
        The fold lies between points after_point and after_point + 1.
    tangent_lam : float
        |dlam/ds| at the located point (zero at an exact fold).
    det_sign_changed : bool
        Whether sign(det F_y) changed between the two neighbouring points:
        the second, independent fold indicator.
    located : bool
        False when only detected (location off or not converged).
    component : int
        Which continuation variable turned (always 0 on a plain branch).
    point : ndarray
        All parameter values at the located point.
    tangent : tuple
        Unit tangent (state part, parameter part) at the located point; at
        a fold of a plain branch its state part is the null vector of F_y.
    error_estimate : dict, optional
        Estimated absolute error of the located values (parameter and
        observables), when the caller made one (e.g. on a finer mesh).
    """
    lam: float
    value: float
    values: dict
    state: np.ndarray
    after_point: int
    tangent_lam: float
    det_sign_changed: bool
    located: bool = True
    component: int = 0
    point: np.ndarray = None
    tangent: tuple = None
    error_estimate: dict = None


@dataclass
class Branch:
    """Points of a branch, in the order they were traced.

    Every stored point is a converged corrector solution.  Per point: `lam`,
    `value` (parameter), `arclength`, `step_size` (the predictor step that
    reached it; nan where it landed on a bound), `tangent_lam` (dlam/ds),
    `det_sign` (sign of det F_y), `newton_iterations`, `residual_norm` and
    the observables in `values`.  `states` holds the node unknowns of the
    points in `state_index` only (first, last and every `profile_stride`-th).
    """
    name: str
    param_name: str
    lam: list = field(default_factory=list)
    value: list = field(default_factory=list)
    arclength: list = field(default_factory=list)
    step_size: list = field(default_factory=list)
    tangent_lam: list = field(default_factory=list)
    det_sign: list = field(default_factory=list)
    newton_iterations: list = field(default_factory=list)
    residual_norm: list = field(default_factory=list)
    values: dict = field(default_factory=dict)
    states: list = field(default_factory=list)
    state_index: list = field(default_factory=list)
    folds: list = field(default_factory=list)
    indicator_mismatches: list = field(default_factory=list)
    stop_reason: str = ""
    steps_rejected: int = 0
    last_state: np.ndarray = None
    last_tangent: tuple = None
    # the continuation variable(s) at the last point: None where the
    # corrector failed at the start and there is none
    last_lam: object = None

    def __len__(self):
        return len(self.lam)

    def array(self, name):
        """One per-point quantity as an array (an observable or a field)."""
        if name in self.values:
            return np.asarray(self.values[name], dtype=float)
        return np.asarray(getattr(self, name), dtype=float)
