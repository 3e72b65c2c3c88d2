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
    # at chi = 0 the solved rod is the rest state, each kink turned by its
    # own angle (the rest state is built in Python, the kink kernel solved)
    rest = solve(params.replace(chi=0.0), mesh=mesh, scheme="gauss3")
    assert np.abs(rest.state - Y0).max() < 1e-12
    assert abs(rest.z_end - (0.4 + 0.3 * math.cos(math.radians(60)) +
                             0.3 * math.cos(math.radians(110)))) < 1e-14
    # the observables read the first and the last leg: the last is free of
    # torsion (M = 0 at its end), the middle one is not
    held, middle, free = (mu[sl] for sl in sol.mesh.segment_nodes)
    assert abs(sol.twist_held - held[0]) < 1e-12 * abs(held[0])
    assert abs(sol.twist_free) < 1e-12 and abs(free).max() < 1e-12
    assert abs(middle[0]) > 1e-2 * abs(held[0])


def test_twist_sign_and_linear_scaling():
    """twist_held is odd in chi at small chi: doubling chi doubles it."""
    a = solve(LINEAR.replace(chi=1e-3), nodes=200, scheme="box").twist_held
    b = solve(LINEAR.replace(chi=2e-3), nodes=200, scheme="box").twist_held
    assert a < 0 and abs(b / a - 2) < 1e-5


ONE_KINK = RodParameters(chi=300.0, alpha=math.radians(70), l1=0.45, G=3.0, rho=0.6,
                         kappa_r=0.05)


@pytest.mark.parametrize("scheme", ["box", "gauss2", "gauss3", "gauss4"])
def test_gamma_only_turns_a_one_kink_rod_about_the_axis(scheme):
    """Gamma enters only d1' (MODEL.md), and d1 only the kink condition:
    another Gamma turns d1 at the kink about d3, which the drag, gravity
    and the clamp's position cannot tell from the whole rod turned about z.
    So z_end, r_perp_max, |r_end x zhat| and the torsional moment are those
    of Gamma = 1 to round-off on every scheme (measured 1e-16 .. 3e-15),
    and twist_held scales as 1/Gamma; with two kinks they are not (z_end
    moves by 9e-3 at Gamma 0.5)."""
    a = solve(ONE_KINK, nodes=40, scheme=scheme)
    b = solve(ONE_KINK.replace(Gamma=0.4), nodes=40, scheme=scheme)
    assert abs(b.z_end - a.z_end) < 1e-13
    assert abs(b.r_perp_max - a.r_perp_max) < 1e-13
    assert abs(math.hypot(b.x_end, b.y_end) - math.hypot(a.x_end, a.y_end)) < 1e-13
    assert abs(b.moment_held - a.moment_held) < 1e-13 * abs(a.moment_held)
    assert abs(0.4 * b.twist_held - a.twist_held) < 1e-13 * abs(a.twist_held)
    assert abs(math.atan2(b.y_end, b.x_end) - math.atan2(a.y_end, a.x_end)) > 0.1


def test_gamma_changes_the_shape_of_a_two_kink_rod():
    # the second kink's d1 has been twisted along a leg that is not the z
    # axis, so no turn about z makes up for it
    two = RodParameters(chi=300.0, kinks=((0.4, math.radians(60)), (0.7, math.radians(50))))
    assert abs(solve(two.replace(Gamma=0.5), nodes=40, scheme="gauss3").z_end -
               solve(two, nodes=40, scheme="gauss3").z_end) > 1e-3


def turn_error(rod, nodes, scheme, g):
    """How far the end's turn about z from Gamma = 1 to g is from
    l1 moment_held (1/g - 1), in radians (signed)."""
    a = solve(rod, nodes=nodes, scheme=scheme)
    b = solve(rod.replace(Gamma=g), nodes=nodes, scheme=scheme)
    want = rod.l1 * a.moment_held * (1 / g - 1)
    got = math.atan2(b.y_end, b.x_end) - math.atan2(a.y_end, a.x_end)
    return (got - want + math.pi) % (2 * math.pi) - math.pi


def test_the_turn_by_gamma_is_l1_times_the_change_of_twist(paper_rod):
    """Without rotational drag M.d3 is constant along the held leg, so d1
    at the kink, and with it the whole rod, turns by l1 M.d3 (1/Gamma - 1)
    about z: on the box scheme to second order (5.3e-3, 1.4e-3 on 40, 80
    nodes at Gamma 0.5), on gauss3/40 to 5e-10."""
    errs = [abs(turn_error(paper_rod, n, "box", 0.5)) for n in (40, 80, 160)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(orders - 2) < 0.2), (errs, orders)
    assert abs(turn_error(paper_rod, 40, "gauss3", 0.5)) < 2e-9


def test_the_turn_by_gamma_holds_with_rotational_drag(paper_rod):
    """With rotational drag M.d3 varies along the held leg, and d1 at the
    kink turns by (1/Gamma - 1) times its integral there, l1 moment_held
    (the leg's mean): the same law, to the scheme's order (kappa_r 1e-2,
    Gamma 0.5: 8.4e-7 and 1.5e-8 on gauss3/40 and /80)."""
    rod = paper_rod.replace(kappa_r=1e-2)
    coarse, fine = (abs(turn_error(rod, n, "gauss3", 0.5)) for n in (40, 80))
    assert abs(math.log2(coarse / fine) - 6) < 0.3, (coarse, fine)
    assert fine < 1e-7
