"""continuation: pseudo-arclength continuation over any relax problem.

``continuation(problem, Y0, lam0, options)``: the problem (a relax system
with one parameter made unknown), the starting point and the settings, kept
apart as in BifurcationKit.  Knows nothing about rods.
"""
from .branch import Branch, Fold
from .options import ContinuationOptions
from .palc import continuation, correct, locate_fold
from .problem import ContinuationProblem

__all__ = ["continuation", "ContinuationProblem", "ContinuationOptions", "Branch", "Fold",
           "correct", "locate_fold"]
