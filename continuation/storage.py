"""Atomic HDF5 output: write to a temporary name beside the target, then rename.

An interrupted run (exception, SIGINT, SIGTERM turned into an exception)
removes its temporary file; a killed one leaves only a ``*.tmp*`` name,
never a file under the requested name that looks complete.
"""
import contextlib
import os

import h5py
import numpy as np


def temporary_path(path, pid=None):
    """Where `atomic_h5` writes before the rename: beside `path`, hidden,
    with the writing process's id (`pid`, default this one's)."""
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    return os.path.join(d, f".{os.path.basename(path)}.tmp{os.getpid() if pid is None else pid}")


@contextlib.contextmanager
def atomic_path(path, before_replace=None):
    """``with atomic_path(path) as tmp:`` a name to write to that is renamed
    onto `path` when the block finishes.  `before_replace()` is called once
    the file is complete, just before the rename: what it raises leaves
    `path` as it was (an interrupt that arrived while the file was
    written), and the temporary file goes either way."""
    path = os.fspath(path)
    tmp = temporary_path(path)
    try:
        yield tmp
        if before_replace is not None:
            before_replace()
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


@contextlib.contextmanager
def atomic_h5(path, before_replace=None):
    """``with atomic_h5(path) as f:`` an h5py.File that appears at `path` only
    when the block finishes (`atomic_path`)."""
    with atomic_path(path, before_replace) as tmp:
        with h5py.File(tmp, "w") as f:
            yield f


def write_branch(group, branch, param_name, stable=None, estimated=()):
    """A continuation.Branch into an h5py group.

    Datasets: `param_name` (the parameter), every observable, `arclength`,
    `newton_iterations`, `residual_norm`, `tangent_lam`, `det_sign` and
    `stable` (if given); subgroup ``folds`` (parameter, observables,
    `located`, `det_sign_changed`, `after_point`, ``<name>_error_estimate``
    for each name of `estimated` (the folds' estimates asked for: empty on
    a branch with no fold) and each that a fold carries, and on a branch
    in k parameters the `component` that turned and the `point`, all k
    values), subgroup ``profiles`` (`index`, `state`).
    """
    group.create_dataset(param_name, data=np.asarray(branch.value, dtype=float))
    for k, v in branch.values.items():
        group.create_dataset(k, data=np.asarray(v, dtype=float))
    group.create_dataset("arclength", data=np.asarray(branch.arclength, dtype=float))
    group.create_dataset("newton_iterations", data=np.asarray(branch.newton_iterations,
                                                              dtype=np.int32))
    group.create_dataset("residual_norm", data=np.asarray(branch.residual_norm, dtype=float))
    group.create_dataset("tangent_lam", data=np.asarray(branch.tangent_lam, dtype=float))
    group.create_dataset("det_sign", data=np.asarray(branch.det_sign, dtype=np.int8))
    if stable is not None:
        group.create_dataset("stable", data=np.asarray(stable, dtype=bool))
    group.attrs["stop_reason"] = branch.stop_reason
    group.attrs["steps_rejected"] = branch.steps_rejected
    folds = group.create_group("folds")
    folds.create_dataset(param_name, data=np.array([f.value for f in branch.folds], dtype=float))
    for k in branch.values:
        folds.create_dataset(k, data=np.array([f.values.get(k, np.nan) for f in branch.folds],
                                              dtype=float))
    folds.create_dataset("located", data=np.array([f.located for f in branch.folds], dtype=bool))
    folds.create_dataset("det_sign_changed",
                         data=np.array([f.det_sign_changed for f in branch.folds], dtype=bool))
    names = dict.fromkeys(estimated)
    for f in branch.folds:
        names.update(dict.fromkeys(f.error_estimate or ()))
    for k in names:
        # absolute error of each located value; nan where a fold has none
        folds.create_dataset(f"{k}_error_estimate", data=np.array(
            [(f.error_estimate or {}).get(k, np.nan) for f in branch.folds], dtype=float))
    folds.create_dataset("after_point", data=np.array([f.after_point for f in branch.folds],
                                                      dtype=np.int64))
    if np.ndim(branch.value[0] if branch.value else 0.0) == 1:
        # (a branch in k parameters: each turn's value is the one of the
        # parameter that turned, `component`; `point` has all k)
        k = len(branch.value[0])
        folds.create_dataset("component", data=np.array([f.component for f in branch.folds],
                                                        dtype=np.int64))
        folds.create_dataset("point", data=np.array([f.point for f in branch.folds],
                                                    dtype=float).reshape(-1, k))
    prof = group.create_group("profiles")
    prof.create_dataset("index", data=np.asarray(branch.state_index, dtype=np.int64))
    prof.create_dataset("state", data=np.asarray(branch.states, dtype=float))
    return group
