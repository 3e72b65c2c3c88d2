"""The leading growth rates of a Gauss collocation state, to the scheme's order.

The box scheme's rates (`stability.growth_rates`) are second order in h,
whatever the states' scheme: the rate of the paper rod's whirl at chi 3000
is 0.11463 on 42 nodes, 3.5e-4 off.  Here the drag on the rates acts where
the collocation equations are written, at the stage points, so a
perturbation e^(lambda t) v of the s-stage scheme's steady state solves
(J + lambda C) v = 0 with J the Jacobian of the uncondensed collocation
equations (nodes and stages as unknowns, `GaussSystem.uncondensed`) and C
the drag on the stage rates: an eigenvalue problem of order 2s (the same
rate is 0.1149908034 on 42 nodes with 3 stages, 3e-9 off; with one stage
it is the box scheme's to all digits).  All of its rates would be a dense
problem of 3s unknowns per interval, 6.5 times the box scheme's cost on 42
nodes with 3 stages; so the box rates give the whole spectrum and its
count, and the leading ones (`targets`) are each carried to the
collocation scheme's by inverse iteration on J + sigma C, sigma the box
rate: one banded sparse LU and a few solves, some 6 ms on 42 nodes.
"""
import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from relax import newton
from relax.gauss import GaussSystem

from .model import ROD, rod_system

# box rates carried to the collocation scheme's at most (the leading ones)
MAX_TARGETS = 8
# |Im lambda| above this is a complex pair (as in `stability`)
COMPLEX_MIN = 1e-8
# inverse iteration stops when its mu = 1 / (sigma - lambda) moves less than
# this (relative): lambda's error is then about this times |lambda - sigma|,
# 1e-13 for a box rate 1e-3 off, 1e-12 for a pair followed a step of 1e-2
# (1e-13 took 11 solves a rate along the paper rod with spin drag, this 10)
INVERSE_TOL = 1e-10
INVERSE_MAX_ITER = 40
# |nu| below this, relative to the largest, is a constraint direction (as
# in `stability`)
NU_FLOOR = 1e-11
# a box rate carried farther than this (relative) says the box spectrum is
# not the scheme's (`refine`): the halved-mesh checks take 10 % as unresolved
TRUSTED = 0.1
# a complex pair or real rate this near the axis, relative (`targets`)
NEAR = 0.1
# see `_surely_stable`
SURELY_STABLE = 0.1


def collocation_factors(params, size, stages, where=None):
    """C = U W^T for the uncondensed collocation equations (`stages` of
    `GaussSystem.uncondensed`, `size` its number of unknowns; `where` the
    position of each of them, U's rows and W^T's columns, if not their
    own): per stage l
    of an interval j, U's columns pick the force rows (and, with spin drag,
    the direction d3 of the moment rows) of the interval's node relation,
    weighted -h b_l, and of its stage equations, weighted -h a_il; W^T's
    rows hold the drag at the stage on its own rates (`rate_factors` of
    `stability` is the one-stage case)."""
    n, nl = ROD.n, ROD.n_left
    off, h, Ys, A, b = (stages[k] for k in ("offset", "h", "values", "A", "b"))
    act = np.flatnonzero(off >= 0)
    K, s = len(act), len(b)
    spin = params.kappa_r != 0.0
    q = 4 if spin else 3
    t = Ys[act, :, 3:6]  # (K, s, 3): d3 at the stages
    o = off[act]
    col = (np.arange(K)[:, None] * s + np.arange(s)) * q  # (K, s): first column of (k, l)
    node_row = nl + n * act  # (K,)
    stage_row = o[:, None] + n * np.arange(s)  # (K, i)
    hb = -h[act, None] * b  # (K, l)
    hA = -h[act, None, None] * A  # (K, i, l)
    ur, uc, uv, wr, wc, wv = [], [], [], [], [], []
    a3 = np.arange(3)
    # force rows: node relation and stage equations, rates of r
    ur.append(np.broadcast_to(node_row[:, None, None] + 9 + a3, (K, s, 3)).ravel())
    uc.append((col[:, :, None] + a3).ravel())
    uv.append(np.broadcast_to(hb[:, :, None], (K, s, 3)).ravel())
    ur.append(np.broadcast_to(stage_row[:, :, None, None] + 9 + a3, (K, s, s, 3)).ravel())
    uc.append(np.broadcast_to(col[:, None, :, None] + a3, (K, s, s, 3)).ravel())
    uv.append(np.broadcast_to(hA[..., None], (K, s, s, 3)).ravel())
    Xi = params.chi * (np.eye(3) + (params.rho - 1.0) * t[..., :, None] * t[..., None, :])
    wr.append(np.broadcast_to(col[:, :, None, None] + a3[:, None], (K, s, 3, 3)).ravel())
    wc.append(np.broadcast_to((o[:, None] + n * np.arange(s))[:, :, None, None] + a3,
                              (K, s, 3, 3)).ravel())
    wv.append(Xi.ravel())
    if spin:
        # the spin drag on the lab-frame spin about d3, d3.zhat + d2.dd1/dt
        d2 = np.cross(t, Ys[act, :, 6:9])
        c = col + 3
        ur.append(np.broadcast_to(node_row[:, None, None] + 12 + a3, (K, s, 3)).ravel())
        uc.append(np.broadcast_to(c[:, :, None], (K, s, 3)).ravel())
        uv.append((hb[:, :, None] * t).ravel())
        ur.append(np.broadcast_to(stage_row[:, :, None, None] + 12 + a3, (K, s, s, 3)).ravel())
        uc.append(np.broadcast_to(c[:, None, :, None], (K, s, s, 3)).ravel())
        uv.append((hA[..., None] * t[:, None, :, :]).ravel())
        wr.append(np.broadcast_to(c[:, :, None], (K, s, 3)).ravel())
        wc.append(((o[:, None] + n * np.arange(s))[:, :, None] + 6 + a3).ravel())
        wv.append((params.chi * params.kappa_r * d2).ravel())
    r = K * s * q
    ur, wc = np.concatenate(ur), np.concatenate(wc)
    if where is not None:
        ur, wc = where[ur], where[wc]
    U = sp.csc_matrix((np.concatenate(uv), (ur, np.concatenate(uc))), shape=(size, r))
    Wt = sp.csr_matrix((np.concatenate(wv), (np.concatenate(wr), wc)), shape=(r, size))
    return U, Wt


def targets(lam, leading=0):
    """The box rates `lam` (largest real part first) to carry, one of each
    pair (Im >= 0): the leading one and the first `leading` (what a
    caller shows); the complex pairs near the axis (|Re| <= NEAR |lambda|,
    and always the nearest: a crossing's sign, and the pair a Hopf point
    follows); the real rate nearest 0 where it is within NEAR of that
    pair's |lambda| (or there is no pair: a fold moves a real rate through
    0, and the box scheme's fold lies elsewhere).  A resolved rate farther
    from the axis keeps its sign at the box scheme's error, which the
    halved-mesh checks hold below RATES_CHECK_RTOL.  At most
    max(MAX_TARGETS, leading), the leading ones."""
    up = [k for k, x in enumerate(lam) if x.imag >= -COMPLEX_MIN]
    cx = [k for k in up if lam[k].imag > COMPLEX_MIN]
    re = [k for k in up if lam[k].imag <= COMPLEX_MIN]
    # (a pair's +Im rate first: `stability._resolved`)
    out = {k for k in up if k <= max(leading - 1, 0)}
    if cx:
        near = min(cx, key=lambda k: abs(lam[k].real))
        out.add(near)
        out.update(k for k in cx if abs(lam[k].real) <= NEAR * abs(lam[k]))
    if re:
        r = min(re, key=lambda k: abs(lam[k]))
        if not cx or abs(lam[r]) <= NEAR * abs(lam[near]):
            out.add(r)
    return sorted(out)[:max(MAX_TARGETS, leading)]


# the patterns of the last few pencils (`_pattern`)
_PATTERNS = []
_PATTERNS_KEPT = 3  # (a mesh, its halved one and another: 10 MB on 42 nodes)


def _pattern(jr, jc, cr, cc, size):
    """(pattern, to): the CSC pattern (sorted, no data) of J + sigma C from
    the entries of J at (jr, jc) and C at (cr, cc), repeats among them,
    and where each entry goes in its data (J's first).  The pattern is a
    mesh's and scheme's, so it is kept for the next pencil: its own sum of
    the entries (a sparse sum and two conversions, 6 of a pencil's 12 ms
    on 42 nodes and 3 stages) is a bincount each."""
    for k, (key, out) in enumerate(_PATTERNS):
        if all(len(a) == len(b) and np.array_equal(a, b)
               for a, b in zip(key, (jr, jc, cr, cc))) and out[0].shape[0] == size:
            _PATTERNS.insert(0, _PATTERNS.pop(k))
            return out
    lin = np.concatenate([jc, cc]) * np.int64(size) + np.concatenate([jr, cr])
    keys, to = np.unique(lin, return_inverse=True)
    cols = keys // size
    pattern = sp.csc_matrix((np.zeros(len(keys)), keys % size,
                             np.searchsorted(cols, np.arange(size + 1))), shape=(size, size))
    key = tuple(a.astype(np.int32) for a in (jr, jc, cr, cc))
    _PATTERNS.insert(0, (key, (pattern, to)))
    del _PATTERNS[_PATTERNS_KEPT:]
    return pattern, to


class _Pencil:
    """J + sigma U W^T of a collocation state, banded, for inverse iteration."""

    def __init__(self, params, mesh, Y, scheme, converged=False):
        # (the box scheme is the one-stage Gauss method: its pencil is
        # that of GaussSystem(stages=1), which has the uncondensed form)
        stages = 1 if scheme == "box" else int(scheme[-1])
        system = GaussSystem(ROD, mesh, stages) if stages == 1 else rod_system(params, mesh,
                                                                                scheme)
        p = params.as_array()
        if not converged:
            res = newton(system, Y, p)
            if not res.converged:
                raise RuntimeError(f"Newton by {scheme} on {mesh.nodes} nodes: {res.message}")
            Y = res.y
        # (in mesh order, banded: `GaussSystem.uncondensed_entries`)
        (jr, jc, jv, N), st = system.uncondensed_entries(Y, p, banded=True)
        self.U, self.Wt = collocation_factors(params, N, st, st["position"])
        C = (self.U @ self.Wt).tocoo()
        pattern, to = _pattern(jr, jc, C.row, C.col, N)
        self.pattern = pattern
        nnz = len(pattern.indices)
        self.J = np.bincount(to[:len(jv)], weights=jv, minlength=nnz)
        self.C = np.bincount(to[len(jv):], weights=C.data, minlength=nnz)

    def all_rates(self):
        """Every finite rate of the pencil (dense, in the rates' r = 3s or
        4s unknowns per interval), unsorted and unfiltered."""
        from ._blas import serial_blas
        J = self.pattern.copy()
        J.data = self.J.copy()
        with serial_blas():
            nu = np.linalg.eigvals(self.Wt @ splu(J, permc_spec="NATURAL").solve(
                self.U.toarray()))
        return -1.0 / nu[np.abs(nu) > NU_FLOOR * np.abs(nu).max()]

    def nearest(self, sigma):
        """The eigenvalue nearest sigma, or None if inverse iteration did
        not settle (two about as near, or a real sigma where the scheme
        has a complex pair)."""
        real = abs(sigma.imag) <= COMPLEX_MIN
        shift = sigma.real if real else sigma
        B = sp.csc_matrix((self.J + shift * self.C, self.pattern.indices, self.pattern.indptr),
                          shape=self.pattern.shape)
        lu = splu(B, permc_spec="NATURAL")
        rng = np.random.default_rng(7)
        z = rng.standard_normal(self.Wt.shape[0])
        if not real:
            z = z + 1j * rng.standard_normal(z.size)
        z /= np.linalg.norm(z)
        mu_old = None
        # (in the rates' coordinates z = W^T v: B^-1 C = B^-1 U W^T)
        for _ in range(INVERSE_MAX_ITER):
            z1 = self.Wt @ lu.solve(self.U @ z)
            mu = np.vdot(z, z1)
            nz = np.linalg.norm(z1)
            if not np.isfinite(nz) or nz == 0.0:
                return None
            z = z1 / nz
            if mu_old is not None and abs(mu - mu_old) <= INVERSE_TOL * abs(mu):
                # mu = 1 / (sigma - lambda)
                lam = (sigma.real if real else sigma) - 1.0 / mu
                return complex(lam.real, 0.0) if real else complex(lam)
            mu_old = mu
        return None


def _surely_stable(x):
    """Whether a box rate is stable beyond the doubt of its error: a real
    part below -SURELY_STABLE |lambda| (the halved-mesh checks take a
    tenth as unresolved).  Such a target that inverse iteration cannot
    carry (a stable real rate far down the axis, where the scheme's nearest
    are a pair: -21.8 of the paper rod at chi 3000) keeps its box value
    unsaid: neither the count nor a crossing hangs on it."""
    return x.real < -SURELY_STABLE * abs(x)


def refine(params, mesh, Y, scheme, lam, leading=0, converged=False):
    """The box rates `lam` (sorted, largest real part first; None where
    the box scheme has no steady state near Y) with their `targets`
    replaced by the `scheme`'s own (a complex pair by the pair),
    re-sorted.  Where a target is carried more than TRUSTED of itself, or
    from a pair to a real rate or back, or where inverse iteration cannot
    carry one that is not `_surely_stable`, or one of the first `leading`
    (two rates of the scheme about as near: by a fold,
    the box scheme's complex pair 0.036 +- 0.081i of the paper rod at chi
    1934.37 is two real rates, 0.090 and -0.031, of gauss3), or there are
    no box rates, all of the scheme's rates instead (`_Pencil.all_rates`,
    6.5 times the cost on 42 nodes with 3 stages).  Unsorted and
    unfiltered: `stability.growth_rates` sorts them and drops the rates the
    mesh does not resolve.  Raises RuntimeError where Newton by the scheme
    fails on the mesh (`converged`: Y is the scheme's steady state there
    already, no Newton)."""
    pencil = _Pencil(params, mesh, Y, scheme, converged)
    if lam is None:
        return pencil.all_rates()
    out = np.array(lam, dtype=complex)
    found = []
    for k in targets(lam, leading):
        x = pencil.nearest(complex(lam[k]))
        if x is None or any(abs(x - y) <= 1e-9 * max(abs(x), 1e-300) for y in found):
            if _surely_stable(lam[k]) and k >= leading:
                continue
            return pencil.all_rates()
        if (abs(x.imag) > COMPLEX_MIN) != (abs(lam[k].imag) > COMPLEX_MIN) or \
                abs(x - lam[k]) > TRUSTED * abs(x):
            # the box spectrum is not the scheme's here (a pair that is two
            # real rates, or a rate that far off): its count cannot be
            # trusted either (soft twist and spin drag at chi 100, 42 nodes:
            # the box pair 200.9 +- 41.6i is gauss3's real 189.8, and the
            # box scheme counts 2 unstable modes where gauss3 has 6)
            return pencil.all_rates()
        found.append(x)
        if abs(lam[k].imag) > COMPLEX_MIN:
            partner = np.flatnonzero(lam == np.conj(lam[k]))
            if len(partner):
                out[partner[0]] = np.conj(x)
        out[k] = x
    return out


def rate_near(params, mesh, Y, scheme, sigma, converged=False):
    """The `scheme`'s rate nearest sigma at its steady state through Y on
    `mesh` (`converged`: Y is that state), by inverse iteration: how a
    crossing pair is followed from one value of a parameter to the next,
    one LU instead of every rate.  None where inverse iteration does not
    settle; RuntimeError where Newton fails."""
    return _Pencil(params, mesh, Y, scheme, converged).nearest(complex(sigma))
