"""Does a mesh graded towards the kink pay?  Error on graded against uniform meshes.

The boundary layer at the kink narrows as delta = chi^(-1/4).  A fixed
grading from chi puts node density 1 + C exp(-|s - l1| / delta) on both
legs (equidistributed: every interval carries the same share of the
density integral), for C = 0 (uniform), 0.5, 1, 2.  A graded mesh has as
many nodes as the uniform one, and a Newton iteration costs the same per
node, so the question is only the error at equal size: the factor by which
grading shrinks the error, and the equivalent saving in intervals,
(e_uniform / e_graded)^(1/p) for a scheme of order p.

Cases as in bench_work_precision (a: alpha 87, G 6.79, chi 1e3, connected;
b: alpha 90, G 0, chi 5e3, folded; c: alpha 90, G 0, chi 1e5); errors of
z_end and twist_held, signed, against gauss3 on a uniform 1536-interval
mesh; each solve is Newton from the reference state interpolated.

A grading pays if it makes every observable's error smaller in every case
(a fixed rule has to serve every rod, and the accuracy target of `--rtol`
is on both observables).

Usage: python benchmarks/bench_grading.py [--quick]
  --quick: the two coarser meshes per scheme only.
Writes benchmarks/results/grading.json.
"""
import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from benchmarks._common import load  # noqa: E402
from benchmarks.bench_work_precision import base_mesh, cases  # noqa: E402
from relax import Mesh  # noqa: E402
from rodmodel.model import observables  # noqa: E402
from rodmodel.solve import refine, solve, solve_at  # noqa: E402

OUT = ROOT / "benchmarks" / "results" / "grading.json"
OBS = ("z_end", "twist_held")
STRENGTHS = (0.0, 0.5, 1.0, 2.0)
MESHES = {"box": (96, 384, 1536), "gauss2": (24, 96, 384), "gauss3": (12, 48, 192)}
ORDER = {"box": 2, "gauss2": 4, "gauss3": 6}


def grading(m, length, layer_at_end, C, delta):
    """Node positions on [0, 1] of a segment of `m` intervals whose density
    is 1 + C exp(-d / delta), d the distance to its kink end (0 or 1)."""
    x = np.linspace(0.0, length, 20001)
    d = length - x if layer_at_end else x
    rho = 1.0 + C * np.exp(-d / delta)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(x))])
    t = np.interp(np.linspace(0.0, cum[-1], m + 1), cum, x) / length
    t[0], t[-1] = 0.0, 1.0
    return t


def graded_mesh(p, intervals, C):
    delta = p.chi ** -0.25
    b = p.breaks
    assert len(b) == 3, "one kink"
    m0, m1 = 2 * intervals // 3, intervals // 3
    return Mesh(b, [m0, m1], [grading(m0, b[1] - b[0], True, C, delta),
                              grading(m1, b[2] - b[1], False, C, delta)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="the two coarser meshes only")
    args = ap.parse_args()
    t0 = time.perf_counter()
    load0 = load()
    out = dict(date=time.strftime("%Y-%m-%d %H:%M"), quick=args.quick, strengths=STRENGTHS,
               cases={})
    verdict = {}
    for key, spec in cases().items():
        p = spec["params"]
        ref_mesh = base_mesh(p).refined(512)
        ref = refine(solve(p, nodes=200, scheme="gauss3", branch=spec["branch"]), ref_mesh)
        rows = []
        for scheme, sizes in MESHES.items():
            for N in sizes[:2] if args.quick else sizes:
                errs = {}
                for C in STRENGTHS:
                    mesh = graded_mesh(p, N, C)
                    r = solve_at(p, mesh, ref.mesh.transfer(ref.state, mesh), scheme)
                    if not r.converged:
                        raise RuntimeError(f"case {key} {scheme} {N} C={C}: {r.message}")
                    o = observables(p, mesh, r.y)
                    errs[C] = {k: o[k] - getattr(ref, k) for k in OBS}
                row = dict(scheme=scheme, intervals=N, error=errs)
                row["gain"] = {C: {k: abs(errs[0.0][k]) / max(abs(errs[C][k]), 1e-16)
                                   for k in OBS} for C in STRENGTHS[1:]}
                row["interval_saving"] = {C: {k: g ** (1.0 / ORDER[scheme])
                                              for k, g in gk.items()}
                                          for C, gk in row["gain"].items()}
                rows.append(row)
                for C in STRENGTHS[1:]:
                    for k in OBS:
                        verdict.setdefault((scheme, C), []).append(row["gain"][C][k])
        out["cases"][key] = dict(title=spec["title"], delta=p.chi ** -0.25, rows=rows)
    print("error gain of grading towards the kink (uniform error / graded error, same "
          "intervals; > 1 is better), z_end / twist_held")
    print(f"{'case':>4} {'scheme':>7} {'N':>5} " + " ".join(f"{'C=' + str(C):>17}"
                                                         for C in STRENGTHS[1:]))
    for key, c in out["cases"].items():
        for r in c["rows"]:
            cells = " ".join(f"{r['gain'][C]['z_end']:7.2f} /{r['gain'][C]['twist_held']:7.2f}"
                             for C in STRENGTHS[1:])
            print(f"{key:>4} {r['scheme']:>7} {r['intervals']:>5} {cells}")
    summary = {}
    for (scheme, C), gains in verdict.items():
        summary[f"{scheme} C={C}"] = dict(worst_gain=min(gains), best_gain=max(gains),
                                          pays=min(gains) > 1.0)
    print("\nworst and best gain over every case, mesh and observable:")
    for k, v in summary.items():
        print(f"  {k:>14}: worst {v['worst_gain']:.2f}, best {v['best_gain']:.2f}"
              f"{'  (pays)' if v['pays'] else ''}")
    out.update(summary=summary, load=[load0, load()], wall_s=time.perf_counter() - t0)
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=1, default=str))
    print(f"wrote {OUT} in {out['wall_s']:.0f} s")


if __name__ == "__main__":
    main()
