"""Linear stability of a steady state, from the rod's own dynamics.

A trace labels its points stable or unstable by counting folds from the
rest state (`continuation.Branch`): a saddle-node moves one eigenvalue
through zero, but two folds may as well leave two unstable eigenvalues as
none.  This module decides without counting.  Away from steady state the
drag acts on the rod's velocities in the lab frame: on z x r + dr/dt (r
in the frame turning with the motor), and the spin drag on the spin about
d3, d3.z + d2.dd1/dt (d1 turns at w x d1, and d2.(w x d1) = w.d3).  So
MODEL.md's balances become

    F' = chi [rho d3 (d3.u) + u - d3 (d3.u)] - G zhat,   u = zhat x r + dr/dt,
    M' = -d3 x F + chi kappa_r d3 (d3.zhat + d2.dd1/dt),

and every other equation stays as it is (no inertia; with kappa_r = 0 the
twist has no drag, so it follows the shape at once).  Time is in units of
1/omega, as in the steady velocity zhat x r, so the rates are in units of
the motor's rate (the frame's turn is the +-i of the straight rod).  On the box scheme
that adds -h chi Xi(d3_mid) (dr/dt_j + dr/dt_{j+1}) / 2 to the force rows
of interval j, and -h chi kappa_r d3_mid d2_mid . (dd1/dt_j +
dd1/dt_{j+1}) / 2 to its moment rows: a matrix C, and a perturbation
e^(lambda t) v of a steady state Y solves (J + lambda C) v = 0 with J the
Jacobian of the steady equations.  C is singular (only r, and with spin
drag d1, have rates), so the finite lambda are found as nu = -1/lambda,
the eigenvalues of J^-1 C (zero for the constraint directions); lambda < 0
in real part for all of them is stability.  Dense linear algebra on the
rates (C = U W^T, and the nonzero eigenvalues of J^-1 U W^T are those of
W^T J^-1 U): meant for meshes of up to a few hundred nodes.
"""
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from relax import newton
from relax.problem import nodes_at
from relax.staircase import staircase_to_sparse

from ._blas import serial_blas
from .model import ROD, rod_mesh, rod_system
from .solve import ORDERS

# |nu| below this, relative to the largest, is a constraint direction (nu = 0
# to round-off) or a mode so stiff that its sign is round-off too
NU_FLOOR = 1e-11


def resolved_rate(params, h):
    """The fastest rate a mesh of smallest interval h resolves: a bend or
    twist of wavelength 2h relaxes at (pi/h)^4 / chi or Gamma (pi/h)^2 /
    (chi kappa_r).  Beyond that the box scheme has rates that belong to no
    rod: it drags each interval at the mean of its end nodes' rates, so a
    rate that alternates from node to node is hardly dragged, and such
    modes come out as fast as 1e5 times this with either sign (the paper
    rod with kappa_r = 2.3e-4 on 42 nodes: +5e10 on the extended branch,
    6e5 times the bound, where the resolved rates are all stable)."""
    k = np.pi / h
    out = k ** 4 / params.chi
    if params.kappa_r != 0.0:
        out += params.Gamma * k * k / (params.chi * params.kappa_r)
    return out


def rate_factors(params, mesh, Y):
    """C = U W^T, C the derivative of the box residual with respect to the
    rates dr/dt (and, with spin drag, dd1/dt) at the nodes (in the
    staircase's row and column order): per interval, U's columns pick its
    three force rows (and, with spin drag, the direction d3 of its moment
    rows), and W^T's rows hold the drag on the rates of its two nodes.
    Sparse: U (N, r) CSC and W^T (r, N) CSR, r = 3 or 4 per interval."""
    n, M, nl = Y.shape[1], mesh.nodes, ROD.n_left
    h = nodes_at(ROD, mesh, params.as_array())[1]
    ur, uc, uv, wr, wc, wv = [], [], [], [], [], []
    k = 0
    for j in range(M - 1):
        if h[j] == 0.0:  # a doubled node: no drag across it
            continue
        t = 0.5 * (Y[j, 3:6] + Y[j + 1, 3:6])
        c = -0.5 * h[j] * params.chi
        Xi = c * (np.eye(3) + (params.rho - 1.0) * np.outer(t, t))
        for a in range(3):
            ur.append(nl + n * j + 9 + a)
            uc.append(k + a)
            uv.append(1.0)
            for node in (j, j + 1):
                wr += [k + a] * 3
                wc += range(n * node, n * node + 3)
                wv += list(Xi[a])
        k += 3
        if params.kappa_r != 0.0:
            # the spin drag acts on the lab-frame spin about d3, d3.zhat +
            # d2.dd1/dt (d1 turns at w x d1, and d2.(w x d1) = w.d3)
            d2 = np.cross(t, 0.5 * (Y[j, 6:9] + Y[j + 1, 6:9]))
            ur += range(nl + n * j + 12, nl + n * j + 15)
            uc += [k] * 3
            uv += list(t)
            for node in (j, j + 1):
                wr += [k] * 3
                wc += range(n * node + 6, n * node + 9)
                wv += list(c * params.kappa_r * d2)
            k += 1
    N = n * M
    return (sp.csc_matrix((uv, (ur, uc)), shape=(N, k)),
            sp.csr_matrix((wv, (wr, wc)), shape=(k, N)))


def rate_matrix(params, mesh, Y):
    """C = U W^T of `rate_factors`, dense."""
    U, Wt = rate_factors(params, mesh, Y)
    return (U @ Wt).toarray()


# the rates are dense linear algebra on 15 unknowns per node: a state on
# a finer mesh is interpolated onto this many first (`growth_rates_of`,
# `trace_stability`)
STABILITY_NODES = 200


def _stability_mesh(params, mesh):
    """`mesh`, or the rod's mesh of STABILITY_NODES where `mesh` is finer."""
    return mesh if mesh.nodes <= STABILITY_NODES else rod_mesh(params, STABILITY_NODES)


def count_unstable(lam):
    """How many of the growth rates `lam` have a positive real part."""
    return int(np.sum(lam.real > 0.0))


def check_stability_parameters(params, chi_name="chi"):
    """ValueError unless the dynamics of `growth_rates` cover the rod."""
    if params.chi <= 0.0:
        raise ValueError(f"{chi_name} = {params.chi!r} is out of range for the stability "
                         f"check: allowed chi > 0 (at chi = 0 there is no drag and no "
                         f"dynamics)")


# the count of unstable modes, and the leading rate to this (relative), on
# the mesh and on the halved one, or `growth_rates_of(check=True)` warns
RATES_CHECK_RTOL = 0.1
# the leading rates `growth_rates_of` makes of the states' scheme's order
# (`rates.refine`), the ones `twirl solve --stability` prints
SHOWN_RATES = 4


def growth_rates_of(sol, check=False):
    """`growth_rates` of a `rodmodel.solve.Solution`, on its mesh, or on
    STABILITY_NODES by interpolation where it is finer; and that mesh's
    number of nodes.  With `check`, the state is carried by Newton onto
    that mesh with every interval halved and the rates made there too: a
    different count, or a leading rate off by more than RATES_CHECK_RTOL,
    is a warning that the mesh does not resolve the rod's dynamics (with
    strong spin drag and a soft twist, kappa_r 1, Gamma 0.2, rho 3 at chi
    100: 11 unstable modes on 42 nodes, 8 on 82, rates of 1e4 to 2e6 that
    belong to no rod)."""
    on = _stability_mesh(sol.params, sol.mesh)
    Y = sol.state if on is sol.mesh else sol.mesh.transfer(sol.state, on)
    lam = growth_rates(sol.params, on, Y, sol.scheme, SHOWN_RATES)
    if check:
        _check_on_halved(sol, on, Y, lam)
    return lam, on.nodes


def _check_on_halved(sol, on, Y, lam):
    import warnings
    fine = on.refined(2)
    try:
        c2, lam2, _ = _count_at(chi_path(sol.params, sol.scheme), fine, sol.params.chi,
                                _carried_to(sol.params, sol.scheme, on, Y, fine), fine)
    except _NotFound as e:
        warnings.warn(f"the stability check on the halved mesh could not be made: {e}",
                      RuntimeWarning, stacklevel=3)
        return
    c1 = count_unstable(lam)
    none = complex(np.nan, np.nan)
    lead1, lead2 = (lam[0] if len(lam) else none), (lam2[0] if len(lam2) else none)
    if _disagree(c1, lead1, c2, lam2):
        warnings.warn(f"the mesh ({on.nodes} nodes) does not resolve the rod's dynamics: "
                      f"{c1} unstable modes there and {c2} on {fine.nodes} nodes, leading "
                      f"rate {lead1:.4g} and {lead2:.4g} ({_more_nodes(on is not sol.mesh, on.nodes)})",
                      RuntimeWarning, stacklevel=3)


def _more_nodes(carried, nodes):
    """What to do about rates a mesh of `nodes` does not resolve: more
    nodes, unless the states were `carried` onto it from a finer mesh (more
    than STABILITY_NODES), where more nodes would not change them."""
    return ("ask for more --nodes" if not carried else
            f"its rates are made on at most {nodes} nodes, so more --nodes cannot help")


def growth_rates(params, mesh, Y, scheme="box", leading=0, converged=False):
    """The finite lambda of the steady state Y (on `mesh`) at `params`
    that the mesh resolves (`resolved_rate`), largest real part first.

    J and C are those of the box scheme at its own steady state nearest Y
    (`box_equilibrium`): a second-order approximation of the rod's
    linearization (the clamped straight rod's slowest rate,
    -beta_1^4 / chi with beta_1 = 1.8751, comes out 4e-4 high on 40 nodes,
    1e-4 on 80; with spin drag, the twist's slowest, -Gamma (pi/2)^2 /
    (chi kappa_r), 2.8e-4 high on 40).  With a Gauss `scheme` (that of the
    states), those that matter (`rates.targets`: the leading rate, the
    complex pairs and the real rate near the axis; with `leading`, the
    first that many) are then that scheme's own, of its order
    2s (`rates.refine`; the paper rod's whirl at chi 3000 on 42 nodes:
    0.11463 by the box scheme, 0.1149908034 by gauss3, 3e-9 off), and so
    are the count's signs (`converged`: Y is that scheme's steady state on
    `mesh` already).  A lambda closer to 0 than the error of its
    scheme, within about h^2 (box) or h^2s of a fold, may have either
    sign."""
    check_stability_parameters(params)
    if np.iscomplexobj(Y) or not np.all(np.isfinite(Y)):
        raise ValueError("Y must be real and finite (a converged steady state)")
    Y = np.asarray(Y, dtype=float)
    if Y.shape != (mesh.nodes, ROD.n):
        raise ValueError(f"Y has shape {Y.shape}: allowed ({mesh.nodes}, {ROD.n}), one row "
                         f"of the {ROD.n} unknowns per node of the mesh")
    if scheme not in ORDERS:
        raise ValueError(f"scheme = {scheme!r} is not one of {tuple(ORDERS)}")
    if scheme == "box":
        return _box_rates(params, mesh, box_equilibrium(params, mesh, Y))
    # (where the box scheme has no steady state near Y, the scheme's own
    # rates, all of them: `rates.refine`)
    Yb = box_equilibrium(params, mesh, Y, fallback=False)
    lam = _box_rates(params, mesh, Yb) if Yb is not None else None
    from .rates import refine
    try:
        return _resolved(params, mesh, refine(params, mesh, Y, scheme, lam, leading, converged))
    except RuntimeError as e:
        import warnings
        if lam is None:
            warnings.warn(f"neither the box scheme nor {scheme} has a steady state near this "
                          f"one on {mesh.nodes} nodes ({e}): its rates are the box scheme's "
                          f"at the state itself, less accurately", RuntimeWarning, stacklevel=2)
            return _box_rates(params, mesh, Y)
        warnings.warn(f"the growth rates stay the box scheme's (second order): {e}",
                      RuntimeWarning, stacklevel=2)
        return lam


def _box_rates(params, mesh, Y):
    """The box scheme's rates at Y (`growth_rates`)."""
    _, Lb, S, T, Rb = rod_system(params, mesh, "box").linearize(Y, params.as_array())
    J = staircase_to_sparse(Lb, S, T, Rb).tocsc()
    U, Wt = rate_factors(params, mesh, Y)
    # the nonzero eigenvalues of J^-1 U W^T are those of W^T J^-1 U, a
    # matrix of the rates' size (r = 3 or 4 per interval, not 15 per node):
    # the same nu to 1e-12, 4x (42 nodes) to 9x (202) faster
    with serial_blas():
        nu = np.linalg.eigvals(Wt @ splu(J).solve(U.toarray()))
    nu = nu[np.abs(nu) > NU_FLOOR * np.abs(nu).max()]
    return _resolved(params, mesh, -1.0 / nu)


def _resolved(params, mesh, lam):
    """The rates `lam` the mesh resolves (`resolved_rate`), largest real
    part first."""
    h = nodes_at(ROD, mesh, params.as_array())[1]
    lam = lam[np.abs(lam) <= resolved_rate(params, h[h > 0].min())]
    # (of a pair, the rate of positive imaginary part first: the order of
    # equal real parts is otherwise round-off's, and a check that compared
    # the leading rates of two meshes saw -200i against +202i)
    return lam[np.lexsort((-lam.imag, -lam.real))]


def box_equilibrium(params, mesh, Y, fallback=True):
    """The box scheme's steady state on `mesh` nearest Y (Newton from Y):
    the rates are the box scheme's own linearization, and at a state of
    another scheme its residual is not zero.  There its Jacobian made the
    rates of a soft, twisted rod (chi 1762, alpha 74.18, l1 0.41, G 28.7,
    Gamma 0.195, rho 1.23, gauss3 on 42 nodes) 0.0052 +- 0.885i, where its
    own equilibrium gives 0.0335 and finer meshes converge to 0.032 (test
    campaign 6).  Y itself where Newton does not converge (a RuntimeWarning;
    near a fold the box scheme's may lie on the other side, and with a soft
    twist, Gamma 0.1, the box and gauss3 states differ by a turn about z
    that Newton cannot carry: campaign 7); without `fallback`, None there
    and no warning (Gauss states then get their scheme's own rates)."""
    res = newton(rod_system(params, mesh, "box"), Y, params.as_array())
    if res.converged:
        return res.y
    if not fallback:
        return None
    import warnings
    warnings.warn(f"the box scheme, whose rates these are, has no steady state near this one "
                  f"on {mesh.nodes} nodes ({res.message}: within about h^2 of a fold its own "
                  f"fold lies elsewhere, and with a soft twist its state can be turned far "
                  f"from another scheme's): its rates are made at the state itself, less "
                  f"accurately (Gauss states and their scheme, growth_rates(..., scheme), "
                  f"have rates of their own)", RuntimeWarning, stacklevel=3)
    return Y


def unstable_modes(params, mesh, Y):
    """How many lambda have a positive real part (0: linearly stable)."""
    return count_unstable(growth_rates(params, mesh, Y))


def along(params, mesh, path, index, states, values, progress=None, check=False, turns=()):
    """`growth_rates` at the states of points `index` of a branch of the
    rod `params` on `mesh` (carried onto STABILITY_NODES where it is
    finer), whose parameter (`path`) has `values` at every point: a dict of
    arrays `index`, `unstable_modes` and `growth_rate` (the rate of largest
    real part, complex), `nodes` and `carried` (whether the states were
    carried onto a coarser mesh).  `progress()` is called before each state
    (it may raise to stop).  With `check`, also `check` (`check_runs`): the
    counts made again on the halved mesh, once per run of equal counts
    (`turns`: the points the branch's folds follow, where the check does
    not look)."""
    on = _stability_mesh(params, mesh)
    count, lead = [], []
    for i, Y in zip(index, states):
        if progress is not None:
            progress()
        Y = Y if on is mesh else mesh.transfer(Y, on)
        # (a branch's own states: the scheme's steady states on its mesh)
        lam = growth_rates(path.at(values[i]), on, Y, path.scheme, converged=on is mesh)
        count.append(count_unstable(lam))
        lead.append(lam[0])
    out = dict(index=np.array(index, dtype=np.int64),
               unstable_modes=np.array(count, dtype=np.int64),
               growth_rate=np.array(lead, dtype=complex), nodes=on.nodes,
               carried=on is not mesh)
    if check:
        out["check"] = check_runs(mesh, on, path, out, states, values, progress, turns)
    return out


def _turn_between(turns, i, j):
    """Whether a fold after one of the points `turns` lies between the
    branch's points i and j (i < j): between two consecutive points the
    stored values are in order either side of it (the paper rod with
    kappa_r 1e-3: chi 2068.67 and 2063.54 across its fold at 2063.50,
    where a Hopf point was reported; campaign 7)."""
    return any(i <= t < j for t in turns)


def _checkable(counts, index, values, turns=()):
    """Per run of equal counts, the stored point nearest its middle whose
    neighbours (where the branch has them) have its count and no turn of
    the parameter `values` between them (at a run's ends the count changes
    with the mesh as the crossing moves, and at a fold the state at a fixed
    parameter does); and the number of runs with no such point."""
    out, short, start, last = [], 0, 0, len(counts) - 1
    v = np.asarray(values, dtype=float)
    for k in range(1, len(counts) + 1):
        if k < len(counts) and counts[k] == counts[start]:
            continue
        # (the run is start .. k-1; a branch's first and last points are
        # its ends, not crossings)
        ok = [m for m in range(start, k)
              if (m > start or m == 0) and (m < k - 1 or m == last)
              and _monotone(v[index[max(m - 1, 0)]:index[min(m + 1, last)] + 1])
              and not _turn_between(turns, index[max(m - 1, 0)], index[min(m + 1, last)])]
        if ok:
            out.append(min(ok, key=lambda m: abs(2 * m - (start + k - 1))))
        else:
            short += 1
        start = k
    return out, short


def _monotone(v):
    d = np.diff(v)  # (one value: True)
    return bool(np.all(d > 0) or np.all(d < 0))


def check_runs(mesh, on, path, st, states, values, progress=None, turns=()):
    """The counts of `along` made again, as `growth_rates_of(check=True)`
    does for one state, at one point inside every run of equal counts
    (`_checkable`): its state carried by Newton onto `on` with every
    interval halved and the rates made there (`_rates_at`).  A dict of arrays
    `index` (the points checked), `unstable_modes_halved` (-1 where Newton
    failed there) and `growth_rate_halved`, `nodes` (of the halved mesh),
    `unresolved`, the positions among them whose count differs, or whose
    leading rate is off by more than RATES_CHECK_RTOL (`check_warning` says
    it in words), and `runs_unchecked`, the runs too short to check."""
    fine = on.refined(2)
    pos, short = _checkable(st["unstable_modes"], st["index"], values, turns)
    count, lead, bad = [], [], []
    for k, m in enumerate(pos):
        if progress is not None:
            progress()
        try:
            lam = _count_at(path, fine, values[st["index"][m]],
                            _carried_to(path.at(values[st["index"][m]]), path.scheme,
                                        mesh, states[m], fine), fine)[1]
        except _NotFound:
            count.append(-1)
            lead.append(complex(np.nan, np.nan))
            bad.append(k)
            continue
        count.append(count_unstable(lam))
        lead.append(lam[0] if len(lam) else complex(np.nan, np.nan))
        if _disagree(st["unstable_modes"][m], st["growth_rate"][m], count[-1], lam):
            bad.append(k)
    return dict(index=st["index"][pos], unstable_modes_halved=np.array(count, dtype=np.int64),
                growth_rate_halved=np.array(lead, dtype=complex), nodes=fine.nodes,
                unresolved=np.array(bad, dtype=np.int64), runs_unchecked=short)


def _disagree(c1, lead1, c2, lam2):
    """Whether a count c1 and leading rate lead1 differ from the count c2
    and rates lam2 on the halved mesh: the counts, or the real or the
    imaginary part by more than RATES_CHECK_RTOL of itself (or of a
    hundredth of |lambda|, where it is smaller).  Parts apart: compared as
    one number, the frame's turn (+-i) hid a growth rate 5x off (0.0052 and
    0.0268 passed as 2.5 % of 0.89)."""
    if c1 != c2:
        return True
    if not len(lam2):
        return False
    l2 = lam2[0]
    floor = 0.01 * abs(l2)
    # (|Im|: either rate of a pair may lead)
    return bool(abs(lead1.real - l2.real) > RATES_CHECK_RTOL * max(abs(l2.real), floor)
                or abs(abs(lead1.imag) - abs(l2.imag)) > RATES_CHECK_RTOL * max(abs(l2.imag),
                                                                                floor))


def check_warning(st, what, name, values, unit=""):
    """The warning for a `check_runs` that found unresolved points (None
    where it found none): `what` the branch or sweep, `name` its parameter
    and `values` its value at every point of the branch.  Points where
    Newton failed on the halved mesh are named apart, as checks not made."""
    ck = st.get("check")
    if ck is None or not len(ck["unresolved"]):
        return None
    parts, failed = [], []
    for k in ck["unresolved"]:
        m = int(np.searchsorted(st["index"], ck["index"][k]))
        c2 = int(ck["unstable_modes_halved"][k])
        v = f"{name} = {float(values[int(ck['index'][k])]):.6g}{unit}"
        if c2 < 0:
            failed.append(v)
        else:
            parts.append(f"at {v} {int(st['unstable_modes'][m])} unstable modes and {c2}, "
                         f"leading rate {complex(st['growth_rate'][m]):.4g} and "
                         f"{complex(ck['growth_rate_halved'][k]):.4g}")
    # (a Newton that fails from the state carried onto the halved mesh
    # leaves the check unmade: it says nothing of the rates themselves)
    out = []
    if parts:
        out.append(f"the mesh ({st['nodes']} nodes) does not resolve the rod's dynamics along "
                   f"{what}: on it and on {ck['nodes']} nodes " + "; ".join(parts) +
                   f" ({_more_nodes(st['carried'], st['nodes'])})")
    if failed:
        out.append(f"the stability check on the halved mesh ({ck['nodes']} nodes) could not be "
                   f"made along {what} at " + ", ".join(failed) +
                   ": Newton from the state carried there failed")
    return "; and ".join(out)


def trace_stability(result, progress=None):
    """`along` every branch of a `trace` result, at its stored states
    (first, last and every `profile_stride`-th point): sets each branch's
    `stability`, with `hopf` the located Hopf points (`hopf_points`) and
    `check` the counts made again on the halved mesh (`check_runs`), a
    RuntimeWarning where they differ (`check_warning`)."""
    import warnings
    check_stability_parameters(result.params.replace(chi=result.chi_max))
    path = chi_path(result.params, result.scheme)
    for rb in result.branches:
        b = rb.branch
        turns = [f.after_point for f in b.folds]
        rb.stability = along(result.params, result.mesh, path, b.state_index, b.states,
                             b.value, progress, check=True, turns=turns)
        rb.stability["hopf"] = hopf_along(path, result.mesh, rb.stability, b.value, b.states,
                                          progress, turns)
        w = check_warning(rb.stability, f"branch {rb.name}", "chi", b.value)
        if w is not None:
            warnings.warn(w, RuntimeWarning, stacklevel=2)


# a Hopf point is bracketed in chi to this (relative): each trial
# is a Newton solve and a set of rates, some 20 ms on 42 nodes
HOPF_RTOL = 1e-9
# |Im lambda| above this is a complex pair (the real ones come out with
# exactly zero imaginary part)
COMPLEX_MIN = 1e-8


@dataclass(frozen=True)
class Path:
    """The parameter along a branch: ``at(v)`` the rod at value v, its
    states solved with `scheme`; `name` the parameter's (messages and the
    keys of `hopf_along`), v kept within (lo, hi)."""
    at: object
    scheme: str
    name: str = "chi"
    lo: float = 0.0
    hi: float = math.inf
    degrees: bool = False  # (v in radians, shown in degrees)

    def show(self, v):
        """`name = v` for messages."""
        return (f"{self.name} = {math.degrees(v):.8g} deg" if self.degrees else
                f"{self.name} = {v:.8g}")


def chi_path(params, scheme):
    """The `Path` of a branch in chi of the rod `params`."""
    return Path(lambda v: params.replace(chi=v), scheme)


def hopf_along(path, mesh, st, values, states, progress=None, turns=()):
    """Where a complex pair of growth rates crosses the imaginary axis
    between two consecutive stored points of a branch on `mesh` whose
    parameter (`path`) has `values` at every point, `st` its `along` and
    `states` the stored ones: where the count of unstable modes changes by
    two and the parameter does not turn between them (no fold: the
    stored values in order, and no fold after one of the points `turns`,
    `_turn_between`).  Located
    by regula falsi on the real part of the pair (`_bisect`), each trial
    solved by Newton from the weighted mean of the states at the bracket's
    ends.  A list of dicts: `<name>` (of `path`), `frequency` (|Im lambda|
    of the pair there), `after_point` (the stored point before it),
    `unstable_modes` (the counts on either side), and
    `<name>_error_estimate`: the point located again on the mesh with
    every interval halved, from its state there (`_located_near`), and the
    error |v_N - v_2N| 2^p / (2^p - 1), p the order of the rates (that of
    the states' scheme, `rates.refine`: 2s for s Gauss stages; the box
    scheme's 2, with `<name>_richardson`, v_2N + (v_2N - v_N) / 3,
    beside it).  `error` says what failed, where something did.  The
    paper rod's whirl ends at chi 7603.6785 on 42 nodes with gauss3 states
    (estimated error 4e-4); with box rates it was 7702.3 on 42 nodes and
    7628.0 on 82 (Richardson 7603.0): a pair that crosses slowly moves its
    crossing by percents at second order."""
    from .solve import halved_mesh_estimate
    on = _stability_mesh(path.at(values[0]), mesh)
    v = np.asarray(values, dtype=float)
    key = path.name
    out = []
    idx, cnt = st["index"], st["unstable_modes"]
    for k in range(len(idx) - 1):
        i, j = int(idx[k]), int(idx[k + 1])
        if abs(int(cnt[k + 1]) - int(cnt[k])) != 2 or not _monotone(v[i:j + 1]) \
                or _turn_between(turns, i, j):
            continue
        found = dict(after_point=i, unstable_modes=(int(cnt[k]), int(cnt[k + 1])))
        try:
            x, Y, pair = _bisect(path, mesh, on, int(cnt[k]), (v[i], states[k]),
                                 (v[j], states[k + 1]), progress, c_hi=int(cnt[k + 1]))
            found[key] = x
            found["frequency"] = float(abs(pair.imag)) if pair is not None else float("nan")
            found["state"] = Y  # (for a Hopf curve through it: not written to files)
            # halved: the mesh of the rates (on a mesh finer than
            # STABILITY_NODES both would be carried onto the same one)
            fine = on.refined(2)
            x2 = _located_near(path, fine, int(cnt[k]), v[i], x,
                               _carried_to(path.at(x), path.scheme, mesh, Y, fine),
                               pair, progress)
            # (the crossing pair is a target of `rates.refine`: of the
            # states' scheme's order)
            err, rich = halved_mesh_estimate(dict(v=x), dict(v=x2), path.scheme)
            found[f"{key}_error_estimate"] = err["v"]
            if rich is not None:
                found[f"{key}_richardson"] = rich["v"]
        except _NotFound as e:
            found.setdefault(key, float("nan"))
            found.setdefault("frequency", float("nan"))
            found["error"] = str(e)
        out.append(found)
    return out


class _NotFound(RuntimeError):
    pass


def _rates_at(p, scheme, mesh, guess, on, where):
    """(rates, state) of the steady state of the rod `p` through `guess`,
    solved by Newton (`scheme`) on `mesh` and its rates made on `on` (the
    mesh itself, or STABILITY_NODES a finer one is carried onto); _NotFound
    naming `where` if Newton fails."""
    Y = _solved(p, scheme, mesh, guess, where)
    Yon = Y if on is mesh else mesh.transfer(Y, on)
    return growth_rates(p, on, Yon, scheme, converged=on is mesh), Y


def _carried_to(p, scheme, mesh, Y, fine):
    """The state Y of the rod `p` on `mesh` as a guess on `fine`: the steady
    state there by Newton from the scheme's interpolant or the linear one
    (`solve_carried`), or the linear one where neither converges (Newton
    from it then fails again, and says where)."""
    from .solve import solve_carried
    r = solve_carried(p, mesh, Y, scheme, fine)
    return r.y if r.converged else mesh.transfer(Y, fine)


def _solved(p, scheme, mesh, guess, where):
    from .solve import solve_at
    res = solve_at(p, mesh, guess, scheme)
    if not res.converged:
        raise _NotFound(f"Newton at {where} on {mesh.nodes} nodes: {res.message}")
    return res.y


def _pair_at(p, scheme, mesh, guess, on, ref, where):
    """(rate, state): the steady state as `_rates_at` solves it, and its
    rate nearest `ref` (`rates.rate_near`: one LU where all the rates are
    the box scheme's spectrum and an LU per leading rate; all of them
    where inverse iteration does not settle)."""
    from .rates import rate_near
    Y = _solved(p, scheme, mesh, guess, where)
    Yon = Y if on is mesh else mesh.transfer(Y, on)
    try:
        x = rate_near(p, on, Yon, scheme, ref, converged=on is mesh)
    except RuntimeError as e:
        raise _NotFound(f"the rates at {where} on {on.nodes} nodes: {e}") from None
    if x is None:
        lam = growth_rates(p, on, Yon, scheme, converged=on is mesh)
        if not len(lam):
            raise _NotFound(f"no rates at {where} on {on.nodes} nodes")
        x = complex(lam[np.argmin(np.abs(lam - ref))])
    return x, Y


def _count_at(path, mesh, x, guess, on):
    """(count, rates, state) of the branch through `guess` at the value x
    of `path` (`_rates_at`)."""
    lam, Y = _rates_at(path.at(x), path.scheme, mesh, guess, on, path.show(x))
    return count_unstable(lam), lam, Y


def _nearest_pair(lam):
    """The rate of a complex pair nearest the imaginary axis (None if none)."""
    pairs = lam[np.abs(lam.imag) > COMPLEX_MIN]
    return complex(pairs[np.argmin(np.abs(pairs.real))]) if len(pairs) else None


def _upper(x):
    return complex(x.real, abs(x.imag))


def _crossing_pairs(lam_a, lam_z, a_fewer):
    """(pa, pz), each the rate with Im > 0, or None: the pair that crosses
    the axis between the rates `lam_a` at one end of a bracket (the end
    with fewer unstable modes if `a_fewer`) and `lam_z` at the other.  Of
    the stable pairs at the end with fewer and the unstable ones at the
    other, the two nearest each other, as a pair moves continuously: the
    stable pair nearest the axis may be another, stable at both ends (the
    paper rod's -0.0047 +- 0.9965i at chi 6880, where the whirl's is
    0.0128 +- 0.7354i; with spin drag 2.3e-4, -0.0051 +- 0.9951i at chi
    5952 where the whirl's is -0.0080 +- 0.7025i: a trial's reference
    interpolated between the two lay where neither was nearest, and 35
    of the trace's 75 trials made all the rates instead)."""
    def side(lam, stable):
        up = lam[lam.imag > COMPLEX_MIN]
        return up[up.real <= 0.0] if stable else up[up.real > 0.0]
    A, Z = side(lam_a, a_fewer), side(lam_z, not a_fewer)
    if not len(A) or not len(Z):
        return None, None
    i, j = np.unravel_index(np.argmin(np.abs(A[:, None] - Z[None, :])), (len(A), len(Z)))
    return complex(A[i]), complex(Z[j])


def _bisect(path, mesh, on, c_lo, lo, hi, progress, c_hi):
    """Between (value, state) brackets `lo` (count c_lo) and `hi` (count
    c_hi): (value, state, rate of the pair) where the pair crossing
    (`_crossing_pairs`) crosses the axis.  Regula falsi
    (Illinois: the end kept twice has its value halved) on its real part,
    the pair followed from the bracket's ends by inverse iteration
    (`_pair_at`; one LU a trial, where all the rates took the box
    spectrum and an LU per leading rate).  The counts at the final
    bracket's ends are made again; where they are not c_lo and c_hi, or
    the ends have no such pair, or it is lost (it turns real), bracketing
    on the count (`_bisect_count`)."""
    (a, Ya), (z, Yz) = lo, hi
    pa, pz = _crossing_pairs(_count_at(path, mesh, a, Ya, on)[1],
                             _count_at(path, mesh, z, Yz, on)[1], c_lo < c_hi)
    if pa is None or pz is None:
        return _by_count(path, mesh, on, c_lo, lo, hi, progress)
    ga, gz = pa.real, pz.real
    Y, lam, kept = Ya, pa, 0
    while abs(z - a) > HOPF_RTOL * abs(a):
        if progress is not None:
            progress()
        w = _falsi_weight(a, z, ga, gz)
        x = a + w * (z - a)
        lam, Y = _pair_at(path.at(x), path.scheme, mesh, (1.0 - w) * Ya + w * Yz, on,
                          (1.0 - w) * pa + w * pz, path.show(x))
        if lam.imag <= COMPLEX_MIN:
            return _by_count(path, mesh, on, c_lo, lo, hi, progress)
        g = lam.real
        to_lo = (g <= 0.0) == (ga <= 0.0)
        kept, halve = _illinois(kept, to_lo)
        if to_lo:
            a, Ya, pa, ga = x, Y, lam, g
            gz = 0.5 * gz if halve else gz
        else:
            z, Yz, pz, gz = x, Y, lam, g
            ga = 0.5 * ga if halve else ga
    if (_count_at(path, mesh, a, Ya, on)[0], _count_at(path, mesh, z, Yz, on)[0]) != \
            (c_lo, c_hi):
        return _by_count(path, mesh, on, c_lo, lo, hi, progress)
    return 0.5 * (a + z), Y, lam


def _falsi_weight(a, z, ga, gz):
    """Where in the bracket (a, z) the next trial goes, as a share of it:
    regula falsi on the values ga, gz at its ends where they are known and
    of opposite signs, else the midpoint (and within a few tolerances of
    an end, where the interpolation no longer pays and its clamp to them
    would stall the bracket)."""
    tol = HOPF_RTOL * abs(a) / abs(z - a)
    if ga is not None and gz is not None and ga * gz < 0.0 and tol < 0.1:
        return min(max(ga / (ga - gz), tol), 1.0 - tol)
    return 0.5


def _illinois(kept, to_lo):
    """(kept, halve): Illinois' count of the moves of one end in a row
    (positive: the lo end), after a move of the lo end (`to_lo`) or the
    hi end, and whether the value at the other end is to be halved (it
    was kept twice)."""
    if to_lo:
        return max(kept, 0) + 1, kept > 0
    return min(kept, 0) - 1, kept < 0


def _by_count(path, mesh, on, c_lo, lo, hi, progress):
    x, Y, lam = _bisect_count(path, mesh, on, c_lo, lo, hi, progress)
    return x, Y, _nearest_pair(lam)


def _secant_near(path, mesh, x, Y, pair, progress):
    """The crossing of the pair near `pair` on another mesh, from the state
    Y near it at the value x: secant on its real part, followed by inverse
    iteration (`_pair_at`), within 15 % of x and the bounds of `path`;
    None where it leaves them or the pair is lost."""
    ref = _upper(pair)
    where = "the crossing on the halved mesh"
    lam0, Y = _pair_at(path.at(x), path.scheme, mesh, Y, mesh, ref, where)
    x0, g0 = x, lam0.real
    x1 = x * (1.0 + 1e-4)
    for _ in range(12):
        if progress is not None:
            progress()
        if not (path.lo < x1 < path.hi and abs(x1 - x) <= 0.15 * abs(x)):
            return None
        lam1, Y = _pair_at(path.at(x1), path.scheme, mesh, Y, mesh, lam0, where)
        if lam1.imag <= COMPLEX_MIN:
            return None
        g1 = lam1.real
        if abs(x1 - x0) <= HOPF_RTOL * abs(x1) or g1 == 0.0:
            return x1
        if g1 == g0:
            return None
        x0, g0, x1, lam0 = x1, g1, x1 - g1 * (x1 - x0) / (g1 - g0), lam1
    return None


def _bisect_count(path, mesh, on, c_lo, lo, hi, progress):
    """Bracketing on the count (`_count_at` on mesh, rates on `on`) between
    (value, state) brackets `lo` (count c_lo) and `hi`: (value, state,
    rates) at the end.  Each trial is a bisection until the real part of
    the pair nearest the axis is known at both ends with opposite signs,
    then regula falsi on it (Illinois: the end kept twice has its value
    halved), some 8 trials where bisection took 27; the count alone moves
    the bracket either way, so a trial from the wrong pair only slows it."""
    (a, Ya), (z, Yz) = lo, hi
    ga = gz = None
    lam, Y, kept = None, Ya, 0
    while abs(z - a) > HOPF_RTOL * abs(a):
        if progress is not None:
            progress()
        w = _falsi_weight(a, z, ga, gz)
        x = a + w * (z - a)
        c, lam, Y = _count_at(path, mesh, x, (1.0 - w) * Ya + w * Yz, on)
        pair = _nearest_pair(lam)
        g = None if pair is None else pair.real
        kept, halve = _illinois(kept, c == c_lo)
        if c == c_lo:
            a, Ya, ga = x, Y, g
            gz = 0.5 * gz if halve and gz is not None else gz
        else:
            z, Yz, gz = x, Y, g
            ga = 0.5 * ga if halve and ga is not None else ga
    if lam is None:
        lam = _count_at(path, mesh, 0.5 * (a + z), 0.5 * (Ya + Yz), on)[1]
    return 0.5 * (a + z), Y, lam


def _bisect_near(path, mesh, c_lo, toward_lo, x, Y, progress):
    """The crossing on another mesh (solved and its rates made there),
    from the state Y near it at the value x: a bracket widened from 1 % of
    x to 15 % (the side of count c_lo lies toward `toward_lo`; within the
    bounds of `path`), then `_bisect`."""
    c, _, Y = _count_at(path, mesh, x, Y, mesh)
    # away from the side of count c_lo if x is on it, else toward it
    sign = (1.0 if toward_lo > x else -1.0) * (-1.0 if c == c_lo else 1.0)
    d = 0.01 * abs(x)
    for _ in range(4):  # (out to 15 % of x)
        other = x + sign * d
        if not path.lo < other < path.hi:
            break
        c2, _, Y2 = _count_at(path, mesh, other, Y, mesh)
        if c2 != c:
            lo, hi = ((x, Y), (other, Y2)) if c == c_lo else ((other, Y2), (x, Y))
            return _bisect_count(path, mesh, mesh, c_lo, lo, hi, progress)[0]
        x, Y, d = other, Y2, 2.0 * d
    raise _NotFound(f"the crossing was not found on the halved mesh ({mesh.nodes} nodes)")


def _located_near(path, mesh, c_lo, toward_lo, x, Y, pair, progress):
    """The crossing of the pair `pair` at x on another mesh: by secant
    (`_secant_near`), or where that fails by bracketing (`_bisect_near`)."""
    try:
        out = _secant_near(path, mesh, x, Y, pair, progress)
    except _NotFound:
        out = None
    return out if out is not None else _bisect_near(path, mesh, c_lo, toward_lo, x, Y, progress)


def runs(chi, counts):
    """Consecutive stored points with the same count of unstable modes:
    (count, first chi, last chi) in the order traced."""
    out = []
    for c, x in zip(counts, chi):
        if out and out[-1][0] == c:
            out[-1][2] = x
        else:
            out.append([int(c), float(x), float(x)])
    return [tuple(r) for r in out]
