"""Run every benchmark script, one after the other, each in its own process.

    python -m benchmarks            (from the repository root)
    python -m benchmarks --full     every script in full mode
    python -m benchmarks --list     the scripts and the mode each runs in

The scripts are benchmarks/bench_*.py, in the order of SCRIPTS (any other
bench_*.py found runs after them); stress.py is a stress test, not a
benchmark, and is not run.  Each prints its own summary, streamed here as
it runs; at the end a table of exit codes and wall times, and the total.

Budget: 10 minutes in all on the 2-core shared machine.  In full mode
they take about 27 minutes (linear_solve 130, terms 14, trace 75, phase
185, work_precision 150, trace_accuracy 112, scaling 257, rtol 368 (181 at 07643d4),
grading 9 s; load about 1) and fine_solve several more, so by default
every script runs with --quick except bench_terms and bench_grading, whose
full runs cost about as much as their quick ones (MODES below): 420 s
measured for the first nine (2026-12-13 at 49627ad, load 0.9-1.3;
linear_solve 9, terms 11, trace 30, phase 119, work_precision 56,
trace_accuracy 55, scaling 91, rtol 41, grading 7 s), and fine_solve 28 s;
455 s for all ten at 6bd3bc2.  On 2026-12-18 (at f89f2eb, load about 1) a
host that ran the same code 2.3x slower took 776 and 803 s: over budget
there; phase's quick mode then dropped its cold --jobs 1 run (58 s there).
With gauss4 added (2026-12-18, same host) the suite took 711 s; the quick
modes of phase (no cold run), scaling (no Gauss memory=stream runs below
1e5, no profiles), trace (no cold run) and trace_accuracy (no threads
check, peer tolerances to 1e-6) then brought it to 533 s at 2590ede
(linear_solve 16, terms 13, trace 39, phase 74, work_precision 87,
trace_accuracy 68, scaling 119, rtol 69, grading 11, fine_solve 37 s;
load about 1).  On 2026-12-20 (at 7c7befa, a host about 1.4x faster,
load 0.7-1.0): 327 s (linear_solve 25, terms 6, trace 20, phase 37,
work_precision 53, trace_accuracy 45, scaling 78, rtol 35, grading 6,
fine_solve 22 s).
--full runs them all in full mode.  Results go to benchmarks/results/ as usual (quick
results overwrite full ones).
"""
import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SCRIPTS = ["bench_linear_solve", "bench_terms", "bench_trace", "bench_phase", "bench_rates",
           "bench_work_precision", "bench_trace_accuracy", "bench_scaling", "bench_rtol",
           "bench_grading", "bench_fine_solve"]
# the flags each script gets by default: full ([]) where that fits the budget
MODES = {name: ["--quick"] for name in SCRIPTS}
MODES["bench_terms"] = []
MODES["bench_grading"] = []
BUDGET_S = 600.0


def scripts():
    found = sorted(p.stem for p in HERE.glob("bench_*.py"))
    return [s for s in SCRIPTS if s in found] + [s for s in found if s not in SCRIPTS]


def main():
    ap = argparse.ArgumentParser(prog="python -m benchmarks", description=__doc__.split("\n")[0])
    ap.add_argument("--full", action="store_true", help="every script in full mode")
    ap.add_argument("--list", action="store_true", help="list the scripts and their modes")
    args = ap.parse_args()
    plan = [(s, [] if args.full else MODES.get(s, ["--quick"])) for s in scripts()]
    if args.list:
        for s, flags in plan:
            print(f"{s:>22}  {'quick' if flags else 'full'}")
        return 0
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT)] + ([env["PYTHONPATH"]]
                                                       if env.get("PYTHONPATH") else []))
    done = []
    t_all = time.perf_counter()
    for s, flags in plan:
        mode = "quick" if flags else "full"
        print(f"\n{'=' * 78}\n{s} ({mode})\n{'=' * 78}", flush=True)
        t = time.perf_counter()
        rc = subprocess.run([sys.executable, str(HERE / f"{s}.py"), *flags], cwd=str(ROOT),
                            env=env).returncode
        done.append((s, mode, rc, time.perf_counter() - t))
        print(f"-- {s}: exit {rc}, {done[-1][3]:.0f} s", flush=True)
    total = time.perf_counter() - t_all
    print(f"\n{'=' * 78}\n{'script':>22} {'mode':>5} {'exit':>4} {'wall s':>7}")
    for s, mode, rc, dt in done:
        print(f"{s:>22} {mode:>5} {rc:>4} {dt:7.0f}")
    print(f"{'total':>22} {'':>5} {'':>4} {total:7.0f}   (budget {BUDGET_S:.0f} s: "
          f"{'within' if total <= BUDGET_S else 'EXCEEDED'})")
    return 0 if all(rc == 0 for _, _, rc, _ in done) else 1


if __name__ == "__main__":
    sys.exit(main())
