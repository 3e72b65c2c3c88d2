"""The `twirl` command line."""
import argparse
import json
import math
import sys

from .model import OBSERVABLES


class _Parser(argparse.ArgumentParser):
    """Errors as one line on stderr and exit code 2, never a traceback."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        sys.exit(2)


def _positive_int(text):
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 8:
        raise argparse.ArgumentTypeError(f"must be at least 8, got {v}")
    return v


def _real(text):
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def _add_rod_arguments(p, chi_required=True):
    p.add_argument("--chi", type=_real, required=chi_required,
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
        return RodParameters(chi=args.chi, alpha=math.radians(args.alpha), l1=args.l1,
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
    return dict(chi=params.chi, alpha_deg=math.degrees(params.alpha), l1=params.l1,
                gravity=params.G, gamma=params.Gamma, rho=params.rho, kappa_r=params.kappa_r)


def _cmd_solve(args):
    from .solve import ConvergenceError, solve
    params = _parameters(args)
    try:
        sol = solve(params, nodes=args.nodes)
    except ConvergenceError as e:
        sys.stderr.write(f"twirl solve: not converged: {e}\n")
        return 1
    record = dict(parameters=_parameter_record(params))
    record.update({k: getattr(sol, k) for k in OBSERVABLES})
    record.update(converged=sol.converged, newton_iterations=sol.newton_iterations,
                  residual_norm=sol.residual_norm, nodes=sol.nodes)
    if args.json:
        print(json.dumps(record))
    else:
        par = record["parameters"]
        print("twirl solve: " + ", ".join(f"{k} = {v:.6g}" for k, v in par.items()))
        for k in OBSERVABLES:
            print(f"  {k:<18s}{record[k]: .12g}")
        print(f"  {'converged':<18s} {sol.converged}")
        print(f"  {'newton_iterations':<18s} {sol.newton_iterations}")
        print(f"  {'residual_norm':<18s} {sol.residual_norm:.3e}")
        print(f"  {'nodes':<18s} {sol.nodes}")
    return 0


def build_parser():
    from .solve import DEFAULT_NODES
    parser = _Parser(prog="twirl", description="Steady states of a twirled kinked rod "
                     "(Koehler & Powers, PRL 85, 4827 (2000)).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    p = sub.add_parser("solve", help="one steady state and its observables")
    _add_rod_arguments(p)
    p.add_argument("--nodes", type=_positive_int, default=DEFAULT_NODES,
                   help=f"mesh points in all, spacing about 1/N (default {DEFAULT_NODES})")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_cmd_solve)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as e:
        sys.stderr.write(f"twirl {args.command}: error: {e}\n")
        return 2


if __name__ == "__main__":
    sys.exit(main())
