"""Meshes made of segments joined at doubled (interface) nodes."""
import numpy as np

from ._check import is_integer, real


def _increasing(b):
    """Whether b is one row of finite, strictly increasing breaks."""
    return b.ndim == 1 and bool(np.all(np.isfinite(b))) and bool(np.all(np.diff(b) > 0))


class BreaksError(ValueError):
    """Segment ends a mesh cannot be moved to (`Mesh.at`): a step of a
    continuation that moves an interface past its neighbour or an end of
    the domain, which the continuation rejects as it does a failed
    corrector."""


class Mesh:
    """Nodes of a piecewise mesh on [breaks[0], breaks[-1]].

    Each segment [breaks[i], breaks[i+1]] has its own nodes, ends included, so
    every interior break appears twice in `s` (the doubled node): once as the
    last node of the segment before it and once as the first node after it.

    Parameters
    ----------
    breaks : sequence of float, increasing
        Segment ends, ``K + 1`` values for ``K`` segments.
    intervals : sequence of int
        Number of mesh intervals in each segment (at least 1).
    grading : sequence of ndarray, optional
        Node positions of each segment on [0, 1] (increasing, from 0 to 1,
        ``intervals[i] + 1`` values); uniform when omitted.

    Attributes
    ----------
    s : ndarray, shape (M,)
        Node positions, doubled nodes included.
    segment_nodes : list of slice
        Nodes of each segment in `s`.
    interfaces : ndarray of int, shape (K - 1,)
        Pair index j such that nodes j, j+1 are the two sides of break i+1.
    h : ndarray, shape (M - 1,)
        Width of each pair; zero at interfaces.
    """

    def __init__(self, breaks, intervals, grading=None):
        breaks = np.asarray(breaks, dtype=float)
        intervals = list(intervals)
        for m in intervals:
            if not is_integer(m) or m < 1:
                raise ValueError(f"intervals = {intervals!r} is out of range: allowed integers "
                                 f">= 1, one per segment")
        intervals = [int(m) for m in intervals]
        if breaks.ndim != 1 or len(breaks) != len(intervals) + 1:
            raise ValueError("breaks must have one more entry than intervals")
        if not _increasing(breaks):
            raise ValueError(f"breaks = {breaks.tolist()} is out of range: allowed finite "
                             f"numbers, strictly increasing")
        pieces, slices = [], []
        start = 0
        for i, m in enumerate(intervals):
            t = np.linspace(0.0, 1.0, m + 1) if grading is None else np.asarray(grading[i], float)
            if t.shape != (m + 1,) or t[0] != 0.0 or t[-1] != 1.0 or np.any(np.diff(t) <= 0):
                raise ValueError(f"grading of segment {i} must increase from 0 to 1 "
                                 f"in {m + 1} values")
            pieces.append(breaks[i] + (breaks[i + 1] - breaks[i]) * t)
            slices.append(slice(start, start + m + 1))
            start += m + 1
        self.breaks = breaks
        self.intervals = tuple(intervals)
        self.s = np.concatenate(pieces)
        # position of every node within its segment, for moving the breaks
        self._t = np.concatenate([(pc - pc[0]) / (pc[-1] - pc[0]) for pc in pieces])
        self._seg = np.concatenate([np.full(m + 1, i) for i, m in enumerate(intervals)])
        self.segment_nodes = slices
        self.interfaces = np.array([sl.stop - 1 for sl in slices[:-1]], dtype=np.int64)
        self.h = np.diff(self.s)
        self.h[self.interfaces] = 0.0

    def at(self, breaks):
        """Node positions and pair widths with the segment ends moved to
        `breaks` (same number of segments and nodes): ``(s, h)``."""
        b = np.asarray(breaks, dtype=float)
        if b.shape != self.breaks.shape or not _increasing(b):
            raise BreaksError(f"breaks {np.ravel(b).tolist()} out of range: a mesh of "
                              f"{self.segments} segments on {self.breaks.tolist()} moves to "
                              f"{self.segments + 1} finite, strictly increasing breaks")
        s = b[self._seg] + (b[self._seg + 1] - b[self._seg]) * self._t
        h = np.diff(s)
        h[self.interfaces] = 0.0
        return s, h

    def transfer(self, Y, other):
        """Values Y (nodes x n) on this mesh, linearly interpolated segment by
        segment onto `other` (same segments): a starting guess there."""
        if other.segments != self.segments:
            raise ValueError("meshes must have the same segments")
        out = np.empty((other.nodes, Y.shape[1]))
        for a, b in zip(self.segment_nodes, other.segment_nodes):
            ta, tb = self._t[a], other._t[b]
            for k in range(Y.shape[1]):
                out[b, k] = np.interp(tb, ta, Y[a, k])
        return out

    @classmethod
    def uniform(cls, breaks, spacing_nodes):
        """Segments with about `spacing_nodes` intervals per unit length.

        Each segment gets ``max(2, round(length * spacing_nodes))`` intervals,
        so the spacing is about ``1 / spacing_nodes`` everywhere.
        """
        real("spacing_nodes", spacing_nodes, 0.0, lo_open=True)
        breaks = np.asarray(breaks, dtype=float)
        if len(np.ravel(breaks)) < 2 or not _increasing(breaks):
            raise ValueError(f"breaks = {np.ravel(breaks).tolist()} is out of range: allowed "
                             f"two or more finite numbers, strictly increasing")
        return cls(breaks, [max(2, int(round(L * spacing_nodes))) for L in np.diff(breaks)])

    @property
    def nodes(self):
        return self.s.size

    @property
    def segments(self):
        return len(self.intervals)

    def segment_of_node(self):
        """Segment index of every node."""
        out = np.empty(self.nodes, dtype=np.int64)
        for i, sl in enumerate(self.segment_nodes):
            out[sl] = i
        return out

    def refined(self, factor=2):
        """The same segments with every interval split in `factor` equal parts."""
        grading = []
        for i, sl in enumerate(self.segment_nodes):
            t = (self.s[sl] - self.s[sl][0]) / (self.s[sl][-1] - self.s[sl][0])
            fine = np.concatenate([np.linspace(a, b, factor + 1)[:-1] for a, b in zip(t[:-1], t[1:])]
                                  + [[1.0]])
            fine[0] = 0.0
            grading.append(fine)
        return Mesh(self.breaks, [factor * m for m in self.intervals], grading)

    def __repr__(self):
        return f"Mesh(breaks={self.breaks.tolist()}, intervals={list(self.intervals)})"
