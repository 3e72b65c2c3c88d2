"""Trace results to and from HDF5 (layout in the README)."""
import math
import sys

import h5py
import numpy as np

from continuation.storage import atomic_h5, write_branch

from .model import OBSERVABLES


def root_attributes(params, nodes, options, chi_min=None, chi_max=None):
    from . import __version__
    a = dict(alpha_deg=math.degrees(params.alpha), l1=params.l1, gravity=params.G,
             gamma=params.Gamma, rho=params.rho, kappa_r=params.kappa_r, nodes=nodes,
             xtol=options.xtol, ftol=options.ftol, fold_tol=options.fold_tol,
             version=__version__, command_line=" ".join(sys.argv))
    if chi_min is not None:
        a.update(chi_min=chi_min, chi_max=chi_max)
    return a


def write_trace(path, result):
    """Write a `TraceResult` atomically to `path`."""
    with atomic_h5(path) as f:
        f.attrs.update(root_attributes(result.params, result.mesh.nodes, result.options,
                                       result.chi_min, result.chi_max))
        f.attrs["notes"] = "; ".join(result.notes)
        f.attrs["kind"] = "twirl trace"
        g = f.create_group("branches")
        for rb in result.branches:
            grp = write_branch(g.create_group(rb.name), rb.branch, "chi", rb.stable())
            grp.attrs["label"] = rb.label
            grp.attrs["contains_rest"] = rb.contains_rest
            grp["profiles"].create_dataset("s", data=result.mesh.s)


class TraceFileError(ValueError):
    """A file that is not a readable twirl trace."""


def read_trace(path):
    """The branches of a trace file as plain dicts of arrays.

    Returns ``(attrs, branches)``; each branch dict has the datasets, plus
    ``label``, ``contains_rest`` and ``folds`` (a dict of arrays).
    """
    try:
        f = h5py.File(path, "r")
    except (OSError, ValueError) as e:
        raise TraceFileError(f"cannot read {path!r} as HDF5: {e}") from None
    with f:
        if "branches" not in f:
            raise TraceFileError(f"{path!r} is not a twirl trace file (no /branches group)")
        attrs = dict(f.attrs)
        branches = {}
        for name, g in f["branches"].items():
            need = ("chi", "z_end", "twist_held")
            if not all(k in g for k in need) or "folds" not in g:
                raise TraceFileError(f"{path!r}: branch {name!r} lacks {need} or folds")
            b = {k: np.asarray(g[k]) for k in g if isinstance(g[k], h5py.Dataset)}
            b["folds"] = {k: np.asarray(v) for k, v in g["folds"].items()}
            b["label"] = str(g.attrs.get("label", ""))
            b["contains_rest"] = bool(g.attrs.get("contains_rest", False))
            branches[name] = b
    return attrs, branches


__all__ = ["write_trace", "read_trace", "TraceFileError", "OBSERVABLES"]
