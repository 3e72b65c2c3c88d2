"""The `twirl` command line."""
import argparse
import json
import math
import os
import re
import signal
import sys

import numpy as np

from relax import SCHEMES

from ._processes import _Side, _Signals
from .model import OBSERVABLES
from .parameters import degrees_as_given



class _Parser(argparse.ArgumentParser):
    """Errors as one line on stderr and exit code 2, never a traceback."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        # what argparse takes for a negative number, not an option: its own
        # pattern misses exponents (--gravity -1e3 was "expected one
        # argument"); no option here looks like a number
        self._negative_number_matcher = re.compile(
            r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.IGNORECASE)

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def _int_at_least(low, high=None):
    """An argparse type: an integer >= low (and <= high)."""
    def parse(text):
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if v < low:
            raise argparse.ArgumentTypeError(f"must be at least {low}, got {v}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"must be at most {high:.0e}, got {v}")
        return v
    return parse


def _mesh_points():
    from .solve import MAX_NODES
    return _int_at_least(8, MAX_NODES)


_steps = _int_at_least(1)


def _real(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _add_rod_arguments(p, with_chi=True):
    if with_chi:
        p.add_argument("--chi", type=_real, required=True,
                       help="dimensionless rotation rate zeta_perp omega L^4 / A, >= 0")
    p.add_argument("--alpha", type=_real, default=90.0,
                   help="exterior kink angle in degrees, 0..180 (default 90)")
    p.add_argument("--l1", type=_real, default=2.0 / 3.0,
                   help="kink position L1/L, 0 < l1 < 1 (default 2/3)")
    p.add_argument("--gravity", type=_real, default=0.0,
                   help="net weight per length G = w L^3 / A along +z (default 0)")
    p.add_argument("--gamma", type=_real, default=1.0,
                   help="twist-to-bend stiffness ratio C/A, > 0 (default 1)")
    p.add_argument("--rho", type=_real, default=0.5,
                   help="drag anisotropy zeta_par/zeta_perp, > 0 (default 0.5)")
    p.add_argument("--kappa-r", type=_real, default=0.0,
                   help="rotational drag zeta_r/(zeta_perp L^2), >= 0 (default 0)")


def _parameters(args):
    from .parameters import RodParameters
    if not 0.0 <= args.alpha <= 180.0:
        raise ValueError(f"--alpha = {args.alpha:g} is out of range: allowed 0 <= alpha <= 180 degrees")
    names = {"chi": "--chi", "l1": "--l1", "G": "--gravity", "Gamma": "--gamma",
             "rho": "--rho", "kappa_r": "--kappa-r"}
    try:
        return RodParameters(chi=getattr(args, "chi", 0.0), alpha=math.radians(args.alpha), l1=args.l1,
                             G=args.gravity, Gamma=args.gamma, rho=args.rho,
                             kappa_r=args.kappa_r)
    except ValueError as e:
        msg = str(e)
        for k, flag in names.items():
            if msg.startswith(k + " "):
                msg = flag + msg[len(k):]
                break
        raise ValueError(msg) from None


def _parameter_record(params):
    return dict(chi=params.chi, alpha_deg=degrees_as_given(params.alpha), l1=params.l1,
                gravity=params.G, gamma=params.Gamma, rho=params.rho, kappa_r=params.kappa_r)


def _check_rtol_flag(args):
    if args.rtol is not None and not 1e-13 <= args.rtol < 1:
        raise ValueError(f"--rtol = {args.rtol:g} is out of range: allowed 1e-13 <= rtol < 1")


def _cmd_solve(args):
    from .solve import BranchNotFound, ConvergenceError, solve
    params = _parameters(args)
    _check_rtol_flag(args)
    if args.stability:
        from .stability import check_stability_parameters
        check_stability_parameters(params, "--chi")
    import warnings
    # the library's warnings (a target missed, a mesh that does not resolve
    # the rod) go to stderr as always, and into the JSON record, whose
    # reader may never look at stderr
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            # the continuations on the way check for a signal at every point,
            # and the Newton carries of a fine mesh before every factorization
            sol = solve(params, nodes=args.nodes, branch=args.branch, scheme=args.scheme,
                        rtol=args.rtol, error_estimate=args.error_estimate,
                        progress=lambda value: _Signals.check())
        except (ConvergenceError, BranchNotFound) as e:
            sol, failed = None, e
        else:
            if args.stability:
                from .stability import growth_rates_of
                _Signals.check()
                lam, on = growth_rates_of(sol, check=True)
    for w in caught:
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    if sol is None:
        sys.stderr.write(f"twirl solve: {failed}\n")
        return 1
    _Signals.check()
    record = dict(parameters=_parameter_record(params), branch=args.branch)
    record.update({k: getattr(sol, k) for k in OBSERVABLES})
    record.update(converged=sol.converged, newton_iterations=sol.newton_iterations,
                  residual_norm=sol.residual_norm, nodes=sol.nodes, scheme=sol.scheme)
    if sol.error_estimate is not None:
        record["error_estimate"] = sol.error_estimate
    if sol.richardson is not None:
        record["richardson"] = sol.richardson
    if args.stability:
        from .stability import SHOWN_RATES, count_unstable
        record["stability"] = dict(unstable_modes=count_unstable(lam), nodes=on,
                                   growth_rates=[[float(x.real), float(x.imag)]
                                                 for x in lam[:SHOWN_RATES]])
    record["warnings"] = [" ".join(str(w.message).split()) for w in caught]
    if args.json:
        print(json.dumps(record))
    else:
        par = record["parameters"]
        print("twirl solve: " + ", ".join(f"{k} = {v:.6g}" for k, v in par.items())
              + f", branch {args.branch}")
        for k in OBSERVABLES:
            print(f"  {k:<18s}{record[k]: .12g}")
        print(f"  {'converged':<18s} {sol.converged}")
        print(f"  {'newton_iterations':<18s} {sol.newton_iterations}")
        print(f"  {'residual_norm':<18s} {sol.residual_norm:.3e}")
        print(f"  {'nodes':<18s} {sol.nodes}")
        print(f"  {'scheme':<18s} {sol.scheme}")
        if sol.error_estimate is not None:
            print("  estimated errors: " + ", ".join(f"{k} {v:.1e}" for k, v in
                                                     sol.error_estimate.items()))
        if args.stability:
            st = record["stability"]
            print(f"  {'unstable_modes':<18s} {st['unstable_modes']} (on {st['nodes']} nodes)")
            print("  growth rates: " + ", ".join(f"{real:.4g}{imag:+.4g}i"
                                                 for real, imag in st["growth_rates"]))
    return 0


def _cannot_create_in(d):
    """Why the output cannot be written in directory d, or None: a probe
    file, made and removed at once, as the run's temporary file is made
    and renamed.  (os.access answers for the permission bits, which root
    bypasses: as root it let /proc and /sys through, and the write after
    the whole run failed with exit 1; campaign 10, S10.)"""
    import tempfile
    try:
        fd, probe = tempfile.mkstemp(dir=d, prefix=".twirl-probe-")
    except OSError as e:
        return f"no file can be made ({e.strerror or type(e).__name__})"
    os.close(fd)
    try:
        os.unlink(probe)
    except OSError as e:  # (an append-only directory: the run's rename fails too)
        return f"a file made cannot be removed or renamed ({e.strerror or type(e).__name__})"
    return None


def _check_output(path, flag):
    """Fail before any work if `path` cannot be written."""
    if not path:
        raise ValueError(f"{flag}: the file name is empty")
    if os.path.isdir(path) or path.endswith(os.sep):
        raise ValueError(f"{flag} {path!r} is a directory")
    d = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(d):
        raise ValueError(f"{flag} {path!r}: directory {d!r} does not exist")
    why = _cannot_create_in(d)
    if why:
        raise ValueError(f"{flag} {path!r}: {why} in directory {d!r}")
    # the file is first written under a longer name beside it (a child of
    # twirl paper writes with its own pid: the longest a pid can be here)
    from continuation.storage import temporary_path
    most = os.pathconf(d, "PC_NAME_MAX")
    pid_max = 4194304  # (Linux's limit, /proc/sys/kernel/pid_max)
    extra = len(os.path.basename(temporary_path(path, pid_max))) - len(os.path.basename(path))
    if len(os.fsencode(os.path.basename(path))) + extra > most:
        raise ValueError(f"{flag} {path!r}: file name too long (at most {most - extra} bytes "
                         "here)")


def _progress(args):
    """The per-point hook of a trace (interrupt check, progress bar) and the bar."""
    bar = None
    if not args.quiet:
        from tqdm import tqdm
        bar = tqdm(total=None, unit=" pts", file=sys.stderr, leave=False,
                   bar_format="{desc} {n_fmt}{unit} [{elapsed}]")

    def hook(phase, value):
        _Signals.check()
        if bar is not None:
            what = f"alpha = {math.degrees(value):.4g} deg" if phase == "search alpha" \
                else f"chi = {value:.4g}"
            bar.set_description_str(f"{phase}: {what}", refresh=False)
            bar.update(1)
        return False
    return hook, bar


def run_trace(params, args, out, plot=None, quiet=False):
    """Trace, write `out` atomically, optionally plot; print a summary."""
    from .io import read_trace, write_trace
    from .trace import default_options, trace
    args.quiet = quiet or getattr(args, "quiet", False)
    hook, bar = _progress(args)
    try:
        steps = getattr(args, "max_steps", None)
        result = trace(params, args.chi_max, chi_min=args.chi_min, nodes=args.nodes,
                       scheme=args.scheme, error_estimate=getattr(args, "error_estimate", False),
                       profile_stride=args.profile_stride, progress=hook,
                       rtol=getattr(args, "rtol", None),
                       options=default_options(max_steps=steps) if steps else None)
    finally:
        if bar is not None:
            bar.close()
    if getattr(args, "stability", False):
        from .stability import trace_stability
        trace_stability(result, progress=_Signals.check)
    # (a signal while the file is written: the old file stays, exit 130)
    write_trace(out, result, before_replace=_Signals.check)
    if result.rtol is not None:
        print(f"rtol = {result.rtol:g}: scheme {result.scheme}, {result.mesh.nodes} nodes")
    for rb in result.branches:
        b = rb.branch
        print(f"branch {rb.name}: {rb.label}, contains_rest = {rb.contains_rest}, "
              f"{len(b)} points, chi {min(b.value):.4g} .. {max(b.value):.4g}, "
              f"{len(b.folds)} fold(s); {b.stop_reason}")
        for f in b.folds:
            print(f"  fold on {rb.name}: chi = {f.value:.10g}, z_end = {f.values['z_end']:.8f}, "
                  f"twist_held = {f.values['twist_held']:.6g}"
                  + ("" if f.det_sign_changed else " (det indicator disagrees)"))
            if f.error_estimate:
                print(f"    estimated error: chi {f.error_estimate['chi']:.2g}, "
                      f"z_end {f.error_estimate['z_end']:.2g}")
        if rb.end_error_estimate:
            print(f"  end at chi = {result.chi_max:g}: " + ", ".join(
                f"{k} = {rb.end_values[k]:.10g} (estimated error {e:.2g})"
                for k, e in rb.end_error_estimate.items()))
        if rb.stability is not None:
            from .stability import runs
            st = rb.stability
            print(f"  stability at {len(st['index'])} stored points (on {st['nodes']} nodes), "
                  "unstable modes: " + ", ".join(
                      f"{c} for chi {a:.4g} .. {z:.4g}" for c, a, z in
                      runs(np.asarray(b.value)[st["index"]], st["unstable_modes"])))
            print("  " + _check_line(st))
            for line in _hopf_lines(st.get("hopf", ()), "chi"):
                print(line)
    for note in result.notes:
        print(f"note: {note}")
    if plot:
        from .plots import plot_trace
        attrs, branches = read_trace(out)
        plot_trace(attrs, branches, plot, before_replace=_Signals.check)
    return result


def _check_plot(path, flag="--plot"):
    """A figure's file writable, matplotlib there, and a format it writes
    named by the extension (without one it would write path + '.png')."""
    _check_output(path, flag)
    from .plots import _pyplot
    _pyplot()
    from matplotlib.backend_bases import FigureCanvasBase
    formats = FigureCanvasBase.get_supported_filetypes()
    ext = os.path.splitext(path)[1][1:].lower()
    if ext not in formats:
        raise ValueError(f"{flag} {path!r}: the extension names no format matplotlib writes "
                         f"(allowed {', '.join(sorted(formats))})")


def _check_outputs(args):
    """-o and --plot writable, two files, and what a plot needs."""
    _check_output(args.output, "-o")
    if args.plot:
        _check_plot(args.plot)
        if os.path.abspath(args.plot) == os.path.abspath(args.output):
            raise ValueError(f"--plot {args.plot!r} is the -o file: the figure would replace "
                             "the HDF5 output")


def _cmd_trace(args):
    params = _parameters(args)
    if not args.chi_min > 0:
        raise ValueError(f"--chi-min = {args.chi_min:g} is out of range: allowed > 0")
    if not args.chi_max > args.chi_min:
        raise ValueError(f"--chi-max = {args.chi_max:g} is out of range: allowed "
                         f"--chi-max > --chi-min = {args.chi_min:g}")
    return _written(run_trace, params, args, "trace")


def _written(run, params, args, command):
    """The tail of `trace` and `phase`: the flags checked, the run, and a
    line naming the files, or exit 1 where the run could not converge."""
    _check_rtol_flag(args)
    _check_outputs(args)
    from .solve import ConvergenceError
    try:
        run(params, args, args.output, args.plot)
    except ConvergenceError as e:
        sys.stderr.write(f"twirl {command}: {e}\n")
        return 1
    print(f"wrote {args.output}" + (f" and {args.plot}" if args.plot else ""))
    return 0


def _cmd_plot(args):
    import h5py
    from .io import read_hopf_curves, read_phase, read_trace
    from .plots import plot_phase, plot_trace
    _check_plot(args.output, "-o")
    if os.path.abspath(args.output) == os.path.abspath(args.input):
        raise ValueError(f"-o {args.output!r} is the input file: the figure would replace it")
    try:
        with h5py.File(args.input, "r") as f:
            # (by its groups where the attribute is gone: a phase file
            # without it was called "not a twirl trace file"; campaign 17)
            kind = f.attrs.get("kind", "twirl phase" if "fold_curves" in f else "")
    except (OSError, ValueError):
        kind = ""
    if kind == "twirl phase":
        plot_phase(*read_phase(args.input), args.output, before_replace=_Signals.check,
                   hopf=read_hopf_curves(args.input))
    else:
        attrs, branches = read_trace(args.input)
        plot_trace(attrs, branches, args.output, before_replace=_Signals.check)
    print(f"wrote {args.output}")
    return 0


def run_phase(params, args, out, plot=None):
    """Phase diagram, written atomically to `out`, optionally plotted."""
    from .io import read_hopf_curves, read_phase, write_phase
    from .phase import phase
    _Signals.check()
    result = phase(params, alpha_min=math.radians(args.alpha_min),
                   alpha_max=math.radians(args.alpha_max), chi_max=args.chi_max,
                   nodes=args.nodes, jobs=args.jobs, scheme=args.scheme,
                   seed_alpha=math.radians(_seed_alpha(args)),
                   sweeps=getattr(args, "sweeps", None),
                   progress=lambda v: _Signals.check(),
                   error_estimate=getattr(args, "error_estimate", False),
                   rtol=getattr(args, "rtol", None),
                   stability=getattr(args, "stability", False),
                   hopf_curves=getattr(args, "hopf_curves", False))
    _Signals.check()
    write_phase(out, result, before_replace=_Signals.check)
    if result.rtol is not None:
        print(f"rtol = {result.rtol:g}: scheme {result.scheme}, {result.mesh.nodes} nodes")
    for c in result.fold_curves:
        print(f"{c.name}: {len(c.chi)} points, alpha {math.degrees(c.first.min()):.4g} .. "
              f"{math.degrees(c.first.max()):.4g} deg, chi {c.chi.min():.4g} .. "
              f"{c.chi.max():.4g}; {_ends(c.stop_reasons)}")
    for i, cu in enumerate(result.cusps):
        print(f"cusp: alpha = {math.degrees(cu.point[0]):.8g} deg, chi = {cu.point[1]:.8g}, "
              f"z_end = {cu.values['z_end']:.6f}")
        est = result.cusp_estimates[i] if i < len(result.cusp_estimates) else None
        if est is not None:
            r = ""
            if est.richardson:
                r = (f"; Richardson alpha = {math.degrees(est.richardson['alpha']):.8g} deg, "
                     f"chi = {est.richardson['chi']:.8g}")
            print(f"  estimated error: alpha {math.degrees(est.error['alpha']):.2g} deg, "
                  f"chi {est.error['chi']:.2g}, z_end {est.error['z_end']:.2g}{r}")
    if not result.cusps:
        print("cusp: none in range")
    for c in result.fold_curves:
        if c.seed_estimate:
            print(f"{c.name} starts at the fold chi = {c.seed.value:.8g} (alpha = "
                  f"{math.degrees(result.seed_alpha):g} deg); estimated error: chi "
                  f"{c.seed_estimate['chi']:.2g}, z_end {c.seed_estimate['z_end']:.2g}")
    for line in _chi_max_lines(result.fold_curves, args.chi_max):
        print(line)
    for sw in result.sweeps:
        st = sw.get("stability")
        if st is not None and len(st["index"]):
            from .stability import runs
            print(f"sweep at chi = {sw['chi']:g} from {sw['start']}: stability at "
                  f"{len(st['index'])} points (on {st['nodes']} nodes), unstable modes: " +
                  ", ".join(f"{c} for alpha {a:.4g} .. {z:.4g} deg" for c, a, z in
                            runs(np.degrees(sw["alpha"][st["index"]]), st["unstable_modes"])))
            print("  " + _check_line(st))
            for line in _hopf_lines(st.get("hopf", ()), "alpha", " deg", math.degrees):
                print(line)
    for k, cv in enumerate(result.hopf_curves or ()):
        a, c = np.degrees(cv.alpha), cv.chi
        print(f"hopf_curve_{k} from alpha = {math.degrees(cv.seed[0]):.8g} deg, chi = "
              f"{cv.seed[1]:g} ({cv.unstable_modes[0]} -> {cv.unstable_modes[1]} unstable "
              f"modes): {len(a)} points, alpha {a.min():.4g} .. {a.max():.4g} deg, chi "
              f"{c.min():.4g} .. {c.max():.4g}; ends: {cv.stop_reasons[0]}; "
              f"{cv.stop_reasons[1]}")
        for chi, alpha in cv.crossings:
            print(f"  crosses chi = {chi:g} at alpha = {math.degrees(alpha):.8g} deg")
    for note in result.notes:
        print(f"note: {note}")
    if plot:
        from .plots import plot_phase
        plot_phase(*read_phase(out), plot, before_replace=_Signals.check,
                   hopf=read_hopf_curves(out))
    return result


def _hopf_lines(hopf, key, unit="", shown=float):
    """The located Hopf points of `stability.hopf_along` (parameter `key`,
    printed as `shown` of it with `unit`), and those that were not."""
    out = []
    for h in hopf:
        c0, c1 = h["unstable_modes"]
        if "error" in h:
            out.append(f"  Hopf point ({c0} -> {c1} unstable modes) after point "
                       f"{h['after_point']} not located: {h['error']}")
        else:
            rich = (f", Richardson {key} = {shown(h[key + '_richardson']):.8g}{unit}"
                    if key + "_richardson" in h else "")
            out.append(f"  Hopf point: a complex pair crosses at {key} = {shown(h[key]):.8g}{unit} "
                       f"({c0} -> {c1} unstable modes), frequency {h['frequency']:.4g}; "
                       f"estimated error {shown(h[key + '_error_estimate']):.2g}{unit}{rich}")
    return out


def _check_line(st):
    """What the stability check on the halved mesh found (the warning
    names the points)."""
    ck = st["check"]
    bad, n = len(ck["unresolved"]), len(ck["index"])
    short = ck["runs_unchecked"]
    if not n:
        return (f"not checked on {ck['nodes']} nodes: no run of equal counts has a stored point "
                f"away from its ends (more with --profile-stride)")
    return (f"checked on {ck['nodes']} nodes inside {n} run{'s' * (n != 1)}: "
            + ("the same counts and leading rates" if not bad else
               f"{bad} differ (see the warning)")
            + (f"; {short} run{'s' * (short != 1)} too short to check" if short else ""))


def _deg_errors(*ends):
    """The ends' estimated errors in alpha, in degrees; "not estimated"
    for one whose estimate could not be made."""
    errs = [e.error["alpha"] for e in ends]
    if not any(math.isnan(e) for e in errs):
        return ", ".join(f"{math.degrees(e):.2g}" for e in errs) + " deg"
    return ", ".join("not estimated" if math.isnan(e) else f"{math.degrees(e):.2g} deg"
                     for e in errs)


def _chi_max_lines(curves, chi_max):
    """What the fold curves say at chi_max: the bistable range between a
    curve's two ends there, and the crossings of curves that meet it once."""
    from .phase import point_on_curve
    lines, single = [], []
    for c in curves:
        if c.ends:
            ends = sorted(c.ends, key=lambda e: e.coarse["alpha"])
            hits = [math.degrees(e.coarse["alpha"]) for e in ends]
        else:
            ends, hits = None, sorted(math.degrees(q[0]) for q in
                                      point_on_curve(c, 1, chi_max))
        if len(hits) >= 2:
            est = f" (estimated errors {_deg_errors(ends[0], ends[-1])})" if ends else ""
            lines.append(f"bistable at chi = {chi_max:g}: alpha in [{hits[0]:.6g}, "
                         f"{hits[-1]:.6g}] deg{est}")
        else:
            single += [(h, c.name) for h in hits]
    if len(single) >= 2:
        # which stretches between such crossings are bistable depends on
        # what lies beyond the alpha range (a tester's run had both curves
        # end at chi = 10), so they are said as they are
        lines.append(f"fold curves meet chi = {chi_max:g} once each: " +
                     ", ".join(f"{name} at alpha = {h:.6g} deg" for h, name in sorted(single)))
    return lines


def _seed_alpha(args):
    """--seed-alpha, or 90 deg, or the middle of the range when 90 is outside."""
    seed = getattr(args, "seed_alpha", None)
    if seed is not None:
        return seed
    return 90.0 if args.alpha_min <= 90.0 <= args.alpha_max else \
        0.5 * (args.alpha_min + args.alpha_max)


def _cmd_phase(args):
    if not 0 <= args.alpha_min < args.alpha_max <= 180:
        raise ValueError(f"--alpha-min {args.alpha_min:g}, --alpha-max {args.alpha_max:g}: "
                         "allowed 0 <= alpha-min < alpha-max <= 180 degrees")
    from .phase import CHI_FLOOR
    if not args.chi_max > CHI_FLOOR:
        raise ValueError(f"--chi-max = {args.chi_max:g} is out of range: allowed > "
                         f"{CHI_FLOOR:g} (the fold curves are followed down to chi = "
                         f"{CHI_FLOOR:g})")
    for c in args.sweeps or ():
        if not 0 < c <= args.chi_max:
            raise ValueError(f"--sweeps: chi = {c:g} is out of range: allowed 0 < chi <= "
                             f"--chi-max = {args.chi_max:g}")
    if not args.alpha_min <= _seed_alpha(args) <= args.alpha_max:
        raise ValueError(f"--seed-alpha = {args.seed_alpha:g} is out of range: allowed "
                         f"--alpha-min <= seed-alpha <= --alpha-max ({args.alpha_min:g} .. "
                         f"{args.alpha_max:g})")
    if args.jobs < 1:
        raise ValueError(f"--jobs = {args.jobs} is out of range: allowed >= 1")
    return _written(run_phase, _parameters(args), args, "phase")


def _ends(reasons):
    """Why a fold curve, followed both ways from its seed, stopped at each
    end (a bound in alpha, radians to the library, in degrees)."""
    from .io import in_degrees
    reasons = [in_degrees(r) for r in reasons]
    if len(reasons) != 2:
        return "; ".join(reasons)
    if reasons[0] == reasons[1]:
        return f"both ends: {reasons[0]}"
    return f"one end: {reasons[0]}; the other: {reasons[1]}"


def _slope(chi, tw, lo, hi):
    m = (chi >= lo) & (chi <= hi)
    if m.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(chi[m]), np.log(np.abs(tw[m])), 1)[0])


def _mesh_words(params, nodes):
    """--nodes N and the node count of its mesh, as a figure's title gives it."""
    from .model import rod_mesh
    return f"N = {nodes} ({rod_mesh(params, nodes).nodes} nodes)"


def _cmd_paper(args):
    from .parameters import RodParameters
    if args.jobs is None:
        args.jobs = min(2, len(os.sched_getaffinity(0)))
    if args.jobs < 1:
        raise ValueError(f"--jobs = {args.jobs} is out of range: allowed >= 1")
    if os.path.exists(args.output) and not os.path.isdir(args.output):
        raise ValueError(f"-o {args.output!r} is a file: twirl paper writes into a directory")
    from .plots import _pyplot
    _pyplot()  # (before the directory is made: a refusal leaves nothing behind)
    try:
        os.makedirs(args.output, exist_ok=True)
    except OSError as e:
        raise ValueError(f"-o {args.output!r}: cannot make the directory ({e.strerror})") from None
    # every file, before any work (a directory in the way of fig4.h5 failed
    # after the trace, with exit code 1)
    for name in ("fig3.h5", "fig3.png", "fig4.h5", "fig4.png", "fig4_gravity.h5",
                 "fig4_gravity.png"):
        _check_output(os.path.join(args.output, name), "-o")
    from .trace import DEFAULT_TRACE_NODES, DEFAULT_TRACE_SCHEME
    given = args.scheme  # (for Fig. 4, whose default is phase's)
    args.scheme = args.scheme or DEFAULT_TRACE_SCHEME
    params = RodParameters(chi=0.0, alpha=math.radians(87.0), l1=2 / 3, G=6.79, Gamma=1.0,
                           rho=0.5)
    args.chi_min, args.chi_max, args.profile_stride = 1e-2, 1e4, 0
    # the figures' folds and cusps come with their accuracy (a few % more time)
    args.error_estimate = True
    h5 = os.path.join(args.output, "fig3.h5")
    png = os.path.join(args.output, "fig3.png")
    print("Fig. 3: alpha = 87 deg, l1 = 2/3, G = 6.79, Gamma = 1, rho = 1/2, "
          f"chi = 1e-2 .. 1e4, {_mesh_words(params, args.nodes or DEFAULT_TRACE_NODES)}, "
          f"scheme {args.scheme}")
    result = run_trace(params, args, h5, png)
    conn = result.branches[0].branch
    chi, tw = conn.array("value"), conn.array("twist_held")
    print(f"twist slope on the connected branch: {_slope(chi, tw, 1e-2, 1.0):.4f} for chi in "
          f"[1e-2, 1], {_slope(chi, tw, 1e3, 1e4):.4f} for chi in [1e3, 1e4]")
    print(f"wrote {h5} and {png}")
    from .phase import DEFAULT_PHASE_NODES, DEFAULT_PHASE_SCHEME
    figs = (("fig4", 0.0), ("fig4_gravity", 6.79))
    # with two processes the two diagrams run side by side, each on one
    # (most of a diagram is its fold curve and cusp, which are serial)
    # --nodes and --scheme hold for every figure (they were Fig. 3's only)
    pa = argparse.Namespace(alpha_min=30.0, alpha_max=150.0, chi_max=1e4,
                            nodes=args.nodes, scheme=given or DEFAULT_PHASE_SCHEME,
                            jobs=max(1, args.jobs // len(figs)),
                            error_estimate=args.error_estimate)
    with _Side(args.jobs >= 2) as side:
        files = [(os.path.join(args.output, f"{tag}.h5"), os.path.join(args.output, f"{tag}.png"))
                 for tag, _ in figs]
        pending = [side.submit(_phase_report, (params.replace(G=G), pa, h5, png))
                   for (_, G), (h5, png) in zip(figs, files)]
        for (tag, G), (h5, png), job in zip(figs, files, pending):
            print(f"\nFig. 4{' with the experiment' + chr(39) + 's gravity' if G else ''}: "
                  f"l1 = 2/3, G = {G:g}, alpha = 30 .. 150 deg, chi up to 1e4, "
                  f"{_mesh_words(params, args.nodes or DEFAULT_PHASE_NODES)}, "
                  f"scheme {pa.scheme}")
            sys.stdout.write(side.result(job))
            print(f"wrote {h5} and {png}")
    return 0


def _phase_report(params, args, out, plot):
    """`run_phase`, its printed report returned as text (so that a child
    process sends back a few lines, not the diagram: the problem objects in
    a result would arrive with their numba kernels to compile again)."""
    import contextlib
    import io
    buf = io.StringIO()
    try:
        with contextlib.redirect_stdout(buf):
            run_phase(params, args, out, plot)
    except KeyboardInterrupt:
        if _Side.child:
            # unwound (the output being written removed); the parent has
            # said why, and a traceback per child would only add noise
            os._exit(130)
        raise
    return buf.getvalue()


def _add_trace_arguments(p, rtol=True):
    from .trace import DEFAULT_TRACE_NODES, DEFAULT_TRACE_SCHEME
    p.add_argument("--nodes", type=_mesh_points(), default=None,
                   help=f"N: mesh spacing about 1/N, N + 2 nodes with the kink's doubled one "
                   f"(default {DEFAULT_TRACE_NODES}, and a check of "
                   "the branch ends on the halved mesh that says when it does not resolve "
                   "the rod)")
    p.add_argument("--scheme", choices=SCHEMES, default=None,
                   help=f"discretization (default {DEFAULT_TRACE_SCHEME}: about 1e-8 relative "
                   "error up to chi = 1e4 with the default nodes"
                   f"{'; or the choice of --rtol' if rtol else ''})")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_error_estimate(p):
    p.add_argument("--error-estimate", action="store_true",
                   help="estimate the error of every fold (and cusp) by locating it again on "
                   "the mesh with every interval halved, and of the states at chi_max; and "
                   "trace again there (phase: its seed trace; trace: where the connected "
                   "branch folds), noting branches that fold otherwise")


def build_parser():
    from continuation import ContinuationOptions

    from .solve import DEFAULT_NODES, DEFAULT_SCHEME
    parser = _Parser(prog="twirl", description="Steady states of a twirled kinked rod "
                     "(Koehler & Powers, PRL 85, 4827 (2000)).")
    from . import __version__
    # (the version HDF5 output records as well)
    parser.add_argument("--version", action="version", version=f"twirl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    p = sub.add_parser("solve", help="one steady state and its observables")
    _add_rod_arguments(p)
    p.add_argument("--nodes", type=_mesh_points(), default=None,
                   help=f"N: mesh spacing about 1/N, N + 2 nodes with the kink's doubled one "
                   f"(default {DEFAULT_NODES}, and "
                   "a check on the halved mesh that warns when it does not resolve the rod)")
    p.add_argument("--branch", choices=("connected", "second"), default="connected",
                   help="the branch through rest, or the other state the fold count calls stable "
                   "(default connected)")
    p.add_argument("--scheme", choices=SCHEMES, default=None,
                   help=f"box (order 2), gauss2 (4), gauss3 (6) or gauss4 (8); default "
                   f"{DEFAULT_SCHEME}, or the choice of --rtol")
    p.add_argument("--rtol", type=_real, default=None,
                   help="relative accuracy target for z_end and twist_held (and x_end, "
                   "y_end relative to the rod's length): picks scheme and mesh (overrides "
                   "--nodes)")
    p.add_argument("--error-estimate", action="store_true",
                   help="estimate the error of every observable from the halved mesh")
    p.add_argument("--stability", action="store_true",
                   help="growth rates of the state from the rod's dynamics (on at most "
                   "200 nodes, see the README, \"Stability\")")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_solve)

    p = sub.add_parser("trace", help="every branch in chi into HDF5")
    _add_rod_arguments(p, with_chi=False)
    p.add_argument("--chi-max", type=_real, default=1e4, help="largest chi (default 1e4)")
    p.add_argument("--chi-min", type=_real, default=1e-2, help="smallest chi (default 1e-2)")
    p.add_argument("-o", "--output", required=True, help="HDF5 file to write")
    p.add_argument("--plot", help="also write this PNG")
    p.add_argument("--profile-stride", type=_int_at_least(0), default=0,
                   help="store the whole state of every k-th point (default: first and last)")
    p.add_argument("--max-steps", type=_steps, default=None,
                   help=f"continuation steps per branch, rejected ones included (default "
                   f"{ContinuationOptions.max_steps}; a rod with strong rotational drag can "
                   f"fold tens of times on the way to chi_max)")
    _add_trace_arguments(p)
    _add_error_estimate(p)
    p.add_argument("--rtol", type=_real, default=None,
                   help="relative accuracy target for the folds (chi, z_end) and for z_end "
                   "and twist_held at every branch's stable end at chi_max: picks scheme and "
                   "mesh (overrides --nodes), and checks it")
    p.add_argument("--stability", action="store_true",
                   help="growth rates at every stored state (--profile-stride) from the "
                   "rod's dynamics (see the README, \"Stability\")")
    p.set_defaults(func=_cmd_trace)

    from .phase import DEFAULT_PHASE_NODES, DEFAULT_PHASE_SCHEME
    p = sub.add_parser("phase", help="fold curves, cusp and alpha sweeps into HDF5")
    p.add_argument("--l1", type=_real, default=2.0 / 3.0, help="kink position (default 2/3)")
    p.add_argument("--gravity", type=_real, default=0.0, help="G (default 0)")
    p.add_argument("--gamma", type=_real, default=1.0, help="C/A (default 1)")
    p.add_argument("--rho", type=_real, default=0.5, help="drag anisotropy (default 0.5)")
    p.add_argument("--kappa-r", type=_real, default=0.0, help="rotational drag (default 0)")
    p.add_argument("--alpha-min", type=_real, default=30.0, help="degrees (default 30)")
    p.add_argument("--alpha-max", type=_real, default=150.0, help="degrees (default 150)")
    p.add_argument("--chi-max", type=_real, default=1e4, help="largest chi (default 1e4)")
    p.add_argument("--sweeps", type=_real, nargs="*", default=None, metavar="CHI",
                   help="chi of the sweeps in alpha, each <= --chi-max (default 500 1500 3000 "
                   "1e4, those up to --chi-max; none when the flag has no values)")
    p.add_argument("--seed-alpha", type=_real, default=None,
                   help="degrees: the angle of the trace in chi whose folds start the fold "
                   "curves (default 90, or the middle of the range when 90 is outside)")
    p.add_argument("--nodes", type=_mesh_points(), default=None,
                   help=f"N: mesh spacing about 1/N, N + 2 nodes with the kink's doubled one "
                   f"(default {DEFAULT_PHASE_NODES}, and a check of the seed "
                   "folds and the bistable range at chi_max on the halved mesh that says when "
                   "it does not resolve the rod)")
    p.add_argument("--scheme", choices=SCHEMES, default=None,
                   help=f"discretization (default {DEFAULT_PHASE_SCHEME}, or the choice of "
                   "--rtol)")
    p.add_argument("--jobs", type=int, default=1, help="parallel processes for the sweeps")
    p.add_argument("-o", "--output", required=True, help="HDF5 file to write")
    p.add_argument("--plot", help="also write this PNG")
    _add_error_estimate(p)
    p.add_argument("--rtol", type=_real, default=None,
                   help="relative accuracy target for the cusp (alpha, chi, z_end), the "
                   "seed folds (chi, z_end) and the ends of the bistable range at --chi-max "
                   "(alpha, z_end): picks scheme and mesh (overrides --nodes), and checks it")
    p.add_argument("--stability", action="store_true",
                   help="growth rates at every point of every sweep from the rod's dynamics "
                   "(see the README, \"Stability\")")
    p.add_argument("--hopf-curves", action="store_true",
                   help="the curves in (alpha, chi) through the sweeps' Hopf points where "
                   "a stable state starts to whirl (implies --stability)")
    p.set_defaults(func=_cmd_phase, alpha=90.0)

    p = sub.add_parser("plot", help="figures of a trace or phase file")
    p.add_argument("input", help="HDF5 file written by twirl trace, phase or paper")
    p.add_argument("-o", "--output", required=True, help="PNG to write")
    p.set_defaults(func=_cmd_plot)

    p = sub.add_parser("paper", help="reproduce the paper's Figs. 3 and 4 (HDF5 and PNG)")
    p.add_argument("-o", "--output", default="paper",
                   help="directory, made with its parents if missing (default ./paper)")
    p.add_argument("--jobs", type=int, default=None,
                   help="processes: with 2 or more the two Fig. 4 diagrams run side by side "
                   "(default: 2 if this process may use 2 cores, else 1)")
    _add_trace_arguments(p, rtol=False)
    p.set_defaults(func=_cmd_paper)
    return parser


def main(argv=None, exiting=None):
    """The `twirl` command: its exit code.  `exiting` (default: when argv
    is None, as the console script calls it) says the process ends with
    it, and main ends the process itself, without Python's shutdown.  That
    shutdown takes a few tenths of a second (numba, h5py, matplotlib), and
    puts back the default handlers first: a signal then gave 143 and
    nothing on stderr, although the run's files are whole (campaign 10,
    D3).  A signal after the run's last look at its flag, up to the exit,
    ends it with 130 and its line."""
    exiting = argv is None if exiting is None else exiting
    rc = _main(argv, exiting)
    if not exiting:
        return rc
    _flush()
    os._exit(rc)


def _flush():
    for stream in (sys.stdout, sys.stderr):
        if stream is None:  # (a descriptor closed at the start: `twirl solve >&-`)
            continue
        try:
            stream.flush()
        except (OSError, ValueError):
            pass


def _main(argv, exiting):
    parser = build_parser()
    args = parser.parse_args(argv)
    # a library warning (an accuracy target missed, a branch not followed
    # alike) is one line on stderr, as errors are
    import warnings
    shown = warnings.showwarning
    warnings.showwarning = lambda message, category, *rest: sys.stderr.write(
        f"twirl {args.command}: warning: {' '.join(str(message).split())}\n")
    # SIGINT and SIGTERM unwind the trace, so temporary files are removed;
    # a SIGINT ignored from the start stays ignored, as for a command run
    # with `&` from a script (a Ctrl-C meant for the job in the foreground
    # stopped it too; campaign 11)
    _Signals.pending = False
    taken = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) != signal.SIG_IGN:
        taken.append(signal.SIGINT)
    previous = {s: signal.signal(s, _Signals.handler) for s in taken}
    try:
        try:
            rc = args.func(args)
        except Exception as e:
            from relax import jit
            if not jit.is_cache_failure(e):
                raise
            # an unreadable numba cache: compile in memory and run again
            sys.stderr.write("twirl: numba cache unreadable; compiling without it\n")
            jit.without_cache()
            rc = args.func(args)
        # a signal that came after the last look at the flag (during a
        # plot, or the rates of solve --stability) still ends the run as
        # one: exit 0 said the run had gone as asked
        _Signals.check()
        return rc
    except BrokenPipeError:
        # the reader of stdout went away (`twirl solve | head -3`): no
        # traceback, and stdout on /dev/null so that the flush at exit is
        # quiet too; 141 is what a shell reports for a SIGPIPE death
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except ValueError as e:
        # one line, whatever the library's message held
        sys.stderr.write(f"twirl {args.command}: error: {' '.join(str(e).split())[:400]}\n")
        return 2
    except MemoryError:
        sys.stderr.write(f"twirl {args.command}: error: out of memory (fewer --nodes need "
                         "less)\n")
        return 1
    except OSError as e:
        # a file or stdout that cannot be written (a full disk, /dev/full)
        sys.stderr.write(f"twirl {args.command}: error: {' '.join(str(e).split())[:400]}\n")
        try:
            sys.stdout.flush()
        except OSError:  # else the flush at exit fails again, with a traceback
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except KeyboardInterrupt:
        sys.stderr.write(_interrupted(args.command))
        return 130
    finally:
        warnings.showwarning = shown
        for s, h in previous.items():
            signal.signal(s, _late_signal(args.command) if exiting else h)
        _Signals.pending = False  # (for a caller that goes on, as the tests do)


def _interrupted(command):
    # (a file finished before the signal is kept: a trace's HDF5 when the
    # signal came during its plot, the figures of twirl paper)
    kept = "; files finished before it are kept" if command != "solve" else ""
    return f"twirl {command}: interrupted; no partial output written{kept}\n"


def _late_signal(command):
    """The handler of a signal after the run, while the process exits: the
    run's files are whole, so 130 and the line at once."""
    def handler(signum, frame):
        try:
            _flush()
            os.write(2, _interrupted(command).encode())
        finally:
            os._exit(130)
    return handler


if __name__ == "__main__":
    sys.exit(main())
