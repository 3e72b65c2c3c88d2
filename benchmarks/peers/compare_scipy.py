"""Accuracy and time of the scipy solve_bvp peer against our solver.

What is measured
----------------
Two cases: the paper's rod at chi = 1000 (alpha = 87 deg, G = 6.79) and the
connected (extended) branch at chi = 5000 for alpha = 90 deg, G = 0
(l1 = 2/3, Gamma = 1, rho = 1/2, kappa_r = 0 in both).

Reference: our box scheme on the 1600-node mesh `rod_mesh(p, 1600)` and on
its `refined(2)`, Richardson-extrapolated (fine + (fine - coarse) / 3).
It differs from the 3200/6400 extrapolation by 1e-14 (z_end) and 7e-13
(twist_held) at chi = 1000 and by 2e-13 and 8e-12 at chi = 5000: peer
differences of that size are the reference's.

Peer: `trace_peer` from chi = 1e-2 with 4 requested values per decade, at
solve_bvp tol = 1e-4, 1e-6, 1e-8 (bc_tol = tol); and tol = 1e-10 as one
more solve_peer call from the end of the 1e-8 trace (a whole trace at
1e-10 takes minutes at chi = 1000 and did not finish in 30 min at chi =
5000, so this is what a user would do).  For each: z_end,
twist_held, their differences from the reference, the final mesh size, the
number of solve_bvp calls, the wall time of the whole trace and of its last
call (for the polished rows, trace_wall includes the 1e-8 trace).  Our
`solve(p, nodes=N, scheme="box")` (which also continues from chi = 1e-2) is timed the
same way, N = 1600 and 3200.  Times are medians over the repeats
(the machine is shared); kernels are compiled before timing.

Run:  python benchmarks/peers/compare_scipy.py [--repeats 3] [--tols 1e-4,1e-6,1e-8]
          [--polish 1e-10] [--cases paper_chi1000,connected90_chi5000]
Writes benchmarks/peers/scipy_compare.json.
"""
import argparse
import json
import os
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from benchmarks.peers import scipy_bvp as sb  # noqa: E402
from rodmodel import RodParameters, rod_mesh, solve  # noqa: E402

CASES = {
    "paper_chi1000": dict(chi=1000.0, alpha=87.0, G=6.79),
    "connected90_chi5000": dict(chi=5000.0, alpha=90.0, G=0.0),
}


def reference(p, repeats):
    mesh = rod_mesh(p, 1600)
    coarse = solve(p, mesh=mesh, scheme="box")
    fine = solve(p, mesh=mesh.refined(2), scheme="box")
    ref = {k: getattr(fine, k) + (getattr(fine, k) - getattr(coarse, k)) / 3
           for k in ("z_end", "twist_held")}
    ours = {}
    for n in (1600, 3200):
        times, s = [], None
        for _ in range(repeats):
            t0 = time.perf_counter()
            s = solve(p, nodes=n, scheme="box")
            times.append(time.perf_counter() - t0)
        ours[str(n)] = dict(z_end=s.z_end, twist_held=s.twist_held,
                            dz=s.z_end - ref["z_end"], dtwist=s.twist_held - ref["twist_held"],
                            wall=statistics.median(times))
    return ref, ours


def peer_run(p, tol, repeats, polish=None):
    """Trace at tol; with `polish`, then one more call at that tol."""
    totals, lasts, res = [], [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        trace = sb.trace_peer(p, sb.geometric_chi(p.chi), tol=tol)
        res = trace[-1]
        calls = sum(r.solves for r in trace)
        if polish is not None and res.success:
            res = sb.solve_peer(p, tol=polish, guess=res)
            calls += 1
        totals.append(time.perf_counter() - t0)
        lasts.append(res.wall)
        if not res.success:
            break
    return dict(success=res.success, chi=res.params.chi, message=res.message,
                trace_tol=tol, tol=res.tol, z_end=res.z_end, twist_held=res.twist_held,
                nodes=res.nodes, solves=calls, trace_wall=statistics.median(totals),
                last_wall=statistics.median(lasts), repeats=len(totals))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--tols", default="1e-4,1e-6,1e-8")
    ap.add_argument("--polish", default="1e-10",
                    help="tolerances reached by one call from the last --tols trace ('' for none)")
    ap.add_argument("--cases", default=",".join(CASES))
    ap.add_argument("--out", default=os.path.join(HERE, "scipy_compare.json"))
    args = ap.parse_args(argv)
    tols = [float(x) for x in args.tols.split(",")]
    polish = [float(x) for x in args.polish.split(",") if x.strip()]
    # compile our kernels before timing
    solve(RodParameters(chi=10.0), nodes=100)
    out = {}
    for name in args.cases.split(","):
        c = CASES[name]
        p = RodParameters(chi=c["chi"], alpha=np.radians(c["alpha"]), l1=2 / 3, G=c["G"])
        ref, ours = reference(p, args.repeats)
        print(f"{name}: reference z_end = {ref['z_end']:.12f}, "
              f"twist_held = {ref['twist_held']:.12f}")
        for n, o in ours.items():
            print(f"  ours  N={n:>5}  dz = {o['dz']:+.2e}  dtwist = {o['dtwist']:+.2e}  "
                  f"wall {o['wall']:.2f} s")
        rows = {}
        runs = [(t, None) for t in tols] + [(tols[-1], t) for t in polish]
        for trace_tol, pol in runs:
            r = peer_run(p, trace_tol, args.repeats, pol)
            r["dz"] = r["z_end"] - ref["z_end"]
            r["dtwist"] = r["twist_held"] - ref["twist_held"]
            key = repr(trace_tol) if pol is None else f"{pol!r} from {trace_tol!r}"
            rows[key] = r
            print(f"  peer tol={key:>13}  {'ok' if r['success'] else 'FAILED'}  "
                  f"z_end = {r['z_end']:.12f} ({r['dz']:+.2e})  "
                  f"twist_held = {r['twist_held']:.12f} ({r['dtwist']:+.2e})  "
                  f"nodes {r['nodes']}  calls {r['solves']}  trace {r['trace_wall']:.2f} s  "
                  f"last {r['last_wall']:.2f} s  (x{r['repeats']})", flush=True)
        out[name] = dict(case=c, reference=ref, ours=ours, peer=rows)
    with open(args.out, "w") as fh:
        json.dump(out, fh, indent=1)
    print("wrote", args.out)


if __name__ == "__main__":
    main()
