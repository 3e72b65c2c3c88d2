"""rodmodel: the twirled kinked rod of MODEL.md on the relax engine."""
from .linear import linear_twist_held, linear_y
from .model import OBSERVABLES, ROD, observables, rest_state, rod_mesh, rod_system
from .parameters import RodParameters
from .solve import (DEFAULT_NODES, BranchNotFound, ConvergenceError, RodSolution, solve,
                    solve_at)

__version__ = "0.1.0"

__all__ = ["RodParameters", "solve", "solve_at", "RodSolution", "ConvergenceError",
           "BranchNotFound",
           "linear_y", "linear_twist_held", "observables", "rest_state", "rod_mesh",
           "rod_system", "ROD", "OBSERVABLES", "DEFAULT_NODES"]
