"""Wall time of `twirl trace` for the paper's rod, warm and cold numba cache.

Measured:
- the whole command (``twirl trace --alpha 87 --l1 0.6667 --gravity 6.79
  --chi-max 10000 --nodes 400``) in a subprocess: warm = the numba cache of
  the package already filled (median of 5); cold = NUMBA_CACHE_DIR pointing
  at a fresh empty folder, so every kernel compiles (median of 3);
- the same trace in this process with the kernels loaded (median of 5),
  its continuation steps, and the share of that time spent in the bordered
  staircase factorization and solve (timed by wrapping StaircaseLU);
- what the default mesh's check of itself costs, in this process: the
  default trace and solve (gauss3, 40 nodes, checked on the halved mesh)
  against the same with ``nodes=40`` given (not checked), interleaved,
  medians of 5 (2 with --quick).

Usage: python benchmarks/bench_trace.py [--quick]
  --quick: 2 runs of each warm measurement, no cold run (24 s on 2026-12-18;
  bench_work_precision measures the compile time in a fresh process).
Writes benchmarks/results/trace.json.
"""
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
CMD = ["trace", "--alpha", "87", "--l1", "0.6667", "--gravity", "6.79", "--chi-max", "10000",
       "--nodes", "400", "--scheme", "box", "--quiet"]
# the default settings (gauss3 on 40 nodes, about 1e-8)
CMD_DEFAULT = CMD[:-5] + ["--quiet"]


def run_cli(env_extra=None, cmd=CMD):
    env = dict(os.environ, **(env_extra or {}))
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "rodmodel.cli", *cmd, "-o",
                        os.path.join(d, "t.h5")], check=True, env=env,
                       stdout=subprocess.DEVNULL)
        return time.perf_counter() - t


def in_process(repeats):
    import relax.staircase as st
    from rodmodel import RodParameters
    from rodmodel.trace import trace
    params = RodParameters(chi=0.0, alpha=math.radians(87), l1=0.6667, G=6.79)
    trace(params, 1e4, nodes=400, scheme="box")  # load the kernels
    spent = {"factor": 0.0, "solve": 0.0}
    init, solve1 = st.StaircaseLU.__init__, st.StaircaseLU._solve1

    def timed_init(self, *a, **k):
        t = time.perf_counter()
        init(self, *a, **k)
        spent["factor"] += time.perf_counter() - t

    def timed_solve(self, b):
        t = time.perf_counter()
        x = solve1(self, b)
        spent["solve"] += time.perf_counter() - t
        return x
    times, shares = [], []
    for _ in range(repeats):
        spent.update(factor=0.0, solve=0.0)
        st.StaircaseLU.__init__, st.StaircaseLU._solve1 = timed_init, timed_solve
        try:
            t = time.perf_counter()
            result = trace(params, 1e4, nodes=400, scheme="box")
            times.append(time.perf_counter() - t)
        finally:
            st.StaircaseLU.__init__, st.StaircaseLU._solve1 = init, solve1
        shares.append((spent["factor"] + spent["solve"]) / times[-1])
    # every continuation run of the trace, the second-branch search included
    points = sum(len(b.branch) for b in result.branches)
    iters = sum(int(np.sum(b.branch.newton_iterations)) for b in result.branches)
    return statistics.median(times), statistics.median(shares), points, iters, result


def check_cost(repeats):
    """Medians of the default trace and solve (checked) and of the same
    with nodes given (unchecked), interleaved."""
    from rodmodel import RodParameters, solve
    from rodmodel.trace import trace
    params = RodParameters(chi=0.0, alpha=math.radians(87), l1=0.6667, G=6.79)
    at = params.replace(chi=1e3)
    runs = {"trace checked": lambda: trace(params, 1e4),
            "trace unchecked": lambda: trace(params, 1e4, nodes=40),
            "solve checked": lambda: solve(at),
            "solve unchecked": lambda: solve(at, nodes=40)}
    times = {k: [] for k in runs}
    for f in runs.values():
        f()
    for _ in range(repeats):
        for k, f in runs.items():
            t = time.perf_counter()
            f()
            times[k].append(time.perf_counter() - t)
    return {k: statistics.median(v) for k, v in times.items()}


def main():
    quick = "--quick" in sys.argv
    run_cli()  # fill the cache
    warm = [run_cli() for _ in range(2 if quick else 5)]
    cold = []
    for _ in range(0 if quick else 3):  # quick: compile time from bench_work_precision
        with tempfile.TemporaryDirectory() as cache:
            cold.append(run_cli({"NUMBA_CACHE_DIR": cache}))
    t_in, share, points, iters, result = in_process(2 if quick else 5)
    run_cli(cmd=CMD_DEFAULT)
    default = [run_cli(cmd=CMD_DEFAULT) for _ in range(2 if quick else 5)]
    check = check_cost(2 if quick else 5)
    folds = [(b.name, f.value, f.values["z_end"]) for b in result.branches for f in b.branch.folds]
    rec = dict(command="twirl " + " ".join(CMD), warm_cli_s=statistics.median(warm),
               warm_cli_all=warm, cold_cli_s=statistics.median(cold) if cold else None,
               cold_cli_all=cold,
               trace_in_process_s=t_in, stored_points=points, corrector_iterations=iters,
               ms_per_stored_point=1e3 * t_in / points, linear_solve_share=share,
               folds=folds, machine=dict(cpus=os.cpu_count(), python=sys.version.split()[0]),
               default_command="twirl " + " ".join(CMD_DEFAULT),
               default_warm_cli_s=statistics.median(default), default_check_s=check,
               load=os.getloadavg(),
               date=time.strftime("%Y-%m-%d %H:%M"))
    cold_text = (f"{rec['cold_cli_s']:.1f} s (median of {len(cold)})" if cold
                 else "skipped in --quick")
    print(f"twirl trace (paper's rod, N = 400): warm {rec['warm_cli_s']:.2f} s "
          f"(median of {len(warm)}), cold {cold_text}")
    print(f"in process: {t_in:.3f} s for {points} stored points of the two branches "
          f"({iters} corrector iterations): {rec['ms_per_stored_point']:.2f} ms per point, "
          f"{100 * share:.0f} % in the staircase factor + solve")
    print(f"folds: {folds}")
    print(f"default settings (gauss3, 40 nodes): warm {rec['default_warm_cli_s']:.2f} s "
          f"(median of {len(default)}); load average {rec['load'][0]:.2f}")
    for what in ("trace", "solve"):
        c, u = check[f"{what} checked"], check[f"{what} unchecked"]
        print(f"the default {what}'s check of itself (in process): {c:.3f} s against "
              f"{u:.3f} s with nodes=40 given, {c / u:.3f}x")
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "trace.json"), "w") as f:
        json.dump(rec, f, indent=1)


if __name__ == "__main__":
    main()
