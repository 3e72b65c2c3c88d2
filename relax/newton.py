"""Damped Newton on a staircase system (affine-invariant damping).

Each iteration factors the Jacobian once.  A trial step y + lam dy is
accepted when the simplified correction, computed with the same factors,
shrinks: ||J^{-1} R(y + lam dy)|| <= (1 - lam/4) ||dy|| (Deuflhard's natural
monotonicity test).  This test is invariant under scaling of the equations,
which matters here: the rows of a boundary-value problem mix positions,
angles, forces and moments of very different sizes.
"""
import math
from dataclasses import dataclass, field

import numpy as np

from ._check import integer, real
from ._memory import small_pages
from .staircase import SingularMatrixError, StaircaseLU, Workspace

CONVERGED = 0
MAX_ITERATIONS = 1
DAMPING_FAILED = 2
SINGULAR = 3
NOT_FINITE = 4

MESSAGES = {
    CONVERGED: "converged: scaled correction below xtol and residual below ftol",
    MAX_ITERATIONS: "not converged: iteration limit reached",
    DAMPING_FAILED: "not converged: damping factor fell below lambda_min",
    SINGULAR: "not converged: singular Jacobian",
    NOT_FINITE: "not converged: residual or correction not finite",
}


@dataclass
class NewtonResult:
    """Outcome of `newton`.

    Attributes
    ----------
    y : ndarray, shape (M, n)
        Last iterate (a solution only when `converged`).
    converged : bool
    status : int
        One of the module constants; `message` says it in words.
    iterations : int
        Jacobian factorizations done.
    residual_history : list of float
        Max-norm of the residual at the start and after every iteration.
    correction_history : list of float
        Scaled RMS norm of every full Newton correction.
    damping_history : list of float
        Accepted damping factor of every iteration.
    residual_norm : float
        Max-norm of the residual at `y`.
    """
    y: np.ndarray
    converged: bool
    status: int
    message: str
    iterations: int
    residual_history: list = field(default_factory=list)
    correction_history: list = field(default_factory=list)
    damping_history: list = field(default_factory=list)
    residual_norm: float = np.nan


def _scale(Y):
    # (array methods: numpy's function wrappers cost a few us a call, and a
    # coarse solve makes hundreds of such calls)
    return np.maximum(np.abs(Y).max(axis=0), 1.0)


def _norm(dY, scale):
    # a dot product rather than mean(x**2): on a coarse mesh, where a whole
    # solve takes a few ms, numpy's mean was a tenth of it
    q = (dY / scale).ravel()
    return math.sqrt(float(np.dot(q, q)) / q.size)


def _max_abs(R):
    """max |R_i|: nan or inf where R is not finite, so that one call is
    also the finiteness check."""
    return float(np.abs(R).max())


def _residual_small(R, Y, ftol):
    """The residual max-norm, and whether it is below ftol times the
    largest component scale (the residual half of convergence)."""
    rn = _max_abs(R)
    return rn, rn <= ftol * float(_scale(Y).max())


def _residual_converged(R, Y, ftol, res):
    """`_residual_small`, with the norm recorded in `res`."""
    rn, ok = _residual_small(R, Y, ftol)
    res.append(rn)
    return ok


@small_pages
def newton(system, Y0, p, xtol=1e-10, ftol=1e-9, max_iter=30, lambda_min=1e-4, memory="auto",
           callback=None):
    """Solve ``system.residual(Y, p) = 0`` by damped Newton.

    Parameters
    ----------
    system : object
        With ``residual(Y, p)`` and ``linearize(Y, p)`` (see `BoxSystem`).
    Y0 : ndarray, shape (M, n)
        Starting iterate.
    p : ndarray
        Parameters passed to the kernels.
    xtol : float
        Convergence when a full Newton correction has scaled RMS norm below
        this; the scale of component i is max(1, max over nodes |y_i|).
    ftol : float
        ... and the residual max-norm is below ``ftol * max(scale)``.
    max_iter : int
        Jacobian factorizations allowed.
    lambda_min : float
        Smallest damping factor tried before giving up.
    memory : {"auto", "factor", "stream"}
        ``factor``: the Jacobian is factored (in place of its blocks) and
        the damping test solves with the same factors (affine invariant).
        ``stream``: the Jacobian is eliminated a chunk at a time as it is
        made and never held (`relax.stream`, 40 % of the memory); the
        damping test is then on the residual: a step lam dY is taken when
        the RMS residual falls by the factor 1 - lam/4 (Deuflhard's
        residual-based variant), and Newton also stops when the residual is
        below ftol and the estimate of the next correction from the last
        two, |dY_k| |dY_k| / |dY_k-1|, is below xtol.  ``auto``: ``stream``
        when the factors would take more than STREAM_ABOVE_BYTES and the
        system can stream.
    callback : callable, optional
        Called with no arguments before every factorization (each can take
        seconds on a fine mesh); an exception raised in it propagates, so a
        caller can stop a long solve between them.

    Returns
    -------
    NewtonResult
    """
    if memory not in ("auto", "factor", "stream"):
        raise ValueError(f"memory = {memory!r} is not one of 'auto', 'factor', 'stream'")
    xtol, ftol, max_iter, lambda_min = check_options(xtol, ftol, max_iter, lambda_min)
    if memory == "auto":
        memory = "stream" if (hasattr(system, "stream") and
                              factor_bytes(system) > STREAM_ABOVE_BYTES) else "factor"
    if memory == "stream":
        return _newton_streaming(system, Y0, p, xtol, ftol, max_iter, lambda_min, callback)
    Y = np.array(Y0, dtype=float)
    shape = Y.shape
    p = np.ascontiguousarray(p, dtype=float)
    # the Jacobian is used up by its factorization: Newton asks for the
    # system's own buffers and factors in place, so a large solve holds one
    # copy of the blocks (2 n^2 M doubles) and allocates nothing per iteration
    R, *blocks = system.linearize(Y, p, reuse=True)
    res = [_max_abs(R)]
    corr, damp = [], []
    lam = 1.0
    # the system's own factor arrays when it offers them (so repeated solves
    # on one mesh allocate nothing), else arrays for this solve
    ws = getattr(system, "workspace", None) or Workspace()

    def done(status):
        rn = _max_abs(R)
        return NewtonResult(Y, status == CONVERGED, status, MESSAGES[status], len(corr),
                            res, corr, damp, rn if math.isfinite(rn) else np.inf)

    if not math.isfinite(res[0]):
        return done(NOT_FINITE)
    for _ in range(max_iter):
        if callback is not None:
            callback()
        try:
            lu = StaircaseLU(*blocks, workspace=ws, overwrite=True)
        except SingularMatrixError:
            return done(SINGULAR)
        dY = -lu.solve(R).reshape(shape)
        scale = _scale(Y)
        ndx = _norm(dY, scale)
        corr.append(ndx)
        if not np.isfinite(ndx):
            return done(NOT_FINITE)
        if ndx <= xtol:
            Y = Y + dY
            R = system.residual(Y, p)
            damp.append(1.0)
            if _residual_converged(R, Y, ftol, res):
                return done(CONVERGED)
            R, *blocks = system.linearize(Y, p, reuse=True)
            continue
        while True:
            Yt = Y + lam * dY
            Rt = system.residual(Yt, p)
            if np.all(np.isfinite(Rt)):
                dYbar = -lu.solve(Rt).reshape(shape)
                theta = _norm(dYbar, scale) / ndx
                if theta <= 1.0 - lam / 4.0:
                    break
                # Deuflhard's estimate of the damping that would have passed
                w = _norm(dYbar - (1.0 - lam) * dY, scale)
                lam_new = min(0.5 * lam, lam * lam * ndx / (2.0 * w)) if w > 0 else 0.5 * lam
            else:
                lam_new = 0.5 * lam
            lam = max(lam_new, 0.1 * lam)
            if lam < lambda_min:
                return done(DAMPING_FAILED)
        damp.append(lam)
        Y = Yt
        if lam == 1.0 and _norm(dYbar, scale) <= xtol:
            # the simplified correction is already below tolerance: take it
            # rather than paying for one more factorization
            Y = Y + dYbar
            R = system.residual(Y, p)
            if _residual_converged(R, Y, ftol, res):
                return done(CONVERGED)
        R, *blocks = system.linearize(Y, p, reuse=True)
        res.append(_max_abs(R))
        lam = min(1.0, 4.0 * lam)
    return done(MAX_ITERATIONS)


def check_options(xtol, ftol, max_iter, lambda_min):
    """ValueError naming the first of Newton's options out of range (xtol
    = -1 gave "not converged" after max_iter factorizations, as if the
    problem were at fault): the options as plain numbers."""
    return (real("xtol", xtol, 0.0), real("ftol", ftol, 0.0), integer("max_iter", max_iter, 1),
            real("lambda_min", lambda_min, 0.0, 1.0, lo_open=True, hi_open=True))


# above this the default Newton streams (the factors of 1e5 nodes of n = 15
# would be 470 MB; the switch comes at about 57,000 nodes)
STREAM_ABOVE_BYTES = 256 * 2 ** 20


def factor_bytes(system):
    """Memory of the reusable staircase factors of one Jacobian of `system`."""
    n, nl, M = system.n, system.n_left, system.M
    return 8 * (nl + 2 * n) * n * (M - 1)


def _rms(R):
    return math.sqrt(float(np.dot(R, R)) / R.size)


def _newton_streaming(system, Y0, p, xtol, ftol, max_iter, lambda_min, callback=None):
    from .problem import ChunkError
    from .stream import stream_solve
    Y = np.array(Y0, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    res, corr, damp = [], [], []
    R = None

    def done(status):
        if R is not None:
            rn = _max_abs(R)
        elif status == DAMPING_FAILED:  # R at Y was let go, its norm kept
            rn = res[-1]
        else:  # (a singular or failed solve let R at Y go: made again, once)
            rn = _max_abs(system.residual(Y, p))
        return NewtonResult(Y, status == CONVERGED, status, MESSAGES[status], len(corr),
                            res, corr, damp, rn if math.isfinite(rn) else np.inf)

    def step(Y):
        try:
            return stream_solve(system, Y, p), None
        except SingularMatrixError:
            return None, SINGULAR
        except ChunkError:
            return None, NOT_FINITE

    if callback is not None:
        callback()
    out, why = step(Y)
    if out is None:
        return done(why)
    (R, dY), out = out, None
    res.append(_max_abs(R))
    if not math.isfinite(res[-1]):
        return done(NOT_FINITE)
    lam = 1.0
    for _ in range(max_iter):
        scale = _scale(Y)
        ndx = _norm(dY, scale)
        corr.append(ndx)
        if not np.isfinite(ndx):
            return done(NOT_FINITE)
        if ndx <= xtol:
            Y = Y + dY
            R = dY = None  # freed before the residual is made
            R = system.residual(Y, p)
            damp.append(1.0)
            if _residual_converged(R, Y, ftol, res):
                return done(CONVERGED)
        else:
            r0 = _rms(R)
            # only R's norms count from here (res[-1] is its max): at 1e5
            # nodes every state-sized array alive while a trial residual is
            # made adds 12 MB to the solve's peak, so R, the last trial and
            # the temporary of Y + lam dY go first
            R = None
            while True:
                Yt = Rt = None
                Yt = np.multiply(dY, lam)
                Yt += Y
                Rt = system.residual(Yt, p)
                if np.all(np.isfinite(Rt)):
                    rt = _rms(Rt)
                    if rt <= (1.0 - lam / 4.0) * r0:
                        break
                    # half the minimizer of the quadratic through |R|^2 at 0
                    # and lam with slope -2|R0|^2 at 0 (the Newton direction)
                    lam_new = lam * lam * r0 * r0 / (2.0 * (rt * rt - (1.0 - 2.0 * lam) * r0 * r0))
                    lam_new = min(0.5 * lam, lam_new) if lam_new > 0 else 0.5 * lam
                else:
                    lam_new = 0.5 * lam
                lam = max(lam_new, 0.1 * lam)
                if lam < lambda_min:
                    return done(DAMPING_FAILED)
            damp.append(lam)
            Y = Yt
            # With no factors there is no simplified correction to stop on;
            # in its place the a-priori estimate of the next correction from
            # the contraction of the last two full steps, theta * |dY|,
            # which overestimates it by 1/theta once Newton is quadratic:
            # it saves the linearization that would only confirm it
            if lam == 1.0 and len(damp) >= 2 and damp[-2] == 1.0:
                theta = corr[-1] / corr[-2]
                if theta <= 0.25 and theta * corr[-1] <= xtol:
                    # (recorded only if it ends the solve: else the next
                    # step records the residual at this Y)
                    rn, ok = _residual_small(Rt, Y, ftol)
                    if ok:
                        R = Rt
                        res.append(rn)
                        return done(CONVERGED)
            del Yt, Rt
        # the last residual and correction go before the next are made:
        # at 1e5 nodes each is 12 MB, and this path exists to save memory
        R = dY = None
        if callback is not None:
            callback()
        out, why = step(Y)
        if out is None:
            return done(why)
        # (and `out` lets them go too: holding the last pair through the
        # next solve cost 23 MB at the peak, at 1e5 nodes)
        (R, dY), out = out, None
        res.append(_max_abs(R))
        lam = min(1.0, 4.0 * lam)
    return done(MAX_ITERATIONS)
