"""Trace results to and from HDF5 (layout in the README)."""
import math
import re
import sys

import h5py
import numpy as np

from continuation.storage import atomic_h5, write_branch

from .model import OBSERVABLES
from .parameters import degrees_as_given


def root_attributes(params, nodes, options, chi_min=None, chi_max=None):
    from . import __version__
    a = dict(alpha_deg=degrees_as_given(params.alpha), l1=params.l1, gravity=params.G,
             gamma=params.Gamma, rho=params.rho, kappa_r=params.kappa_r, nodes=nodes,
             xtol=options.xtol, ftol=options.ftol, fold_tol=options.fold_tol,
             version=__version__, command_line=" ".join(sys.argv))
    if chi_min is not None:
        a.update(chi_min=chi_min, chi_max=chi_max)
    return a


def write_trace(path, result, before_replace=None):
    """Write a `TraceResult` atomically to `path` (`before_replace` as for
    `continuation.storage.atomic_h5`)."""
    with atomic_h5(path, before_replace) as f:
        f.attrs.update(root_attributes(result.params, result.mesh.nodes, result.options,
                                       result.chi_min, result.chi_max))
        f.attrs["notes"] = "; ".join(result.notes)
        f.attrs["kind"] = "twirl trace"
        f.attrs["scheme"] = result.scheme
        if result.rtol is not None:
            f.attrs["rtol"] = result.rtol
        g = f.create_group("branches")
        for rb in result.branches:
            grp = write_branch(g.create_group(rb.name), rb.branch, "chi", rb.stable(),
                               ("chi", "z_end") if result.folds_estimated else ())
            grp.attrs["label"] = rb.label
            grp.attrs["contains_rest"] = rb.contains_rest
            for k, e in (rb.end_error_estimate or {}).items():
                # at the stable end at chi_max, absolute
                grp.attrs[f"end_{k}"] = rb.end_values[k]
                grp.attrs[f"end_{k}_error_estimate"] = e
            grp["profiles"].create_dataset("s", data=result.mesh.s)
            if rb.stability is not None:
                _write_stability(grp, rb.stability, "chi", rb.branch.value,
                                 box=result.scheme == "box")


def in_degrees(reason):
    """A stop reason of a continuation in alpha, whose values the library
    gives in radians (its bounds, where its corrector failed), with them in
    degrees (as everything else in a file and on the command line)."""
    # (to 5 digits: the library's radians have 6, and 95 deg came out
    # 94.9998; a number already followed by "deg" is left alone)
    return re.sub(r"\balpha = ([-+]?\d[\d.e+-]*)(?=[^\d.e+-]|$)(?! deg)",
                  lambda m: f"alpha = {math.degrees(float(m.group(1))):.5g} deg", reason)


def _write_stability(grp, st, name, values, degrees=False, box=False):
    """A `stability` group: the rates of the points `st["index"]` of a
    branch whose parameter `name` has `values` (`box`: states of the box
    scheme, whose Hopf points have Richardson values)."""
    g = grp.create_group("stability")
    g.attrs["nodes"] = st["nodes"]
    g.create_dataset("index", data=st["index"])
    at = np.asarray(values, dtype=float)[st["index"]]
    g.create_dataset(name, data=np.degrees(at) if degrees else at)
    g.create_dataset("unstable_modes", data=st["unstable_modes"])
    g.create_dataset("growth_rate_re", data=st["growth_rate"].real)
    g.create_dataset("growth_rate_im", data=st["growth_rate"].imag)
    if "hopf" in st:
        # (located ones only; what failed goes to the attribute `errors`)
        ok = [h for h in st["hopf"] if "error" not in h]
        hg = g.create_group("hopf")
        key = "alpha" if degrees else name  # (the keys of stability.hopf_along)
        # (Richardson values for box states only: the rates of Gauss ones
        # are of order 2s, `rates.refine`)
        # (not by `all` alone: of no Hopf point at all it is true, and gauss3
        # files got an empty `_richardson` that the layout says is box only)
        for suffix in ("", "_error_estimate") + (("_richardson",) if box else ()):
            if not all(key + suffix in h for h in ok):
                continue
            at = np.array([h[key + suffix] for h in ok], dtype=float)
            hg.create_dataset(name + suffix, data=np.degrees(at) if degrees else at)
        hg.create_dataset("frequency", data=np.array([h["frequency"] for h in ok], dtype=float))
        hg.create_dataset("after_point", data=np.array([h["after_point"] for h in ok],
                                                       dtype=np.int64))
        hg.create_dataset("unstable_modes", data=np.array(
            [h["unstable_modes"] for h in ok], dtype=np.int64).reshape(len(ok), 2))
        hg.attrs["errors"] = "; ".join(h["error"] for h in st["hopf"] if "error" in h)
    if "check" in st:
        ck = st["check"]
        cg = g.create_group("check")
        cg.attrs["nodes"] = ck["nodes"]
        cg.attrs["runs_unchecked"] = ck["runs_unchecked"]
        cg.create_dataset("index", data=ck["index"])
        cg.create_dataset("unstable_modes_halved", data=ck["unstable_modes_halved"])
        cg.create_dataset("growth_rate_halved_re", data=ck["growth_rate_halved"].real)
        cg.create_dataset("growth_rate_halved_im", data=ck["growth_rate_halved"].imag)
        cg.create_dataset("unresolved", data=ck["unresolved"])


class TraceFileError(ValueError):
    """A file that is not a readable twirl trace."""


def read_trace(path):
    """The branches of a trace file as plain dicts of arrays.

    Returns ``(attrs, branches)``; each branch dict has the datasets, plus
    ``label``, ``contains_rest``, ``folds`` (a dict of arrays) and, in a
    file of ``trace --stability``, ``stability`` (``index``,
    ``unstable_modes``).
    """
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise TraceFileError(f"cannot read {path!r} as HDF5: {type(e).__name__}") from None
    with f:
        if "branches" not in f:
            raise TraceFileError(f"{path!r} is not a twirl trace file (no /branches group)")
        attrs = dict(f.attrs)
        branches = {}
        for name, g in f["branches"].items():
            need = ("chi", "z_end", "twist_held")
            if not isinstance(g, h5py.Group) or \
                    not all(isinstance(g.get(k), h5py.Dataset) for k in need) \
                    or "folds" not in g:
                raise TraceFileError(f"{path!r}: branch {name!r} lacks {need} or folds")
            b = {k: np.asarray(g[k]) for k in g if isinstance(g[k], h5py.Dataset)}
            _one_length(path, f"branch {name!r}", {k: b[k] for k in need})
            # what the figure reads, named when missing (not a KeyError and
            # a traceback; campaign 17)
            folds = _datasets(path, g["folds"], need)
            folds.update({k: np.asarray(v) for k, v in g["folds"].items()
                          if isinstance(v, h5py.Dataset)})
            b["folds"] = folds
            if "stability" in g:
                b["stability"] = _stability(path, g["stability"], b["chi"].size)
            b["label"] = str(g.attrs.get("label", ""))
            b["contains_rest"] = bool(g.attrs.get("contains_rest", False))
            branches[name] = b
    if not branches:  # (a trace writes its connected branch, from rest, at least)
        raise TraceFileError(f"{path!r}: its /branches group is empty")
    return attrs, branches


__all__ = ["write_trace", "read_trace", "TraceFileError", "OBSERVABLES"]


def write_phase(path, result, before_replace=None):
    """Write a `PhaseResult` atomically to `path` (layout in the README;
    `before_replace` as for `continuation.storage.atomic_h5`)."""
    with atomic_h5(path, before_replace) as f:
        f.attrs.update(root_attributes(result.params, result.mesh.nodes, result.options))
        f.attrs.update(kind="twirl phase", notes="; ".join(result.notes),
                       alpha_min_deg=degrees_as_given(result.alpha_min),
                       alpha_max_deg=degrees_as_given(result.alpha_max), chi_max=result.chi_max,
                       seed_alpha_deg=degrees_as_given(result.seed_alpha), scheme=result.scheme)
        if result.rtol is not None:
            f.attrs["rtol"] = result.rtol
        f.attrs.pop("alpha_deg", None)
        g = f.create_group("fold_curves")
        for c in result.fold_curves:
            cg = g.create_group(c.name)
            first = np.degrees(c.first) if c.first_name == "alpha" else c.first
            cg.create_dataset("alpha_deg" if c.first_name == "alpha" else c.first_name,
                              data=first)
            cg.create_dataset("chi", data=c.chi)
            cg.create_dataset("z_end", data=c.z_end)
            cg.attrs["stop_reasons"] = "; ".join(in_degrees(r) for r in c.stop_reasons)
            if c.seed is not None:
                cg.attrs.update(seed_chi=c.seed.value, seed_z_end=c.seed.values["z_end"])
            for k, e in (c.seed_estimate or {}).items():
                cg.attrs[f"seed_{k}_error_estimate"] = e
            if c.ends:
                # (nan for an end whose estimate could not be made, named in the notes)
                cg.attrs.update(
                    chi_max_alpha_deg=np.degrees([e.coarse["alpha"] for e in c.ends]),
                    chi_max_z_end=[e.coarse["z_end"] for e in c.ends],
                    chi_max_alpha_deg_error_estimate=np.degrees([e.error["alpha"]
                                                                 for e in c.ends]),
                    chi_max_z_end_error_estimate=[e.error["z_end"] for e in c.ends])
            t = cg.create_group("turns")
            t.create_dataset("component", data=np.array([x.component for x in c.turns], int))
            t.create_dataset("alpha_deg", data=np.degrees([x.point[0] for x in c.turns]))
            t.create_dataset("chi", data=np.array([x.point[1] for x in c.turns], float))
        if result.cusps:
            cu = result.cusps[0]
            cgp = f.create_group("cusp")
            cgp.attrs.update(alpha_deg=math.degrees(cu.point[0]), chi=float(cu.point[1]),
                             z_end=float(cu.values.get("z_end", np.nan)))
            est = result.cusp_estimates[0] if result.cusp_estimates else None
            if est is not None:
                cgp.attrs.update(alpha_deg_error_estimate=math.degrees(est.error["alpha"]),
                                 chi_error_estimate=est.error["chi"],
                                 z_end_error_estimate=est.error["z_end"])
            # every cusp (a rod can have several: /cusp is the first of them)
            all_ = f.create_group("cusps")
            all_.create_dataset("alpha_deg", data=np.degrees([c.point[0] for c in result.cusps]))
            all_.create_dataset("chi", data=np.array([c.point[1] for c in result.cusps], float))
            all_.create_dataset("z_end", data=np.array([c.values.get("z_end", np.nan)
                                                        for c in result.cusps], float))
            ests = result.cusp_estimates
            # (nan for a cusp whose estimate could not be made, named in the notes)
            if len(ests) == len(result.cusps):
                all_.create_dataset("alpha_deg_error_estimate",
                                    data=np.degrees(_errors(ests, "alpha")))
                for k in ("chi", "z_end"):
                    all_.create_dataset(f"{k}_error_estimate", data=_errors(ests, k))
        if result.hopf_curves is not None:
            _write_hopf_curves(f.create_group("hopf_curves"), result.hopf_curves)
        s = f.create_group("alpha_sweeps")
        for sw in result.sweeps:
            at = s.require_group(f"{sw['chi']:g}")
            # (the name has 6 digits, as the sweeps are told apart; the
            # value itself is kept whole: campaign 17, D5)
            at.attrs["chi"] = sw["chi"]
            grp = at.create_group(f"from_{sw['start']}")
            grp.create_dataset("alpha_deg", data=np.degrees(sw["alpha"]))
            grp.create_dataset("z_end", data=sw["z_end"])
            grp.create_dataset("twist_held", data=sw["twist_held"])
            grp.attrs.update(stop_reason=in_degrees(sw["stop_reason"]),
                             start_label=sw["start_label"],
                             end_label=sw.get("end_label", ""))
            if sw.get("stability") is not None:
                _write_stability(grp, sw["stability"], "alpha_deg", sw["alpha"], degrees=True,
                                 box=result.scheme == "box")
            fo = grp.create_group("folds")
            fo.create_dataset("alpha_deg", data=np.degrees([x[0] for x in sw["folds"]]))
            fo.create_dataset("z_end", data=np.array([x[1] for x in sw["folds"]], float))
            fo.create_dataset("det_sign_changed", data=np.array([x[3] for x in sw["folds"]],
                                                                bool))
            est = sw.get("fold_estimates")
            # nan for a fold whose estimate could not be made (named in the
            # notes), as for a trace's folds: one such fold dropped the
            # estimates of every other fold of its sweep
            if est is not None:
                fo.create_dataset("alpha_deg_error_estimate",
                                  data=np.degrees(_errors(est, "alpha")))
                fo.create_dataset("z_end_error_estimate", data=_errors(est, "z_end"))


def _errors(estimates, key):
    """The estimated errors of `key`, nan where an estimate is None."""
    return np.array([np.nan if e is None else e.error[key] for e in estimates], float)


def read_phase(path):
    """``(attrs, curves, cusp, sweeps)`` of a phase file as plain arrays;
    `cusp` holds the first cusp's attributes and, under ``"all"``, the
    datasets of every cusp."""
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise TraceFileError(f"cannot read {path!r} as HDF5: {type(e).__name__}") from None
    with f:
        if "fold_curves" not in f or "alpha_sweeps" not in f:
            raise TraceFileError(f"{path!r} is not a twirl phase file")
        for name in ("fold_curves", "alpha_sweeps", "cusps", "hopf_curves"):
            if name in f and not isinstance(f[name], h5py.Group):
                raise TraceFileError(f"{path!r}: /{name} is not a group")
        attrs = dict(f.attrs)
        cusp = dict(f["cusp"].attrs) if "cusp" in f else None
        if cusp is not None and not all(k in cusp for k in ("alpha_deg", "chi")):
            raise TraceFileError(f"{path!r}: /cusp lacks its attribute alpha_deg or chi")
        if cusp is not None and "cusps" in f:
            cusp["all"] = {d: np.asarray(v) for d, v in f["cusps"].items()}
        curves = {k: _datasets(path, v, ("alpha_deg", "chi", "z_end"))
                  for k, v in f["fold_curves"].items()}
        sweeps = {}
        for name, g in f["alpha_sweeps"].items():
            if not isinstance(g, h5py.Group):
                raise TraceFileError(f"{path!r}: {g.name} is not a group")
            chi = float(g.attrs.get("chi", name))
            sweeps[chi] = {b: _datasets(path, v, ("alpha_deg", "z_end")) for b, v in g.items()}
            for b, v in g.items():
                if "stability" in v:
                    sweeps[chi][b]["stability"] = _stability(
                        path, v["stability"], sweeps[chi][b]["alpha_deg"].size)
    return attrs, curves, cusp, sweeps


def _write_hopf_curves(g, curves):
    for k, cv in enumerate(curves):
        c = g.create_group(f"hopf_curve_{k}")
        c.create_dataset("alpha_deg", data=np.degrees(cv.alpha))
        for name in ("chi", "frequency", "z_end", "twist_held"):
            c.create_dataset(name, data=getattr(cv, name))
        c.create_dataset("crossing_chi", data=np.array([x[0] for x in cv.crossings], float))
        c.create_dataset("crossing_alpha_deg",
                         data=np.degrees(np.array([x[1] for x in cv.crossings], float)))
        c.attrs.update(seed_alpha_deg=math.degrees(cv.seed[0]), seed_chi=cv.seed[1],
                       unstable_modes=np.array(cv.unstable_modes, dtype=np.int64),
                       stop_reason_first=cv.stop_reasons[0], stop_reason_last=cv.stop_reasons[1])


def read_hopf_curves(path):
    """The Hopf curves of a phase file (`phase --hopf-curves`): name ->
    dict of its datasets; empty where it has none."""
    with h5py.File(path, "r") as f:
        if "hopf_curves" not in f:
            return {}
        return {k: _datasets(path, v, ("alpha_deg", "chi", "frequency"))
                for k, v in f["hopf_curves"].items()}


def _datasets(path, group, names):
    """The datasets `names` of `group` as arrays, or a TraceFileError
    naming the first one missing (not h5py's KeyError and a traceback)."""
    if not isinstance(group, h5py.Group):
        raise TraceFileError(f"{path!r}: {group.name} is not a group")
    missing = [d for d in names if not isinstance(group.get(d), h5py.Dataset)]
    if missing:
        raise TraceFileError(f"{path!r}: {group.name} lacks {missing[0]!r}")
    return _one_length(path, group.name, {d: np.asarray(group[d]) for d in names})


def _one_length(path, where, arrays):
    """`arrays` (name -> array), or a TraceFileError where they are not
    1-d of one length: the figure pairs them point by point, and arrays of
    other lengths failed inside matplotlib, with a message that named none
    of them (review 18, S2)."""
    n = next(iter(arrays.values())).shape
    if len(n) != 1 or any(a.shape != n for a in arrays.values()):
        raise TraceFileError(f"{path!r}: {where}: {', '.join(arrays)} are not 1-d arrays "
                             "of one length")
    return arrays


def _stability(path, group, points):
    """A `stability` group whose `index` must point into a branch of
    `points` points (an index past its end was an IndexError in the plot)."""
    st = _datasets(path, group, ("index", "unstable_modes"))
    i = st["index"]
    if i.size and (not np.issubdtype(i.dtype, np.integer) or i.min() < 0 or i.max() >= points):
        raise TraceFileError(f"{path!r}: {group.name}/index must be integers in "
                             f"[0, {points - 1}]")
    return st
