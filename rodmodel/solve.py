"""One steady state: from rest to the requested chi by stepping chi."""
import math
from dataclasses import dataclass, field

import numpy as np

from relax import newton

from .model import OBSERVABLES, observables, rest_state, rod_mesh, rod_system
from .parameters import RodParameters

DEFAULT_NODES = 1600
CHI_FIRST = 1.0  # below this the rest state is close enough to start Newton


class ConvergenceError(RuntimeError):
    """Newton did not converge; `result` holds the last NewtonResult."""

    def __init__(self, message, result=None, chi=None):
        super().__init__(message)
        self.result = result
        self.chi = chi


@dataclass
class RodSolution:
    """A converged steady state.

    Attributes
    ----------
    params : RodParameters
    mesh : relax.Mesh
    s : ndarray, shape (M,)
        Arclength of every node (the kink appears twice).
    state : ndarray, shape (M, 15)
        Columns r, d3, d1, F, M (x, y, z each), as in MODEL.md.
    converged : bool
        Always True for a returned solution; failures raise ConvergenceError.
    newton_iterations : int
        Newton iterations of the last solve (at the requested chi).
    residual_norm : float
        Max-norm of the discrete residual.
    residual_history : list of float
        Residual max-norm at every Newton iterate of the last solve.
    chi_steps : int
        Values of chi solved on the way from rest.
    z_end, x_end, y_end, twist_held, twist_free, moment_held, r_perp_max : float
        Observables named as in MODEL.md.
    """
    params: RodParameters
    mesh: object
    state: np.ndarray
    converged: bool
    newton_iterations: int
    residual_norm: float
    residual_history: list
    chi_steps: int
    values: dict = field(repr=False)

    def __post_init__(self):
        for k, v in self.values.items():
            setattr(self, k, v)

    @property
    def s(self):
        return self.mesh.s

    @property
    def nodes(self):
        return self.mesh.nodes


def solve_at(params, mesh, Y0, **newton_options):
    """Newton at `params` from the guess Y0 on `mesh`; a `relax.NewtonResult`."""
    return newton(rod_system(params, mesh), Y0, params.as_array(), **newton_options)


def solve(params, nodes=DEFAULT_NODES, initial=None, max_steps=400, mesh=None,
          **newton_options):
    """Steady state of the rod at ``params.chi``.

    Starting from the rest state (chi = 0), chi is stepped up geometrically;
    each step starts Newton from a secant prediction in log chi, and a step
    that fails is halved.  This follows the branch connected to the rest
    state as long as it has no fold below the requested chi.

    Parameters
    ----------
    params : RodParameters
    nodes : int
        Mesh points in all (spacing about 1/nodes), at least 8.
    initial : RodSolution, optional
        Start from this solution (same kinks and mesh) instead of rest.
    mesh : relax.Mesh, optional
        Use this mesh (its breaks must be the kink positions) instead of the
        uniform one of `nodes` points; for refinement studies.
    max_steps : int
        Most chi values tried on the way.
    **newton_options
        Passed to `relax.newton` (xtol, ftol, max_iter, lambda_min).

    Returns
    -------
    RodSolution

    Raises
    ------
    ConvergenceError
        When chi cannot be reached.
    ValueError
        For a bad `nodes`.
    """
    if not isinstance(params, RodParameters):
        raise ValueError("params must be a RodParameters")
    if isinstance(nodes, bool) or not isinstance(nodes, (int, np.integer)) or not 8 <= nodes <= 10**7:
        raise ValueError(f"nodes = {nodes!r} is out of range: allowed an integer 8 <= nodes <= 1e7")
    if mesh is None:
        mesh = rod_mesh(params, int(nodes))
    elif not np.allclose(mesh.breaks, params.breaks, rtol=0, atol=1e-15):
        raise ValueError(f"mesh breaks {mesh.breaks.tolist()} are not the kinks {params.breaks}")
    target = params.chi
    if initial is not None:
        if initial.mesh.s.shape != mesh.s.shape or initial.params.kinks != params.kinks:
            raise ValueError("initial must be a solution for the same kinks and nodes")
        path = [(initial.params.chi, initial.state)]
    else:
        path = [(0.0, rest_state(params, mesh))]
    steps = 0
    if abs(path[-1][0] - target) <= 1e-14 * max(1.0, target):
        result = solve_at(params, mesh, path[-1][1], **newton_options)
        if not result.converged:
            raise ConvergenceError(f"Newton at chi = {target:g}: {result.message}", result, target)
        return _solution(params, mesh, result, 1)
    # step in u = log(chi); the first step from rest goes to min(target, CHI_FIRST)
    du = math.log(2.0)
    first = min(target, CHI_FIRST)
    result = None
    while steps < max_steps:
        chi0 = path[-1][0]
        if chi0 == 0.0:
            chi1 = first
        else:
            chi1 = math.exp(math.log(chi0) + math.copysign(du, target - chi0))
            if (chi1 - target) * (chi0 - target) <= 0:
                chi1 = target
        result = solve_at(params.replace(chi=chi1), mesh, _predict(path, chi1), **newton_options)
        steps += 1
        if result.converged:
            path = path[-1:] + [(chi1, result.y)]
            if chi1 == target:
                return _solution(params, mesh, result, steps)
            if result.iterations <= 4:
                du = min(2.0 * du, math.log(4.0))
        elif chi0 == 0.0:
            first *= 0.1
            if first < 1e-8:
                break
        else:
            du *= 0.5
            if du < 1e-4:
                break
    last = path[-1][0]
    why = result.message if result is not None else "no step"
    raise ConvergenceError(f"could not reach chi = {target:g} (last converged chi = {last:g}, "
                           f"{steps} steps): {why}", result, last)


def _predict(path, chi):
    """Starting guess at chi from the last solutions on the path."""
    if len(path) == 1:
        return path[0][1]
    (ca, Ya), (cb, Yb) = path[-2], path[-1]
    if ca == 0.0:
        # from rest the deformation grows in proportion to chi
        return Ya + (Yb - Ya) * (chi / cb)
    w = (math.log(chi) - math.log(cb)) / (math.log(cb) - math.log(ca))
    return Yb + w * (Yb - Ya)


def _solution(params, mesh, result, steps):
    Y = result.y
    if not np.all(np.isfinite(Y)):
        raise ConvergenceError("solution not finite", result, params.chi)
    return RodSolution(params, mesh, Y, True, result.iterations, result.residual_norm,
                       list(result.residual_history), steps, observables(params, mesh, Y))


__all__ = ["solve", "solve_at", "RodSolution", "ConvergenceError", "OBSERVABLES"]
