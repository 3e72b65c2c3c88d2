"""Work-precision: error of z_end and twist_held against wall time, ours and scipy's solve_bvp.

Cases (Gamma = 1, rho = 1/2, l1 = 2/3):
  a  alpha = 87 deg, G = 6.79, chi = 1000, branch connected to rest
  b  alpha = 90 deg, G = 0,    chi = 5000, folded branch (the second state)
  c  alpha = 90 deg, G = 0,    chi = 1e5,  branch connected to rest

Every solve starts from the same neighbouring solution: the state at
0.9 chi on the same branch (gauss3, 200 nodes, from `solve`), interpolated
linearly onto the target mesh.  Timed: the Newton solve at chi only
(`solve_at`: building the discretization and Newton), not the observables.
Methods (meshes uniform, spacing 1/3 halved k times, so consecutive meshes
halve every interval exactly):
  box        box scheme (order 2), 48 .. 24576 intervals
  box+R      Richardson from box on N and 2N intervals, q_2N + (q_2N - q_N)/3;
             its cost is the sum of the two (median) solve times
  gauss2     2-stage Gauss collocation (order 4), 6 .. 1536 intervals
  gauss3     3-stage Gauss collocation (order 6), 6 .. 1536 intervals
  gauss4     4-stage Gauss collocation (order 8), 6 .. 384 intervals
  solve_bvp  benchmarks/peers/scipy_bvp.py, tol = 1e-3 .. 1e-10, guess: the
             same neighbour interpolated onto 51 uniform nodes (solve_peer's
             default initial mesh), max_nodes capped (PEER_MAX_NODES) so that
             a tolerance solve_bvp cannot meet fails in bounded time; timed:
             the solve_bvp call (PeerResult.wall).
Reference: the finest gauss3 result; its agreement with box+R on the two
finest box meshes and with solve_bvp at its tightest successful tol is
printed.  Errors are absolute, |q - q_ref|, floored at 1e-16 for the plot.

Repeats: every round runs every setting once (interleaved, same load); a
setting whose first run took < 1 s gets all the rounds, < 10 s three, else
one; medians.  A warm-up solve per scheme (and one solve_bvp call) runs
before; numba compilation is measured apart, in a fresh process with an
empty NUMBA_CACHE_DIR (first call minus a warm call, per scheme, and a short
continuation run).

For each case, observable and error level 1e-4 .. 1e-10: the time our best
method and solve_bvp need for that error, interpolated on each method's
Pareto front in log-log, and their ratio.  A time marked "<=" means that
the method's cheapest run is already that accurate (an upper bound).

Usage: python benchmarks/bench_work_precision.py [--quick]
  --quick: 3 rounds, box to 6144 intervals, gauss2 to 384, gauss4 to 192,
  peer tol to 1e-8.
Writes benchmarks/results/work_precision.json and work_precision.png.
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

# serial BLAS, as AUTO was timed on one core: multithreaded OpenBLAS dot products on
# long vectors cost ms each on this loaded 2-core machine (see bench_trace_accuracy)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import (ERROR_FLOOR, Task, front, interleaved, load,  # noqa: E402
                                peer_guess, time_to)
from benchmarks.peers.scipy_bvp import solve_peer  # noqa: E402
from relax import Mesh  # noqa: E402
from rodmodel import RodParameters, solve  # noqa: E402
from rodmodel.model import observables  # noqa: E402
from rodmodel.solve import solve_at  # noqa: E402
from rodmodel.trace import label_of  # noqa: E402

OUT = ROOT / "benchmarks" / "results"
OBS = ("z_end", "twist_held")
LEVELS = [10.0 ** -k for k in range(4, 11)]
OURS = ("box", "box+R", "gauss2", "gauss3", "gauss4")
METHODS = OURS + ("solve_bvp",)
NEIGHBOUR_NODES = 200
NEIGHBOUR_FACTOR = 0.9
PEER_NODES = 51
PEER_MAX_NODES = 6000
PEER_SLOW_S = 60.0  # a tolerance that took longer (or failed) ends the peer's sweep


def cases():
    return {
        "a": dict(title="alpha=87 deg, G=6.79, chi=1000, connected branch", branch="connected",
                  params=RodParameters(chi=1000.0, alpha=math.radians(87), l1=2 / 3, G=6.79)),
        "b": dict(title="alpha=90 deg, G=0, chi=5000, folded branch", branch="second",
                  params=RodParameters(chi=5000.0, alpha=math.pi / 2, l1=2 / 3, G=0.0)),
        "c": dict(title="alpha=90 deg, G=0, chi=1e5, connected branch", branch="connected",
                  params=RodParameters(chi=1e5, alpha=math.pi / 2, l1=2 / 3, G=0.0)),
    }


def base_mesh(p):
    """Uniform spacing 1/3 (l1 = 2/3): intervals (2, 1); refined(2**k) has 3 * 2**k."""
    assert abs(p.l1 - 2 / 3) < 1e-12
    return Mesh(p.breaks, [2, 1])


def plan(quick):
    if quick:
        return (dict(box=range(4, 12), gauss2=range(1, 8), gauss3=range(1, 9),
                     gauss4=range(1, 7)),
                [10.0 ** -k for k in range(3, 9)], 3)
    return (dict(box=range(4, 14), gauss2=range(1, 10), gauss3=range(1, 10),
                 gauss4=range(1, 8)),
            [10.0 ** -k for k in range(3, 11)], 5)


_COMPILE_PROBE = r"""
import json, math, time
t0 = time.perf_counter()
import numpy as np
from relax import Mesh
from rodmodel import RodParameters, rest_state
from rodmodel.solve import solve_at
from rodmodel.trace import connected_branch
out = dict(import_s=time.perf_counter() - t0)
p = RodParameters(chi=1.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
mesh = Mesh(p.breaks, [8, 4])
Y0 = rest_state(p, mesh)
def twice(f):
    t = time.perf_counter(); f(); first = time.perf_counter() - t
    t = time.perf_counter(); f(); warm = time.perf_counter() - t
    return dict(first_s=first, warm_s=warm, compile_s=first - warm)
for s in ("box", "gauss2", "gauss3", "gauss4"):
    out[s] = twice(lambda: solve_at(p, mesh, Y0, s))
out["continuation"] = twice(lambda: connected_branch(p, mesh, 1e-2, 10.0, scheme="box"))
out["total_compile_s"] = sum(out[k]["compile_s"] for k in ("box", "gauss2", "gauss3",
                                                           "gauss4", "continuation"))
print(json.dumps(out))
"""


def compile_time():
    """Probe in a fresh process with an empty numba cache, then again with it filled."""
    with tempfile.TemporaryDirectory() as d:
        env = dict(os.environ, NUMBA_CACHE_DIR=d)
        res = {}
        for name in ("empty_cache", "filled_cache"):
            t = time.perf_counter()
            r = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env, cwd=str(ROOT),
                               check=True, capture_output=True, text=True)
            res[name] = json.loads(r.stdout.strip().splitlines()[-1])
            res[name]["process_wall_s"] = time.perf_counter() - t
    return res


def our_fn(p, mesh, Y0, scheme):
    def fn():
        t = time.perf_counter()
        res = solve_at(p, mesh, Y0, scheme)
        dt = time.perf_counter() - t
        if not res.converged:
            raise RuntimeError(res.message)
        return dt, res
    return fn


def peer_fn(p, tol, guess, t):
    def fn():
        r = solve_peer(p, tol, guess, t, max_nodes=PEER_MAX_NODES)
        return r.wall, r
    return fn


def run_case(key, spec, quick):
    schemes, tols, rounds = plan(quick)
    p = spec["params"]
    load0 = load()
    t = time.perf_counter()
    nb = solve(p.replace(chi=NEIGHBOUR_FACTOR * p.chi), nodes=NEIGHBOUR_NODES, scheme="gauss3",
               branch=spec["branch"])
    t_nb = time.perf_counter() - t
    base = base_mesh(p)
    tasks = []
    for scheme, ks in schemes.items():
        for k in ks:
            mesh = base.refined(2 ** k)
            tasks.append(Task(f"{scheme} {sum(mesh.intervals)}",
                              our_fn(p, mesh, nb.mesh.transfer(nb.state, mesh), scheme),
                              dict(method=scheme, intervals=sum(mesh.intervals),
                                   nodes=mesh.nodes, mesh=mesh)))
    tp = np.linspace(0.0, 1.0, PEER_NODES)
    guess = peer_guess(nb.mesh, nb.state, p.l1, tp)
    peer_tasks = []
    for tol in tols:
        peer_tasks.append(Task(f"solve_bvp {tol:g}", peer_fn(p, tol, guess, tp),
                               dict(method="solve_bvp", tol=tol)))
    tasks += peer_tasks

    # warm-up: one coarse solve per scheme and one solve_bvp call, untimed
    for scheme in schemes:
        m = base.refined(8)
        solve_at(p, m, nb.mesh.transfer(nb.state, m), scheme)
    solve_peer(p, 1e-3, guess, tp, max_nodes=PEER_MAX_NODES)

    def before(task, r):
        if task.meta["method"] != "solve_bvp":
            return
        if task.result is not None and not task.result.success:
            task.skip = task.skip or "did not converge (no repeat)"
        if r == 0:
            i = peer_tasks.index(task)
            if i:
                prev = peer_tasks[i - 1]
                if prev.skip or prev.failed or not prev.result.success or \
                        prev.times[0] > PEER_SLOW_S:
                    task.skip = f"skipped: tol {prev.meta['tol']:g} failed or took > " \
                                f"{PEER_SLOW_S:g} s"

    interleaved(tasks, rounds, before)
    load1 = load()

    rows = []
    for task in tasks:
        m = task.meta
        row = dict(method=m["method"], reps=len(task.times),
                   times=[float(x) for x in task.times], time=task.median)
        if m["method"] == "solve_bvp":
            row["tol"] = m["tol"]
            r = task.result
            if r is not None:
                row.update(nodes=r.nodes, niter=r.niter, success=r.success,
                           message=r.message)
                if r.success:
                    row.update({k: float(getattr(r, k)) for k in OBS})
        else:
            row.update(intervals=m["intervals"], nodes=m["nodes"])
            if task.result is not None:
                row["iterations"] = task.result.iterations
                vals = observables(p, m["mesh"], task.result.y)
                row.update({k: float(vals[k]) for k in OBS})
        if task.failed:
            row["failed"] = task.failed
        if task.skip and not task.times:
            row["skipped"] = task.skip
        rows.append(row)
    # Richardson from consecutive box meshes (every interval halved)
    box = [r for r in rows if r["method"] == "box" and "z_end" in r]
    for r1, r2 in zip(box, box[1:]):
        rows.append(dict(method="box+R", intervals=[r1["intervals"], r2["intervals"]],
                         nodes=r2["nodes"], time=r1["time"] + r2["time"],
                         **{k: r2[k] + (r2[k] - r1[k]) / 3.0 for k in OBS}))
    g3 = [r for r in rows if r["method"] == "gauss3" and "z_end" in r]
    ref_row = g3[-1]
    ref = {k: ref_row[k] for k in OBS}
    for r in rows:
        if "z_end" in r:
            r.update({f"err_{k}": abs(r[k] - ref[k]) for k in OBS})
    boxR = [r for r in rows if r["method"] == "box+R"]
    peer_ok = [r for r in rows if r["method"] == "solve_bvp" and "z_end" in r]
    confirm = dict(
        reference=f"gauss3, {ref_row['intervals']} intervals",
        gauss3_second_finest={k: g3[-2][f"err_{k}"] for k in OBS} if len(g3) > 1 else None,
        box_richardson_finest=dict(intervals=boxR[-1]["intervals"],
                                   **{k: boxR[-1][f"err_{k}"] for k in OBS}) if boxR else None,
        solve_bvp_tightest=dict(tol=peer_ok[-1]["tol"], nodes=peer_ok[-1]["nodes"],
                                **{k: peer_ok[-1][f"err_{k}"] for k in OBS}) if peer_ok else None)

    # observed orders from consecutive halvings, where both errors are above round-off
    orders = {}
    for meth in OURS:
        rs = [r for r in rows if r["method"] == meth and "err_z_end" in r]
        orders[meth] = {}
        for k in OBS:
            o = []
            for r1, r2 in zip(rs, rs[1:]):
                e1, e2 = r1[f"err_{k}"], r2[f"err_{k}"]
                o.append(math.log2(e1 / e2) if min(e1, e2) > 1e-13 else None)
            orders[meth][k] = o

    fronts, reach = {}, {}
    for k in OBS:
        fronts[k] = {meth: front([(r["time"], r[f"err_{k}"]) for r in rows
                                  if r["method"] == meth and f"err_{k}" in r])
                     for meth in METHODS}
        reach[k] = []
        for lev in LEVELS:
            best = (None, "not reached", None)
            for meth in OURS:
                tt, how = time_to(fronts[k][meth], lev)
                if tt is not None and (best[0] is None or tt < best[0]):
                    best = (tt, how, meth)
            tp_, how_p = time_to(fronts[k]["solve_bvp"], lev)
            reach[k].append(dict(level=lev, ours_time=best[0], ours_how=best[1],
                                 ours_method=best[2], peer_time=tp_, peer_how=how_p,
                                 ratio=(tp_ / best[0]) if tp_ and best[0] else None))
    return dict(key=key, title=spec["title"], branch=spec["branch"],
                params=dict(chi=p.chi, alpha_deg=math.degrees(p.alpha), l1=p.l1, G=p.G,
                            Gamma=p.Gamma, rho=p.rho),
                neighbour=dict(chi=NEIGHBOUR_FACTOR * p.chi, scheme="gauss3",
                               nodes=nb.mesh.nodes, z_end=nb.z_end, label=label_of(nb.z_end, p),
                               seconds=t_nb),
                rounds=rounds, load_before=load0, load_after=load1, reference=ref,
                confirm=confirm, orders=orders, rows=rows, reach=reach,
                fronts={k: {m: f for m, f in v.items()} for k, v in fronts.items()})


def fmt_t(t, how=None):
    if t is None:
        return "      -"
    s = f"{t * 1e3:7.1f}" if t < 10 else f"{t * 1e3:7.0f}"
    return ("<=" if how == "cheapest" else "  ") + s


def print_case(c):
    print(f"\n== case {c['key']}: {c['title']} (neighbour at chi={c['neighbour']['chi']:g}, "
          f"{c['neighbour']['label']}; load {c['load_before']} -> {c['load_after']})")
    print(f"{'method':>9} {'N / tol':>13} {'nodes':>6} {'its':>3} {'ms':>9} {'reps':>4} "
          f"{'err z_end':>9} {'err twist':>9}")
    for r in c["rows"]:
        if r["method"] == "solve_bvp":
            what = f"tol {r['tol']:.0e}"
            its = r.get("niter", "")
        else:
            what = (str(r["intervals"]) if r["method"] != "box+R"
                    else f"{r['intervals'][0]}+{r['intervals'][1]}")
            its = r.get("iterations", "")
        if "err_z_end" in r:
            errs = f"{r['err_z_end']:9.1e} {r['err_twist_held']:9.1e}"
        else:
            errs = r.get("failed") or r.get("skipped") or r.get("message", "")
        t = fmt_t(r["time"]) if r.get("time") is not None else "      -"
        print(f"{r['method']:>9} {what:>13} {r.get('nodes', ''):>6} {its:>3} {t:>9} "
              f"{r.get('reps', ''):>4} {errs}")
    cf = c["confirm"]
    print(f"reference {cf['reference']}: z_end = {c['reference']['z_end']!r}, "
          f"twist_held = {c['reference']['twist_held']!r}")
    for name in ("gauss3_second_finest", "box_richardson_finest", "solve_bvp_tightest"):
        v = cf[name]
        if v:
            extra = {k: x for k, x in v.items() if k not in OBS}
            print(f"  |{name} - ref|: z_end {v['z_end']:.1e}, twist_held {v['twist_held']:.1e}"
                  f"  {extra if extra else ''}")
    for meth, o in c["orders"].items():
        print(f"  observed order {meth:>6} (z_end): "
              + " ".join("-" if x is None else f"{x:.1f}" for x in o["z_end"]))


def print_reach(results):
    print("\nTime to reach an absolute error (ms; best of ours and its method; '<=' = the "
          "cheapest run is already that accurate); ratio = solve_bvp / ours")
    for k in OBS:
        print(f"\n{k}:")
        print(f"{'case':>4} {'error':>6} {'ours':>9} {'method':>7} {'solve_bvp':>10} {'ratio':>7}")
        for c in results:
            for r in c["reach"][k]:
                ratio = f"{r['ratio']:7.1f}" if r["ratio"] else "      -"
                print(f"{c['key']:>4} {r['level']:6.0e} {fmt_t(r['ours_time'], r['ours_how']):>9} "
                      f"{r['ours_method'] or '-':>7} {fmt_t(r['peer_time'], r['peer_how']):>10} "
                      f"{ratio}")


def plot(results, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    style = {"box": "C0o-", "box+R": "C1s--", "gauss2": "C2^-", "gauss3": "C3v-",
             "gauss4": "C4<-",
             "solve_bvp": "kD-"}
    fig, axes = plt.subplots(len(results), 2, figsize=(11, 4 * len(results)), squeeze=False)
    for i, c in enumerate(results):
        for j, k in enumerate(OBS):
            ax = axes[i, j]
            for meth in METHODS:
                # in the order of the meshes (tolerances), not of the times
                pts = [(r["time"], max(r[f"err_{k}"], ERROR_FLOOR)) for r in c["rows"]
                       if r["method"] == meth and f"err_{k}" in r]
                if pts:
                    ax.loglog(*zip(*pts), style[meth], label=meth, ms=4)
            ax.set_title(f"({c['key']}) {c['title']}: {k}", fontsize=9)
            ax.set_xlabel("wall time of the solve [s]")
            ax.set_ylabel(f"|{k} - reference|")
            ax.grid(True, which="major", alpha=0.3)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer rounds, meshes and tolerances")
    args = ap.parse_args()
    t_all = time.perf_counter()
    comp = compile_time()
    e = comp["empty_cache"]
    print(f"numba compile (fresh process, empty cache): box {e['box']['compile_s']:.1f} s, "
          f"gauss2 {e['gauss2']['compile_s']:.1f} s, gauss3 {e['gauss3']['compile_s']:.1f} s, "
          f"gauss4 {e['gauss4']['compile_s']:.1f} s (the kernels of gauss2), "
          f"continuation {e['continuation']['compile_s']:.1f} s; total "
          f"{e['total_compile_s']:.1f} s (import {e['import_s']:.1f} s); with the cache filled "
          f"the first calls cost {comp['filled_cache']['total_compile_s']:.2f} s more than warm")
    results = []
    for key, spec in cases().items():
        c = run_case(key, spec, args.quick)
        print_case(c)
        results.append(c)
    print_reach(results)
    OUT.mkdir(parents=True, exist_ok=True)
    plot(results, OUT / "work_precision.png")
    rec = dict(quick=args.quick, date=time.strftime("%Y-%m-%d %H:%M"),
               machine=dict(cpus=os.cpu_count(), python=platform.python_version(),
                            numpy=np.__version__),
               error="absolute |q - q_ref|", levels=LEVELS, peer_initial_nodes=PEER_NODES,
               peer_max_nodes=PEER_MAX_NODES, neighbour_factor=NEIGHBOUR_FACTOR,
               numba_compile=comp, cases=results, wall_s=time.perf_counter() - t_all)
    (OUT / "work_precision.json").write_text(json.dumps(rec, indent=1, default=float))
    print(f"\nwrote {OUT / 'work_precision.json'} and work_precision.png "
          f"({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
