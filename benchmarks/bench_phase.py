"""Wall time of `twirl phase` at its defaults, warm and cold, --jobs 1 and 2,
against box on 200 nodes (the default until gauss3 on 40 replaced it).

``twirl phase --l1 0.6667 --gravity 0 --alpha-min 30 --alpha-max 150
--chi-max 1e4`` (gauss3, N = 40) in a subprocess: warm = the package's
numba cache filled (median of 3 per jobs setting, interleaved with the
same command with ``--scheme box --nodes 200``), cold = NUMBA_CACHE_DIR at a
fresh empty folder so every kernel compiles (one run per jobs setting; the
worker processes share that cache folder).  --quick: one warm run of each
and no cold run (65 s of the 135 s it took on 2026-12-18; the compile time
is measured apart by bench_work_precision and bench_trace).

Usage: python benchmarks/bench_phase.py [--quick]
Writes benchmarks/results/phase.json.
"""
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
CMD = ["phase", "--l1", "0.6667", "--gravity", "0", "--alpha-min", "30", "--alpha-max", "150",
       "--chi-max", "1e4"]


BASELINE = ["--scheme", "box", "--nodes", "200"]


def run(jobs, env_extra=None, extra=()):
    env = dict(os.environ, **(env_extra or {}))
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "rodmodel.cli", *CMD, *extra, "--jobs",
                            str(jobs), "-o", os.path.join(d, "p.h5")], check=True, env=env,
                           capture_output=True, text=True)
        return time.perf_counter() - t, r.stdout


def main():
    quick = "--quick" in sys.argv
    run(1)
    run(1, extra=BASELINE)
    rec = dict(command="twirl " + " ".join(CMD), baseline=" ".join(BASELINE),
               date=time.strftime("%Y-%m-%d %H:%M"),
               machine=dict(cpus=os.cpu_count(), python=sys.version.split()[0]))
    for jobs in (1, 2):
        warm, base = [], []
        for _ in range(1 if quick else 3):
            t, out = run(jobs)
            warm.append(t)
            t, base_out = run(jobs, extra=BASELINE)
            base.append(t)
        cold = None
        if not quick:  # (a minute of compiling)
            with tempfile.TemporaryDirectory() as cache:
                cold = run(jobs, {"NUMBA_CACHE_DIR": cache})[0]
        w, b = statistics.median(warm), statistics.median(base)
        rec[f"jobs{jobs}"] = dict(warm_s=w, warm_all=warm, cold_s=cold, baseline_warm_s=b,
                                  baseline_all=base, ratio=w / b)
        cold_text = "skipped in --quick" if cold is None else f"{cold:.1f} s"
        print(f"--jobs {jobs}: warm {w:.2f} s (median of {len(warm)}), cold {cold_text}; "
              f"box/200 warm {b:.2f} s: ratio {w / b:.2f}")
    rec["output"] = out
    rec["baseline_output"] = base_out
    print(out)
    print(base_out)
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "phase.json"), "w") as f:
        json.dump(rec, f, indent=1)


if __name__ == "__main__":
    main()
