"""relax: Newton relaxation of boundary-value problems on meshes with doubled
nodes, solved by a bordered staircase LU.  Knows nothing about rods."""
from .jacobian_check import check_jacobians
from .mesh import BreaksError, Mesh
from .newton import NewtonResult, newton
from .problem import SCHEMES, BoxSystem, BVProblem, make_system
from .staircase import SingularMatrixError, StaircaseLU, Workspace, staircase_to_sparse
from . import jit as _jit

_jit.lock_caches()

__all__ = ["Mesh", "BVProblem", "BoxSystem", "make_system", "SCHEMES", "newton", "NewtonResult",
           "StaircaseLU", "SingularMatrixError", "Workspace", "staircase_to_sparse",
           "check_jacobians", "BreaksError"]
