"""The growth rates against the rod's dynamics integrated in time.

`rodmodel.stability` finds the rates as the eigenvalues of the pencil
J + lambda C.  Here the same dynamics are integrated in time instead, by
backward Euler on the box scheme, with the drag on the rates written
afresh from MODEL.md's balances (the lab-frame velocity zhat x r + dr/dt
in the drag force, the lab-frame spin d3.zhat + d2.dd1/dt in the spin
drag), not from `stability.rate_factors`.  A small perturbation of a
steady state then evolves as sum_k c_k mu_k^n v_k with mu = 1/(1 - lambda
dt) exactly (backward Euler on the pencil's modes), so the leading mu,
read off the trajectory by a linear recurrence fitted to it, gives the
leading lambda with no error of the time step: an independent check of
the pencil, its rank reduction and its ordering, on a stable state, a
saddle and a whirl that no fold count sees.
"""
import math

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from relax.problem import nodes_at
from relax.staircase import staircase_to_sparse
from rodmodel import RodParameters, solve, solve_at
from rodmodel.model import ROD, rod_system
from rodmodel.stability import growth_rates
from rodmodel.trace import trace

PAPER = RodParameters(chi=0.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
NODES = 40
# small enough that the trajectory is linear (the saddle's rate came out
# 6e-5 off at 1e-8, 6e-6 at 1e-9), and above the noise of the steps'
# Newton, whose singular values RANK_TOL keeps out of the fit
AMPLITUDE = 1e-9
RANK_TOL = 1e-5


class BackwardEuler:
    """F(Y) + C(Y) (Y - Y_prev) / dt = 0 per step on the box scheme, F the
    steady residual and C(Y) the drag on the rates at Y."""

    def __init__(self, params, mesh):
        self.p, self.mesh = params, mesh
        self.system = rod_system(params, mesh, "box")
        h = nodes_at(ROD, mesh, params.as_array())[1]
        self.j = np.flatnonzero(h > 0)  # intervals (a doubled node has no drag across it)
        self.h = h[self.j]
        self.rows = ROD.n_left + ROD.n * self.j  # first row of each interval's pair

    def _mid(self, Y, cols):
        return 0.5 * (Y[self.j, cols] + Y[self.j + 1, cols])

    def drag(self, Y, Ydot):
        """What the rates add to the box residual: -h chi Xi(d3) dr/dt on
        the force rows, -h chi kappa_r d3 (d2.dd1/dt) on the moment rows,
        at the interval's midpoint."""
        p, out = self.p, np.zeros(Y.size)
        t, u = self._mid(Y, slice(3, 6)), self._mid(Ydot, slice(0, 3))
        tu = np.einsum("ji,ji->j", t, u)[:, None]
        force = u + (p.rho - 1.0) * t * tu
        c = -self.h * p.chi
        for a in range(3):
            out[self.rows + 9 + a] += c * force[:, a]
        if p.kappa_r:
            d2 = np.cross(t, self._mid(Y, slice(6, 9)))
            spin = np.einsum("ji,ji->j", d2, self._mid(Ydot, slice(6, 9)))
            for a in range(3):
                out[self.rows + 12 + a] += p.kappa_r * c * t[:, a] * spin
        return out

    def drag_jacobian(self, Y, dt):
        """d(drag)/dY at fixed midpoint directions: the terms left out
        multiply the rates, which are of the perturbation's size, so
        Newton on it still converges to round-off."""
        p, n = self.p, ROD.n
        t = self._mid(Y, slice(3, 6))
        c = -0.5 * self.h * p.chi / dt
        X = np.eye(3)[None] + (p.rho - 1.0) * t[:, :, None] * t[:, None, :]
        blocks = [(9, 0, c[:, None, None] * X)]
        if p.kappa_r:
            d2 = np.cross(t, self._mid(Y, slice(6, 9)))
            blocks.append((12, 6, p.kappa_r * c[:, None, None] * t[:, :, None] * d2[:, None, :]))
        rows, cols, vals = [], [], []
        a, b = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        for r0, c0, B in blocks:
            for node in (self.j, self.j + 1):
                rows.append((self.rows + r0)[:, None, None] + a[None])
                cols.append((n * node + c0)[:, None, None] + b[None])
                vals.append(B)
        N = Y.size
        return sp.csr_matrix((np.concatenate([v.ravel() for v in vals]),
                              (np.concatenate([r.ravel() for r in rows]),
                               np.concatenate([q.ravel() for q in cols]))), shape=(N, N))

    def step(self, Y0, dt):
        pa, Y = self.p.as_array(), Y0.copy()
        for _ in range(20):
            R = self.system.residual(Y, pa) + self.drag(Y, (Y - Y0) / dt)
            if np.abs(R).max() < 1e-13:
                return Y
            _, Lb, S, T, Rb = self.system.linearize(Y, pa)
            A = (staircase_to_sparse(Lb, S, T, Rb) + self.drag_jacobian(Y, dt)).tocsc()
            Y = Y - splu(A).solve(R).reshape(Y.shape)
        raise AssertionError("a backward Euler step did not converge")


def leading_rate(params, mesh, Ystar, dt, t_end, seed=1):
    """The leading lambda seen in the trajectory from Ystar perturbed,
    by dynamic mode decomposition of its second half: the snapshots'
    map on their leading singular directions (down to RANK_TOL), whose
    eigenvalues are the mu of the modes the data hold; the mode of
    largest amplitude in the last snapshot is the leading one (the mode
    of largest mu can be the square of the leading one, of the
    trajectory's second order), lambda = (1 - 1/mu) / dt, the pair's
    member of positive imaginary part."""
    be = BackwardEuler(params, mesh)
    rng = np.random.default_rng(seed)
    Y = Ystar + AMPLITUDE * rng.standard_normal(Ystar.shape)
    steps = int(round(t_end / dt))
    D = []
    for _ in range(steps):
        Y = be.step(Y, dt)
        D.append((Y - Ystar).ravel())
    D = np.array(D[steps // 2:]).T
    U, s, Vh = np.linalg.svd(D[:, :-1], full_matrices=False)
    r = int(np.sum(s > RANK_TOL * s[0]))
    U = U[:, :r]
    mu, W = np.linalg.eig(U.T @ D[:, 1:] @ Vh[:r].T / s[:r])
    k = np.argmax(np.abs(np.linalg.solve(W, U.T @ D[:, -1])))
    lam = (1.0 - 1.0 / mu[k]) / dt
    return complex(lam.real, abs(lam.imag))


@pytest.fixture(scope="module")
def paper_box_trace():
    return trace(PAPER, 1e4, profile_stride=1, scheme="box", nodes=NODES)


def _state(res, branch, chi):
    """The stored state of `branch` nearest chi, as the box scheme's steady
    state at its own chi."""
    b = res.branches[branch].branch
    k = int(np.argmin([abs(math.exp(b.lam[i]) - chi) for i in b.state_index]))
    p = PAPER.replace(chi=math.exp(b.lam[b.state_index[k]]))
    out = solve_at(p, res.mesh, b.states[k], "box", xtol=1e-13)
    assert out.converged
    return p, res.branches[branch].stable()[b.state_index[k]], out.y


@pytest.mark.parametrize("branch, chi, called_stable, kind", [
    (0, 800.0, True, "a decaying pair"),
    (1, 3000.0, False, "a real rate: the saddle"),
    (1, 2900.0, True, "a growing pair: the whirl"),
])
def test_the_leading_rate_is_the_one_the_dynamics_show(paper_box_trace, branch, chi,
                                                       called_stable, kind):
    p, stable, Y = _state(paper_box_trace, branch, chi)
    assert stable == called_stable  # (the fold count's label of the state)
    lam = growth_rates(p, paper_box_trace.mesh, Y, scheme="box")
    seen = leading_rate(p, paper_box_trace.mesh, Y, dt=0.25, t_end=30.0)
    if kind.startswith("a real"):
        assert abs(lam[0].imag) < 1e-12 and lam[0].real > 0.2, lam[:3]
    elif kind.startswith("a growing"):
        assert lam[0].real > 0.05 and lam[0].imag > 0.3, lam[:3]
    else:
        assert lam[0].real < 0, lam[:3]
    # (C without the drag's anisotropy, rho = 1 in rate_factors alone,
    # moved these rates by 4 to 13 %)
    assert abs(seen - lam[0]) < 1e-4 * abs(lam[0]), (seen, lam[:3])


def test_the_spin_drag_whirl_is_the_one_the_dynamics_show():
    """With spin drag the rates of d1 enter too (C's fourth column per
    interval): the whirl of the folded state slows to 0.027 +- 0.447i
    (with the spin drag on d1's rates doubled in rate_factors it was
    stable, -0.0095)."""
    p = PAPER.replace(chi=3000.0, kappa_r=1e-3)
    s = solve(p, nodes=NODES, scheme="box", branch="second")
    Y = solve_at(p, s.mesh, s.state, "box", xtol=1e-13).y
    lam = growth_rates(p, s.mesh, Y, scheme="box")
    assert 0.0 < lam[0].real < 0.05, lam[:3]
    seen = leading_rate(p, s.mesh, Y, dt=0.5, t_end=60.0)
    assert abs(seen - lam[0]) < 1e-4 * abs(lam[0]), (seen, lam[:3])
