"""Analytic Jacobians of every rod kernel against central differences."""
import numpy as np
import pytest

from relax import BoxSystem, Mesh
from rodmodel import ROD, RodParameters, rest_state
from rodmodel import _kernels as K

from conftest import fd, random_frame_state

CASES = [
    dict(chi=50.0, alpha=1.3, G=3.0, Gamma=0.7, rho=0.5, kappa_r=0.02),
    dict(chi=800.0, alpha=2.9, G=-4.0, Gamma=2.5, rho=1.7, kappa_r=0.0),
    dict(chi=7.0, alpha=0.4, G=0.0, Gamma=1.0, rho=1.0, kappa_r=0.0),
]


def assert_close(Ja, Jn, tol=1e-6):
    scale = max(1.0, np.max(np.abs(Jn)))
    assert np.max(np.abs(Ja - Jn)) <= tol * scale, np.max(np.abs(Ja - Jn)) / scale


@pytest.mark.parametrize("case", CASES)
def test_rhs_jacobian(case):
    p = RodParameters(**case).as_array()
    rng = np.random.default_rng(0)
    y = random_frame_state(rng, 5)
    s = np.zeros(5)
    f = np.empty((5, 15))
    J = np.empty((5, 15, 15))
    K.rhs(s, y, p, f, J, True)
    for k in range(5):
        def fun(yk):
            out = np.empty((1, 15))
            K.rhs(s[:1], yk[None, :], p, out, J[:1].copy(), False)
            return out[0]
        assert_close(J[k], fd(fun, y[k].copy()))


@pytest.mark.parametrize("case", CASES)
def test_kink_clamp_free_end_jacobians(case):
    p = RodParameters(**case).as_array()
    rng = np.random.default_rng(1)
    ya, yb = random_frame_state(rng, 2)
    E, Ja, Jb = np.empty(15), np.empty((15, 15)), np.empty((15, 15))
    K.kink(0, ya, yb, p, E, Ja, Jb, True)

    def kink_of(x):
        out = np.empty(15)
        K.kink(0, x[:15], x[15:], p, out, Ja.copy(), Jb.copy(), False)
        return out
    assert_close(np.hstack([Ja, Jb]), fd(kink_of, np.concatenate([ya, yb])))
    for kernel, m in [(K.clamp, 9), (K.free_end, 6)]:
        E, J = np.empty(m), np.empty((m, 15))
        kernel(ya, p, E, J, True)

        def end_of(x, kernel=kernel, m=m):
            out = np.empty(m)
            kernel(x, p, out, np.empty((m, 15)), False)
            return out
        assert_close(J, fd(end_of, ya.copy()))


@pytest.mark.parametrize("case", CASES)
def test_assembled_blocks(case):
    """The staircase blocks of the whole box system, node by node."""
    params = RodParameters(**case)
    p = params.as_array()
    mesh = Mesh(params.breaks, [3, 2])
    system = BoxSystem(ROD, mesh)
    rng = np.random.default_rng(2)
    Y = rest_state(params, mesh) + 0.1 * rng.standard_normal((mesh.nodes, 15))
    R, Lb, S, T, Rb = system.linearize(Y, p)
    from relax import staircase_to_sparse
    A = staircase_to_sparse(Lb, S, T, Rb).toarray()
    An = fd(lambda x: system.residual(x.reshape(Y.shape), p), Y.ravel().copy())
    assert_close(A, An)
    assert np.allclose(R, system.residual(Y, p), rtol=0, atol=1e-15)


def test_rhs_against_numpy_twin():
    """The kernel against MODEL.md written out with Omega in the frame basis."""
    case = CASES[0]
    params = RodParameters(**case)
    chi, G, Gam, rho, kap = params.chi, params.G, params.Gamma, params.rho, params.kappa_r
    rng = np.random.default_rng(5)
    y = random_frame_state(rng, 20)
    f = np.empty((20, 15))
    K.rhs(np.zeros(20), y, params.as_array(), f, np.empty((20, 15, 15)), False)
    z = np.array([0.0, 0.0, 1.0])
    for k in range(20):
        r, d3, d1, F, M = y[k].reshape(5, 3)
        d2 = np.cross(d3, d1)
        Om = (M @ d1) * d1 + (M @ d2) * d2 + (M @ d3) / Gam * d3
        v = np.cross(z, r)
        fd_ = chi * (rho * d3 * (d3 @ v) + v - d3 * (d3 @ v))
        m = chi * kap * d3 * d3[2]
        want = np.concatenate([d3, np.cross(Om, d3), np.cross(Om, d1), fd_ - G * z,
                               -np.cross(d3, F) + m])
        assert np.allclose(f[k], want, rtol=1e-13, atol=1e-12)


@pytest.mark.parametrize("scheme", ["gauss2", "gauss4"])
def test_collocation_parameter_step_is_the_derivative_of_the_residual(scheme):
    """`GaussSystem.parameter_step` takes dR/dp from the stages, f, df/dy and
    W of the last linearization (the stages' linear response) instead of
    solving the stages again at p + d: for every parameter of the rhs it is
    the central difference of re-solved residuals, to that difference's own
    error (1e-9 here; the forward difference it replaces is no closer).
    Where what it
    needs is not kept it says so (None), and the caller differences."""
    from rodmodel import rod_mesh, rod_system, solve
    from rodmodel.parameters import KINK0
    p = RodParameters(chi=800.0, alpha=1.52, l1=2 / 3, G=6.79, Gamma=1.3, rho=0.6,
                      kappa_r=0.01)
    sol = solve(p, nodes=30, scheme="gauss3")
    Y = sol.state * (1 + 1e-3 * np.sin(np.arange(sol.state.size)).reshape(sol.state.shape))
    sy = rod_system(p, sol.mesh, scheme)
    pa = p.as_array()
    for i in range(5):  # chi, G, Gamma, rho, kappa_r
        R = sy.linearize(Y, pa)[0]
        d = 1e-6 * max(1.0, abs(pa[i]))
        q = pa.copy()
        q[i] += d
        step = sy.parameter_step(Y, pa, q, R)
        dd = 1e-4 * max(1.0, abs(pa[i]))
        qp, qm = pa.copy(), pa.copy()
        qp[i] += dd
        qm[i] -= dd
        ref = (sy.residual(Y, qp) - sy.residual(Y, qm)) / (2 * dd)
        # Gamma enters as 1/Gamma: a forward difference's O(d) error, 1e-6
        assert_close(step / d, ref, 2e-6 if i == 2 else 1e-8)
    assert sy.parameter_step(Y, pa, q, R) is None  # a residual call came in between
    sy.linearize(Y, pa)
    moved = pa.copy()
    moved[KINK0] += 1e-6  # the kink moves: so do the nodes
    assert sy.parameter_step(Y, pa, moved, R) is None
    fine = rod_mesh(p, 600)  # more than one chunk of intervals
    big = rod_system(p, fine, scheme)
    Yf = sol.mesh.transfer(sol.state, fine)
    Rf = big.linearize(Yf, pa)[0]
    assert big.parameter_step(Yf, pa, q, Rf) is None


def test_collocation_parameter_step_in_the_kink_angle_is_the_derivative_of_the_residual():
    """The kink angle enters the kink rows alone (`with_edges`), which
    `parameter_step` takes from the edges where the intervals' rows come
    from the stages: in it too the step is the central difference of
    re-solved residuals (to the forward difference's own O(d) error, the
    angle's second derivative being O(1)).  A sweep in alpha continues in
    it; the edges' difference turned around, and a step asked at other
    parameters than its linearization's, passed every test (a
    deliberate-fault audit, 2026-12-22)."""
    from rodmodel import rod_system, solve
    from rodmodel.parameters import KINK0
    p = RodParameters(chi=800.0, alpha=1.52, l1=2 / 3, G=6.79, Gamma=1.3)
    sol = solve(p, nodes=30, scheme="gauss3")
    Y = sol.state * (1 + 1e-3 * np.sin(np.arange(sol.state.size)).reshape(sol.state.shape))
    sy = rod_system(p, sol.mesh, "gauss3")
    pa = p.as_array()
    i = KINK0 + 1
    R = sy.linearize(Y, pa)[0]
    other = pa.copy()
    other[0] *= 1.01
    q = pa.copy()
    q[i] += 1e-6
    # (what it keeps is of the linearization at pa: at other parameters it
    # has nothing to give)
    assert sy.parameter_step(Y, other, q, R) is None
    step = sy.parameter_step(Y, pa, q, R)
    dd = 1e-4
    qp, qm = pa.copy(), pa.copy()
    qp[i] += dd
    qm[i] -= dd
    ref = (sy.residual(Y, qp) - sy.residual(Y, qm)) / (2 * dd)
    assert np.abs(ref).max() > 0.1
    assert_close(step / 1e-6, ref, 2e-6)
