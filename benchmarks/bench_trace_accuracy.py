"""Whole-branch cost at a given accuracy: our trace, solve_bvp's and AUTO-07p's.

The paper's connected branch (alpha = 87 deg, G = 6.8, l1 = 2/3, Gamma = 1,
rho = 1/2) from rest, chi = 1e-2, to chi = 1e4.

Accuracy of a setting (scheme, N = `rod_mesh` nodes): the z_end error at
chi = 1000 and 5500 of its discrete solution (Newton on that mesh from the
reference interpolated: the state the trace's corrector converges to),
against gauss3 on 800 nodes (checked against 400).  Among the gauss3 and
among the gauss4 meshes the smallest whose larger error of the two is
below 2x the level is taken for the levels 1e-6, 1e-9, 1e-11, and for the
AUTO comparisons the smallest with error <= 2.1e-8 (AUTO NTST=5's larger
error), <= 5e-12 (as asked, to compare with NTST=10; AUTO's own errors
there are 5e-12 / 4e-11) and <= 1e-12 (NTST=20).  Both are timed; the
summary row of a level is the faster of the two (the other is kept in
`alternative`).

Timed: the whole `connected_branch(p, mesh, 1e-2, 1e4, scheme=...)` (the
start at chi = 1e-2 included), warm (one untimed run first), median of 5,
the settings interleaved inside every round; its accepted steps, rejected
steps, Newton iterations per step.  Peer: `trace_peer` (natural
continuation with solve_bvp) over geometric chi, 2 per decade, plus 5500,
at tol 1e-3 .. 1e-8 (median of 3 when a trace takes < 10 s, else one run);
errors at 1000 and 5500 from its results.  Note: `trace_peer` overflows
(math.exp of a step that grows by 1.5 at every success) for lists of more
than about 17 values, so 4 per decade cannot be used.  A peer tolerance is
matched to each of our settings as the loosest one at least as accurate;
the peer's time at exactly our error is also interpolated (log-log).

AUTO-07p figures (measured earlier on this machine, one core, NCOL=4, 92
steps, 325 Newton iterations): NTST=5: 0.79 s, 8.6 ms/step, z_end error
1.4e-9 / 2.1e-8 at chi 1000 / 5500; NTST=10: 1.30 s, 14 ms/step, 5e-12 /
4e-11; NTST=20: 2.63 s, 29 ms/step, 1e-12 / 8e-13.

OpenBLAS runs single-threaded here (OPENBLAS_NUM_THREADS=1 unless set):
AUTO was timed on one core, and with OpenBLAS's default threads the
continuation's dot products on long vectors (N >~ 700 nodes) cost
milliseconds each on this loaded 2-core machine; the effect is measured
apart on one trace (box, 800 nodes) in fresh processes with the default
and with one thread.

Machine load (os.getloadavg) is recorded at the start, after every round
and at the end.

Usage: python benchmarks/bench_trace_accuracy.py [--quick]
  --quick: 3 rounds, peer tol 1e-3 .. 1e-6, no OpenBLAS threads check.
Writes benchmarks/results/trace_accuracy.json.
"""
import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

# serial BLAS, as AUTO was timed on one core: multithreaded OpenBLAS dot products on
# long vectors cost ms each on this loaded 2-core machine (see bench_trace_accuracy)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import Task, front, interleaved, load, time_to  # noqa: E402
from benchmarks.peers.scipy_bvp import geometric_chi, trace_peer  # noqa: E402
from rodmodel import RodParameters, rod_mesh, solve  # noqa: E402
from rodmodel.model import observables  # noqa: E402
from rodmodel.solve import solve_at  # noqa: E402
from rodmodel.trace import connected_branch  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "trace_accuracy.json"
P0 = RodParameters(chi=0.0, alpha=math.radians(87), l1=2 / 3, G=6.8)
CHI_MIN, CHI_MAX = 1e-2, 1e4
CHECK = (1000.0, 5500.0)
CANDIDATES = {"gauss3": [6, 8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48, 56, 64, 72, 80, 96, 112,
                        128],
              "gauss4": [8, 10, 12, 14, 16, 20, 24, 28, 32, 40, 48]}
LEVELS = {"1e-6": 1e-6, "1e-9": 1e-9, "1e-11": 1e-11}
AUTO = {
    "NTST=5": dict(time=0.79, ms_per_step=8.6, err=(1.4e-9, 2.1e-8), want=2.1e-8),
    "NTST=10": dict(time=1.30, ms_per_step=14.0, err=(5e-12, 4e-11), want=5e-12),
    "NTST=20": dict(time=2.63, ms_per_step=29.0, err=(1e-12, 8e-13), want=1e-12),
}
AUTO_STEPS, AUTO_NEWTON = 92, 325


def references():
    """gauss3 on 800 nodes at each check chi (from a 40-node solve by continuation)."""
    refs = {}
    for chi in CHECK:
        p = P0.replace(chi=chi)
        s = solve(p, nodes=40, scheme="gauss3")
        vals = []
        for N in (400, 800):
            m = rod_mesh(p, N)
            r = solve_at(p, m, s.mesh.transfer(s.state, m), "gauss3")
            assert r.converged, r.message
            vals.append((m, r.y, observables(p, m, r.y)))
        refs[chi] = dict(mesh=vals[1][0], Y=vals[1][1], values=vals[1][2],
                         check_400={k: abs(vals[0][2][k] - vals[1][2][k])
                                    for k in ("z_end", "twist_held")})
    return refs


def setting_errors(scheme, N, refs):
    m = rod_mesh(P0, N)
    out = {}
    for chi in CHECK:
        p = P0.replace(chi=chi)
        ref = refs[chi]
        r = solve_at(p, m, ref["mesh"].transfer(ref["Y"], m), scheme)
        if not r.converged:
            return None
        v = observables(p, m, r.y)
        out[chi] = {k: abs(v[k] - ref["values"][k]) for k in ("z_end", "twist_held")}
    return dict(scheme=scheme, N=N, nodes=m.nodes, intervals=list(m.intervals),
                err_z_end=[out[c]["z_end"] for c in CHECK],
                err_twist_held=[out[c]["twist_held"] for c in CHECK],
                max_err=max(out[c]["z_end"] for c in CHECK))


def our_trace(scheme, N):
    mesh = rod_mesh(P0, N)

    def fn():
        t = time.perf_counter()
        br = connected_branch(P0, mesh, CHI_MIN, CHI_MAX, scheme=scheme)
        dt = time.perf_counter() - t
        if abs(br.value[-1] - CHI_MAX) > 1e-9 * CHI_MAX:
            raise RuntimeError(f"trace stopped: {br.stop_reason}")
        return dt, br
    return fn


def peer_trace(tol, chis):
    def fn():
        t = time.perf_counter()
        res = trace_peer(P0, chis, tol)
        dt = time.perf_counter() - t
        return dt, res
    return fn


_THREADS_PROBE = r"""
import math, sys, time
from rodmodel import RodParameters, rod_mesh
from rodmodel.trace import connected_branch
p = RodParameters(chi=0.0, alpha=math.radians(87), l1=2 / 3, G=6.8)
mesh = rod_mesh(p, int(sys.argv[2]))
connected_branch(p, mesh, 1e-2, 1e4, scheme=sys.argv[1])
t = time.perf_counter()
connected_branch(p, mesh, 1e-2, 1e4, scheme=sys.argv[1])
print(time.perf_counter() - t)
"""


def blas_threads_effect(rounds, setting=("box", 800)):
    """The same warm trace in fresh processes with OpenBLAS at its default thread
    count and at one thread (medians): the continuation's dot products on long
    vectors go through BLAS."""
    out = {"default": [], "one": []}
    for _ in range(rounds):
        for name in out:
            env = dict(os.environ)
            env.pop("OPENBLAS_NUM_THREADS", None)
            if name == "one":
                env["OPENBLAS_NUM_THREADS"] = "1"
            r = subprocess.run([sys.executable, "-c", _THREADS_PROBE, *map(str, setting)],
                               env=env, cwd=str(ROOT), check=True, capture_output=True,
                               text=True)
            out[name].append(float(r.stdout.split()[-1]))
    med = {k: float(np.median(v)) for k, v in out.items()}
    return dict(setting=list(setting), times=out, median=med,
                default_over_one=med["default"] / med["one"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer rounds and peer tolerances")
    args = ap.parse_args()
    rounds = 3 if args.quick else 5
    tols = [10.0 ** -k for k in range(3, 7 if args.quick else 9)]
    t_all = time.perf_counter()
    loads = [("start", load())]

    threads = None if args.quick else blas_threads_effect(3)
    loads.append(("after threads check", load()))
    refs = references()
    cands = {s: [e for e in (setting_errors(s, N, refs) for N in Ns) if e]
             for s, Ns in CANDIDATES.items()}
    others = [e for e in (setting_errors(s, N, refs) for s, N in
                          [("gauss2", 24), ("gauss2", 48), ("box", 400), ("box", 800)]) if e]

    def smallest(limit):
        """The smallest mesh of each scheme that meets the limit."""
        out = []
        for cs in cands.values():
            ok = [c for c in cs if c["max_err"] <= limit]
            out.append(ok[0] if ok else cs[-1])
        return out
    chosen = {}
    for name, lev in LEVELS.items():
        chosen[f"level {name}"] = smallest(2 * lev)
    for name, a in AUTO.items():
        chosen[f"vs AUTO {name}"] = smallest(a["want"])
    settings = {}
    order = {"gauss4": 0, "gauss3": 1, "gauss2": 2, "box": 3}
    for c in sorted([c for cs in chosen.values() for c in cs] + others,
                    key=lambda c: (order[c["scheme"]], c["N"])):
        settings.setdefault((c["scheme"], c["N"]), c)

    chis = sorted(set(float(c) for c in geometric_chi(CHI_MAX, CHI_MIN, per_decade=2))
                  | {CHECK[1]})
    tasks = [Task(f"{s} {N}", our_trace(s, N), dict(kind="ours", key=(s, N)))
             for (s, N) in settings]
    peer = [Task(f"solve_bvp {tol:g}", peer_trace(tol, chis), dict(kind="peer", tol=tol))
            for tol in tols]
    for task in tasks:  # warm: every setting once, untimed
        task.fn()

    def before(task, r):
        if r and task is tasks[0]:
            loads.append((f"after round {r}", load()))
    interleaved(tasks + peer, rounds, before)
    loads.append(("end", load()))

    ours = []
    for task in tasks:
        s, N = task.meta["key"]
        br = task.result
        steps = len(br) - 1
        its = int(np.sum(br.newton_iterations))
        ours.append(dict(settings[(s, N)], time=task.median, times=task.times,
                         steps=steps, rejected=int(br.steps_rejected), newton_iterations=its,
                         iterations_per_step=its / steps, ms_per_step=1e3 * task.median / steps,
                         failed=task.failed))
    peers = []
    for task in peer:
        res = task.result
        row = dict(tol=task.meta["tol"], time=task.median, times=task.times, failed=task.failed)
        if res:
            done = len(res) == len(chis) and res[-1].success
            errs = []
            for c in CHECK:
                hit = [r for r in res if abs(r.params.chi - c) < 1e-9 * c and r.success]
                errs.append(abs(hit[0].z_end - refs[c]["values"]["z_end"]) if hit else None)
            row.update(completed=done, solve_bvp_calls=sum(r.solves for r in res),
                       solve_bvp_seconds=sum(r.trace_wall for r in res),
                       final_nodes=res[-1].nodes, err_z_end=errs,
                       max_err=max(errs) if done and None not in errs else None)
        peers.append(row)
    pfront = front([(p["time"], p["max_err"]) for p in peers if p.get("max_err") is not None])

    def match(err):
        ok = [p for p in peers if p.get("max_err") is not None and p["max_err"] <= err]
        loosest = max(ok, key=lambda p: p["tol"]) if ok else None
        t_int, how = time_to(pfront, err)
        return loosest, t_int, how

    by_key = {(o["scheme"], o["N"]): o for o in ours}
    summary = []
    for name, cs in chosen.items():
        # the faster of the schemes' smallest meshes that meet the level
        both = sorted((by_key[(c["scheme"], c["N"])] for c in cs), key=lambda o: o["time"])
        o = both[0]
        pm, t_int, how = match(o["max_err"])
        row = dict(name=name, scheme=o["scheme"], N=o["N"], err_z_end=o["err_z_end"],
                   time=o["time"], steps=o["steps"], newton_iterations=o["newton_iterations"],
                   ms_per_step=o["ms_per_step"],
                   peer_tol=pm["tol"] if pm else None, peer_time=pm["time"] if pm else None,
                   peer_err=pm["max_err"] if pm else None,
                   peer_ratio=(pm["time"] / o["time"]) if pm else None,
                   peer_time_at_our_error=t_int, peer_time_how=how,
                   peer_ratio_interpolated=(t_int / o["time"]) if t_int else None,
                   alternative={k: both[1][k] for k in ("scheme", "N", "err_z_end", "time",
                                                        "ms_per_step")})
        if name.startswith("vs AUTO"):
            a = AUTO[name.split()[-1]]
            row.update(auto_time=a["time"], auto_ms_per_step=a["ms_per_step"],
                       auto_err=list(a["err"]), auto_over_ours=a["time"] / o["time"],
                       auto_per_step_over_ours=a["ms_per_step"] / o["ms_per_step"])
        summary.append(row)

    print(f"paper's connected branch (alpha=87 deg, G=6.8), chi {CHI_MIN:g} .. {CHI_MAX:g}; "
          f"reference gauss3 800 nodes (vs 400: z_end "
          f"{max(refs[c]['check_400']['z_end'] for c in CHECK):.1e})")
    print(f"\nours: connected_branch, warm, median of {rounds}")
    print(f"{'scheme':>7} {'N':>4} {'z_end err 1000':>14} {'5500':>8} {'time s':>7} {'steps':>5} "
          f"{'rej':>3} {'its/step':>8} {'ms/step':>7}")
    for o in ours:
        print(f"{o['scheme']:>7} {o['N']:>4} {o['err_z_end'][0]:14.1e} {o['err_z_end'][1]:8.1e} "
              f"{o['time']:7.3f} {o['steps']:>5} {o['rejected']:>3} "
              f"{o['iterations_per_step']:8.2f} {o['ms_per_step']:7.2f}")
    print(f"\nsolve_bvp: trace_peer over {len(chis)} chi values (2 per decade + 5500)")
    print(f"{'tol':>6} {'z_end err 1000':>14} {'5500':>8} {'time s':>7} {'calls':>5} "
          f"{'nodes':>6} {'reps':>4}")
    for p in peers:
        if p.get("err_z_end"):
            e = ["-" if x is None else f"{x:.1e}" for x in p["err_z_end"]]
            print(f"{p['tol']:6.0e} {e[0]:>14} {e[1]:>8} {p['time']:7.2f} "
                  f"{p['solve_bvp_calls']:>5} {p['final_nodes']:>6} {len(p['times']):>4}"
                  + ("" if p["completed"] else "  (did not complete)"))
        else:
            print(f"{p['tol']:6.0e} failed: {p['failed']}")
    print("\nsummary (ratio = other's time / ours)")
    print(f"{'setting':>16} {'ours':>10} {'max err':>8} {'time s':>7} {'ms/step':>7} "
          f"{'peer tol':>8} {'peer s':>7} {'ratio':>6} {'interp':>6} {'AUTO s':>6} "
          f"{'AUTO/ours':>9} {'per step':>8}")
    for r in summary:
        pr = f"{r['peer_ratio']:6.1f}" if r["peer_ratio"] else "     -"
        pi = f"{r['peer_ratio_interpolated']:6.1f}" if r["peer_ratio_interpolated"] else "     -"
        ptol = f"{r['peer_tol']:8.0e}" if r["peer_tol"] else "       -"
        pt = f"{r['peer_time']:7.2f}" if r["peer_time"] else "      -"
        auto = (f"{r['auto_time']:6.2f} {r['auto_over_ours']:9.2f} "
                f"{r['auto_per_step_over_ours']:8.2f}" if "auto_time" in r else "")
        print(f"{r['name']:>16} {r['scheme'] + ' ' + str(r['N']):>10} {max(r['err_z_end']):8.1e} "
              f"{r['time']:7.3f} {r['ms_per_step']:7.2f} {ptol} {pt} {pr} {pi} {auto}"
              f"  (else {r['alternative']['scheme']} {r['alternative']['N']}: "
              f"{r['alternative']['time']:.3f} s)")
    if threads:
        med = threads["median"]
        print(f"OpenBLAS threads: the warm {threads['setting'][0]} N={threads['setting'][1]} trace "
              f"takes {med['default']:.2f} s with the default thread count and "
              f"{med['one']:.2f} s with one thread ({threads['default_over_one']:.1f}x; "
              f"all timings above use one thread)")
    print(f"AUTO: {AUTO_STEPS} steps, {AUTO_NEWTON} Newton iterations; machine load "
          + ", ".join(f"{n} {v[0]}" for n, v in loads))

    rec = dict(quick=args.quick, date=time.strftime("%Y-%m-%d %H:%M"),
               machine=dict(cpus=os.cpu_count(), python=platform.python_version()),
               params=dict(alpha_deg=87.0, G=6.8, l1=2 / 3, Gamma=1.0, rho=0.5,
                           chi_min=CHI_MIN, chi_max=CHI_MAX),
               check_chi=list(CHECK),
               reference={str(c): dict(values=refs[c]["values"], diff_400_800=refs[c]["check_400"])
                          for c in CHECK},
               candidates=cands["gauss3"], candidates_gauss4=cands["gauss4"],
               other_schemes=others, ours=ours, peer=peers,
               peer_chi_values=chis, summary=summary,
               auto=dict(figures=AUTO, steps=AUTO_STEPS, newton_iterations=AUTO_NEWTON),
               load=loads, rounds=rounds, blas_threads=threads,
               openblas_num_threads=os.environ.get("OPENBLAS_NUM_THREADS"),
               wall_s=time.perf_counter() - t_all)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(rec, indent=1, default=float))
    print(f"wrote {OUT} ({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
