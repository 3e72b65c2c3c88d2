"""Growth rates: the box scheme's against the states' scheme's own (gauss3), time and error.

What is measured
----------------
The stored states of the paper rod's trace to chi = 1e4 (alpha 87 deg,
G 6.79, gauss3 on 42 nodes, every point stored), without and with the
experiment's spin drag (kappa_r 2.3e-4): `stability.growth_rates` at every
state with scheme="box" (the box scheme's rates at its own steady state
nearest, second order) and scheme="gauss3" (`rates.refine`: those box rates,
then the ones that matter carried to gauss3's own by inverse iteration,
order 6).  Both are timed in the same run, interleaved state by state, and
the time is the median over the rounds of the total over the states (the
first round, which pays the numba kernels' loading, is reported apart).

Error: at a few states (chi about 3000 and 6000 on the folded branch, and
1e4 on both) the leading rate against gauss3 on 162 nodes (the 42-node
state carried there by Newton), whose own error is below 1e-10 there.

Run:  python benchmarks/bench_rates.py [--quick]
Writes benchmarks/results/rates.json.
"""
import argparse
import json
import math
import statistics
import time
import warnings
from pathlib import Path


from rodmodel import RodParameters
from rodmodel.solve import solve_at
from rodmodel.stability import growth_rates
from rodmodel.trace import trace

OUT = Path(__file__).resolve().parent / "results" / "rates.json"
ROD = RodParameters(chi=0.0, alpha=math.radians(87), l1=2 / 3, G=6.79)
CASES = {"paper rod": {}, "kappa_r 2.3e-4": dict(kappa_r=2.3e-4)}
CHECK_CHI = (3000.0, 6000.0, 1e4)


def load():
    import os
    return [round(x, 2) for x in os.getloadavg()]


def states(rod):
    res = trace(rod, 1e4, profile_stride=1)
    out = []
    for rb in res.branches:
        b = rb.branch
        out += [(rb.name, rod.replace(chi=float(b.value[i])), Y)
                for i, Y in zip(b.state_index, b.states)]
    return res.mesh, out


def timed(mesh, pts, scheme):
    t = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # (the box rates' own warnings by the fold)
        # (converged: a branch's own states, as `stability.along` passes them)
        lead = [growth_rates(p, mesh, Y, scheme, converged=True)[0] for _, p, Y in pts]
    return time.perf_counter() - t, lead


def errors(mesh, pts, lead):
    fine = mesh.refined(4)
    out = []
    for chi in CHECK_CHI:
        for name in ("second", "connected") if chi == 1e4 else ("second",):
            k = min((k for k, (n, _, _) in enumerate(pts) if n == name),
                    key=lambda k: abs(pts[k][1].chi - chi))
            _, p, Y = pts[k]
            Yf = solve_at(p, fine, mesh.transfer(Y, fine), "gauss3")
            ref = growth_rates(p, fine, Yf.y, "gauss3")[0]
            out.append(dict(branch=name, chi=p.chi, reference=[ref.real, abs(ref.imag)],
                            **{s: abs(complex(lead[s][k].real, abs(lead[s][k].imag)) -
                                      complex(ref.real, abs(ref.imag)))
                               for s in lead}))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="3 rounds instead of 5")
    args = ap.parse_args()
    rounds = 3 if args.quick else 5
    t_all = time.perf_counter()
    results = {}
    for case, change in CASES.items():
        mesh, pts = states(ROD.replace(**change))
        first, times, lead = {}, {"box": [], "gauss3": []}, {}
        for r in range(rounds):
            for scheme in ("box", "gauss3"):
                dt, lead[scheme] = timed(mesh, pts, scheme)
                if r == 0:
                    first[scheme] = dt
                else:
                    times[scheme].append(dt)
        med = {s: statistics.median(v) for s, v in times.items()}
        err = errors(mesh, pts, lead)
        results[case] = dict(states=len(pts), nodes=mesh.nodes, first_round_s=first,
                             median_s=med, ratio_gauss3_to_box=med["gauss3"] / med["box"],
                             per_state_ms={s: 1e3 * v / len(pts) for s, v in med.items()},
                             leading_rate_errors=err, load=load())
        print(f"{case}: {len(pts)} states on {mesh.nodes} nodes; rates of all, median of "
              f"{rounds - 1} rounds: box {med['box']:.2f} s, gauss3 {med['gauss3']:.2f} s "
              f"(ratio {med['gauss3'] / med['box']:.2f}; first round {first['box']:.2f} and "
              f"{first['gauss3']:.2f} s); load {load()}")
        for e in err:
            print(f"  leading rate at chi {e['chi']:.6g} ({e['branch']}): error box "
                  f"{e['box']:.1e}, gauss3 {e['gauss3']:.1e} (reference "
                  f"{e['reference'][0]:.10g} +- {e['reference'][1]:.10g}i, 162 nodes)")
    OUT.parent.mkdir(exist_ok=True)
    OUT.write_text(json.dumps(dict(cases=results, rounds=rounds,
                                   wall_s=time.perf_counter() - t_all), indent=1))
    print(f"wrote {OUT} ({time.perf_counter() - t_all:.0f} s)")


if __name__ == "__main__":
    main()
