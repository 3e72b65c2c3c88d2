"""Newton corrections with the Jacobian eliminated as it is made (relax.stream)."""
import math

import numpy as np
import pytest

import importlib
from relax import StaircaseLU, newton
from relax.stream import stream_solve
from rodmodel import RodParameters, rod_system, solve

rn = importlib.import_module("relax.newton")  # the module (relax.newton is also the function)

ROD = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)


@pytest.fixture(scope="module")
def near():
    sol = solve(ROD.replace(chi=900.0), nodes=120, scheme="box")
    return sol.mesh, sol.state


@pytest.mark.parametrize("scheme", ["box", "gauss2", "gauss3"])
def test_stream_solve_is_the_staircase_solve(near, scheme, monkeypatch):
    """Same residual and correction as factoring the whole Jacobian, with
    chunks small enough that pairs, the doubled node and chunk borders mix."""
    import relax.problem as problem
    monkeypatch.setattr(problem, "BOX_CHUNK", 9)
    mesh, Y = near
    pa = ROD.as_array()
    sy = rod_system(ROD, mesh, scheme)
    if scheme != "box":
        sy.chunk = 9
    R, dY = stream_solve(sy, Y, pa)
    R2, *blocks = rod_system(ROD, mesh, scheme).linearize(Y, pa)
    x = -StaircaseLU(*blocks).solve(R2).reshape(Y.shape)
    assert np.max(np.abs(R - R2)) <= 1e-13 * max(1.0, np.max(np.abs(R2)))
    assert np.max(np.abs(dY - x)) <= 1e-12 * np.max(np.abs(x))


@pytest.mark.parametrize("scheme", ["box", "gauss3"])
def test_streaming_newton_finds_the_same_solution(near, scheme):
    mesh, Y = near
    pa = ROD.as_array()
    a = newton(rod_system(ROD, mesh, scheme), Y, pa, memory="factor")
    b = newton(rod_system(ROD, mesh, scheme), Y, pa, memory="stream")
    assert a.converged and b.converged
    assert np.max(np.abs(a.y - b.y)) < 1e-11
    # quadratic convergence: each correction at most about the square of the last
    c = b.correction_history
    assert c[-1] <= 1e-10 and all(c[i + 1] < 10 * c[i] ** 2 for i in range(len(c) - 1))


def test_streaming_newton_stops_on_the_contraction_estimate():
    """Close to the solution two full steps whose contraction predicts a
    next correction below xtol end the streaming solve, with no third
    linearization to confirm it; the iterate is then within xtol of the
    solution."""
    ref = solve(ROD, nodes=200, scheme="gauss3")
    from rodmodel import rod_mesh
    mesh = rod_mesh(ROD, 120)
    Y = ref.mesh.transfer(ref.state, mesh)
    pa = ROD.as_array()
    b = newton(rod_system(ROD, mesh), Y, pa, memory="stream")
    exact = newton(rod_system(ROD, mesh), b.y, pa, memory="factor", xtol=1e-14, ftol=1e-13)
    assert b.converged and exact.converged
    c = b.correction_history
    assert len(c) == 2 and c[-1] > 1e-10 and c[1] / c[0] * c[1] <= 1e-10
    scale = np.maximum(1.0, np.max(np.abs(exact.y), axis=0))
    assert np.sqrt(np.mean(((b.y - exact.y) / scale) ** 2)) < 1e-10


def test_streaming_newton_damps_from_far():
    """From the rest state at chi = 1000 full steps overshoot: the residual
    test damps, and the solution is the factor path's."""
    p = ROD
    from rodmodel import rest_state, rod_mesh
    mesh = rod_mesh(p, 80)
    Y0 = rest_state(p, mesh)
    a = newton(rod_system(p, mesh), Y0, p.as_array(), memory="factor", max_iter=60)
    b = newton(rod_system(p, mesh), Y0, p.as_array(), memory="stream", max_iter=60)
    assert a.converged and b.converged
    assert min(b.damping_history) < 1.0
    assert np.max(np.abs(a.y - b.y)) < 1e-10


@pytest.mark.parametrize("memory", ["factor", "stream"])
def test_newton_that_cannot_damp_reports_the_residual_where_it_stopped(memory):
    """The streaming path lets the residual at y go before its trial steps
    (memory); a solve that gives up there still reports that residual."""
    from rodmodel import rest_state, rod_mesh
    mesh = rod_mesh(ROD, 80)
    sy = rod_system(ROD, mesh)
    r = newton(sy, rest_state(ROD, mesh), ROD.as_array(), memory=memory, lambda_min=0.99)
    assert r.status == rn.DAMPING_FAILED and not r.converged
    true = float(np.max(np.abs(rod_system(ROD, mesh).residual(r.y, ROD.as_array()))))
    assert true > 1.0 and r.residual_norm == pytest.approx(true, rel=1e-12)


def test_auto_streams_only_large_systems(near, monkeypatch):
    mesh, Y = near
    calls = []
    real = rn._newton_streaming
    monkeypatch.setattr(rn, "_newton_streaming", lambda *a: calls.append(1) or real(*a))
    sy = rod_system(ROD, mesh)
    assert rn.factor_bytes(sy) < rn.STREAM_ABOVE_BYTES
    assert newton(sy, Y, ROD.as_array()).converged and not calls
    monkeypatch.setattr(rn, "STREAM_ABOVE_BYTES", rn.factor_bytes(sy) - 1)
    assert newton(sy, Y, ROD.as_array()).converged and calls
    with pytest.raises(ValueError, match="memory"):
        newton(sy, Y, ROD.as_array(), memory="small")


@pytest.mark.parametrize("nodes", [40, 400])
def test_factor_bytes_are_the_factors_newton_holds(nodes):
    """`factor_bytes`, on which the default Newton decides to stream, is
    what the factor path holds: the blocks it factors in place and the
    workspace's fill, all but the pivots (a few per cent).  One interval's
    worth, the count without its factor M - 1, passed every test and would
    have streamed no mesh there is memory for (a deliberate-fault audit,
    2026-12-22)."""
    from relax.staircase import Workspace
    from rodmodel import rest_state, rod_mesh
    mesh = rod_mesh(ROD, nodes)
    sy = rod_system(ROD, mesh)
    R, *blocks = sy.linearize(rest_state(ROD, mesh), ROD.as_array(), reuse=True)
    ws = Workspace()
    StaircaseLU(*blocks, workspace=ws, overwrite=True)
    held = sum(b.nbytes for b in blocks) + sum(getattr(a, "nbytes", 0) for a in ws.arrays)
    assert 0.95 * held < rn.factor_bytes(sy) <= held
    # ... so the default streams from about 57,000 nodes, as said there
    big, small = (rod_system(ROD, rod_mesh(ROD, m)) for m in (60000, 54000))
    assert rn.factor_bytes(small) < rn.STREAM_ABOVE_BYTES < rn.factor_bytes(big)


def test_huge_page_advice_is_restored(near):
    """The engine turns numpy's huge-page advice off only while it runs."""
    from relax import _memory
    if _memory._set_madvise_hugepage is None:
        pytest.skip("this numpy has no huge-page switch")
    mesh, Y = near
    old = _memory._set_madvise_hugepage(True)
    try:
        seen = []
        real = _memory._set_madvise_hugepage

        def spy(flag):
            seen.append(flag)
            return real(flag)
        _memory._set_madvise_hugepage = spy
        try:
            assert newton(rod_system(ROD, mesh), Y, ROD.as_array()).converged
        finally:
            _memory._set_madvise_hugepage = real
        assert seen and seen[0] is False
        assert real(True) is True  # the caller's setting is back
    finally:
        _memory._set_madvise_hugepage(old)
