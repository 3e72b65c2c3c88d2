"""A fast subset of benchmarks/stress.py: extreme rods complete or stop with a
documented reason, every stored point valid; Newton from poor guesses ends."""
import math
import os
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from benchmarks.stress import REASONS, run_one  # noqa: E402
from relax import newton  # noqa: E402
from rodmodel import RodParameters, rod_system, solve  # noqa: E402

CASES = [
    (1, 0.05, -5.0, 0.5, 1.0, 1e4, 100, "box", 0.0),
    (179, 0.95, 50.0, 2.0, 0.5, 1e4, 100, "box", 0.0),
    (5, 0.2, 6.79, 2.0, 1.0, 1e4, 100, "box", 0.0),
    (175, 0.5, -5.0, 0.5, 0.5, 1e4, 100, "box", 0.0),
    (90, 2 / 3, 0.0, 1.0, 0.5, 1e6, 200, "box", 0.0),
    (87, 2 / 3, 6.79, 1.0, 0.5, 1e4, 20, "box", 0.0),
    # the default of `twirl trace` (gauss3, 40 nodes) on the same extremes
    (1, 0.05, -5.0, 0.5, 1.0, 1e4, 40, "gauss3", 0.0),
    (179, 0.95, 50.0, 2.0, 0.5, 1e4, 40, "gauss3", 0.0),
    (90, 2 / 3, 0.0, 1.0, 0.5, 1e6, 80, "gauss3", 0.0),
    (165, 0.05, 50.0, 0.5, 0.5, 1e4, 40, "gauss3", 0.0),  # damps through failed stage solves
    # rotational drag: long snaking branches (the step budget may end them)
    (90, 2 / 3, 0.0, 1.0, 0.5, 1e4, 40, "gauss3", 1.0),
    (150, 0.4, 0.0, 1.0, 0.5, 1e4, 100, "box", 0.1),
]


@pytest.mark.parametrize("case", CASES)
def test_extreme_rods(case):
    rec = run_one(case)
    assert rec["status"] in ("completed", "stopped"), rec
    assert any(rec["reason"].startswith(r) for r in REASONS), rec
    if "max_residual" in rec:
        assert rec["max_residual"] < 1e-8 and rec["max_invariant_error"] < 1e-9
        assert rec["finite"] and rec["max_chord_ratio"] < 3.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_newton_from_a_perturbed_state_ends(seed):
    """Either a valid solution or a reported failure, in bounded iterations."""
    p = RodParameters(chi=3000.0, alpha=math.radians(87), G=6.79)
    sol = solve(p, nodes=100, scheme="box")
    rng = np.random.default_rng(seed)
    guess = sol.state * (1 + 0.3 * rng.standard_normal(sol.state.shape))
    t = time.perf_counter()
    res = newton(rod_system(p, sol.mesh), guess, p.as_array(), max_iter=40)
    assert time.perf_counter() - t < 30 and res.iterations <= 40
    if res.converged:
        Y = res.y
        assert np.max(np.abs(rod_system(p, sol.mesh).residual(Y, p.as_array()))) < 1e-8
        assert np.max(np.abs(np.linalg.norm(Y[:, 3:6], axis=1) - 1)) < 1e-10
    else:
        assert res.message.startswith("not converged")
