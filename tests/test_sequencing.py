"""A solve on a fine mesh follows its path on a pilot mesh and carries the
state up by Newton: the same state as the path followed on the mesh
itself, and the mesh itself wherever the pilot cannot be trusted."""
import importlib
import math

import numpy as np
import pytest

import rodmodel.trace as T
from rodmodel import RodParameters, solve
from rodmodel.model import rod_mesh

S = importlib.import_module("rodmodel.solve")  # (rodmodel.solve is also the function)

PAPER_ROD = RodParameters(chi=5000.0, alpha=math.pi / 2, l1=2 / 3, G=0.0)
# folds 4 times on the way to chi = 2000 on 40 gauss3 nodes (test_accuracy)
FOLDING_ROD = RodParameters(chi=2000.0, alpha=math.radians(45), l1=0.4, kappa_r=0.1)


@pytest.fixture
def paths(monkeypatch):
    """The nodes of every mesh a continuation in chi from rest ran on."""
    seen = []
    real = T._trace_from_rest

    def recording(params, mesh, *rest):
        seen.append(mesh.nodes)
        return real(params, mesh, *rest)
    monkeypatch.setattr(T, "_trace_from_rest", recording)
    return seen


def _on_the_mesh_itself(params, nodes, branch):
    return S._solve_on(params, nodes, branch, None, S.CHI_START, "gauss3", {})


@pytest.fixture(scope="module")
def followed_on_600():
    """The connected and second states of PAPER_ROD by the path followed
    on 600 nodes itself.  The second state's solve follows the connected
    path there first: its end, polished by Newton as `_on_the_mesh_itself`
    does for branch "connected", is that state (the same arrays), and the
    path is not followed twice."""
    second, conn_end = S._solve_with_connected(PAPER_ROD, 600, "second", None, S.CHI_START,
                                               "gauss3", {})
    connected = S._polished(PAPER_ROD, second.mesh, conn_end, "gauss3", {})
    return {"connected": connected, "second": second}


@pytest.mark.parametrize("branch", ["connected", "second"])
def test_the_pilot_carried_up_is_the_state_followed_on_the_mesh(paths, branch, followed_on_600):
    sol = solve(PAPER_ROD, nodes=600, branch=branch)
    assert sol.mesh.nodes == rod_mesh(PAPER_ROD, 600).nodes
    # every path on the pilot's nodes: connected (and the search's reference rod)
    assert set(paths) == {rod_mesh(PAPER_ROD, S.SEQUENCE_PILOT).nodes}
    ref = followed_on_600[branch]
    assert np.max(np.abs(sol.state - ref.state)) < 1e-10
    assert sol.converged and sol.residual_norm < 1e-9


def test_the_carries_report_before_every_factorization(monkeypatch):
    # (so that an interrupt need not wait for a Newton on the fine mesh:
    # seconds per factorization on 1e5 nodes)
    # (a pilot of 20 nodes carried up to 60: one carry, as from 200 to 600;
    # the order of the reports is the claim, and 600 nodes cost 10x)
    monkeypatch.setattr(S, "SEQUENCE_PILOT", 20)
    direct, sequenced = [], []
    solve(PAPER_ROD, nodes=S.SEQUENCE_PILOT, progress=direct.append)  # the pilot's path alone
    sol = solve(PAPER_ROD, nodes=60, progress=sequenced.append)
    assert sol.mesh.nodes > 2 * S.SEQUENCE_PILOT  # (a sequenced solve)
    assert sequenced[:len(direct)] == direct
    carries = sequenced[len(direct):]
    assert len(carries) >= sol.newton_iterations >= 1 and set(carries) == {PAPER_ROD.chi}


def test_a_turning_path_is_trusted_where_the_doubled_pilot_agrees(paths, monkeypatch):
    # 22 and 42 nodes both fold 4 times, to the same state
    monkeypatch.setattr(S, "SEQUENCE_PILOT", 20)
    sol = solve(FOLDING_ROD, nodes=200)
    assert paths == [rod_mesh(FOLDING_ROD, 20).nodes, rod_mesh(FOLDING_ROD, 20).refined(2).nodes]
    assert sol.path_folds == 4 and sol.mesh.nodes == rod_mesh(FOLDING_ROD, 200).nodes
    ref = _on_the_mesh_itself(FOLDING_ROD, 200, "connected")
    assert ref.path_folds == 4 and np.max(np.abs(sol.state - ref.state)) < 1e-10


def test_a_turning_path_whose_doubled_pilot_ends_elsewhere_is_followed_on_the_mesh(
        paths, monkeypatch):
    monkeypatch.setattr(S, "SEQUENCE_PILOT", 20)
    monkeypatch.setattr(S, "same_state", lambda *states: False)
    solve(FOLDING_ROD, nodes=170)
    assert paths == [rod_mesh(FOLDING_ROD, 20).nodes, rod_mesh(FOLDING_ROD, 20).refined(2).nodes,
                     rod_mesh(FOLDING_ROD, 170).nodes]


def test_a_turning_path_on_a_mesh_of_few_pilots_is_followed_on_the_mesh(paths, monkeypatch):
    # with a 40-node pilot the rod's path folds, and 100 nodes are not
    # DOUBLE_CHECK_ABOVE pilots: the doubled pilot would cost about as much
    monkeypatch.setattr(S, "SEQUENCE_PILOT", 40)
    sol = solve(FOLDING_ROD, nodes=100)
    pilot, fine = rod_mesh(FOLDING_ROD, 40).nodes, rod_mesh(FOLDING_ROD, 100).nodes
    assert paths == [pilot, fine]
    assert sol.path_folds > 0
    ref = _on_the_mesh_itself(FOLDING_ROD, 100, "connected")
    assert np.max(np.abs(sol.state - ref.state)) < 1e-10


def test_a_mesh_at_most_twice_the_pilot_is_solved_directly(paths, monkeypatch):
    # (on a pilot of 20 nodes, as above: the path on the mesh of 40 nodes,
    # not 400, is the one at the bound)
    monkeypatch.setattr(S, "SEQUENCE_PILOT", 20)
    solve(PAPER_ROD, nodes=2 * S.SEQUENCE_PILOT - 2)
    assert rod_mesh(PAPER_ROD, 2 * S.SEQUENCE_PILOT - 2).nodes == 2 * S.SEQUENCE_PILOT
    assert paths == [rod_mesh(PAPER_ROD, 2 * S.SEQUENCE_PILOT - 2).nodes]


def test_a_pilot_that_does_not_converge_leaves_the_mesh_itself_to_try(paths, monkeypatch):
    # (a pilot of 20 nodes and a mesh of 60, more than twice that, as
    # above: the mesh itself is what is followed, and 600 nodes cost 10x)
    monkeypatch.setattr(S, "SEQUENCE_PILOT", 20)
    real = S._solve_with_connected

    def failing_pilot(params, nodes, *rest):
        if nodes == S.SEQUENCE_PILOT:
            raise S.ConvergenceError("step budget used", None, 1.0)
        return real(params, nodes, *rest)
    monkeypatch.setattr(S, "_solve_with_connected", failing_pilot)
    sol = solve(PAPER_ROD, nodes=60)
    assert rod_mesh(PAPER_ROD, 60).nodes > 2 * S.SEQUENCE_PILOT  # (a sequenced solve)
    assert paths == [rod_mesh(PAPER_ROD, 60).nodes] and sol.converged


def test_a_state_newton_reaches_from_rest_is_solved_directly(paths, monkeypatch):
    pilots = []
    monkeypatch.setattr(S, "_carried_up", lambda *a: pilots.append(a))
    sol = solve(PAPER_ROD.replace(chi=S.CHI_START), nodes=1000)
    assert pilots == [] and sol.mesh.nodes == rod_mesh(PAPER_ROD, 1000).nodes


def test_a_given_mesh_with_wrong_breaks_is_refused_before_any_pilot(paths):
    from relax import Mesh
    with pytest.raises(ValueError, match="are not the kinks"):
        solve(PAPER_ROD, mesh=Mesh([0.0, 0.5, 1.0], [400, 400]))
    assert paths == []
