"""Block lower-triangular layout of a collocation W from the pattern of df/dy.

W = I - h (A x J) couples component r of one stage to component q of every
stage exactly where J[r, q] != 0 (or r = q).  Components that feed nothing
else (a sink of the dependence graph, like the rod's d1 and z) and groups
that depend on each other only one way make W block lower-triangular once
its rows and columns are ordered by the strongly connected components of
that graph, taken in dependence order; factoring the diagonal blocks alone
is then exact, and cheaper by the sum of cubes.
"""
import numpy as np


def _strong_components(P):
    """Strongly connected components of the graph r -> q where P[r, q]
    (Kosaraju: n is a few dozen, so plain Python and no scipy import)."""
    n = P.shape[0]
    out = [np.flatnonzero(P[r]).tolist() for r in range(n)]
    inn = [np.flatnonzero(P[:, q]).tolist() for q in range(n)]
    seen, finish = [False] * n, []
    for root in range(n):
        if seen[root]:
            continue
        seen[root] = True
        stack = [(root, iter(out[root]))]
        while stack:
            v, it = stack[-1]
            w = next(it, None)
            if w is None:
                stack.pop()
                finish.append(v)
            elif not seen[w]:
                seen[w] = True
                stack.append((w, iter(out[w])))
    label = [-1] * n
    k = 0
    for root in reversed(finish):
        if label[root] >= 0:
            continue
        label[root] = k
        todo = [root]
        while todo:
            v = todo.pop()
            for w in inn[v]:
                if label[w] < 0:
                    label[w] = k
                    todo.append(w)
        k += 1
    return k, np.array(label)


def component_blocks(pattern):
    """Groups of components, in an order where the derivative of each group
    depends only on its own group and earlier ones (pattern[r, q]: f_r
    depends on y_q).  Within a group, ascending order."""
    P = np.asarray(pattern, dtype=bool)
    k, label = _strong_components(P)
    groups = [sorted(np.flatnonzero(label == g).tolist()) for g in range(k)]
    # dependence between groups: g needs h when some row of g reads a column of h
    needs = [set() for _ in range(k)]
    for r, q in zip(*np.nonzero(P)):
        if label[r] != label[q]:
            needs[label[r]].add(label[q])
    order, done = [], set()
    while len(order) < k:
        # the ready group with the smallest first component: deterministic
        ready = [g for g in range(k) if g not in done and needs[g] <= done]
        g = min(ready, key=lambda g: groups[g][0])
        order.append(g)
        done.add(g)
    return [groups[g] for g in order]


class WLayout:
    """The rows of W for `s` stages and the pattern of df/dy.

    widx (s, n): widx[i, r] is the row (and column) of stage i, component r,
    stage-major inside each block of components; starts (K + 1,): where the
    diagonal blocks begin; upper (k, 2): the (r, q) of J that must be zero
    for the layout to be exact (rows of a block, columns of a later one).
    For the condensation's right-hand sides (1 x I), whose columns are the
    components: order (n,) puts them block by block, and lead (s n,) is how
    many of those columns can be nonzero in each row of W^-1 (1 x I), since
    a block's rows never see the columns of later blocks.  cpos (n,) and
    cstarts (K + 1,) are the same layout for an n x n matrix with the
    pattern of J (cpos[r]: the row of component r).
    """

    def __init__(self, pattern, s):
        blocks = component_blocks(pattern)
        n = sum(len(b) for b in blocks)
        self.widx = np.empty((s, n), np.int64)
        self.lead = np.empty(s * n, np.int64)
        starts, where = [0], np.empty(n, np.int64)
        for kb, comps in enumerate(blocks):
            m = len(comps)
            for pos, r in enumerate(comps):
                where[r] = kb
                for i in range(s):
                    self.widx[i, r] = starts[-1] + i * m + pos
            starts.append(starts[-1] + s * m)
            self.lead[starts[-2]:starts[-1]] = starts[-1] // s
        self.starts = np.array(starts, np.int64)
        self.order = np.array([r for comps in blocks for r in comps], np.int64)
        self.cpos = np.argsort(self.order).astype(np.int64)
        self.cstarts = self.starts // s
        self.upper = np.array([(r, q) for r in range(n) for q in range(n)
                               if where[r] < where[q]], dtype=np.int64).reshape(-1, 2)
