"""A solve on a fine mesh: the path on a pilot mesh carried up by Newton, against the path on the mesh itself.

`solve(params, nodes=N)` with N above 2 * SEQUENCE_PILOT follows its path
to chi on SEQUENCE_PILOT nodes and carries the state up by Newton
(`rodmodel.solve._sequenced`); where the pilot's path turns, it is trusted
only if its doubled mesh, also by continuation, arrives at the same state.
The baseline, measured in the same run, is what `solve` did before:
the whole path followed by continuation on the N-node mesh
(`rodmodel.solve._solve_on`).  For each case: both wall times (medians of
the repeats; compile excluded by a warm-up on a small mesh), their ratio,
and the max-norm difference of the two states (the same solution of the
same discretization, so round-off).

Cases (gauss3):
  paper      alpha 87, G 6.79, chi 1e3, connected    quick N 5000, full 5000, 20000
  second     alpha 90, G 0, chi 5e3, second branch   full only, N 5000
  folding    alpha 120, l1 0.5, kappa_r 0.05, chi 5e3, connected: its path
             folds 12 times (pilot and doubled pilot)  full only, N 2000

Usage: python benchmarks/bench_fine_solve.py [--quick]
  --quick: the paper case at 5000 nodes only, one run of each (about 25 s).
Writes benchmarks/results/fine_solve.json.
"""
import argparse
import importlib
import json
import math
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import Task, interleaved, load  # noqa: E402
from rodmodel import RodParameters  # noqa: E402

S = importlib.import_module("rodmodel.solve")  # (rodmodel.solve is also the function)
OUT = ROOT / "benchmarks" / "results" / "fine_solve.json"
SCHEME = "gauss3"


def cases(quick):
    paper = RodParameters(chi=1e3, alpha=math.radians(87), l1=2 / 3, G=6.79)
    if quick:
        return [("paper", paper, "connected", 5000)]
    return [("paper", paper, "connected", 5000), ("paper", paper, "connected", 20000),
            ("second", RodParameters(chi=5e3, alpha=math.pi / 2, l1=2 / 3), "second", 5000),
            ("folding", RodParameters(chi=5e3, alpha=math.radians(120), l1=0.5, kappa_r=0.05),
             "connected", 2000)]


def timed(fn):
    def run():
        t = time.perf_counter()
        sol = fn()
        return time.perf_counter() - t, sol
    return run


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the paper case at 5000 nodes, once")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rounds = 1 if args.quick else 3
    rows = []
    for name, p, branch, N in cases(args.quick):
        S.solve(p.replace(chi=10.0), nodes=20, scheme=SCHEME)  # compile this rod's terms, untimed
        load0 = load()
        seq = Task("pilot", timed(lambda: S.solve(p, nodes=N, branch=branch, scheme=SCHEME)))
        base = Task("mesh", timed(lambda: S._solve_on(p, N, branch, None, S.CHI_START, SCHEME,
                                                      {})))
        interleaved([seq, base], rounds)
        diff = float(np.max(np.abs(seq.result.state - base.result.state)))
        row = dict(case=name, branch=branch, nodes=seq.result.mesh.nodes,
                   params=dict(chi=p.chi, alpha_deg=math.degrees(p.alpha), l1=p.l1, G=p.G,
                               kappa_r=p.kappa_r),
                   pilot_s=seq.median, pilot_runs=seq.times, mesh_s=base.median,
                   mesh_runs=base.times, ratio=base.median / seq.median, state_diff=diff,
                   same_state=bool(S.same_state(seq.result.state, base.result.state)),
                   path_folds=base.result.path_folds, load=[load0, load()])
        rows.append(row)
        print(f"{name:>8} {branch:>9} N {row['nodes']:>6}: pilot and carries "
              f"{row['pilot_s']:7.2f} s, path on the mesh {row['mesh_s']:7.2f} s, "
              f"ratio {row['ratio']:6.1f}x; states differ by {diff:.1e} "
              f"({'same' if row['same_state'] else 'NOT the same'}); path folds "
              f"{row['path_folds']}; load {load0[0]} -> {row['load'][1][0]}", flush=True)
    out = dict(date=time.strftime("%Y-%m-%d %H:%M"), quick=args.quick, scheme=SCHEME,
               sequence_pilot=S.SEQUENCE_PILOT, sequence_step=S.SEQUENCE_STEP,
               double_check_above=S.DOUBLE_CHECK_ABOVE, rows=rows,
               wall_s=time.perf_counter() - t0)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1))
    print(f"wrote {OUT} ({out['wall_s']:.0f} s)")
    return 0 if all(r["same_state"] for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
