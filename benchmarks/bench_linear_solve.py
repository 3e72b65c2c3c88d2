"""Linear solve of the rod Jacobian: our staircase LU against LAPACK band LU and SuperLU.

What is measured
----------------
The matrix is the box-scheme Jacobian of the rod (MODEL.md, chi = 1000,
alpha = 87 deg, l1 = 2/3, G = 6.79) on a mesh of about N = 1e2 .. 1e5 nodes
(n = 15 unknowns per node, 9 left conditions).  To avoid a long chi ramp at
every N, the state is the converged solution on a 1000-node mesh,
interpolated linearly (segment by segment) to the finer mesh; the matrix so
has the rod's exact block structure and values close to a Newton step's.
Partial pivoting is really used (most pivot rows are exchanged).

For each N, with one right-hand side b (standard normal):
  ours    StaircaseLU(Lb, S, T, Rb) + .solve(b)   (relax/staircase.py, numba)
  banded  scipy.linalg.solve_banded((kl, ku), ab, b)  (LAPACK dgbsv); the band
          widths are read off the sparse pattern; building `ab` is timed apart
  splu    scipy.sparse.linalg.splu(A_csc) + .solve(b)  (SuperLU, COLAMD)
The three solutions are compared (relative 2-norm differences).  Also timed:
ours split into factor and solve, solve_banded with the narrower band of the
numerically nonzero entries, and ours with k = 1, 2 dense random bordering
rows and columns.  Every time is the median of several repeats (the machine is
shared); the methods are interleaved inside every repeat so that they see
the same load, after one untimed warm-up round; numba kernels are compiled
before timing.  OpenBLAS is limited to one thread (OPENBLAS_NUM_THREADS=1
unless set), as all the methods are serial.

Numba compile time is measured in fresh subprocesses on a small random
staircase: first call with NUMBA_CACHE_DIR set to an empty temp dir (compile),
first call again with that dir now filled (cache load), and a warm call.

Run:  python benchmarks/bench_linear_solve.py [--quick]
Writes benchmarks/results/linear_solve.json.
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # all methods serial, like ours
import numpy as np  # noqa: E402
import scipy  # noqa: E402
import scipy.linalg as sla  # noqa: E402
import scipy.sparse as sp  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402

from relax.staircase import StaircaseLU, Workspace, staircase_to_sparse  # noqa: E402
from rodmodel import RodParameters, rod_mesh, rod_system, solve  # noqa: E402

PARAMS = RodParameters(chi=1000.0, alpha=np.radians(87), l1=2 / 3, G=6.79)
COARSE_NODES = 1000
OUT = Path(__file__).resolve().parent / "results" / "linear_solve.json"


def interleaved_medians(calls, repeats):
    """calls: {name: fn}.  Every repeat runs each fn once, so that all see the
    same machine load; returns the median time and the last result per name."""
    times = {name: [] for name in calls}
    out = {}
    for rep in range(repeats + 1):  # the first round is a warm-up, not timed
        for name, fn in calls.items():
            t0 = time.perf_counter()
            out[name] = fn()
            if rep:
                times[name].append(time.perf_counter() - t0)
    return {name: float(np.median(v)) for name, v in times.items()}, out


def interpolated_state(coarse, mesh):
    """The coarse solution interpolated linearly to `mesh`, segment by segment."""
    Y = np.empty((mesh.nodes, coarse.state.shape[1]))
    for a, b in zip(coarse.mesh.segment_nodes, mesh.segment_nodes):
        for i in range(Y.shape[1]):
            Y[b, i] = np.interp(mesh.s[b], coarse.mesh.s[a], coarse.state[a, i])
    return Y


def band_storage(A, kl, ku):
    """LAPACK band storage ab[ku + i - j, j] = A[i, j] of a sparse matrix."""
    A = A.tocoo()
    keep = (A.row - A.col <= kl) & (A.col - A.row <= ku)
    assert not np.any(A.data[~keep]), "nonzero entry outside the band"
    A = sp.coo_matrix((A.data[keep], (A.row[keep], A.col[keep])), shape=A.shape)
    ab = np.zeros((kl + ku + 1, A.shape[1]))
    ab[ku + A.row - A.col, A.col] = A.data
    return ab


def rel(x, y):
    return float(np.linalg.norm(x - y) / np.linalg.norm(y))


def bench_size(coarse, N, repeats, rng):
    mesh = rod_mesh(PARAMS, N)
    _, Lb, S, T, Rb = rod_system(PARAMS, mesh).linearize(interpolated_state(coarse, mesh),
                                                         PARAMS.as_array())
    n_left, n = Lb.shape
    A = staircase_to_sparse(Lb, S, T, Rb).tocoo()
    size = A.shape[0]
    b = rng.standard_normal(size)
    # band widths: structural pattern (all block entries) and numerically nonzero
    kl, ku = int((A.row - A.col).max()), int((A.col - A.row).max())
    assert (kl, ku) == (n_left + n - 1, 2 * n - 1 - n_left), (kl, ku)
    nz = A.data != 0
    kl_nz, ku_nz = int((A.row - A.col)[nz].max()), int((A.col - A.row)[nz].max())

    ab = band_storage(A, kl, ku)
    ab_nz = band_storage(A, kl_nz, ku_nz)
    Acsc = A.tocsc()
    lu = StaircaseLU(Lb, S, T, Rb)
    npiv = int((lu._piv != np.arange(n)).sum())
    border = {}
    for k in (1, 2):
        B, C, D = (rng.standard_normal(shape) for shape in ((size, k), (k, size), (k, k)))
        border[k] = (B, C, D, rng.standard_normal(size + k))
    ws = Workspace()
    calls = {
        "ours": lambda: StaircaseLU(Lb, S, T, Rb).solve(b),
        # as inside Newton: the factor arrays are reused between iterations
        "ours_workspace": lambda: StaircaseLU(Lb, S, T, Rb, workspace=ws).solve(b),
        "ours_factor": lambda: StaircaseLU(Lb, S, T, Rb),
        "ours_solve": lambda: lu.solve(b),
        "band_build": lambda: band_storage(A, kl, ku),
        "banded": lambda: sla.solve_banded((kl, ku), ab, b, check_finite=False),
        "banded_nonzero": lambda: sla.solve_banded((kl_nz, ku_nz), ab_nz, b, check_finite=False),
        "splu": lambda: spla.splu(Acsc).solve(b),
    }
    for k, (B, C, D, bk) in border.items():
        calls[f"ours_k{k}"] = lambda B=B, C=C, D=D, bk=bk: StaircaseLU(Lb, S, T, Rb, B, C, D).solve(bk)
    t, x = interleaved_medians(calls, repeats)
    x_ours = x["ours"]
    borders = {}
    for k, (B, C, D, bk) in border.items():
        Ak = sp.bmat([[A, B], [C, D]], format="csr")
        borders[k] = dict(time=t[f"ours_k{k}"], ratio_to_k0=t[f"ours_k{k}"] / t["ours"],
                          rel_residual=float(np.linalg.norm(Ak @ x[f"ours_k{k}"] - bk)
                                             / np.linalg.norm(bk)))
    t_ours, t_band, t_band_nz, t_splu = t["ours"], t["banded"], t["banded_nonzero"], t["splu"]
    x_band, x_band_nz, x_splu = x["banded"], x["banded_nonzero"], x["splu"]

    return dict(
        N=N, nodes=mesh.nodes, unknowns=size, repeats=repeats, kl=kl, ku=ku,
        kl_nonzero=kl_nz, ku_nonzero=ku_nz, row_exchanges=npiv, pivot_steps=int(lu._piv.size),
        ours=t_ours, ours_factor=t["ours_factor"], ours_solve=t["ours_solve"], banded=t_band,
        banded_nonzero=t_band_nz, band_build=t["band_build"], splu=t_splu, banded_over_ours=t_band / t_ours,
        banded_nonzero_over_ours=t_band_nz / t_ours, splu_over_ours=t_splu / t_ours,
        ours_us_per_node=1e6 * t_ours / mesh.nodes,
        ours_workspace=t["ours_workspace"],
        ours_workspace_us_per_node=1e6 * t["ours_workspace"] / mesh.nodes,
        banded_over_ours_workspace=t_band / t["ours_workspace"],
        relerr_banded_vs_ours=rel(x_ours, x_band), relerr_splu_vs_ours=rel(x_ours, x_splu),
        relerr_banded_nonzero_vs_ours=rel(x_ours, x_band_nz),
        rel_residual_ours=float(np.linalg.norm(A @ x_ours - b) / np.linalg.norm(b)),
        border_k1=borders[1], border_k2=borders[2],
    )


_COMPILE_PROBE = """
import time
t0 = time.perf_counter()
import numpy as np
from relax.staircase import StaircaseLU
t_import = time.perf_counter() - t0
rng = np.random.default_rng(1)
n, nl, M = 15, 9, 50
args = (rng.standard_normal((nl, n)), rng.standard_normal((M - 1, n, n)),
        rng.standard_normal((M - 1, n, n)), rng.standard_normal((n - nl, n)))
b = rng.standard_normal(n * M)
t0 = time.perf_counter(); StaircaseLU(*args).solve(b); t_first = time.perf_counter() - t0
t0 = time.perf_counter(); StaircaseLU(*args).solve(b); t_warm = time.perf_counter() - t0
print(t_import, t_first, t_warm)
"""


def compile_times(repeats):
    """First-call time with an empty numba cache, with a filled one, and warm."""
    cold, cached, warm = [], [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as d:
            env = dict(os.environ, NUMBA_CACHE_DIR=d)
            for dest in (cold, cached):
                out = subprocess.run([sys.executable, "-c", _COMPILE_PROBE], env=env,
                                     check=True, capture_output=True, text=True).stdout
                _, first, w = map(float, out.split())
                dest.append(first)
                warm.append(w)
    return dict(first_call_empty_cache=float(np.median(cold)),
                first_call_cached=float(np.median(cached)),
                warm_call=float(np.median(warm)), repeats=repeats)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="N up to 1e3, fewer repeats")
    args = ap.parse_args()
    plan = {100: 5, 1000: 3} if args.quick else {100: 21, 1000: 15, 10000: 9, 100000: 3}

    coarse = solve(PARAMS, nodes=COARSE_NODES)
    rng = np.random.default_rng(0)
    rows = [bench_size(coarse, N, reps, rng) for N, reps in plan.items()]
    comp = compile_times(1 if args.quick else 3)

    print(f"rod Jacobian at chi={PARAMS.chi}, state interpolated from {COARSE_NODES} nodes; "
          f"medians (s)")
    print(f"{'N':>7} {'ours':>9} {'banded':>9} {'splu':>9} {'band/ours':>9} "
          f"{'splu/ours':>9} {'us/node':>8}  relerr banded, splu")
    for r in rows:
        print(f"{r['N']:>7} {r['ours']:9.3g} {r['banded']:9.3g} {r['splu']:9.3g} "
              f"{r['banded_over_ours']:9.2f} {r['splu_over_ours']:9.2f} "
              f"{r['ours_us_per_node']:8.2f}  {r['relerr_banded_vs_ours']:.1e}, "
              f"{r['relerr_splu_vs_ours']:.1e}")
    print(f"\n{'N':>7} {'factor':>9} {'solve':>9} {'bandNZ':>9} {'bNZ/ours':>9} "
          f"{'build ab':>9} {'k=1/k=0':>8} {'k=2/k=0':>8}  (bandNZ: kl, ku of nonzeros)")
    for r in rows:
        print(f"{r['N']:>7} {r['ours_factor']:9.3g} {r['ours_solve']:9.3g} "
              f"{r['banded_nonzero']:9.3g} {r['banded_nonzero_over_ours']:9.2f} "
              f"{r['band_build']:9.3g} {r['border_k1']['ratio_to_k0']:8.2f} "
              f"{r['border_k2']['ratio_to_k0']:8.2f}  ({r['kl_nonzero']}, {r['ku_nonzero']})")
    print(f"\n{'N':>7} {'ours+ws':>9} {'band/ours+ws':>12} {'us/node':>8}  (factor arrays "
          f"reused, as in Newton)")
    for r in rows:
        print(f"{r['N']:>7} {r['ours_workspace']:9.3g} {r['banded_over_ours_workspace']:12.2f} "
              f"{r['ours_workspace_us_per_node']:8.2f}")
    r = rows[0]
    print(f"\nband widths kl={r['kl']}, ku={r['ku']} (structural); row exchanges "
          f"{r['row_exchanges']} of {r['pivot_steps']} pivot steps at N={r['N']}")
    print(f"numba: first call {comp['first_call_empty_cache']:.2f} s with an empty cache, "
          f"{comp['first_call_cached']:.3f} s from cache, warm {comp['warm_call'] * 1e3:.2f} ms "
          f"(50 nodes; medians of {comp['repeats']} fresh processes)")

    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(dict(
        matrix=f"rod Jacobian, chi={PARAMS.chi}, alpha=87deg, l1=2/3, G=6.79, state "
               f"interpolated from the converged {COARSE_NODES}-node solution",
        machine=dict(python=platform.python_version(), cpus=os.cpu_count(),
                     numpy=np.__version__, scipy=scipy.__version__),
        quick=args.quick, sizes=rows, numba_compile=comp), indent=1))
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
