"""The accuracy target: `solve(rtol=...)` against the cheapest setting that meets it.

For the three cases of bench_work_precision (a: alpha 87, G 6.79, chi 1e3,
connected; b: alpha 90, G 0, chi 5e3, second branch; c: alpha 90, G 0,
chi 1e5, connected) and rtol = 1e-6 and 1e-8:

- `solve(params, branch=..., rtol=rtol)`: its wall time (median of
  REPEATS), scheme and mesh, and its true relative error in z_end and
  twist_held against a reference (gauss3 on 400 nodes, whose own error is
  about 1e-13 relative);
- the cheapest setting that would have met the target: for each scheme,
  `solve(params, branch=..., nodes=N, scheme=s)` on uniform meshes of
  N = N0 * 1.25^k nodes, the first N whose true error is below rtol (box
  starts where its second-order error could first be that small); the
  cheapest of the four (box, gauss2, gauss3, gauss4) by median wall time.

Goal (issue 5): true error below rtol, and cost at most twice the
cheapest.  The whole pipeline is timed (continuation from chi = 1e-2 up to
chi included) because that is what either way costs the user.

Then the choice of scheme of `trace(rtol=...)`: a rotational-drag rod
(alpha 45, l1 0.4, kappa_r 0.1) to chi = 1e3 at rtol 1e-6, where
scheme_for gives gauss2 but the trace climbs to gauss3 (its predicted mesh
costs less per step): the trace with no scheme against the same trace
forced to gauss2 and to gauss3 (median of REPEATS each), with the true
relative error of its connected end (gauss3 on 400 nodes).

Usage: python benchmarks/bench_rtol.py [--quick]
  --quick: rtol 1e-8 only, 1 repeat, box left out of the search (it needs
  10,000-26,000 nodes there and was 25-200x slower than gauss3 in the full
  run, which takes about 6 minutes).
Writes benchmarks/results/rtol.json.
"""
import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import load  # noqa: E402
from rodmodel import RodParameters, solve  # noqa: E402
from rodmodel.solve import ORDERS  # noqa: E402
from rodmodel.trace import trace  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "rtol.json"
OBS = ("z_end", "twist_held")
REPEATS = 3
START = {"box": 2000, "gauss2": 30, "gauss3": 16, "gauss4": 10}
GROWTH = 1.25


def cases():
    return {
        "a": (RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79), "connected"),
        "b": (RodParameters(chi=5000.0, alpha=math.pi / 2, l1=2 / 3, G=0.0), "second"),
        "c": (RodParameters(chi=1e5, alpha=math.pi / 2, l1=2 / 3, G=0.0), "connected"),
    }


def rel_error(sol, ref):
    return max(abs(getattr(sol, k) / getattr(ref, k) - 1.0) for k in OBS)


def timed(fn, repeats):
    out, ts = None, []
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return out, float(np.median(ts)), ts


def cheapest(params, branch, ref, rtol, repeats, schemes):
    found = {}
    for scheme, n0 in START.items():
        if scheme not in schemes:
            continue
        N = n0
        while N <= 40000:
            sol = solve(params, branch=branch, nodes=N, scheme=scheme)
            err = rel_error(sol, ref)
            if err < rtol:
                _, t, ts = timed(lambda: solve(params, branch=branch, nodes=N, scheme=scheme),
                                 repeats)
                found[scheme] = dict(nodes=N, error=err, seconds=t, runs=ts)
                break
            # jump ahead by the scheme's order once the error is known
            need = (err / rtol) ** (1.0 / ORDERS[scheme])
            N = int(math.ceil(N * max(GROWTH, 0.9 * need))) if need > 2 else \
                int(math.ceil(N * GROWTH))
    best = min(found, key=lambda s: found[s]["seconds"])
    return best, found


def trace_climb(repeats, rtol=1e-6):
    rod = RodParameters(chi=1e3, alpha=math.radians(45), l1=0.4, kappa_r=0.1)
    ref = solve(rod, nodes=400, scheme="gauss3")
    for scheme in ("gauss2", "gauss3"):  # load the rotational-drag kernels, untimed
        trace(rod, 10.0, nodes=20, scheme=scheme)
    out = {}
    for scheme in (None, "gauss2", "gauss3"):
        res, t, ts = timed(lambda: trace(rod, 1e3, rtol=rtol, scheme=scheme), repeats)
        end = res.branches[0]
        err = max(abs(end.end_values[k] / getattr(ref, k) - 1.0) for k in OBS)
        out[scheme or "default"] = dict(scheme=res.scheme, nodes=res.mesh.nodes, seconds=t,
                                        runs=ts, points=len(end.branch.lam), true_error=err,
                                        load=load())
        print(f"trace rtol {rtol:.0e}, kappa_r rod, scheme {scheme or 'not given'}: "
              f"{res.scheme} on {res.mesh.nodes} nodes, {len(end.branch.lam)} points, "
              f"{t:.2f} s, connected end's true error {err:.1e}", flush=True)
    d = out["default"]["seconds"]
    print(f"trace climb: default / gauss2 {d / out['gauss2']['seconds']:.2f}x, "
          f"default / gauss3 {d / out['gauss3']['seconds']:.2f}x", flush=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="rtol 1e-8 only, 1 repeat")
    args = ap.parse_args()
    rtols = [1e-8] if args.quick else [1e-6, 1e-8]
    repeats = 1 if args.quick else REPEATS
    t_all = time.perf_counter()
    solve(cases()["a"][0].replace(chi=1.0), nodes=50, scheme="gauss3")  # load the kernels
    rows = []
    for key, (params, branch) in cases().items():
        ref = solve(params, branch=branch, nodes=400, scheme="gauss3")
        for rtol in rtols:
            sol, t, ts = timed(lambda: solve(params, branch=branch, rtol=rtol), repeats)
            err = rel_error(sol, ref)
            best, found = cheapest(params, branch, ref, rtol, repeats,
                                   ("gauss2", "gauss3", "gauss4") if args.quick
                                   else tuple(START))
            row = dict(case=key, branch=branch, rtol=rtol, scheme=sol.scheme,
                       nodes=sol.mesh.nodes, seconds=t, runs=ts, true_error=err,
                       estimated=max(sol.error_estimate[k] / abs(getattr(sol, k)) for k in OBS),
                       met=err < rtol, cheapest=best, cheapest_settings=found,
                       cost_ratio=t / found[best]["seconds"], load=load())
            row["within_2x"] = row["cost_ratio"] <= 2.0
            rows.append(row)
            print(f"case {key} rtol {rtol:.0e}: {sol.scheme} on {sol.mesh.nodes} nodes, "
                  f"{t:.3f} s, true error {err:.2e} ({'met' if row['met'] else 'NOT met'}); "
                  f"cheapest {best} on {found[best]['nodes']} nodes {found[best]['seconds']:.3f} s"
                  f" (error {found[best]['error']:.1e}); ratio {row['cost_ratio']:.2f} "
                  f"({'within' if row['within_2x'] else 'NOT within'} 2x); others: " +
                  ", ".join(f"{s} {v['nodes']} nodes {v['seconds']:.3f} s"
                            for s, v in found.items() if s != best), flush=True)
    climb = trace_climb(repeats)
    rec = dict(quick=args.quick, date=time.strftime("%Y-%m-%d %H:%M"),
               machine=dict(cpus=os.cpu_count(), python=platform.python_version()),
               reference="gauss3, 400 nodes", rows=rows, trace_climb=climb,
               wall_s=time.perf_counter() - t_all)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(rec, indent=1, default=float))
    print(f"wrote {OUT} ({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
