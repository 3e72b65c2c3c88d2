"""Cost per Newton iteration and peak memory against the mesh size, per scheme.

Newton solves (`relax.newton`, default tolerances) of the paper's rod
(alpha = 87 deg, l1 = 2/3, G = 6.79) at chi = 1000 on a uniform mesh of
about N = 1e3, 1e4, 1e5 nodes, for box, gauss2, gauss3 and gauss4, from the
converged state (gauss3, 200 nodes) interpolated linearly onto the mesh.
Reported: time / iterations, and that per node, (1) for repeated solves on
one system, whose blocks and factor arrays are then reused: the steady cost
of an iteration, median of 5 below 1e5 nodes, one at 1e5; (2) for the first
solve on a new system, on fresh memory, whose page faults a 1e3 solve does
not see (glibc recycles its small arrays).  The ratio of the per-node time
at 1e5 to that at 1e3 (goal: within 1.5x), and peak memory.

Every run is a fresh subprocess (the numba cache already filled; a small
solve of the same scheme first loads the kernels, untimed), which reports
the peak resident memory of the whole process: VmHWM of /proc/self/status
(its own address space since exec; getrusage's ru_maxrss is not, because
Linux carries the parent's resident size into it across the exec).  The baseline is the same process without the measured
solves (imports, the 200-node state and the small warm-up solve).  Rounds:
every round runs every case once (interleaved, same load), medians; the
Gauss solves at 1e5 take tens of seconds and run in the first
round only.  For scale, the LU factors of one Jacobian alone take
(n_l + 2n) n doubles per node (4.7 kB for the rod: n = 15, n_l = 9), which
the factorization in place of the blocks reaches; the rest is the state
vectors and the interpreter.  At N = 1e4 a cProfile of one solve per scheme
gives the share of the main kernels.  OpenBLAS is single-threaded (as
everywhere here; the Newton solve does not use BLAS on long vectors anyway).

Usage: python benchmarks/bench_scaling.py [--quick]
  --quick: 2 rounds, the Gauss schemes at 1e5 skipped, and below it their
  memory="stream" runs (the default factors there) and the profiles (all
  stated in the output).
Writes benchmarks/results/scaling.json.
"""
import argparse
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import load  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "scaling.json"
SIZES = (1000, 10000, 100000)
SCHEMES = ("box", "gauss2", "gauss3", "gauss4")
MODES = ("factor", "stream")  # relax.newton(memory=...): auto is factor at 1e3, stream at 1e5
SLOW = {(s, 100000, m) for s in ("gauss2", "gauss3", "gauss4") for m in MODES}  # first round only
GOAL_RATIO, GOAL_MB = 1.5, 500.0

_PROBE = r"""
import json, math, resource, sys, time
import numpy as np
from relax import Mesh
from rodmodel import RodParameters, rod_mesh
from rodmodel.model import rod_system
from relax import newton
state_file, scheme, N, profile = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4] == "1"
mode = sys.argv[5]
d = np.load(state_file)
p = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
src = Mesh(d["breaks"], [int(m) for m in d["intervals"]])
small = rod_mesh(p, 50)
newton(rod_system(p, small, scheme), src.transfer(d["Y"], small), p.as_array(),
       memory=mode)  # load the kernels
def peak_kb():
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
out = dict(baseline_maxrss_kb=peak_kb())
if N:
    mesh = rod_mesh(p, N)
    Y0 = src.transfer(d["Y"], mesh)
    if profile:
        import cProfile, pstats
        pr = cProfile.Profile()
        pr.enable()
    # first solve on a new system: its blocks and factor arrays are fresh
    # memory (page faults); then repeated solves on the same system, from the
    # same start, reuse them: the steady cost of an iteration
    system = rod_system(p, mesh, scheme)
    t = time.perf_counter()
    r = newton(system, Y0, p.as_array(), memory=mode)
    fresh = time.perf_counter() - t
    fresh_its = r.iterations
    times = []
    for _ in range(0 if profile else 1 if N >= 100000 else 5):
        t = time.perf_counter()
        r = newton(system, Y0, p.as_array(), memory=mode)
        times.append(time.perf_counter() - t)
    dt = float(np.median(times)) if times else fresh
    if profile:
        pr.disable()
        st = pstats.Stats(pr)
        import os
        out["profile"] = sorted(((f"{os.path.basename(k[0])}:{k[2]}", v[2] / dt)
                                 for k, v in st.stats.items()), key=lambda x: -x[1])[:6]
    out.update(nodes=mesh.nodes, seconds=dt, fresh_seconds=fresh, fresh_iterations=fresh_its,
               iterations=r.iterations,
               converged=r.converged,
               maxrss_kb=peak_kb())
print(json.dumps(out))
"""


def probe(state_file, scheme, N, mode="factor", profile=False):
    r = subprocess.run([sys.executable, "-c", _PROBE, state_file, scheme, str(N),
                        "1" if profile else "0", mode], cwd=str(ROOT), check=True,
                       capture_output=True, text=True, env=dict(os.environ))
    return json.loads(r.stdout.strip().splitlines()[-1])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="2 rounds; the Gauss schemes at 1e5, their stream runs and the "
                    "profiles skipped")
    args = ap.parse_args()
    rounds = 2 if args.quick else 5
    t_all = time.perf_counter()
    from rodmodel import RodParameters, solve
    p = RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
    sol = solve(p, nodes=200, scheme="gauss3")
    from relax.newton import factor_bytes
    from rodmodel import rod_system
    factor_kb_per_node = factor_bytes(rod_system(p, sol.mesh)) / (sol.mesh.nodes - 1) / 1024.0
    loads = [("start", load())]
    cases = [(s, N, m) for N in SIZES for s in SCHEMES for m in MODES]
    skipped = {}
    if args.quick:
        for c in SLOW:
            skipped[c] = "skipped in --quick (tens of seconds per solve)"
        for c in cases:
            if c[0] != "box" and c[2] == "stream" and c[1] < 100000:
                skipped[c] = "skipped in --quick (memory=auto factors below 1e5)"
    runs = {c: [] for c in cases}
    base = {s: [] for s in SCHEMES}
    with tempfile.TemporaryDirectory() as d:
        f = os.path.join(d, "state.npz")
        np.savez(f, breaks=sol.mesh.breaks, intervals=np.array(sol.mesh.intervals), Y=sol.state)
        for r in range(rounds):
            for s in SCHEMES:
                base[s].append(probe(f, s, 0)["baseline_maxrss_kb"])
            for c in cases:
                if c in skipped or (r and c in SLOW):
                    continue
                runs[c].append(probe(f, *c))
            loads.append((f"after round {r + 1}", load()))
        profiles = {}
        if not args.quick:
            profiles = {s: probe(f, s, 10000, profile=True)["profile"] for s in SCHEMES}
            profiles["box stream"] = probe(f, "box", 10000, "stream", profile=True)["profile"]
    loads.append(("end", load()))

    rows = []
    for (s, N, m), rs in runs.items():
        if not rs:
            rows.append(dict(scheme=s, mode=m, N=N, skipped=skipped.get((s, N, m))))
            continue
        per_it = [x["seconds"] / x["iterations"] for x in rs]
        t_it = float(np.median(per_it))
        t_fresh = float(np.median([x["fresh_seconds"] / x["fresh_iterations"] for x in rs]))
        rows.append(dict(scheme=s, mode=m, N=N, nodes=rs[0]["nodes"], runs=len(rs),
                         us_per_node_solve=1e6 * float(np.median([x["seconds"] for x in rs])) /
                         rs[0]["nodes"],
                         iterations=[x["iterations"] for x in rs],
                         converged=all(x["converged"] for x in rs),
                         seconds=[x["seconds"] for x in rs], s_per_iteration=t_it,
                         us_per_node_iteration=1e6 * t_it / rs[0]["nodes"],
                         fresh_us_per_node_iteration=1e6 * t_fresh / rs[0]["nodes"],
                         peak_mb=max(x["maxrss_kb"] for x in rs) / 1024.0,
                         baseline_mb=float(np.median(base[s])) / 1024.0))
    summary = {}
    for s, m in [(s, m) for s in SCHEMES for m in MODES]:
        r3 = next(r for r in rows if (r["scheme"], r["mode"], r["N"]) == (s, m, 1000))
        r5 = next(r for r in rows if (r["scheme"], r["mode"], r["N"]) == (s, m, 100000))
        if "us_per_node_iteration" not in r3:
            continue
        if "us_per_node_iteration" in r5:
            ratio = r5["us_per_node_iteration"] / r3["us_per_node_iteration"]
            summary[f"{s} {m}"] = dict(fresh_ratio_1e5_over_1e3=r5["fresh_us_per_node_iteration"] /
                              r3["fresh_us_per_node_iteration"],
                              us_per_node_iteration_1e3=r3["us_per_node_iteration"],
                              us_per_node_iteration_1e5=r5["us_per_node_iteration"],
                              us_per_node_solve_1e3=r3["us_per_node_solve"],
                              us_per_node_solve_1e5=r5["us_per_node_solve"],
                              ratio_1e5_over_1e3=ratio, ratio_goal_met=ratio <= GOAL_RATIO,
                              peak_mb_1e5=r5["peak_mb"], peak_above_baseline_mb_1e5=
                              r5["peak_mb"] - r5["baseline_mb"],
                              kb_per_node_1e5=1024 * (r5["peak_mb"] - r5["baseline_mb"]) /
                              r5["nodes"], factor_kb_per_node=factor_kb_per_node,
                              peak_goal_met=r5["peak_mb"] < GOAL_MB)
        else:
            summary[f"{s} {m}"] = dict(us_per_node_iteration_1e3=r3["us_per_node_iteration"],
                                       skipped_1e5=r5.get("skipped"))

    print(f"one Newton solve at chi=1000 (paper's rod) from an interpolated converged state; "
          f"fresh process per run, medians of up to {rounds} rounds")
    print(f"{'scheme':>7} {'mode':>6} {'N':>7} {'its':>6} {'s/iter':>9} {'us/node/it':>10} "
          f"{'fresh':>7} {'us/node/solve':>13} {'peak MB':>8} {'base MB':>8} {'runs':>4}")
    for r in rows:
        if "skipped" in r:
            print(f"{r['scheme']:>7} {r['mode']:>6} {r['N']:>7}  {r['skipped']}")
            continue
        its = ",".join(map(str, sorted(set(r["iterations"]))))
        print(f"{r['scheme']:>7} {r['mode']:>6} {r['N']:>7} {its:>6} {r['s_per_iteration']:9.4f} "
              f"{r['us_per_node_iteration']:10.2f} {r['fresh_us_per_node_iteration']:7.2f} "
              f"{r['us_per_node_solve']:13.2f} "
              f"{r['peak_mb']:8.0f} {r['baseline_mb']:8.0f} "
              f"{r['runs']:>4}")
    print(f"\nper node per iteration, 1e5 vs 1e3 (goal <= {GOAL_RATIO}x); peak at 1e5 "
          f"(goal < {GOAL_MB:.0f} MB)")
    for s, v in summary.items():
        if "ratio_1e5_over_1e3" in v:
            print(f"{s:>7}: {v['us_per_node_iteration_1e3']:.2f} -> "
                  f"{v['us_per_node_iteration_1e5']:.2f} us ({v['ratio_1e5_over_1e3']:.2f}x, "
                  f"{'met' if v['ratio_goal_met'] else 'NOT met'}; first solve on fresh "
                  f"memory {v['fresh_ratio_1e5_over_1e3']:.2f}x; whole solve "
                  f"{v['us_per_node_solve_1e3']:.1f} -> {v['us_per_node_solve_1e5']:.1f} us/node); "
                  f"peak {v['peak_mb_1e5']:.0f} MB "
                  f"({v['kb_per_node_1e5']:.1f} kB/node above the baseline, of which the "
                  f"LU factors {v['factor_kb_per_node']:.1f}; "
                  f"{'met' if v['peak_goal_met'] else 'NOT met'})")
        else:
            print(f"{s:>7}: {v['us_per_node_iteration_1e3']:.2f} us at 1e3; 1e5 "
                  f"{v['skipped_1e5']}")
    auto = {}
    for s in SCHEMES:
        a, b = summary.get(f"{s} factor", {}), summary.get(f"{s} stream", {})
        if "us_per_node_solve_1e3" in a and "us_per_node_solve_1e5" in b:
            auto[s] = dict(us_per_node_solve_1e3=a["us_per_node_solve_1e3"],
                           us_per_node_solve_1e5=b["us_per_node_solve_1e5"],
                           ratio=b["us_per_node_solve_1e5"] / a["us_per_node_solve_1e3"],
                           peak_mb_1e5=b["peak_mb_1e5"])
            print(f"{s:>7} default (memory=auto: factor at 1e3, stream at 1e5): whole solve "
                  f"{a['us_per_node_solve_1e3']:.1f} -> {b['us_per_node_solve_1e5']:.1f} us/node "
                  f"({auto[s]['ratio']:.2f}x), peak {b['peak_mb_1e5']:.0f} MB")
    print("\nshare of one solve at N=1e4 (cProfile, own time):"
          + (" skipped in --quick" if args.quick else ""))
    for s, pr in profiles.items():
        print(f"{s:>7}: " + ", ".join(f"{name} {100 * x:.0f}%" for name, x in pr[:4]))
    print("machine load: " + ", ".join(f"{n} {v[0]}" for n, v in loads))
    rec = dict(quick=args.quick, date=time.strftime("%Y-%m-%d %H:%M"),
               machine=dict(cpus=os.cpu_count(), python=platform.python_version()),
               problem="paper's rod, chi=1000, alpha=87 deg, l1=2/3, G=6.79; Newton from the "
                       "gauss3 200-node solution interpolated", rows=rows, summary=summary, auto=auto,
               profile_1e4=profiles, goals=dict(ratio=GOAL_RATIO, peak_mb=GOAL_MB),
               load=loads, rounds=rounds, wall_s=time.perf_counter() - t_all)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(rec, indent=1, default=float))
    print(f"wrote {OUT} ({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
