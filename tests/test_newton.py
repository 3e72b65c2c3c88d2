"""Newton reports failure as a value, and solve never returns it as a solution."""
import numpy as np
import pytest

from relax import newton
from rodmodel import ConvergenceError, RodParameters, rest_state, rod_mesh, rod_system, solve


def test_iteration_limit_is_reported(paper_rod):
    mesh = rod_mesh(paper_rod, 100)
    res = newton(rod_system(paper_rod, mesh), rest_state(paper_rod, mesh),
                 paper_rod.as_array(), max_iter=2)
    assert not res.converged
    assert res.iterations == 2
    assert "not converged" in res.message
    assert len(res.residual_history) == 3


def test_nan_guess_is_reported(paper_rod):
    mesh = rod_mesh(paper_rod, 50)
    Y = rest_state(paper_rod, mesh)
    Y[3, 10] = np.nan
    res = newton(rod_system(paper_rod, mesh), Y, paper_rod.as_array())
    assert not res.converged and "finite" in res.message


def test_solve_raises_instead_of_returning(paper_rod):
    with pytest.raises(ConvergenceError) as e:
        solve(paper_rod, nodes=60, scheme="box", xtol=0.0, max_iter=3)
    assert "not converged" in str(e.value)
    assert e.value.result is not None and not e.value.result.converged


def test_newton_from_rest_at_high_chi_ends_either_way():
    """A poor guess: either a valid solution or a reported failure, quickly."""
    params = RodParameters(chi=1e4, alpha=np.radians(87), G=6.79)
    mesh = rod_mesh(params, 100)
    res = newton(rod_system(params, mesh), rest_state(params, mesh), params.as_array(),
                 max_iter=40)
    assert res.iterations <= 40
    if res.converged:
        R = rod_system(params, mesh).residual(res.y, params.as_array())
        assert np.max(np.abs(R)) < 1e-8
        assert np.max(np.abs(np.linalg.norm(res.y[:, 3:6], axis=1) - 1)) < 1e-10
    else:
        assert res.message.startswith("not converged")


@pytest.mark.parametrize("memory", ["factor", "stream"])
def test_callback_comes_before_every_factorization_and_can_stop(paper_rod, memory):
    p = paper_rod.replace(chi=50.0)
    mesh = rod_mesh(p, 60)
    system, Y0 = rod_system(p, mesh), rest_state(p, mesh)
    calls = []
    res = newton(system, Y0, p.as_array(), memory=memory, callback=lambda: calls.append(1))
    assert res.converged and res.iterations >= 3
    # the factored path ends on a simplified correction, the streamed one
    # on a correction estimate: neither factors again after the last
    assert len(calls) == res.iterations

    class Stop(Exception):
        pass

    def stop_second():
        calls.append(1)
        if len(calls) == 2:
            raise Stop
    calls.clear()
    with pytest.raises(Stop):
        newton(system, Y0, p.as_array(), memory=memory, callback=stop_second)
    same = newton(system, Y0, p.as_array(), memory=memory)  # the callback changes nothing
    assert np.array_equal(same.y, res.y) and same.iterations == res.iterations
