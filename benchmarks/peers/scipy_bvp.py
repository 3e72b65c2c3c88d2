"""Peer solver: the kinked rod of MODEL.md with `scipy.integrate.solve_bvp`.

An independent implementation of the same model, written as a careful user
of scipy would write it, to cross-check `rodmodel` and to benchmark against
it.  Nothing here imports the package's kernels.

Formulation
-----------
The two legs are mapped to t in [0, 1] and stacked into 30 unknowns,
``Y = (y1, y2)``, each ``y = (r, d3, d1, F, M)`` (x, y, z each):

* leg 1 (held), s = l1 t:                 dy1/dt =  l1 f(y1)
* leg 2 (free), s = 1 - (1 - l1) t:       dy2/dt = -(1 - l1) f(y2)

so that leg 2 runs backwards from the free end and every boundary condition
is separated:

* t = 0: y1 clamped (r = 0, d3 = zhat, d1 = xhat; 9 conditions) and y2 free
  (F = 0, M = 0; 6 conditions);
* t = 1: the kink between y1(1) (s = l1-) and y2(1) (s = l1+): r, F, M
  continuous and the frame turned by alpha about d2 (15 conditions).

f is MODEL.md's right-hand side with Omega = M + (1/Gamma - 1)(M.d3) d3.
solve_bvp gets the analytic Jacobians `fun_jac` (shape (30, 30, m)) and
`bc_jac`.

API
---
`rest_guess(params, t)`, `solve_peer(params, tol, guess, t, max_nodes)` (one
solve_bvp call) and `trace_peer(params, chi_values, tol)` (natural-parameter
continuation in chi).  `params` is any object with attributes chi, alpha
(radians), l1, G, Gamma, rho, kappa_r, e.g. `rodmodel.RodParameters`
(single kink only).
"""
import math
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np
from scipy.integrate import solve_bvp

N_LEG = 15
N = 2 * N_LEG
MAX_NODES = 20_000  # SuperLU ran out of memory on 48601 nodes (1.46e6 unknowns)
DEFAULT_GUESS_NODES = 51

_NAMES = ("chi", "alpha", "l1", "G", "Gamma", "rho", "kappa_r")
_I3 = np.eye(3)[:, :, None]
_ZHAT_SKEW = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]])  # zhat x .
_EZ = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------- parameters
def _as_params(params, **changes):
    """A plain namespace of the seven floats (single kink only)."""
    kinks = getattr(params, "kinks", None)
    if kinks is not None and len(kinks) != 1:
        raise ValueError("the scipy peer handles a single kink only")
    d = {k: float(getattr(params, k)) for k in _NAMES}
    d.update({k: float(v) for k, v in changes.items()})
    if not 0.0 < d["l1"] < 1.0:
        raise ValueError(f"l1 = {d['l1']} must lie in (0, 1)")
    if d["Gamma"] <= 0.0:
        raise ValueError(f"Gamma = {d['Gamma']} must be positive")
    return SimpleNamespace(**d)


# --------------------------------------------------------------------------- one leg
def _cross(a, b):
    """Cross product of (3, m) arrays along axis 0."""
    return np.array([a[1] * b[2] - a[2] * b[1],
                     a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _skew(a):
    """(3, m) -> (3, 3, m) with skew(a)[:, :, k] @ b = a[:, k] x b."""
    z = np.zeros_like(a[0])
    return np.array([[z, -a[2], a[1]],
                     [a[2], z, -a[0]],
                     [-a[1], a[0], z]])


def _mat(A, B):
    """Batched 3x3 products, (3, 3, m) @ (3, 3, m)."""
    return np.einsum("ijm,jkm->ikm", A, B)


def rod_rhs(y, p):
    """MODEL.md's f(y) = dy/ds for states y of shape (15, m)."""
    r, d3, d1, F, M = y[0:3], y[3:6], y[6:9], y[9:12], y[12:15]
    c = 1.0 / p.Gamma - 1.0
    mu = np.sum(M * d3, axis=0)
    Om = M + c * mu * d3
    v = np.array([-r[1], r[0], np.zeros_like(r[0])])  # zhat x r
    w = np.sum(d3 * v, axis=0)
    out = np.empty_like(y)
    out[0:3] = d3
    out[3:6] = _cross(Om, d3)
    out[6:9] = _cross(Om, d1)
    out[9:12] = p.chi * (p.rho * d3 * w + v - d3 * w)
    out[11] -= p.G
    out[12:15] = -_cross(d3, F) + p.chi * p.kappa_r * d3 * d3[2]
    return out


def rod_rhs_jac(y, p):
    """df/dy of `rod_rhs`, shape (15, 15, m)."""
    r, d3, d1, F, M = y[0:3], y[3:6], y[6:9], y[9:12], y[12:15]
    m = y.shape[1]
    c = 1.0 / p.Gamma - 1.0
    mu = np.sum(M * d3, axis=0)
    Om = M + c * mu * d3
    v = np.array([-r[1], r[0], np.zeros_like(r[0])])
    w = np.sum(d3 * v, axis=0)
    dOm_dd3 = c * (d3[:, None] * M[None, :] + mu * _I3)   # d Omega_i / d d3_j
    dOm_dM = _I3 + c * d3[:, None] * d3[None, :]           # d Omega_i / d M_j
    S_Om, S_d3, S_d1 = _skew(Om), _skew(d3), _skew(d1)

    J = np.zeros((N_LEG, N_LEG, m))
    J[0:3, 3:6] = _I3
    # d3' = Omega x d3 = -d3 x Omega
    J[3:6, 3:6] = S_Om - _mat(S_d3, dOm_dd3)
    J[3:6, 12:15] = -_mat(S_d3, dOm_dM)
    # d1' = Omega x d1
    J[6:9, 3:6] = -_mat(S_d1, dOm_dd3)
    J[6:9, 6:9] = S_Om
    J[6:9, 12:15] = -_mat(S_d1, dOm_dM)
    # F' = chi [v + (rho - 1) d3 (d3.v)] - G zhat,  dv/dr = [zhat]x
    P = _I3 + (p.rho - 1.0) * d3[:, None] * d3[None, :]
    J[9:12, 0:3] = p.chi * np.einsum("ijm,jk->ikm", P, _ZHAT_SKEW)
    J[9:12, 3:6] = p.chi * (p.rho - 1.0) * (w * _I3 + d3[:, None] * v[None, :])
    # M' = -d3 x F + chi kappa_r d3 (d3.zhat)
    J[12:15, 3:6] = _skew(F) + p.chi * p.kappa_r * (d3[2] * _I3 + d3[:, None] * _EZ[None, :, None])
    J[12:15, 9:12] = -S_d3
    return J


# --------------------------------------------------------------------------- two legs
def make_fun(p):
    """solve_bvp's fun(t, Y) and fun_jac(t, Y) for the stacked two-leg system."""
    a, b = p.l1, -(1.0 - p.l1)

    def fun(t, Y):
        out = np.empty_like(Y)
        out[:N_LEG] = a * rod_rhs(Y[:N_LEG], p)
        out[N_LEG:] = b * rod_rhs(Y[N_LEG:], p)
        return out

    def fun_jac(t, Y):
        J = np.zeros((N, N, Y.shape[1]))
        J[:N_LEG, :N_LEG] = a * rod_rhs_jac(Y[:N_LEG], p)
        J[N_LEG:, N_LEG:] = b * rod_rhs_jac(Y[N_LEG:], p)
        return J

    return fun, fun_jac


def make_bc(p):
    """solve_bvp's bc(ya, yb) and bc_jac(ya, yb): 15 conditions at t = 0, 15 at t = 1."""
    ca, sa = math.cos(p.alpha), math.sin(p.alpha)
    H = 0        # leg-1 offsets
    R, D3, D1, F, M = 0, 3, 6, 9, 12
    Fr = N_LEG   # leg-2 offset

    # t = 0: rows 0..8 clamp leg 1, rows 9..14 free end (leg 2)
    Ja = np.zeros((N, N))
    Ja[0:9, H:H + 9] = np.eye(9)
    Ja[9:15, Fr + F:Fr + F + 6] = np.eye(6)
    # t = 1: rows 15..29 kink, y2(1) - T y1(1)
    Jb = np.zeros((N, N))
    e = np.eye(3)
    for row, off in ((15, R), (18, F), (21, M)):
        Jb[row:row + 3, Fr + off:Fr + off + 3] = e
        Jb[row:row + 3, H + off:H + off + 3] = -e
    Jb[24:27, Fr + D3:Fr + D3 + 3] = e
    Jb[24:27, H + D3:H + D3 + 3] = -ca * e
    Jb[24:27, H + D1:H + D1 + 3] = -sa * e
    Jb[27:30, Fr + D1:Fr + D1 + 3] = e
    Jb[27:30, H + D3:H + D3 + 3] = sa * e
    Jb[27:30, H + D1:H + D1 + 3] = -ca * e
    target = np.zeros(N)
    target[D3 + 2] = 1.0   # d3 = zhat
    target[D1 + 0] = 1.0   # d1 = xhat

    def bc(ya, yb):
        return Ja @ ya + Jb @ yb - target

    def bc_jac(ya, yb):
        return Ja.copy(), Jb.copy()

    return bc, bc_jac


# --------------------------------------------------------------------------- rest state
def rest_guess(params, t):
    """The undeformed rod (the chi = 0 solution) on the mesh t, shape (30, len(t))."""
    p = _as_params(params)
    t = np.asarray(t, dtype=float)
    ca, sa = math.cos(p.alpha), math.sin(p.alpha)
    zhat, xhat = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    t3, d13 = ca * zhat + sa * xhat, -sa * zhat + ca * xhat
    Y = np.zeros((N, t.size))
    Y[0:3] = p.l1 * np.outer(zhat, t)
    Y[3:6] = zhat[:, None]
    Y[6:9] = xhat[:, None]
    Y[N_LEG + 0:N_LEG + 3] = p.l1 * zhat[:, None] + (1.0 - p.l1) * np.outer(t3, 1.0 - t)
    Y[N_LEG + 3:N_LEG + 6] = t3[:, None]
    Y[N_LEG + 6:N_LEG + 9] = d13[:, None]
    return Y


# --------------------------------------------------------------------------- results
@dataclass
class PeerResult:
    """One solve_bvp call and the observables of MODEL.md.

    Attributes
    ----------
    params : namespace of the seven floats
    tol, bc_tol : float
    bvp : the scipy result (sol, x, y, rms_residuals, niter, status, ...)
    nodes, niter, success, message, status, wall :
        mesh size of the answer, solve_bvp iterations, outcome, seconds in
        solve_bvp.
    z_end, x_end, y_end, twist_held, twist_free, moment_held, r_perp_max :
        observables named as in MODEL.md.
    solves, trace_wall : int, float
        solve_bvp calls (failures included) and their total seconds spent
        to reach this point from the previous requested value (set by
        `trace_peer`; 1 and `wall` for a lone solve).
    """
    params: object
    tol: float
    bc_tol: float
    bvp: object = field(repr=False)
    wall: float
    solves: int = 1
    trace_wall: float = None
    values: dict = field(default_factory=dict)

    def __post_init__(self):
        b = self.bvp
        self.nodes = int(b.x.size)
        self.niter = int(getattr(b, "niter", -1))
        self.success = bool(b.success)
        self.status = int(b.status)
        if self.trace_wall is None:
            self.trace_wall = self.wall
        self.message = str(b.message)
        self.values = _observables(self.params, b)
        for k, v in self.values.items():
            setattr(self, k, v)

    @property
    def sol(self):
        return self.bvp.sol

    @property
    def x(self):
        return self.bvp.x

    @property
    def y(self):
        return self.bvp.y

    def state(self, s):
        """The state (r, d3, d1, F, M) at arclengths s, shape (len(s), 15).

        s == l1 is taken on the held side (l1-)."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        l1 = self.params.l1
        out = np.empty((s.size, N_LEG))
        held = s <= l1
        if held.any():
            out[held] = self.sol(s[held] / l1)[:N_LEG].T
        if (~held).any():
            out[~held] = self.sol((1.0 - s[~held]) / (1.0 - l1))[N_LEG:].T
        return out


def _trapezoid_mean(t, q):
    return float(np.sum(0.5 * (q[1:] + q[:-1]) * np.diff(t)) / (t[-1] - t[0]))


def _observables(p, b):
    t, Y = b.x, b.y
    y1, y2 = Y[:N_LEG], Y[N_LEG:]
    mu1 = np.sum(y1[12:15] * y1[3:6], axis=0)
    mu2 = np.sum(y2[12:15] * y2[3:6], axis=0)
    m_held, m_free = _trapezoid_mean(t, mu1), _trapezoid_mean(t, mu2)
    # distance from the axis: on the nodes and on 3 points inside every interval
    tt = np.concatenate([t, *(t[:-1] + q * np.diff(t) for q in (0.25, 0.5, 0.75))])
    Yd = b.sol(tt) if b.sol is not None else Y
    rp = max(np.max(np.hypot(Yd[0], Yd[1])), np.max(np.hypot(Yd[N_LEG], Yd[N_LEG + 1])))
    return dict(z_end=float(y2[2, 0]), x_end=float(y2[0, 0]), y_end=float(y2[1, 0]),
                twist_held=m_held / p.Gamma, twist_free=m_free / p.Gamma,
                moment_held=m_held, r_perp_max=float(rp))


# --------------------------------------------------------------------------- solving
def solve_peer(params, tol=1e-6, guess=None, t=None, max_nodes=MAX_NODES, bc_tol=None,
               verbose=0):
    """One solve_bvp call at ``params.chi``.

    Parameters
    ----------
    params : RodParameters or any object with chi, alpha, l1, G, Gamma, rho, kappa_r
    tol : float
        solve_bvp's tolerance on the relative collocation residual.
    guess : ndarray (30, len(t)), PeerResult, or None
        Initial guess on the mesh t; a previous PeerResult stands for its
        solution on its own mesh; None: the rest state `rest_guess`.
    t : ndarray, optional
        Initial mesh on [0, 1] (default: 51 uniform nodes, or the previous
        result's mesh).
    max_nodes : int
    bc_tol : float, optional
        Absolute tolerance on the boundary conditions (default: tol).

    Returns
    -------
    PeerResult
    """
    p = _as_params(params)
    if isinstance(guess, PeerResult):
        t = guess.x if t is None else np.asarray(t, float)
        guess = guess.sol(t)
    if t is None:
        t = np.linspace(0.0, 1.0, DEFAULT_GUESS_NODES)
    t = np.asarray(t, dtype=float)
    if guess is None:
        guess = rest_guess(p, t)
    guess = np.asarray(guess, dtype=float)
    if guess.shape != (N, t.size):
        raise ValueError(f"guess has shape {guess.shape}, expected {(N, t.size)}")
    bc_tol = tol if bc_tol is None else bc_tol
    fun, fun_jac = make_fun(p)
    bc, bc_jac = make_bc(p)
    t0 = time.perf_counter()
    res = solve_bvp(fun, bc, t, guess, fun_jac=fun_jac, bc_jac=bc_jac, tol=tol,
                    bc_tol=bc_tol, max_nodes=max_nodes, verbose=verbose)
    wall = time.perf_counter() - t0
    return PeerResult(p, tol, bc_tol, res, wall)


def trace_peer(params, chi_values, tol=1e-6, max_nodes=MAX_NODES, bc_tol=None,
               max_growth=1.5, max_halvings=12, t=None):
    """Natural-parameter continuation in chi through `chi_values` (increasing).

    The first value is solved from the rest state (on `t`, default 51
    nodes); every later solve starts from the previous converged solution
    on its own mesh.  Steps are geometric in chi, never past the next
    requested value: a failed step is halved (in log chi) and retried from
    the last converged point, at most `max_halvings` times in a row; after a
    success the step grows by 1.5.

    A step also fails when solve_bvp would let the mesh grow by more than
    `max_growth` (it is then given ``max_nodes = max_growth * nodes``; None
    disables the guard).  Reason: solve_bvp's inner Newton stops after 4
    Jacobians, and from a guess that is too far it returns unconverged
    collocation residuals, above 100 tol on every interval, so 2 nodes are
    inserted in every interval (the mesh triples) and nodes are never
    removed; left alone, the mesh triples at every step of a coarse trace
    at tight tol (16201 nodes at chi = 562 for tol = 1e-8, then SuperLU runs
    out of memory).

    Returns the list of PeerResult at the requested values that were
    reached; if a value cannot be reached, the failed attempt (success
    False) ends the list.  Each result's `solves` counts the solve_bvp calls
    spent since the previous requested value, failures included, and
    `trace_wall` their total time (`wall` is the last call's).
    """
    p = _as_params(params)
    chi_values = [float(c) for c in chi_values]
    if not chi_values or any(c <= 0 for c in chi_values) or any(
            b <= a for a, b in zip(chi_values, chi_values[1:])):
        raise ValueError("chi_values must be positive and strictly increasing")
    out = []
    first = solve_peer(_as_params(p, chi=chi_values[0]), tol, None, t, max_nodes, bc_tol)
    out.append(first)
    if not first.success:
        return out
    prev = first
    step = math.log(chi_values[1] / chi_values[0]) if len(chi_values) > 1 else 0.0
    for target in chi_values[1:]:
        calls, wall, halvings = 0, 0.0, 0
        while prev.params.chi < target:
            chi = prev.params.chi
            trial = chi * math.exp(step)
            if trial >= target * (1 - 1e-12):
                trial = target
            cap = max_nodes if max_growth is None else min(max_nodes,
                                                            int(max_growth * prev.nodes))
            res = solve_peer(_as_params(p, chi=trial), tol, prev, None, cap, bc_tol)
            calls += 1
            wall += res.wall
            if res.success:
                prev, halvings = res, 0
                # grow, but never beyond a decade: clipped steps would
                # otherwise grow without bound (and overflow exp)
                step = min(1.5 * step, math.log(10.0))
            else:
                halvings += 1
                step = 0.5 * min(step, math.log(trial / chi))
                if halvings > max_halvings:
                    res.solves, res.trace_wall = calls, wall
                    out.append(res)
                    return out
        prev.solves, prev.trace_wall = calls, wall
        out.append(prev)
    return out


def geometric_chi(chi_max, chi_min=1e-2, per_decade=4):
    """Geometric chi values from chi_min to chi_max (both included)."""
    k = max(1, int(math.ceil(per_decade * math.log10(chi_max / chi_min))))
    chi = chi_min * (chi_max / chi_min) ** (np.arange(k + 1) / k)
    chi[0], chi[-1] = chi_min, chi_max
    return [float(c) for c in chi]


__all__ = ["rest_guess", "solve_peer", "trace_peer", "geometric_chi", "PeerResult",
           "rod_rhs", "rod_rhs_jac", "make_fun", "make_bc"]
