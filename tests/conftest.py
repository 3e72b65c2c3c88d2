import numpy as np
import pytest

from rodmodel import RodParameters


@pytest.fixture
def paper_rod():
    """The paper's rod of Fig. 3 at chi = 1000."""
    return RodParameters(chi=1000.0, alpha=np.radians(87), l1=2 / 3, G=6.79)


def random_frame_state(rng, m):
    """m random states with an orthonormal frame (d3, d1) and random r, F, M."""
    y = rng.standard_normal((m, 15))
    for k in range(m):
        q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
        y[k, 3:6], y[k, 6:9] = q[:, 0], q[:, 1]
    return y


def fd(fun, x, h=1e-6):
    """Central differences of fun (vector -> vector) at x, column by column."""
    cols = []
    for q in range(x.size):
        e = np.zeros_like(x)
        e[q] = h * max(1.0, abs(x[q]))
        cols.append((fun(x + e) - fun(x - e)) / (2 * e[q]))
    return np.array(cols).T


def finer_gauss3(sol, factor=3):
    """The observables of gauss3 on sol's mesh made `factor` times finer
    (Newton from sol): a reference for sol's true error."""
    from rodmodel.model import observables
    from rodmodel.solve import solve_at
    m = sol.mesh.refined(factor)
    r = solve_at(sol.params, m, sol.mesh.transfer(sol.state, m), "gauss3")
    assert r.converged
    return observables(sol.params, m, r.y)
