"""Cost of the optional physics terms of the rod right-hand side.

What is measured
----------------
`rodmodel._kernels.rhs` (numba) evaluated on m = 1e4 and 1e5 points, with and
without the Jacobian, for these parameter sets (chi = 1000, one kink at
l1 = 2/3 of 87 deg throughout):

  all off   Gamma = 1, rho = 1, kappa_r = 0, G = 0  (the kernel skips the
            twist, anisotropy and rotational-drag branches)
  Gamma     Gamma = 0.7 alone          rho      rho = 0.5 alone
  kappa_r   kappa_r = 1e-4 alone       G        G = 6.79 alone
  all on    all four at once

and, for the same sets, a whole `BoxSystem.linearize` (residual and
staircase blocks) at N = 1e4 nodes, beside the kernel alone on that mesh's
N - 1 midpoints, to show the kernel's share of assembly.

The points are the converged rod state at the paper's parameters (1000-node
solve) interpolated to a mesh of m nodes; the values do not change the work
(the kernel has no data-dependent branches).  Cases are interleaved inside
every repeat, so the all-off baseline is measured under the same machine load
as the others; times are medians over the repeats and are also given
relative to the baseline.  Kernels are compiled before timing.

Run:  python benchmarks/bench_terms.py [--quick]
Writes benchmarks/results/terms.json.
"""
import argparse
import json
import time
from pathlib import Path

import numpy as np

from rodmodel import RodParameters, rod_mesh, rod_system, solve
from rodmodel._kernels import rhs

ALPHA = np.radians(87)
OFF = dict(Gamma=1.0, rho=1.0, kappa_r=0.0, G=0.0)
CASES = {
    "all off": {},
    "Gamma": dict(Gamma=0.7),
    "rho": dict(rho=0.5),
    "kappa_r": dict(kappa_r=1e-4),
    "G": dict(G=6.79),
    "all on": dict(Gamma=0.7, rho=0.5, kappa_r=1e-4, G=6.79),
}
OUT = Path(__file__).resolve().parent / "results" / "terms.json"


def params(case):
    return RodParameters(chi=1000.0, alpha=ALPHA, l1=2 / 3, **{**OFF, **CASES[case]})


def state_on(coarse, mesh):
    """The coarse solution interpolated linearly to `mesh`, segment by segment."""
    Y = np.empty((mesh.nodes, 15))
    for a, b in zip(coarse.mesh.segment_nodes, mesh.segment_nodes):
        for i in range(15):
            Y[b, i] = np.interp(mesh.s[b], coarse.mesh.s[a], coarse.state[a, i])
    return Y


def interleaved_medians(calls, repeats):
    """calls: {name: fn}.  Every repeat runs each fn once; medians per name."""
    times = {name: [] for name in calls}
    for _ in range(repeats):
        for name, fn in calls.items():
            t0 = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(t)) for name, t in times.items()}


def kernel_calls(coarse, m):
    mesh = rod_mesh(params("all off"), m)
    s, y = mesh.s, state_on(coarse, mesh)
    f = np.empty_like(y)
    J = np.empty((len(s), 15, 15))
    noJ = np.empty((0, 15, 15))
    calls = {}
    for case in CASES:
        p = params(case).as_array()
        calls[(case, "f")] = lambda p=p: rhs(s, y, p, f, noJ, False)
        calls[(case, "f+J")] = lambda p=p: rhs(s, y, p, f, J, True)
    return len(s), calls


def assembly_calls(coarse, N):
    mesh = rod_mesh(params("all off"), N)
    Y = state_on(coarse, mesh)
    system = rod_system(params("all off"), mesh)
    sm = 0.5 * (mesh.s[1:] + mesh.s[:-1])
    Ym = 0.5 * (Y[1:] + Y[:-1])
    f = np.empty_like(Ym)
    J = np.empty((len(sm), 15, 15))
    calls = {}
    for case in CASES:
        p = params(case).as_array()
        calls[(case, "linearize")] = lambda p=p: system.linearize(Y, p)
        calls[(case, "kernel")] = lambda p=p: rhs(sm, Ym, p, f, J, True)
    return mesh.nodes, calls


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="m = 1e4 only, fewer repeats")
    args = ap.parse_args()
    sizes = {10_000: 15} if args.quick else {10_000: 61, 100_000: 21}
    N_asm, asm_repeats = 10_000, 7 if args.quick else 31

    coarse = solve(RodParameters(chi=1000.0, alpha=ALPHA, l1=2 / 3, G=6.79), nodes=1000,
                   scheme="box")
    results = dict(kernel=[], assembly=None, quick=args.quick)
    for m, reps in sizes.items():
        points, calls = kernel_calls(coarse, m)
        interleaved_medians(calls, 1)  # compile and warm up
        med = interleaved_medians(calls, reps)
        rows = {}
        for case in CASES:
            rows[case] = {w: dict(time=med[(case, w)], per_point_ns=1e9 * med[(case, w)] / points,
                                  relative=med[(case, w)] / med[("all off", w)])
                          for w in ("f", "f+J")}
        results["kernel"].append(dict(points=points, repeats=reps, cases=rows))

    nodes, calls = assembly_calls(coarse, N_asm)
    interleaved_medians(calls, 1)
    med = interleaved_medians(calls, asm_repeats)
    results["assembly"] = dict(nodes=nodes, repeats=asm_repeats, cases={
        case: dict(linearize=med[(case, "linearize")], kernel=med[(case, "kernel")],
                   relative=med[(case, "linearize")] / med[("all off", "linearize")],
                   kernel_share=med[(case, "kernel")] / med[(case, "linearize")])
        for case in CASES})

    for k in results["kernel"]:
        print(f"rhs kernel on m = {k['points']} points (median of {k['repeats']}): "
              f"ns/point and time relative to 'all off'")
        print(f"  {'case':<8} {'f ns/pt':>9} {'f rel':>7} {'f+J ns/pt':>10} {'f+J rel':>8}")
        for case, r in k["cases"].items():
            print(f"  {case:<8} {r['f']['per_point_ns']:9.2f} {r['f']['relative']:7.2f} "
                  f"{r['f+J']['per_point_ns']:10.1f} {r['f+J']['relative']:8.2f}")
    a = results["assembly"]
    print(f"system.linearize at N = {a['nodes']} nodes (median of {a['repeats']})")
    print(f"  {'case':<8} {'linearize ms':>12} {'rel':>6} {'kernel ms':>10} {'kernel share':>12}")
    for case, r in a["cases"].items():
        print(f"  {case:<8} {1e3 * r['linearize']:12.3f} {r['relative']:6.2f} "
              f"{1e3 * r['kernel']:10.3f} {r['kernel_share']:12.2f}")

    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(results, indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
