"""Stress matrix: traces far from the paper's rod, each either completes or
stops with a documented reason, and every stored point is valid.

For every combination of the matrix (alpha x l1 x G x Gamma x rho), and
a sample with rotational drag (alpha x l1 x kappa_r), the
branch connected to rest is traced in log chi from 1e-2 to chi_max (1e4;
1e6 for a sample), box scheme, N = 100; a separate set varies N from 20 to
1e5 at a few parameter points.  With --scheme gauss2, gauss3 or gauss4
the same matrix runs on N = 40 (the default of `twirl trace`), the sample
to 1e6 on 80 and the set of sizes from 10 to 20,000 nodes (where the W of
all intervals would pass 64 MB, about 4,000 intervals for gauss3 and 2,300
for gauss4, the stage equations are solved on the split W, as on every
first call).
Per run: completed or stopped, the stop reason, points, folds, time, the
largest residual and the largest
invariant error (|d3| - 1, |d1| - 1, d1.d3, and the spread of M.d3 along
each leg where kappa_r = 0) among stored points, NaN/inf, and the largest
ratio of the chord between consecutive points to the predictor step (a
jump to another branch would show as a chord much longer than the step).

A failure is a crash, a hang (over --timeout seconds), an invalid stored
point (residual above 1e-8, non-finite, invariant error above 1e-9) or a
stop without a reason from the documented list:
    reached the upper bound chi = ...   (completed)
    reached the lower bound chi = ...   (the branch folded back to chi_min)
    minimum step: corrector failed at chi = ...  (or: the tangent turns by more
        than ... deg in one step, or: the step moves an interface out of the domain)
    step budget (... steps) used
    corrector failed at the start (...)
    could not start: Newton at chi_min failed (...)

Usage: python benchmarks/stress.py [--quick] [--jobs N] [--timeout S] [--scheme S]
Writes benchmarks/results/stress.json (box) or stress_<scheme>.json and
prints a one-screen summary.
"""
import argparse
import itertools
import json
import math
import os
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor, TimeoutError as FutTimeout

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ALPHAS = [1, 5, 15, 30, 45, 60, 75, 85, 90, 95, 105, 120, 135, 150, 165, 175, 179]
L1S = [0.05, 0.2, 0.5, 2 / 3, 0.95]
GS = [-5.0, 0.0, 6.79, 50.0]
GAMMAS = [0.5, 1.0, 2.0]
RHOS = [0.5, 1.0]
KAPPAS = [0.01, 0.1, 1.0]
REASONS = ("reached the upper bound", "reached the lower bound", "minimum step", "step budget",
           "corrector failed at the start", "could not start", "closed curve")


def invariant_error(Y, mesh, rotational_drag=False):
    """The discrete invariants: frame orthonormality, and without
    rotational drag the spread of M.d3 along each leg.  (With it,
    M.d3 - chi kappa_r z is constant along a leg for the ODE, but only
    where |d3| = 1, which the stages do not keep: the schemes hold it to
    their order, not to round-off, so it is no check of validity here.)"""
    d3, d1 = Y[:, 3:6], Y[:, 6:9]
    e = max(np.max(np.abs(np.linalg.norm(d3, axis=1) - 1)),
            np.max(np.abs(np.linalg.norm(d1, axis=1) - 1)),
            np.max(np.abs(np.einsum("ij,ij->i", d1, d3))))
    if rotational_drag:
        return float(e)
    mu = np.einsum("ij,ij->i", Y[:, 12:15], d3)
    spread = max(np.ptp(mu[sl]) / max(1.0, np.max(np.abs(mu[sl])))
                 for sl in mesh.segment_nodes)
    return float(max(e, spread))


def run_one(case):
    from rodmodel import RodParameters, rod_mesh
    from rodmodel.solve import ConvergenceError
    from rodmodel.trace import connected_branch, default_options
    alpha, l1, G, Gamma, rho, chi_max, nodes, scheme, kappa_r = case
    rec = dict(alpha_deg=alpha, l1=l1, G=G, Gamma=Gamma, rho=rho, chi_max=chi_max, nodes=nodes,
               scheme=scheme, kappa_r=kappa_r)
    t = time.perf_counter()
    try:
        p = RodParameters(chi=0.0, alpha=math.radians(alpha), l1=l1, G=G, Gamma=Gamma, rho=rho,
                          kappa_r=kappa_r)
        mesh = rod_mesh(p, nodes)
        try:
            br = connected_branch(p, mesh, 1e-2, chi_max, opts=default_options(max_steps=600),
                                  stride=1, scheme=scheme)
        except ConvergenceError as e:
            rec.update(status="stopped", reason=f"could not start: Newton at chi_min failed ({e})",
                       time=time.perf_counter() - t)
            return rec
        res = np.asarray(br.residual_norm)
        finite = all(np.all(np.isfinite(Y)) for Y in br.states)
        inv = max(invariant_error(Y, mesh, kappa_r != 0) for Y in br.states)
        # chord between consecutive points against the predictor step
        chords = np.diff(np.asarray(br.arclength))
        steps = np.asarray(br.step_size[1:])
        ok = np.isfinite(steps) & (steps > 0)
        jump = float(np.max(chords[ok] / steps[ok])) if ok.any() else 0.0
        reached = abs(br.value[-1] / chi_max - 1) < 1e-9
        reason = br.stop_reason
        valid = finite and float(res.max()) <= 1e-8 and inv <= 1e-9 and jump < 3.0
        known = any(reason.startswith(r) for r in REASONS)
        status = ("failed" if not (valid and known) else
                  "completed" if reached else "stopped")
        rec.update(status=status, reason=reason, points=len(br), rejected=br.steps_rejected,
                   folds=len(br.folds), chi_reached=float(br.value[-1]),
                   max_residual=float(res.max()), max_invariant_error=inv, max_chord_ratio=jump,
                   finite=bool(finite), time=time.perf_counter() - t)
    except Exception as e:  # a crash is a failure, recorded, not raised
        rec.update(status="failed", reason=f"crash: {type(e).__name__}: {e}",
                   time=time.perf_counter() - t)
    return rec


# nodes of the matrix, of the sample to chi = 1e6, and the set of sizes
SIZES = {"box": (100, 200, (20, 50, 1000, 10000, 100000), (20, 2000)),
         "gauss": (40, 80, (10, 40, 400, 4000, 20000), (10, 4000))}


def matrix(quick, scheme="box"):
    main_n, big_n, sizes, quick_sizes = SIZES["box" if scheme == "box" else "gauss"]
    cases = []
    if quick:
        combos = [(a, l1, G, g, r) for a in (1, 90, 179) for l1 in (0.05, 2 / 3, 0.95)
                  for G in (-5.0, 50.0) for g in (0.5, 2.0) for r in (1.0,)]
    else:
        combos = list(itertools.product(ALPHAS, L1S, GS, GAMMAS, RHOS))
    cases += [c + (1e4, main_n) for c in combos]
    # rotation rates up to 1e6 on a sample, and meshes from 20 to 1e5 nodes
    big = [(a, 2 / 3, 0.0, 1.0, 0.5) for a in (15, 87, 90, 150)]
    cases += [c + (1e6, big_n) for c in (big[:2] if quick else big)]
    for n in (quick_sizes if quick else sizes):
        cases.append((87, 2 / 3, 6.79, 1.0, 0.5, 1e4, n))
    cases = [c + (scheme, 0.0) for c in cases]
    # rotational drag, off in the matrix: a sample (its branches can snake
    # through many folds: alpha 45, l1 0.4, kappa_r 0.1 has 8 by chi = 1e4)
    kap = [(a, l1, 0.0, 1.0, 0.5, 1e4, main_n, scheme, k)
           for a in ((90,) if quick else (45, 90, 150)) for l1 in (0.4, 2 / 3)
           for k in ((0.1,) if quick else KAPPAS)]
    return cases + kap


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--timeout", type=float, default=600.0)
    from relax import SCHEMES
    ap.add_argument("--scheme", choices=SCHEMES, default="box")
    args = ap.parse_args()
    cases = matrix(args.quick, args.scheme)
    t0 = time.perf_counter()
    out = []
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        futs = [(c, pool.submit(run_one, c)) for c in cases]
        for c, f in futs:
            try:
                out.append(f.result(timeout=args.timeout))
            except FutTimeout:
                out.append(dict(zip(("alpha_deg", "l1", "G", "Gamma", "rho", "chi_max",
                                     "nodes", "scheme", "kappa_r"), c), status="failed",
                                reason=f"hang: over {args.timeout:g} s"))
    wall = time.perf_counter() - t0
    status = Counter(r["status"] for r in out)
    reasons = Counter(r["reason"].split(" chi =")[0].split(" (")[0] for r in out)
    valid = [r for r in out if "max_residual" in r]
    summary = dict(runs=len(out), wall_s=wall, status=dict(status), reasons=dict(reasons),
                   max_residual=max((r["max_residual"] for r in valid), default=None),
                   max_invariant_error=max((r["max_invariant_error"] for r in valid),
                                           default=None),
                   max_chord_ratio=max((r["max_chord_ratio"] for r in valid), default=None))
    print(f"stress matrix ({args.scheme}): {len(out)} runs in {wall:.0f} s with {args.jobs} jobs")
    print(f"  completed {status['completed']}, stopped with a reason {status['stopped']}, "
          f"failed {status['failed']}")
    for k, v in sorted(reasons.items(), key=lambda kv: -kv[1]):
        print(f"  {v:5d}  {k}")
    print(f"  largest residual over stored points {summary['max_residual']:.1e}, "
          f"invariant error {summary['max_invariant_error']:.1e}, "
          f"chord/step {summary['max_chord_ratio']:.2f}")
    for r in out:
        if r["status"] == "failed":
            print("  FAILED:", {k: r.get(k) for k in ("alpha_deg", "l1", "G", "Gamma", "rho",
                                                       "kappa_r", "chi_max", "nodes", "reason")})
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    name = "stress.json" if args.scheme == "box" else f"stress_{args.scheme}.json"
    with open(os.path.join(HERE, "results", name), "w") as f:
        json.dump(dict(summary=summary, runs=out, quick=args.quick, scheme=args.scheme), f,
                  indent=1)


if __name__ == "__main__":
    main()
