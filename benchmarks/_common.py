"""Helpers shared by the accuracy and scaling benchmarks (not a benchmark itself).

- `Task` and `interleaved`: repeated timings where every repeat runs every
  task once (all see the same machine load), medians reported;
- `front` and `time_to`: the work-precision front of a method and the time
  it needs for an error level (log-log interpolation);
- `peer_guess`: one of our states on a `relax.Mesh` as the (30, m) guess of
  the scipy peer (leg 1 forward, leg 2 backward from the free end);
- `load`: os.getloadavg() as a list.
"""
import math
import os
import statistics
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:  # so that `benchmarks.peers` imports when run as a script
    sys.path.insert(0, ROOT)

ERROR_FLOOR = 1e-16  # errors below this (round-off) are plotted and interpolated as this


def load():
    return [round(x, 2) for x in os.getloadavg()]


class Task:
    """One timed setting: `fn()` returns (seconds, result).

    Repeats: as many as the rounds when the first run took under `fast`
    seconds, 3 when under `slow`, else 1 (reported in `reps`).
    """

    def __init__(self, name, fn, meta=None, fast=1.0, slow=10.0):
        self.name, self.fn, self.meta = name, fn, dict(meta or {})
        self.fast, self.slow = fast, slow
        self.times = []
        self.result = None
        self.failed = None
        self.max_reps = None
        self.skip = None

    @property
    def median(self):
        return statistics.median(self.times) if self.times else None

    def run_once(self, rounds):
        if self.skip or self.failed or (self.max_reps is not None and
                                        len(self.times) >= self.max_reps):
            return False
        try:
            dt, res = self.fn()
        except Exception as exc:  # a failed solve is a result, recorded
            self.failed = f"{type(exc).__name__}: {exc}"
            return False
        self.times.append(dt)
        self.result = res
        if self.max_reps is None:
            self.max_reps = rounds if dt < self.fast else (min(3, rounds) if dt < self.slow else 1)
        return True


def interleaved(tasks, rounds, before_task=None):
    """Run the tasks round after round (each at most once per round).

    `before_task(task, round)` may set task.skip (e.g. after a looser
    tolerance of the same method failed)."""
    for r in range(rounds):
        for task in tasks:
            if before_task is not None:
                before_task(task, r)
            task.run_once(rounds)


def front(points):
    """Pareto front of (time, error) points: by increasing time, each point
    more accurate than every cheaper one."""
    out = []
    for t, e in sorted((t, max(e, ERROR_FLOOR)) for t, e in points if t is not None):
        if not out or e < out[-1][1]:
            out.append((t, e))
    return out


def time_to(fr, level):
    """Time to reach `level` on a front, interpolated linearly in log-log.

    Returns (time, how): how is "interp", "cheapest" (the cheapest point is
    already at least that accurate: the time is an upper bound) or
    "not reached" (time None)."""
    if not fr:
        return None, "not reached"
    if fr[0][1] <= level:
        return fr[0][0], "cheapest"
    for (t0, e0), (t1, e1) in zip(fr, fr[1:]):
        if e1 <= level:
            f = (math.log(level) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), "interp"
    return None, "not reached"


def peer_guess(mesh, Y, l1, t):
    """State Y (nodes x 15) on a one-kink mesh as the peer's (30, len(t))
    guess: leg 1 at s = l1 t, leg 2 at s = 1 - (1 - l1) t (linear
    interpolation within each leg)."""
    s = mesh.s
    held, free = mesh.segment_nodes[0], mesh.segment_nodes[-1]
    G = np.empty((30, t.size))
    for k in range(15):
        G[k] = np.interp(l1 * t, s[held], Y[held, k])
        G[15 + k] = np.interp(1.0 - (1.0 - l1) * t, s[free], Y[free, k])
    return G

