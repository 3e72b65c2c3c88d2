"""The scipy.integrate.solve_bvp peer (benchmarks/peers/scipy_bvp.py).

Its analytic Jacobians against central differences, its rest state, and its
agreement with our solver at chi = 100 (the paper's rod).
"""
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from benchmarks.peers import scipy_bvp as sb  # noqa: E402
from rodmodel import RodParameters, rod_mesh, solve  # noqa: E402

# every optional term on
ALL_ON = RodParameters(chi=37.0, alpha=np.radians(87), l1=0.6, G=3.1, Gamma=0.7, rho=0.4,
                       kappa_r=0.05)


def _random_states(rng, m, orthonormal):
    Y = rng.standard_normal((sb.N, m))
    if orthonormal:
        for k in range(m):
            for off in (0, sb.N_LEG):
                q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
                Y[off + 3:off + 6, k], Y[off + 6:off + 9, k] = q[:, 0], q[:, 1]
    return Y


def _close(J, Jfd, rtol):
    """Entrywise |J - Jfd| <= rtol * (|J| + 1) (entries are O(1) to O(chi))."""
    return np.all(np.abs(J - Jfd) <= rtol * (np.abs(J) + 1.0))


@pytest.mark.parametrize("orthonormal", [True, False])
def test_fun_jac_matches_central_differences(orthonormal):
    p = sb._as_params(ALL_ON)
    fun, fun_jac = sb.make_fun(p)
    rng = np.random.default_rng(7)
    Y = _random_states(rng, 9, orthonormal)
    t = np.linspace(0, 1, Y.shape[1])
    J = fun_jac(t, Y)
    assert J.shape == (sb.N, sb.N, Y.shape[1])
    h = 1e-6
    Jfd = np.empty_like(J)
    for j in range(sb.N):
        e = np.zeros((sb.N, 1))
        e[j] = h
        Jfd[:, j] = (fun(t, Y + e) - fun(t, Y - e)) / (2 * h)
    assert _close(J, Jfd, 1e-6), np.max(np.abs(J - Jfd))
    # the legs do not couple in the equations
    assert not np.any(J[:sb.N_LEG, sb.N_LEG:]) and not np.any(J[sb.N_LEG:, :sb.N_LEG])


def test_bc_jac_matches_central_differences():
    p = sb._as_params(ALL_ON)
    bc, bc_jac = sb.make_bc(p)
    rng = np.random.default_rng(8)
    ya, yb = rng.standard_normal(sb.N), rng.standard_normal(sb.N)
    Ja, Jb = bc_jac(ya, yb)
    h = 1e-6
    I = np.eye(sb.N)
    Jafd = np.array([(bc(ya + h * e, yb) - bc(ya - h * e, yb)) / (2 * h) for e in I]).T
    Jbfd = np.array([(bc(ya, yb + h * e) - bc(ya, yb - h * e)) / (2 * h) for e in I]).T
    assert _close(Ja, Jafd, 1e-6) and _close(Jb, Jbfd, 1e-6)
    # separated: 15 conditions at t = 0 only, 15 at t = 1 only
    assert not np.any(Ja[15:]) and not np.any(Jb[:15])


def test_rest_guess_is_the_chi0_solution():
    p = RodParameters(chi=0.0, alpha=np.radians(87), l1=2 / 3, G=0.0, Gamma=0.7)
    q = sb._as_params(p)
    t = np.linspace(0, 1, 11)
    Y = sb.rest_guess(p, t)
    fun, _ = sb.make_fun(q)
    bc, _ = sb.make_bc(q)
    assert np.max(np.abs(bc(Y[:, 0], Y[:, -1]))) < 1e-15
    assert np.max(np.abs(np.gradient(Y, t, axis=1) - fun(t, Y))) < 1e-14
    res = sb.solve_peer(p, tol=1e-8)
    assert res.success and res.z_end == pytest.approx(p.rest_z_end(), abs=1e-14)


# |ours(nodes=1600) - extrapolated| / |extrapolated| measured at chi = 100,
# alpha = 87 deg, G = 6.79; the bounds below are twice these.
MEASURED_1600 = dict(z_end=2.55e-8, x_end=5.7e-7, y_end=1.27e-6, twist_held=1.74e-6,
                     moment_held=1.74e-6, r_perp_max=6.1e-8)


def test_peer_agrees_with_our_solver_at_chi_100():
    """Peer at tol 1e-8 against `solve` at chi = 100 (alpha 87, G 6.79).

    Measured: our 1600-node values differ from the Richardson extrapolation
    (meshes of 800 and 1600 intervals; it agrees with the 1600/3200 one to
    1e-14) by MEASURED_1600, relative; the peer at tol 1e-8 differs from
    the extrapolation by at most 5.6e-11 relative (y_end; z_end 6e-12,
    twist_held 4.9e-11), and its twist_free (exactly 0: M = 0 at the free
    end) is -4.2e-12.  Bounds: twice MEASURED_1600 against our 1600-node
    solve, 3e-10 against the extrapolation, 2e-11 on twist_free.
    """
    p = RodParameters(chi=100.0, alpha=np.radians(87), l1=2 / 3, G=6.79)
    trace = sb.trace_peer(p, sb.geometric_chi(100.0), tol=1e-8)
    peer = trace[-1]
    assert peer.success and peer.params.chi == 100.0
    ours = solve(p, nodes=1600, scheme="box")
    mesh = rod_mesh(p, 800)
    coarse, fine = solve(p, mesh=mesh, scheme="box"), solve(p, mesh=mesh.refined(2), scheme="box")
    for name, measured in MEASURED_1600.items():
        q, o = getattr(peer, name), getattr(ours, name)
        assert abs(q - o) <= 2 * measured * abs(o), (name, q, o)
        c, f = getattr(coarse, name), getattr(fine, name)
        extrapolated = f + (f - c) / 3
        assert abs(q - extrapolated) <= 3e-10 * abs(extrapolated), (name, q, extrapolated)
    assert abs(peer.twist_free) <= 2e-11 and abs(ours.twist_free) <= 1e-14
