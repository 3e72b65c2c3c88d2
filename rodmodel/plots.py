"""Figures of traces (matplotlib, the `plot` extra)."""
import math
import os

import numpy as np


def _pyplot():
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ValueError("plotting needs matplotlib: pip install 'twirl[plot]'") from None
    return plt


COLORS = {"connected": "C0", "second": "C3"}


def _segments(mask):
    """Runs of equal value in a boolean array, as (start, stop, value)."""
    edges = np.flatnonzero(np.diff(mask.astype(int))) + 1
    starts = np.concatenate([[0], edges])
    stops = np.concatenate([edges, [mask.size]])
    return [(a, b, bool(mask[a])) for a, b in zip(starts, stops)]


def plot_trace(attrs, branches, path, title=None, before_replace=None):
    """Fig. 3 of the paper from a trace: (a) z_end against chi, (b) twist.

    Stable parts are solid, unstable dashed; folds are marked.  A point is
    on the stable side before the first fold of its branch and after an
    even number of folds (the branches start at their stable end).
    """
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.3))
    whirls = False
    for name, b in branches.items():
        chi, z, tw = b["chi"], b["z_end"], np.abs(b["twist_held"])
        stable = b.get("stable", np.ones(chi.size, bool))
        color = COLORS.get(name, None)
        lab = f"{name} ({b['label']})"
        for a, e, st in _segments(stable):
            e1 = min(e + 1, chi.size)  # join the runs at the fold
            style = "-" if st else "--"
            ax1.plot(chi[a:e1], z[a:e1], style, color=color, label=lab if a == 0 else None)
            ax2.plot(chi[a:e1], tw[a:e1], style, color=color, label=lab if a == 0 else None)
        fc = b["folds"].get("chi", np.array([]))
        if fc.size:
            ax1.plot(fc, b["folds"]["z_end"], "kx", ms=8, mew=2,
                     label="fold" if name == "second" or "second" not in branches else None)
            ax2.plot(fc, np.abs(b["folds"]["twist_held"]), "kx", ms=8, mew=2)
        st = b.get("stability")
        if st is not None:
            idx = _whirls(st, stable)
            whirls = whirls or len(idx) > 0
            for ax, q in ((ax1, z), (ax2, tw)):
                ax.plot(chi[idx], q[idx], color=color, **WHIRL)
    if whirls:
        ax1.plot([], [], color="0.4", label="whirls (growth rates)", **WHIRL)
    l1 = float(attrs.get("l1", 2 / 3))
    for zref, txt in [(1.0, "fully extended"), (2 * l1 - 1, "fully folded")]:
        ax1.axhline(zref, color="0.6", lw=0.8, ls=":")
        ax1.text(0.01, zref, txt, transform=ax1.get_yaxis_transform(), ha="left",
                 va="bottom", fontsize=8, color="0.4")
    ax1.set_xscale("log")
    ax1.set_xlabel(r"$\chi = \zeta_\perp \omega L^4 / A$")
    ax1.set_ylabel(r"$z$ of the free end, $z_{end}$")
    ax1.set_title("(a) extension (solid stable, dashed unstable)")
    ax1.legend(fontsize=8, loc="center left")
    allchi = np.concatenate([b["chi"] for b in branches.values()])
    alltw = np.concatenate([np.abs(b["twist_held"]) for b in branches.values()])
    c0, c1 = allchi.min(), allchi.max()
    conn = branches.get("connected", next(iter(branches.values())))
    i0 = int(np.argmin(conn["chi"]))
    i1 = int(np.argmax(conn["chi"]))
    t0, t1 = abs(conn["twist_held"][i0]), abs(conn["twist_held"][i1])
    x = np.geomspace(c0, min(c1, 30 * conn["chi"][i0]), 10)
    ax2.plot(x, t0 * (x / conn["chi"][i0]), ":", color="k", lw=1, label="slope 1")
    x = np.geomspace(max(c0, c1 / 300), c1, 10)
    ax2.plot(x, 1.3 * t1 * (x / conn["chi"][i1]) ** 0.25, "-.", color="k", lw=1,
             label="slope 1/4")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_ylim(alltw[alltw > 0].min() / 2, alltw.max() * 3)
    ax2.set_xlabel(r"$\chi$")
    ax2.set_ylabel(r"$|\Omega \cdot d_3|$ in the held leg, $|$twist_held$|$")
    ax2.set_title("(b) twist in the held leg")
    ax2.legend(fontsize=8, loc="upper left")
    sup = title or (f"alpha = {float(attrs.get('alpha_deg', np.nan)):.4g} deg, l1 = {l1:.4g}, "
                    f"G = {float(attrs.get('gravity', np.nan)):.4g}, "
                    f"Gamma = {float(attrs.get('gamma', np.nan)):.3g}, "
                    f"rho = {float(attrs.get('rho', np.nan)):.3g}, "
                    + (f"kappa_r = {float(attrs['kappa_r']):.3g}, "
                       if float(attrs.get("kappa_r", 0.0)) else "") +
                    f"{int(attrs.get('nodes', 0))} nodes, {attrs.get('scheme', 'box')}")
    fig.suptitle(sup, fontsize=10)
    _layout(fig, attrs)
    _save(fig, path, before_replace)
    plt.close(fig)
    return path


def _layout(fig, attrs):
    """Tight layout, with a line in red under the axes where the file's
    notes say its mesh does not resolve the rod: a figure travels without
    the notes."""
    from .solve import UNRESOLVED
    if UNRESOLVED not in str(attrs.get("notes", "")):
        fig.tight_layout()
        return
    fig.text(0.5, 0.01, "the mesh of this figure does not resolve the rod (see the file's "
             "notes): its curves may be wrong; recompute with --rtol 1e-8", ha="center",
             va="bottom", color="C3", fontsize=9)
    fig.tight_layout(rect=(0, 0.05, 1, 1))


def _between_turns(x):
    """Index ranges of x between the points where it turns back (each
    range ends on the next one's first point, so the pieces join)."""
    if len(x) < 3:
        return [(0, len(x))]
    d = np.sign(np.diff(x))
    turns = [i + 1 for i in range(len(d) - 1) if d[i] != 0 and d[i + 1] == -d[i]]
    edges = [0] + turns + [len(x) - 1]
    return [(a, b + 1) for a, b in zip(edges[:-1], edges[1:])]


# the marker of `_whirls`, in the trace figure and the phase sweep panel
WHIRL = dict(marker="o", ls="none", ms=3.5, mfc="none", mew=0.8)


def _whirls(st, stable):
    """The stored points (`st` a stability dict, `stable` the fold count's
    verdict per point) where the growth rates call unstable what the fold
    count calls stable: an even count, so complex pairs, a whirl (README,
    "Stability"); an odd count beside a fold is the fold's own real rate,
    h^2 away."""
    n = st["unstable_modes"]
    return st["index"][(n > 0) & (n % 2 == 0) & stable[st["index"]]]


def _save(fig, path, before_replace=None):
    """The figure written beside `path` and renamed onto it, as the HDF5
    files are (`continuation.storage.atomic_path`): a signal while it is
    drawn or written leaves an old figure of that name as it was, and
    `before_replace()` may raise to stop the rename."""
    from continuation.storage import atomic_path
    with atomic_path(path, before_replace) as tmp:
        fig.savefig(tmp, dpi=120, format=os.path.splitext(os.fspath(path))[1][1:] or None)


def _rod_terms(attrs):
    """Gamma, rho and kappa_r for a title, where they are not the paper's."""
    out = ""
    for key, name, paper in (("gamma", "Gamma", 1.0), ("rho", "rho", 0.5),
                             ("kappa_r", "kappa_r", 0.0)):
        v = float(attrs.get(key, paper))
        if v != paper:
            out += f", {name} = {v:.3g}"
    return out


def _inside(a, chi, chi_max):
    """A point inside the region that a curve from chi_max down and back
    up to chi_max closes with chi_max: at a chi halfway down (in log) to
    the curve's lowest, midway between where the curve first comes down
    through it from either end (not the mean alpha of the curve, which a
    curve bulging sideways puts outside)."""
    at = min(math.sqrt(chi_max * float(np.min(chi))), chi_max / 2.2)
    below = np.flatnonzero(chi < at)
    if not len(below):
        return float(np.mean(a)), at
    i, j = below[0], below[-1]

    def cross(k, m):  # between points k and m, where chi passes `at` (log)
        t = math.log(at / chi[k]) / math.log(chi[m] / chi[k])
        return a[k] + t * (a[m] - a[k])
    lo = cross(i - 1, i) if i > 0 else a[i]
    hi = cross(j + 1, j) if j + 1 < len(a) else a[j]
    return 0.5 * (lo + hi), at


def plot_phase(attrs, curves, cusp, sweeps, path, title=None, before_replace=None, hopf=None):
    """Fig. 4 of the paper: left the (alpha, chi) plane with the fold curves
    (dashed), the bistable region shaded and the cusp, and any Hopf curves
    (`hopf`, of `io.read_hopf_curves`: dotted); right z_end against alpha at
    several chi from the sweeps."""
    plt = _pyplot()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.4))
    chi_max = float(attrs.get("chi_max", 1e4))
    amin, amax = float(attrs.get("alpha_min_deg", 30)), float(attrs.get("alpha_max_deg", 150))
    # a curve is the boundary of a region closed by chi_max only where both
    # its ends are on chi_max: one that ends on an alpha bound or on the
    # lower chi bound encloses nothing that it alone can say is bistable
    # (closed through chi_max, a bulge into a narrow window was shaded where
    # the rod is monostable, and curves from chi = 10 drew a false strip)
    shaded = [name for name, c in curves.items()
              if len(c["chi"]) and abs(c["chi"][0] / chi_max - 1) < 1e-9
              and abs(c["chi"][-1] / chi_max - 1) < 1e-9]
    for name, c in curves.items():
        a, chi = c["alpha_deg"], c["chi"]
        if name in shaded:
            ax1.fill(np.concatenate([a, [a[-1], a[0]]]),
                     np.concatenate([chi, [chi_max, chi_max]]), color="C2", alpha=0.25, lw=0,
                     label="bistable" if name == shaded[0] else None)
        ax1.plot(a, chi, "--", color="k", lw=1.5, label="fold curve" if name.endswith("_0")
                 else None)
    for k, h in enumerate((hopf or {}).values()):
        ax1.plot(h["alpha_deg"], h["chi"], ":", color="C3", lw=2.0,
                 label="Hopf curve (a stable state starts to whirl)" if k == 0 else None)
    if cusp:
        more = len(cusp["all"]["chi"]) - 1 if "all" in cusp else 0
        label = f"cusp ({cusp['alpha_deg']:.2f} deg, chi = {cusp['chi']:.0f})"
        if more:
            ax1.plot(cusp["all"]["alpha_deg"][1:], cusp["all"]["chi"][1:], "r*", ms=9,
                     label=f"{more} more cusp{'s' if more > 1 else ''}")
        ax1.plot([cusp["alpha_deg"]], [cusp["chi"]], "r*", ms=13, label=label)
    ax1.set_yscale("log")
    ax1.set_xlim(amin, amax)
    # (the Hopf curves too: without a fold curve they fell below the axis;
    # campaign 7)
    low = [c["chi"].min() for c in curves.values()] + \
        [h["chi"].min() for h in (hopf or {}).values() if len(h["chi"])] + [chi_max]
    ax1.set_ylim(min(low) / 3, chi_max)
    ylo, yhi = ax1.get_ylim()
    # (above the legend, which Hopf curves make taller)
    yt = ylo * (yhi / ylo) ** 0.32 if hopf else ylo * 2
    ax1.text(amin + 0.12 * (amax - amin), yt, "extends", fontsize=12)
    ax1.text(amax - 0.25 * (amax - amin), yt, "folds", fontsize=12)
    if shaded:
        c = curves[shaded[0]]
        ax1.text(*_inside(c["alpha_deg"], c["chi"], chi_max), "bistable", ha="center",
                 va="center", fontsize=12)
    if len(shaded) < len(curves):
        ax1.text(0.02, 0.02, "unshaded: curves not ending on chi_max at both ends",
                 transform=ax1.transAxes, fontsize=8, color="0.3")
    ax1.set_xlabel(r"kink angle $\alpha$ (deg)")
    ax1.set_ylabel(r"$\chi$")
    ax1.set_title("(a) phase diagram")
    if curves or cusp or hopf:
        ax1.legend(fontsize=7 if hopf else 8, loc="lower right")
    if not (curves or cusp):
        ax1.text(0.5, 0.5, f"no fold curve up to chi = {chi_max:g}", transform=ax1.transAxes,
                 ha="center", fontsize=10, color="0.3")
    turned = whirls = False
    for i, (chi, bs) in enumerate(sorted(sweeps.items())):
        for j, (b, d) in enumerate(sorted(bs.items())):
            # stable (solid) from its start, a state traced from rest, to the
            # first turn in alpha, and after every second one (the fold
            # count, as in the trace figure); the sweep from the folded end
            # thinner
            a, z = d["alpha_deg"], d["z_end"]
            folds = np.full(len(a), -1, dtype=np.int64)  # passed before each point
            for k, (lo, hi) in enumerate(_between_turns(a)):
                ax2.plot(a[lo:hi], z[lo:hi], "-" if k % 2 == 0 else "--",
                         color=f"C{i}", lw=1.5 if j == 0 else 1.0,
                         label=f"chi = {chi:g}" if j == 0 and k == 0 else None)
                turned = turned or k > 0
                # (a turning point is the end of the stretch before it)
                folds[lo:hi][folds[lo:hi] < 0] = k
            st = d.get("stability")
            if st is not None:
                idx = _whirls(st, folds % 2 == 0)
                ax2.plot(a[idx], z[idx], color=f"C{i}", **WHIRL)
                whirls = whirls or len(idx) > 0
    if turned:
        ax2.plot([], [], "--", color="0.4", label="unstable (fold count)")
    if whirls:
        ax2.plot([], [], color="0.4", label="whirls (growth rates)", **WHIRL)
    l1 = float(attrs.get("l1", 2 / 3))
    for zref, txt in [(1.0, "fully extended"), (2 * l1 - 1, "fully folded")]:
        ax2.axhline(zref, color="0.6", lw=0.8, ls=":")
        ax2.text(0.01, zref, txt, transform=ax2.get_yaxis_transform(), va="bottom",
                 fontsize=8, color="0.4")
    ax2.set_xlabel(r"kink angle $\alpha$ (deg)")
    ax2.set_ylabel(r"$z_{end}$")
    ax2.set_title("(b) sweeps in alpha at fixed chi (hysteresis)")
    if sweeps:
        ax2.legend(fontsize=8, loc="center left")
    else:
        ax2.set_xlim(amin, amax)
        ax2.text(0.5, 0.5, "no sweeps", transform=ax2.transAxes, ha="center", fontsize=10,
                 color="0.3")
    fig.suptitle(title or (f"l1 = {l1:.4g}, G = {float(attrs.get('gravity', 0)):.4g}"
                           f"{_rod_terms(attrs)}, {int(attrs.get('nodes', 0))} nodes, "
                           f"{attrs.get('scheme', 'box')}"), fontsize=10)
    _layout(fig, attrs)
    _save(fig, path, before_replace)
    plt.close(fig)
    return path
