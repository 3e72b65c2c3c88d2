"""Newton corrections without holding the Jacobian (for very large meshes).

`stream_solve` asks the system for its Jacobian a chunk of pairs at a time
(`System.stream`) and eliminates each chunk as it comes (`_stream`), so
that of the whole linearization only n (n + 1) numbers per pair remain,
about 1.9 kB per node for n = 15 against 4.7 kB for the factors of
`StaircaseLU` (which a damping test can solve with again) and 3.6 kB for
the blocks themselves.  At 1e5 nodes that is 190 MB instead of 470 MB.
The price: one right-hand side per linearization, so Newton's damping
test on this path is on the residual (see `relax.newton`).
"""
import numpy as np

from . import _stream
from ._staircase import dims
from .staircase import SingularMatrixError


def stream_solve(system, Y, p):
    """``(R, dY)``: the residual at Y and the Newton correction
    dY = -F_Y^{-1} R, shape (M, n).  Raises SingularMatrixError, or the
    system's ChunkError where the residual is not defined."""
    n, nl, M = system.n, system.n_left, system.M
    C = getattr(system, "_stream_C", None)
    if C is None or C.shape[0] != M - 1:
        C = system._stream_C = np.empty((M - 1, n, n))
    # d becomes dY in place (back substitution reads d_j before writing
    # x_j): one state-sized array less at the peak, 12 MB at 1e5 nodes; it
    # is new every call because the caller keeps dY
    d = np.empty((M, n))
    ntup, nltup, _ = dims(n, nl, 0)
    gen = system.stream(Y, p)
    R, Lb, Rb = next(gen)
    E = R[nl:nl + n * (M - 1)].reshape(M - 1, n)
    left = np.empty((nl, n + 1))
    left[:, :n] = Lb
    left[:, n] = -R[:nl]
    for a, b, S, T in gen:
        if not _stream.eliminate(ntup, nltup, S, T, -E[a:b], left, C[a:b], d[a:b]):
            gen.close()
            raise SingularMatrixError("staircase matrix is singular (zero pivot in a panel)")
    A = np.vstack([left[:, :n], Rb])
    rhs = np.concatenate([left[:, n], -R[nl + n * (M - 1):]])
    try:
        ylast = np.linalg.solve(A, rhs)
    except np.linalg.LinAlgError:
        raise SingularMatrixError("staircase matrix is singular (the final block)") from None
    _stream.back_substitute(C, d, ylast, d)
    return R, d
