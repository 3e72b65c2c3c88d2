"""One steady state at a requested chi, on a named branch."""
import math
from dataclasses import dataclass, field

import numpy as np

from relax import newton

from .model import OBSERVABLES, observables, rest_state, rod_mesh, rod_system
from .parameters import RodParameters

DEFAULT_NODES = 1600
CHI_START = 1e-2  # below this Newton starts from the rest state itself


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


def solve_at(params, mesh, Y0, scheme="box", **newton_options):
    """Newton at `params` from the guess Y0 on `mesh`; a `relax.NewtonResult`."""
    return newton(rod_system(params, mesh, scheme), Y0, params.as_array(), **newton_options)


class BranchNotFound(RuntimeError):
    """The requested branch does not exist at this chi (or was not found)."""


BRANCHES = ("connected", "second")


def solve(params, nodes=DEFAULT_NODES, branch="connected", mesh=None, chi_start=CHI_START,
          scheme="box", **newton_options):
    """Steady state of the rod at ``params.chi``.

    ``branch="connected"``: the state on the branch through the rest state.
    Below `chi_start` Newton starts from the rest state itself; above, the
    branch is followed from chi_start by pseudo-arclength continuation in
    log chi (through folds, if it has any) and the state is taken where it
    reaches chi.  ``branch="second"``: the other stable state at chi
    (folded if the connected one extends, and the reverse), found by
    continuation in alpha from a rod that is unambiguously so (see
    `rodmodel.trace`).  The result is polished by Newton at fixed chi,
    whose history is reported.

    Parameters
    ----------
    params : RodParameters
    nodes : int
        Mesh points in all (spacing about 1/nodes), 8 <= nodes <= 1e7.
    branch : {"connected", "second"}
    mesh : relax.Mesh, optional
        Use this mesh (its breaks must be the kink positions) instead of the
        uniform one of `nodes` points; for refinement studies.
    chi_start : float
        Where continuation starts.
    scheme : {"box", "gauss2", "gauss3"}
        Discretization: box (implicit midpoint, order 2) or Gauss-Legendre
        collocation with 2 or 3 stages (orders 4 and 6).
    **newton_options
        Passed to `relax.newton` (xtol, ftol, max_iter, lambda_min).

    Returns
    -------
    RodSolution

    Raises
    ------
    ConvergenceError
        When chi cannot be reached.
    BranchNotFound
        When ``branch="second"`` and the rod has no second state at chi.
    ValueError
        For a bad `nodes` or `branch`.
    """
    if not isinstance(params, RodParameters):
        raise ValueError("params must be a RodParameters")
    if isinstance(nodes, bool) or not isinstance(nodes, (int, np.integer)) or not 8 <= nodes <= 10**7:
        raise ValueError(f"nodes = {nodes!r} is out of range: allowed an integer 8 <= nodes <= 1e7")
    if branch not in BRANCHES:
        raise ValueError(f"branch = {branch!r} is not one of {BRANCHES}")
    if mesh is None:
        mesh = rod_mesh(params, int(nodes))
    elif not np.allclose(mesh.breaks, params.breaks, rtol=0, atol=1e-15):
        raise ValueError(f"mesh breaks {mesh.breaks.tolist()} are not the kinks {params.breaks}")
    chi = params.chi
    if branch == "connected" and chi <= chi_start:
        guess = rest_state(params, mesh)
    else:
        from .trace import connected_branch, label_of, other_state
        br = connected_branch(params, mesh, min(chi_start, chi), chi, scheme=scheme)
        if abs(br.last_lam - math.log(chi)) > 1e-12 * max(1.0, abs(math.log(chi))):
            raise ConvergenceError(f"could not reach chi = {chi:g} on the connected branch: "
                                   f"{br.stop_reason}", None, br.value[-1] if br.value else None)
        guess = br.last_state
        if branch == "second":
            want = "extended" if label_of(guess[-1, 2], params) == "folded" else "folded"
            guess, why = other_state(params, mesh, chi, want, min(chi_start, chi),
                                     scheme=scheme)
            if guess is None:
                raise BranchNotFound(f"no second state at chi = {chi:g}: {why}")
    result = solve_at(params, mesh, guess, scheme, **newton_options)
    if not result.converged:
        raise ConvergenceError(f"Newton at chi = {chi:g}: {result.message}", result, chi)
    return _solution(params, mesh, result)


def _solution(params, mesh, result):
    Y = result.y
    if not np.all(np.isfinite(Y)):
        raise ConvergenceError("solution not finite", result, params.chi)
    return RodSolution(params, mesh, Y, True, result.iterations, result.residual_norm,
                       list(result.residual_history), observables(params, mesh, Y))


__all__ = ["solve", "solve_at", "RodSolution", "ConvergenceError", "BranchNotFound",
           "OBSERVABLES"]
