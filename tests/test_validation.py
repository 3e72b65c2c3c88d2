"""Bad input: ValueError naming the parameter (library), exit 2 and one line (CLI)."""
import math
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rodmodel import RodParameters, solve
from rodmodel.cli import main

BAD = [
    (dict(chi=-1.0), "chi"),
    (dict(chi=math.nan), "chi"),
    (dict(chi=math.inf), "chi"),
    (dict(chi="fast"), "chi"),
    (dict(chi=1.0, alpha=-0.1), "alpha"),
    (dict(chi=1.0, alpha=math.pi + 1e-9), "alpha"),
    (dict(chi=1.0, alpha=math.nan), "alpha"),
    (dict(chi=1.0, l1=0.0), "l1"),
    (dict(chi=1.0, l1=1.0), "l1"),
    (dict(chi=1.0, l1=-math.inf), "l1"),
    (dict(chi=1.0, Gamma=0.0), "Gamma"),
    (dict(chi=1.0, Gamma=-2.0), "Gamma"),
    (dict(chi=1.0, rho=0.0), "rho"),
    (dict(chi=1.0, rho=math.nan), "rho"),
    (dict(chi=1.0, kappa_r=-1e-9), "kappa_r"),
    (dict(chi=1.0, G=math.inf), "G"),
    (dict(chi=1.0, G=None), "G"),
    (dict(chi=1.0, kinks=[(0.5, 0.3), (0.4, 0.3)]), "increasing"),
    (dict(chi=1.0, kinks=[(0.5, 4.0)]), "angle"),
    (dict(chi=1.0, kinks=[(1.5, 1.0)]), "position"),
    (dict(chi=1.0, kinks=[]), "kinks"),
    (dict(chi=1.0, kinks=[1, 2]), "kinks"),
    (dict(chi="1"), "chi"),  # float() took both as 1.0
    (dict(chi=True), "chi"),
]


@pytest.mark.parametrize("kwargs,name", BAD)
def test_library_names_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        RodParameters(**kwargs)


@pytest.mark.parametrize("nodes", [7, 0, -5, 2.5, "100", True, 10**8])
def test_bad_nodes(nodes):
    with pytest.raises(ValueError, match="nodes"):
        solve(RodParameters(chi=1.0), nodes=nodes)


def test_trace_rtol_is_checked_and_excludes_a_mesh():
    from rodmodel.model import rod_mesh
    from rodmodel.trace import trace
    rod = RodParameters(chi=0.0)
    for bad in (0.0, 1.0, 1e-14, "1e-8", True):
        with pytest.raises(ValueError, match="rtol"):
            trace(rod, 1e4, rtol=bad)
    with pytest.raises(ValueError, match="mesh and rtol"):
        trace(rod, 1e4, rtol=1e-8, mesh=rod_mesh(rod, 40))


def test_phase_rtol_is_checked_and_excludes_a_mesh():
    from rodmodel.model import rod_mesh
    from rodmodel.phase import phase
    rod = RodParameters(chi=0.0)
    for bad in (0.0, 1.0, 1e-14, "1e-8", True):
        with pytest.raises(ValueError, match="rtol"):
            phase(rod, rtol=bad)
    with pytest.raises(ValueError, match="mesh and rtol"):
        phase(rod, rtol=1e-8, mesh=rod_mesh(rod, 40))
    # the seed trace's folds start the fold curves: its angle must lie in range
    with pytest.raises(ValueError, match="seed_alpha"):
        phase(rod, alpha_min=math.radians(140), alpha_max=math.radians(150))
    for bad in ((500.0, 2e4), (0.0,), (-1.0,)):
        with pytest.raises(ValueError, match="sweeps"):
            phase(rod, sweeps=bad)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@settings(max_examples=200, deadline=None)
@given(chi=st.one_of(finite, st.just(math.nan)), alpha=finite, l1=finite, Gamma=finite,
       rho=finite, kappa_r=finite)
def test_validation_property(chi, alpha, l1, Gamma, rho, kappa_r):
    """Accepted exactly when every value lies in its documented range."""
    ok = (chi >= 0 and 0 <= alpha <= math.pi and 0 < l1 < 1 and Gamma > 0 and rho > 0
          and kappa_r >= 0)
    try:
        p = RodParameters(chi=chi, alpha=alpha, l1=l1, Gamma=Gamma, rho=rho, kappa_r=kappa_r)
    except ValueError:
        assert not ok
    else:
        assert ok
        assert p.as_array()[0] == chi and p.kinks == ((l1, alpha),)


CLI_BAD = [
    (["solve", "--chi", "-1"], "--chi"),
    (["solve", "--chi", "nan"], "--chi"),
    (["solve", "--chi", "inf"], "--chi"),
    (["solve", "--chi", "abc"], "--chi"),
    (["solve"], "--chi"),
    (["solve", "--chi", "1", "--alpha", "181"], "--alpha"),
    (["solve", "--chi", "1", "--alpha", "-1"], "--alpha"),
    (["solve", "--chi", "1", "--l1", "0"], "--l1"),
    (["solve", "--chi", "1", "--l1", "1.2"], "--l1"),
    (["solve", "--chi", "1", "--gravity", "inf"], "--gravity"),
    (["solve", "--chi", "1", "--gamma", "0"], "--gamma"),
    (["solve", "--chi", "1", "--rho", "-0.5"], "--rho"),
    (["solve", "--chi", "1", "--kappa-r", "-1"], "--kappa-r"),
    (["solve", "--chi", "1", "--nodes", "3"], "--nodes"),
    (["solve", "--chi", "1", "--nodes", "1e3"], "--nodes"),
    (["solve", "--chi", "1", "--bogus"], "--bogus"),
    (["solve", "--chi", "1", "--rtol", "0"], "--rtol"),
    (["trace", "-o", "never.h5", "--rtol", "1"], "--rtol"),
    (["solve", "--chi", "1", "--gravity", "-inf"], "--gravity"),   # (a value, not an option)
    (["solve", "--chi", "1", "--nodes", "20000000"], "--nodes"),
    (["trace", "--nodes", "20000000", "-o", "never.h5"], "--nodes"),
    (["trace", "-o", ""], "-o"),
    (["trace", "-o", "no_such_dir/"], "-o"),
    (["trace", "-o", "a" * 251 + ".h5"], "-o"),     # its temporary name would be too long
    (["trace", "-o", "never.h5", "--plot", "fig"], "--plot"),    # no format named
    (["trace", "-o", "never.h5", "--plot", "fig.txt"], "--plot"),
    (["trace", "-o", "same.png", "--plot", "same.png"], "--plot"),
    (["phase", "-o", "never.h5", "--sweeps", "500", "500.0000001"], "twice"),
    (["plot", "f.png", "-o", "f.png"], "is the input file"),
    (["paper", "-o", "/proc/no_such_dir"], "-o"),
    (["frobnicate"], "frobnicate"),
    ([], "COMMAND"),
]


@pytest.mark.parametrize("argv,name", CLI_BAD)
def test_cli_bad_arguments(argv, name, capsys):
    with pytest.raises(SystemExit) as e:
        code = main(argv)
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name in err and "Traceback" not in err


def test_cli_version_is_the_installed_one(capsys):
    from importlib.metadata import version

    import rodmodel
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0
    # the package metadata pip installed and what the code reports are one
    assert capsys.readouterr().out == f"twirl {version('twirl')}\n"
    assert version("twirl") == rodmodel.__version__


def test_cli_negative_numbers_in_exponent_form_are_values(capsys):
    # argparse's own pattern took -5e-1 for an option ("expected one argument")
    assert main(["solve", "--chi", "1", "--gravity", "-5e-1", "--json"]) == 0
    import json
    assert json.loads(capsys.readouterr().out)["parameters"]["gravity"] == -0.5


def test_cli_paper_into_a_file_is_refused_before_any_work(tmp_path, capsys):
    f = tmp_path / "plainfile"
    f.write_text("")
    assert main(["paper", "-o", str(f)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "-o" in err and "is a file" in err


def test_cli_paper_without_matplotlib_makes_no_directory(tmp_path, capsys, monkeypatch):
    """The directory was made before the check, and left behind empty."""
    import builtins
    real_import = builtins.__import__

    def no_matplotlib(name, *args, **kwargs):
        if name.split(".")[0] == "matplotlib":
            raise ImportError(name)
        return real_import(name, *args, **kwargs)
    monkeypatch.setattr(builtins, "__import__", no_matplotlib)
    out = tmp_path / "new" / "dir"
    assert main(["paper", "-o", str(out)]) == 2
    assert "plotting needs matplotlib" in capsys.readouterr().err
    assert not (tmp_path / "new").exists()


def test_cli_a_stdout_that_cannot_be_written_is_one_line():
    with open("/dev/full", "w") as full:
        r = subprocess.run([sys.executable, "-m", "rodmodel.cli", "solve", "--chi", "1"],
                           stdout=full, stderr=subprocess.PIPE, text=True)
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and "No space left" in r.stderr


@pytest.mark.parametrize("kwargs,name", [
    (dict(mesh=[0.0, 0.5, 1.0]), "relax.Mesh"),
    (dict(mesh="two-kink"), "relax.Mesh"),
    (dict(chi_start=0.0), "chi_start"), (dict(chi_start=-1.0), "chi_start"),
    (dict(chi_start=math.nan), "chi_start"), (dict(chi_start="1"), "chi_start"),
    (dict(chi_start=np.bool_(True)), "chi_start"), (dict(rtol="1e-8"), "rtol"),
    (dict(rtol=True), "rtol"),
    # Newton's own options: xtol = -1 ended as "not converged" after the
    # iteration budget, as if the rod were at fault
    (dict(xtol=-1.0), "xtol"), (dict(ftol=math.nan), "ftol"), (dict(max_iter=0), "max_iter"),
    (dict(max_iter=2.5), "max_iter"), (dict(lambda_min=1.5), "lambda_min")])
def test_solve_checks_mesh_and_chi_start(kwargs, name):
    with pytest.raises(ValueError, match=name):
        solve(RodParameters(chi=10.0), **kwargs)


def test_numpy_numbers_are_numbers():
    # chi_start = np.int64(1) used to be refused as out of range
    from rodmodel.trace import trace
    rod = RodParameters(chi=100.0)
    z = solve(rod, chi_start=1.0).z_end
    assert solve(rod, chi_start=np.int64(1)).z_end == z
    assert solve(rod, chi_start=np.float32(1.0)).z_end == z
    assert solve(rod, rtol=np.float32(1e-6)).scheme == "gauss2"
    traced = trace(RodParameters(chi=0.0), chi_max=np.int64(100), nodes=np.int64(40))
    assert traced.branches[0].branch.value[-1] == pytest.approx(100.0, rel=1e-12)


def test_a_mesh_of_other_kinks_is_refused_by_solve_trace_and_phase():
    from rodmodel.model import rod_mesh
    from rodmodel.phase import phase
    from rodmodel.trace import trace
    rod = RodParameters(chi=10.0)
    other = rod_mesh(RodParameters(chi=1.0, kinks=((0.3, 1.0), (0.6, 1.0))), 40)
    for run in (lambda: solve(rod, mesh=other), lambda: trace(rod, 1e3, mesh=other),
                lambda: phase(rod, mesh=other)):
        with pytest.raises(ValueError, match="are not the kinks"):
            run()


def test_a_parameter_array_shorter_than_its_kinks_is_refused():
    """The kink kernel reads two numbers per kink past the count, and
    compiled code does not check its bounds."""
    from rodmodel.model import rest_state, rod_mesh, rod_system
    two = RodParameters(chi=0.0, kinks=((0.3, 1.0), (0.6, 1.0)))
    mesh = rod_mesh(two, 20)
    system, Y = rod_system(two, mesh, "gauss3"), rest_state(two, mesh)
    assert np.abs(system.residual(Y, two.as_array())).max() < 1e-12  # (rest is exact)
    for short, need in ((7, 10), (5, 6)):
        with pytest.raises(ValueError, match=rf"p have shape \({short},\): allowed at least "
                                             rf"\({need},\)"):
            system.residual(Y, two.as_array()[:short])


def test_cli_subprocess_one_line():
    r = subprocess.run([sys.executable, "-m", "rodmodel.cli", "solve", "--chi", "1",
                        "--l1", "2"], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and "--l1" in r.stderr and r.stdout == ""


def test_cli_json_has_every_field(capsys):
    import json
    assert main(["solve", "--chi", "100", "--alpha", "87", "--gravity", "6.79",
                 "--nodes", "200", "--json"]) == 0
    rec = json.loads(capsys.readouterr().out)
    for k in ("z_end", "x_end", "y_end", "twist_held", "twist_free", "moment_held",
              "r_perp_max", "converged", "newton_iterations", "residual_norm", "nodes",
              "parameters"):
        assert k in rec
    assert rec["converged"] is True and rec["parameters"]["alpha_deg"] == 87.0
    sol = solve(RodParameters(chi=100.0, alpha=np.radians(87), G=6.79), nodes=200)
    assert rec["z_end"] == sol.z_end


def test_a_connected_branch_that_turns_back_below_chi_says_where(capsys, tmp_path):
    """A rod standing against its weight (G = -50) folds back at chi of
    about 7 and returns to chi_min: solve says where it turned, at the fold
    that a trace locates, besides the stop reason; the CLI in one line with
    exit code 1 (not converged, not bad input)."""
    import re

    from rodmodel.solve import ConvergenceError
    from rodmodel.model import rod_mesh
    from rodmodel.trace import connected_branch
    p = RodParameters(chi=2000.0, alpha=math.pi / 2, l1=2 / 3, G=-50.0)
    with pytest.raises(ConvergenceError, match="reached the lower bound") as e:
        solve(p)
    top = float(re.search(r"turns back near chi = ([0-9.e+-]+) and", str(e.value)).group(1))
    br = connected_branch(p, rod_mesh(p, 40), 1e-2, 2000.0, scheme="gauss3")
    (fold,) = br.folds
    assert fold.located and abs(top / fold.value - 1) < 0.01
    assert main(["solve", "--chi", "2000", "--gravity", "-50", "--branch", "second"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sought from the connected one" in err
    # trace with rtol picks its mesh at chi_max on the connected branch,
    # which it cannot reach: exit 1 and no file (0 passed the suite, a
    # deliberate fault, 2026-12-22)
    out = tmp_path / "t.h5"
    assert main(["trace", "--gravity", "-50", "--chi-max", "2000", "--rtol", "1e-6",
                 "--quiet", "-o", str(out)]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "reached the lower bound" in err and not out.exists()


def test_trace_and_phase_say_that_they_need_one_kink():
    # both continue in the kink's angle; a rod of two kinks used to reach
    # phase's first replace(alpha=...) and fail with "alpha and l1 name the
    # single kink", which does not say what the caller did wrong
    from rodmodel.phase import phase
    from rodmodel.trace import trace
    two = RodParameters(chi=0.0, kinks=((0.4, math.radians(60)), (0.7, math.radians(50))))
    with pytest.raises(ValueError, match="trace needs a rod with one kink"):
        trace(two, 1e4)
    with pytest.raises(ValueError, match="phase needs a rod with one kink"):
        phase(two, sweeps=())


def test_solve_says_that_the_second_state_needs_one_kink():
    # it is sought by continuation in the kink's angle; this used to fail in
    # replace(alpha=...) with "alpha and l1 name the single kink", which the
    # caller, who passed neither, could not act on
    two = RodParameters(chi=500.0, kinks=((0.4, math.radians(60)), (0.7, math.radians(50))))
    with pytest.raises(ValueError, match="branch = 'second' needs a rod with one kink"):
        solve(two, branch="second")


@pytest.mark.parametrize("kwargs,name", [
    (dict(nodes=bad), "nodes") for bad in (7, 0, -5, 40.5, "100", True, 10**8)] + [
    (dict(scheme="gauss9"), "scheme"), (dict(profile_stride=-1), "profile_stride"),
    (dict(profile_stride=2.5), "profile_stride"), (dict(chi_max="1e4"), "chi_max"),
    (dict(chi_max=True), "chi_max"), (dict(chi_min=None), "chi_min")])
def test_trace_checks_its_arguments_as_solve_does(kwargs, name):
    # trace used to run nodes = -5 or 40.5 silently on another mesh, and
    # nodes = 1e9 to a MemoryError
    from rodmodel.trace import trace
    kwargs = dict(dict(chi_max=1e4), **kwargs)
    with pytest.raises(ValueError, match=name):
        trace(RodParameters(chi=0.0), **kwargs)


@pytest.mark.parametrize("kwargs,name", [
    (dict(nodes=3), "nodes"), (dict(nodes=10**8), "nodes"), (dict(scheme="rk4"), "scheme"),
    (dict(jobs=0), "jobs"), (dict(jobs=1.5), "jobs"),
    (dict(sweeps=(500.0, 500.0)), "given twice"),
    (dict(sweeps=(500.0, 500.0000000001)), "given twice"), (dict(sweeps=("500",)), "sweeps"),
    (dict(alpha_min=None), "alpha_min"), (dict(seed_alpha="1.5"), "seed_alpha"),
    (dict(chi_max=np.bool_(True)), "chi_max"),
    (dict(chi_floor=0.0), "chi_floor"), (dict(chi_floor=math.nan), "chi_floor")])
def test_phase_checks_its_arguments_before_any_work(kwargs, name):
    # two sweeps that print alike to 6 digits (the names of their HDF5
    # groups) used to run the whole diagram and then fail in h5py
    from rodmodel.phase import phase
    with pytest.raises(ValueError, match=name):
        phase(RodParameters(chi=0.0), **kwargs)


@pytest.mark.parametrize("params,z_end", [
    (RodParameters(chi=100.0, alpha=0.0), 1.0),          # straight: stays on the axis
    (RodParameters(chi=0.0), RodParameters(chi=0.0).rest_z_end())])   # at rest
def test_rtol_on_a_rod_the_scheme_represents_exactly(params, z_end):
    # the pilots' error estimate is 0 there, which used to scale the mesh to
    # no intervals at all and end in a ValueError from Mesh (exit 2 from the
    # CLI, as if the input were bad)
    sol = solve(params, rtol=1e-9)
    assert abs(sol.z_end - z_end) < 1e-13
    assert all(e < 1e-13 for e in sol.error_estimate.values())


def test_no_second_state_at_rest_says_why(capsys):
    # chi = 0 used to reach math.log(0) in the search ("math domain error",
    # exit 2 as if the input were bad). Unloaded, F = M = 0 from the free
    # end, so the rest state is the only one; under weight the search in
    # log chi cannot start there, and says to ask for a small chi
    from rodmodel.solve import BranchNotFound
    with pytest.raises(BranchNotFound, match="one state, the rest state"):
        solve(RodParameters(chi=0.0), branch="second")
    with pytest.raises(BranchNotFound, match="log chi"):
        solve(RodParameters(chi=0.0, G=3.0), branch="second", rtol=1e-8)
    assert main(["solve", "--chi", "0", "--branch", "second"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no second state at chi = 0" in err


def test_the_linear_theory_and_the_rates_check_their_input():
    from rodmodel import linear_twist_held, linear_y, rest_state, rod_mesh
    from rodmodel.stability import growth_rates
    with pytest.raises(ValueError, match="l1"):
        linear_twist_held(1.0, 2.0)  # (was 1/3, with no complaint)
    with pytest.raises(ValueError, match="l1"):
        linear_y([0.5], 1.0, 0.0)
    rod = RodParameters(chi=10.0)
    mesh = rod_mesh(rod, 20)
    with pytest.raises(ValueError, match="shape"):  # (an IndexError deep in the kernels)
        growth_rates(rod, mesh, rest_state(rod, mesh)[:5])
    for bad in (dict(l1="0.5"), dict(l1=None), dict(chi=math.nan)):  # (TypeError, or nan)
        with pytest.raises(ValueError, match=next(iter(bad))):
            linear_twist_held(**dict(dict(chi=1.0, l1=0.5), **bad))
    Y = rest_state(rod, mesh)
    Y[3, 3] = math.nan  # ("Factor is exactly singular" from SuperLU)
    with pytest.raises(ValueError, match="finite"):
        growth_rates(rod, mesh, Y)


def test_newton_options_of_numpy_types_are_numbers():
    # np.int64(1) was refused as "out of range" for xtol
    rod = RodParameters(chi=10.0)
    z = solve(rod, nodes=20).z_end
    assert solve(rod, nodes=20, xtol=np.int64(1), max_iter=np.int64(30)).z_end == \
        pytest.approx(z, abs=1e-8)


def test_stop_reasons_give_the_bound_in_degrees_as_set():
    from rodmodel.io import in_degrees
    for deg in (95.0, 80.0, 30.0):  # (95 came out 94.9998)
        reason = f"reached the upper bound alpha = {math.radians(deg):.6g}"
        assert in_degrees(reason) == f"reached the upper bound alpha = {deg:g} deg"


def test_angles_given_in_degrees_come_back_as_given(tmp_path, capsys):
    # 30 deg was written as 29.999999999999996 (campaign 17, S3); what is
    # written converts back to the very radians the run used
    import json

    import h5py

    from rodmodel.parameters import degrees_as_given
    rng = np.random.default_rng(3)
    for a in np.concatenate([rng.uniform(0, math.pi, 2000), rng.uniform(0, 1e-6, 50)]):
        g = degrees_as_given(a)
        assert g == math.degrees(a) or math.radians(g) == a  # (shorter only if exact)
        if math.radians(math.degrees(a)) == a:
            assert math.radians(g) == a
        assert abs(degrees_as_given(a) - math.degrees(a)) <= 4e-16 * max(1.0, math.degrees(a))
    for d in range(181):
        assert degrees_as_given(math.radians(d)) == d
    assert math.degrees(math.radians(30)) != 30  # (what the files had)
    assert main(["solve", "--chi", "10", "--alpha", "30", "--nodes", "8", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["parameters"]["alpha_deg"] == 30
    out = tmp_path / "t.h5"
    assert main(["trace", "--alpha", "30", "--chi-max", "10", "--nodes", "8", "--quiet",
                 "-o", str(out)]) == 0
    with h5py.File(out) as f:
        assert f.attrs["alpha_deg"] == 30
