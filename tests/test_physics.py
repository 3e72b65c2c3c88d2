"""Closed forms, invariants and observed orders of the rod solutions."""
import math

import numpy as np
import pytest

from rodmodel import (RodParameters, linear_twist_held, linear_y, rest_state, rod_mesh,
                      solve)


def observed_orders(values):
    d = np.diff(np.asarray(values))
    return np.log2(d[:-1] / d[1:])


def refined_solutions(params, nodes, levels):
    mesh = rod_mesh(params, nodes)
    out = []
    for _ in range(levels):
        out.append(solve(params, mesh=mesh, scheme="box"))
        mesh = mesh.refined(2)
    return out


@pytest.mark.parametrize("alpha_deg", [0.0, 37.0, 90.0, 151.0, 180.0])
def test_rest_state(alpha_deg):
    params = RodParameters(chi=0.0, alpha=math.radians(alpha_deg), l1=0.3)
    sol = solve(params, nodes=50, scheme="box")
    want = 0.3 + 0.7 * math.cos(math.radians(alpha_deg))
    assert abs(sol.z_end - want) < 1e-14
    assert abs(params.rest_z_end() - want) < 1e-14
    assert sol.newton_iterations <= 1 and sol.residual_norm < 1e-14


LINEAR = RodParameters(chi=1e-3, alpha=math.pi / 2, l1=2 / 3, G=0.0, Gamma=1.0, rho=0.5)


def linear_deviation(sol):
    params = sol.params
    y_lin = np.empty(sol.nodes)
    for k, sl in enumerate(sol.mesh.segment_nodes):
        s = sol.s[sl]
        y_lin[sl] = linear_y(s, params.chi, params.l1) if k else \
            -(params.chi / 12) * s**2 * (3 * params.l1 - s) * (params.l1 - 1) ** 2
    dy = np.max(np.abs(sol.state[:, 1] - y_lin)) / np.max(np.abs(y_lin))
    tw = linear_twist_held(params.chi, params.l1)
    return dy, abs(sol.twist_held - tw) / abs(tw)


def test_linear_theory_at_400_nodes():
    dy, dtw = linear_deviation(solve(LINEAR, nodes=400, scheme="box"))
    assert dy < 1e-4 and dtw < 1e-4


def test_linear_theory_deviation_is_second_order():
    sols = refined_solutions(LINEAR, 50, 3)
    dev = np.array([linear_deviation(s) for s in sols])
    for col in dev.T:
        orders = np.log2(col[:-1] / col[1:])
        assert np.all(np.abs(orders - 2) < 0.1), orders


def test_linear_closed_form_is_continuous_and_clamped():
    l1 = 2 / 3
    assert linear_y(0.0, 1.0, l1) == 0.0
    left = -(1 / 12) * l1**2 * (3 * l1 - l1) * (l1 - 1) ** 2
    assert abs(float(linear_y(l1 + 1e-13, 1.0, l1)) - left) < 1e-12


@pytest.mark.parametrize("Gamma", [1.0, 0.7])
def test_invariants(paper_rod, Gamma):
    params = paper_rod.replace(Gamma=Gamma)
    sol = solve(params, nodes=800, scheme="box")
    Y = sol.state
    d3, d1 = Y[:, 3:6], Y[:, 6:9]
    assert np.max(np.abs(np.linalg.norm(d3, axis=1) - 1)) < 1e-12
    assert np.max(np.abs(np.linalg.norm(d1, axis=1) - 1)) < 1e-12
    assert np.max(np.abs(np.einsum("ij,ij->i", d1, d3))) < 1e-12
    mu = np.einsum("ij,ij->i", Y[:, 12:15], d3)
    for sl in sol.mesh.segment_nodes:
        assert np.ptp(mu[sl]) < 1e-10
    # the kink traps twist: the held leg twists, the free leg does not
    assert abs(mu[sol.mesh.segment_nodes[0]][0]) > 1.0
    assert abs(sol.twist_held - sol.moment_held / Gamma) < 1e-14


def test_mesh_convergence_order(paper_rod):
    sols = refined_solutions(paper_rod, 100, 4)
    assert [s.nodes for s in sols] == [102, 202, 402, 802]
    for name in ("z_end", "twist_held"):
        orders = observed_orders([getattr(s, name) for s in sols])
        assert np.all(np.abs(orders - 2) < 0.05), (name, orders)


def test_newton_converges_quadratically(paper_rod):
    """From the solution at chi = 800 to chi = 1000: each residual is about
    the square of the one before (relative to the first)."""
    from rodmodel import solve_at
    near = solve(paper_rod.replace(chi=800.0), nodes=400, scheme="box")
    res = solve_at(paper_rod, near.mesh, near.state)
    assert res.converged
    r = np.array(res.residual_history)
    assert r[-1] < 1e-13 and len(r) >= 4
    x = np.log(r / r[0])[1:]
    assert np.all(x[1:] / x[:-1] > 1.6), r


def test_several_kinks():
    """Three legs need no new code: rest shape, invariants and convergence."""
    params = RodParameters(chi=200.0, kinks=[(0.4, math.radians(60)), (0.7, math.radians(50))])
    mesh = rod_mesh(params, 300)
    Y0 = rest_state(params, mesh)
    t_last = Y0[-1, 3:6]
    assert abs(np.linalg.norm(t_last) - 1) < 1e-15
    assert abs(t_last[2] - math.cos(math.radians(110))) < 1e-14
    sol = solve(params, mesh=mesh, scheme="box")
    mu = np.einsum("ij,ij->i", sol.state[:, 12:15], sol.state[:, 3:6])
    assert len(sol.mesh.segment_nodes) == 3
    for sl in sol.mesh.segment_nodes:
        assert np.ptp(mu[sl]) < 1e-10
    assert sol.z_end != pytest.approx(float(Y0[-1, 2]), abs=1e-3)


def test_twist_sign_and_linear_scaling():
    """twist_held is odd in chi at small chi: doubling chi doubles it."""
    a = solve(LINEAR.replace(chi=1e-3), nodes=200, scheme="box").twist_held
    b = solve(LINEAR.replace(chi=2e-3), nodes=200, scheme="box").twist_held
    assert a < 0 and abs(b / a - 2) < 1e-5
