"""Wall time of `twirl phase` at its defaults, warm and cold, --jobs 1 and 2.

``twirl phase --l1 0.6667 --gravity 0 --alpha-min 30 --alpha-max 150
--chi-max 1e4`` (N = 200) in a subprocess: warm = the package's numba cache
filled (median of 3 per jobs setting), cold = NUMBA_CACHE_DIR at a fresh
empty folder so every kernel compiles (one run per jobs setting; the
worker processes share that cache folder).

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


def run(jobs, env_extra=None):
    env = dict(os.environ, **(env_extra or {}))
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "rodmodel.cli", *CMD, "--jobs", str(jobs),
                            "-o", os.path.join(d, "p.h5")], check=True, env=env,
                           capture_output=True, text=True)
        return time.perf_counter() - t, r.stdout


def main():
    quick = "--quick" in sys.argv
    run(1)
    rec = dict(command="twirl " + " ".join(CMD), date=time.strftime("%Y-%m-%d %H:%M"),
               machine=dict(cpus=os.cpu_count(), python=sys.version.split()[0]))
    for jobs in (1, 2):
        warm = [run(jobs)[0] for _ in range(1 if quick else 3)]
        with tempfile.TemporaryDirectory() as cache:
            cold, out = run(jobs, {"NUMBA_CACHE_DIR": cache})
        rec[f"jobs{jobs}"] = dict(warm_s=statistics.median(warm), warm_all=warm, cold_s=cold)
        print(f"--jobs {jobs}: warm {statistics.median(warm):.2f} s (median of {len(warm)}), "
              f"cold {cold:.1f} s")
    rec["output"] = out
    print(out)
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "phase.json"), "w") as f:
        json.dump(rec, f, indent=1)


if __name__ == "__main__":
    main()
