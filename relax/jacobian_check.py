"""A problem's analytic Jacobians against central differences of its own
kernels, for the author of a `BVProblem`: a Jacobian a little off still
lets Newton converge (more slowly), but moves every fold the continuation
locates (df/dy off by 1e-3 moved the Bratu fold by 1.7e-6, 900 times
gauss3's own error on 20 intervals)."""
import numpy as np

from .problem import nodes_at

STEP = 1e-6  # relative to max(1, |y_i|)


def check_jacobians(problem, mesh, Y, p):
    """The largest error of each kernel's Jacobian at the state Y (nodes x
    n) on `mesh`, relative to max(1, the largest entry of the difference
    Jacobian): ``{"rhs": ..., "left": ..., "right": ..., "interface": ...}``
    (interface only with doubled nodes; nan or inf where an entry came out
    so).  `rhs` is checked at every node, `interface` at each doubled node,
    the ends at theirs.  The Jacobian buffers are filled with nan before
    each analytic call: the engine does not clear them, so an entry a
    kernel leaves unwritten is stale memory there, and nan here.  Central
    differences of step 1e-6 max(1, |y_i|): errors near 1e-8 are theirs."""
    # (the kernels are called here directly, past System's checks)
    Y, p = problem.check_state(Y, mesh.nodes), problem.check_params(p)
    n, nl = problem.n, problem.n_left
    s = nodes_at(problem, mesh, p)[0]
    out = {}

    def worst(Ja, Jd):
        with np.errstate(invalid="ignore"):
            e = np.abs(Ja - Jd).max() / max(1.0, float(np.abs(Jd).max()))
        return float(e) if np.isfinite(e) else float("inf")

    def diff(fun, x, m):
        # (m outputs of the n' inputs x)
        J = np.empty((m, x.size))
        for i in range(x.size):
            h = STEP * max(1.0, abs(x[i]))
            xp, xm = x.copy(), x.copy()
            xp[i] += h
            xm[i] -= h
            J[:, i] = (fun(xp) - fun(xm)) / (2.0 * h)
        return J

    f = np.empty((1, n))
    errs = []
    for k in range(mesh.nodes):
        J = np.full((1, n, n), np.nan)
        problem.rhs(s[k:k + 1], Y[k:k + 1], p, f, J, True)

        def rhs_of(y, k=k):
            out = np.empty((1, n))
            problem.rhs(s[k:k + 1], y[None, :], p, out, np.empty((1, n, n)), False)
            return out[0]
        errs.append(worst(J[0], diff(rhs_of, Y[k].copy(), n)))
    out["rhs"] = max(errs)
    for name, kernel, y, m in (("left", problem.left, Y[0], nl),
                               ("right", problem.right, Y[-1], n - nl)):
        if m == 0:
            continue
        E, J = np.empty(m), np.full((m, n), np.nan)
        kernel(y, p, E, J, True)

        def end_of(x, kernel=kernel, m=m):
            out = np.empty(m)
            kernel(x, p, out, np.empty((m, n)), False)
            return out
        out[name] = worst(J, diff(end_of, y.copy(), m))
    errs = []
    for i, j in enumerate(mesh.interfaces):
        E, Ja, Jb = np.empty(n), np.full((n, n), np.nan), np.full((n, n), np.nan)
        problem.interface(i, Y[j], Y[j + 1], p, E, Ja, Jb, True)

        def across(x, i=i):
            out = np.empty(n)
            problem.interface(i, x[:n], x[n:], p, out, np.empty((n, n)), np.empty((n, n)),
                              False)
            return out
        errs.append(worst(np.hstack([Ja, Jb]), diff(across, np.concatenate([Y[j], Y[j + 1]]),
                                                     n)))
    if errs:
        out["interface"] = max(errs)
    return out
