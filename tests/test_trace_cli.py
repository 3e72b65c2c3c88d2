"""twirl trace / plot / paper: the HDF5 layout, atomic output, signals, bad input."""
import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from rodmodel.cli import main

TRACE = ["trace", "--alpha", "90", "--chi-max", "1e4", "--nodes", "40", "--quiet"]
BRANCH_SETS = ("chi", "z_end", "x_end", "y_end", "twist_held", "twist_free", "moment_held",
               "r_perp_max", "arclength", "newton_iterations", "residual_norm")


@pytest.fixture(scope="module")
def trace_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("trace") / "t.h5"
    assert main(TRACE + ["-o", str(path), "--profile-stride", "5"]) == 0
    return path


def _popen_interruptible(cmd, **kwargs):
    """Popen, the child starting with SIGINT's default action.  A test run
    started with SIGINT ignored (`pytest &` from a script) passes that on,
    and twirl rightly keeps it ignored: the trace ran on for 30 s and the
    phase to its end (exit 0), two failures that said nothing about twirl.
    Only SIG_IGN outlives exec, so a Python handler here for the moment of
    the fork is enough (a preexec_fn is unsafe beside the worker's threads)."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return subprocess.Popen(cmd, **kwargs)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_layout_readable_with_plain_h5py(trace_file):
    with h5py.File(trace_file, "r") as f:
        for a in ("alpha_deg", "l1", "gravity", "gamma", "rho", "kappa_r", "nodes", "xtol",
                  "ftol", "version", "command_line"):
            assert a in f.attrs
        assert f.attrs["alpha_deg"] == 90.0 and f.attrs["nodes"] == 42
        assert f.attrs["scheme"] == "gauss3"
        assert sorted(f["branches"]) == ["connected", "second"]
        for name, g in f["branches"].items():
            n = g["chi"].shape[0]
            for d in BRANCH_SETS:
                assert g[d].shape == (n,), (name, d)
            assert g.attrs["label"] in ("extended", "folded")
            assert g.attrs["contains_rest"] == (name == "connected")
            for d in ("chi", "z_end", "twist_held"):
                assert d in g["folds"]
            prof = g["profiles"]
            idx = prof["index"][()]
            assert prof["state"].shape == (idx.size, 42, 15)
            assert prof["s"].shape == (42,)
            assert idx[0] == 0 and idx[-1] == n - 1 and np.all(idx[1:-1] % 5 == 0)
            # a stored profile is the point's state: its z_end matches
            assert np.allclose(prof["state"][:, -1, 2], g["z_end"][idx], rtol=0, atol=1e-15)
        assert f["branches/connected/folds/chi"].shape == (0,)
        assert f["branches/second/folds/chi"].shape == (1,)


def test_default_profiles_first_and_last_only(tmp_path):
    out = tmp_path / "d.h5"
    assert main(TRACE + ["-o", str(out)]) == 0
    with h5py.File(out, "r") as f:
        for g in f["branches"].values():
            assert g["profiles/state"].shape[0] == 2


def test_max_steps_bounds_the_steps_of_a_branch(tmp_path):
    # 15 steps (the default budget is 2000) end the connected branch
    # before chi_max, and the file and its notes say why
    out = tmp_path / "s.h5"
    assert main(TRACE + ["-o", str(out), "--max-steps", "15"]) == 0
    with h5py.File(out, "r") as f:
        g = f["branches/connected"]
        assert g.attrs["stop_reason"] == "step budget (15 steps) used"
        assert g["chi"].shape[0] == 16 and g["chi"][-1] < 1e4
        assert "step budget (15 steps)" in f.attrs["notes"]


def test_plot_writes_png(trace_file, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "f.png"
    assert main(["plot", str(trace_file), "-o", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("content", [b"", b"not hdf5 at all", "something_else", "branches"])
def test_plot_rejects_bad_files(tmp_path, capsys, content):
    path = tmp_path / "bad.h5"
    if isinstance(content, str):
        # (an empty /branches group used to reach the plot: a matplotlib
        # warning and a numpy error, two lines)
        with h5py.File(path, "w") as f:
            f.create_group(content)
    else:
        path.write_bytes(content)
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "bad.h5" in err
    assert main(["plot", str(tmp_path / "missing.h5"), "-o", str(tmp_path / "x.png")]) == 2


def test_rtol_trace_records_its_target_and_end_estimates(tmp_path, capsys):
    out = tmp_path / "r.h5"
    argv = ["trace", "--alpha", "90", "--chi-max", "1e4", "--rtol", "1e-6", "--quiet"]
    assert main(argv + ["-o", str(out)]) == 0
    assert "rtol = 1e-06: scheme gauss2" in capsys.readouterr().out
    with h5py.File(out, "r") as f:
        assert f.attrs["rtol"] == 1e-6 and f.attrs["scheme"] == "gauss2"
        assert f.attrs["notes"] == ""
        for name, g in f["branches"].items():
            for k in ("z_end", "twist_held"):
                assert 0 < g.attrs[f"end_{k}_error_estimate"] < 1e-6 * abs(g.attrs[f"end_{k}"])
            folds = g["folds"]
            for i in range(folds["chi"].shape[0]):
                assert folds["chi_error_estimate"][i] < 1e-6 * folds["chi"][i]
        # the stable end of each branch is a stored point of it
        assert g.attrs["end_z_end"] in g["z_end"][()]


@pytest.mark.parametrize("extra,name", [
    (["--chi-max", "1e-3"], "--chi-max"),
    (["--chi-min", "0"], "--chi-min"),
    (["--chi-max", "nan"], "--chi-max"),
    (["--profile-stride", "-1"], "--profile-stride"),
    (["--max-steps", "0"], "--max-steps"),
    (["--max-steps", "2.5"], "--max-steps"),
])
def test_trace_bad_arguments(tmp_path, capsys, extra, name):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(TRACE + extra + ["-o", str(tmp_path / "x.h5")]))
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name in err
    assert not (tmp_path / "x.h5").exists()


def test_unwritable_output_fails_before_work(tmp_path, capsys):
    t = time.perf_counter()
    assert main(TRACE + ["-o", str(tmp_path / "no" / "such" / "dir.h5")]) == 2
    assert time.perf_counter() - t < 1.0
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.parametrize("where", ["/proc", "/sys"])
def test_a_directory_no_file_can_be_made_in_fails_before_work(where, tmp_path, capsys):
    # as root (CI's user) os.access lets these through, and the write after
    # the whole run failed with exit 1; the probe file of a directory that
    # can be written is gone again
    t = time.perf_counter()
    assert main(TRACE + ["-o", f"{where}/x.h5"]) == 2
    assert time.perf_counter() - t < 1.0
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no file can be made" in err and f"'{where}'" in err
    assert main(TRACE + ["--chi-max", "10", "-o", str(tmp_path / "x.h5")]) == 0
    assert os.listdir(tmp_path) == ["x.h5"]


def test_a_directory_whose_files_cannot_be_removed_fails_before_work(tmp_path, capsys,
                                                                     monkeypatch):
    # (an append-only directory: the probe is made, but neither it nor the
    # run's temporary file can be removed or renamed; this was exit 1 and
    # a traceback-free but unchecked OSError)
    def refuse(path):
        raise PermissionError(1, "Operation not permitted", path)
    monkeypatch.setattr(os, "unlink", refuse)
    assert main(TRACE + ["-o", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot be removed or renamed" in err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_leaves_no_partial_file(tmp_path, sig):
    out = tmp_path / "t.h5"
    out.write_bytes(b"previous result")
    cmd = [sys.executable, "-m", "rodmodel.cli", "trace", "--alpha", "90", "--chi-max", "1e6",
           "--nodes", "400", "-o", str(out)]
    proc = _popen_interruptible(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE)
    os.set_blocking(proc.stderr.fileno(), False)
    seen = b""
    deadline = time.time() + 60
    while b"connected" not in seen and time.time() < deadline:  # the progress bar is up
        time.sleep(0.05)
        seen += proc.stderr.read() or b""
    assert b"connected" in seen
    proc.send_signal(sig)
    proc.wait(timeout=30)
    assert proc.returncode == 130
    assert out.read_bytes() == b"previous result"
    assert os.listdir(tmp_path) == ["t.h5"]


def test_paper_stopped_in_fig4_leaves_no_fig4_file_and_no_child(tmp_path):
    # the two Fig. 4 diagrams run in child processes: a SIGTERM to the
    # parent alone must stop them too, and their half-written files go
    out = tmp_path / "paper"
    cmd = [sys.executable, "-u", "-m", "rodmodel.cli", "paper", "-o", str(out), "--jobs", "2"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    os.set_blocking(proc.stdout.fileno(), False)
    seen = b""
    deadline = time.time() + 120
    while b"Fig. 4:" not in seen and time.time() < deadline:
        time.sleep(0.05)
        seen += proc.stdout.read() or b""
    assert b"Fig. 4:" in seen
    time.sleep(1.5)  # the children are under way
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    assert proc.returncode == 130
    assert b"Traceback" not in proc.stderr.read()
    time.sleep(0.5)
    assert not _processes_with(str(out))
    assert sorted(os.listdir(out)) == ["fig3.h5", "fig3.png"]


def _processes_with(word):
    """Pids of live processes whose command line holds `word`."""
    found = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            with open(f"/proc/{pid}/cmdline", "rb") as f:
                if word.encode() in f.read():
                    with open(f"/proc/{pid}/stat") as g:
                        if g.read().split(") ")[-1][0] != "Z":
                            found.append(int(pid))
        except OSError:
            pass
    return found


def test_kill_never_leaves_a_complete_looking_file(tmp_path):
    out = tmp_path / "t.h5"
    cmd = [sys.executable, "-m", "rodmodel.cli", "trace", "--alpha", "90", "--chi-max", "1e6",
           "--nodes", "400", "-o", str(out), "--quiet"]
    proc = subprocess.Popen(cmd, stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL)
    time.sleep(3.0)
    proc.kill()
    proc.wait(timeout=30)
    assert not out.exists()
    for name in os.listdir(tmp_path):
        assert ".tmp" in name


PHASE = ["phase", "--nodes", "60"]


@pytest.mark.parametrize("extra,name", [
    (["--alpha-min", "100", "--alpha-max", "90"], "--alpha-min"),
    (["--alpha-max", "200"], "--alpha-max"),
    (["--jobs", "0"], "--jobs"),
    (["--chi-max", "5"], "--chi-max = 5 is out of range"),
    (["--l1", "1.5"], "--l1"),
    (["--gravity", "nan"], "--gravity"),
    (["--nodes", "two"], "--nodes"),
    (["--rtol", "0"], "--rtol"),
    (["--rtol", "1"], "--rtol"),
    (["--alpha-min", "100", "--seed-alpha", "90"], "--seed-alpha"),
    (["--sweeps", "500", "2e4"], "--sweeps"),
    (["--sweeps", "-1"], "--sweeps"),
])
def test_phase_bad_arguments(tmp_path, capsys, extra, name):
    with pytest.raises(SystemExit) as e:
        raise SystemExit(main(PHASE + extra + ["-o", str(tmp_path / "p.h5")]))
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and name in err
    assert not (tmp_path / "p.h5").exists()


def test_phase_seed_angle_lies_in_the_range():
    import argparse
    from rodmodel.cli import _seed_alpha
    ns = lambda lo, hi, seed=None: argparse.Namespace(alpha_min=lo, alpha_max=hi, seed_alpha=seed)
    assert _seed_alpha(ns(30, 150)) == 90
    assert _seed_alpha(ns(140, 150)) == 145
    assert _seed_alpha(ns(10, 60)) == 35
    assert _seed_alpha(ns(30, 150, 120)) == 120


def test_phase_unwritable_output(tmp_path, capsys):
    assert main(PHASE + ["-o", str(tmp_path / "missing" / "p.h5")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_plot_rejects_a_foreign_hdf5_and_a_directory(tmp_path, capsys):
    path = tmp_path / "foreign.h5"
    with h5py.File(path, "w") as f:
        f.create_dataset("x", data=np.arange(3))
        f.create_group("branches").create_group("b")
    assert main(["plot", str(path), "-o", str(tmp_path / "x.png")]) == 2
    assert main(["plot", str(tmp_path), "-o", str(tmp_path / "x.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 2


def test_corrupt_numba_cache_falls_back_to_compiling(tmp_path):
    cache = tmp_path / "cache"
    cache.mkdir()
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache))
    # below CHI_START and on the box scheme: Newton from rest, no continuation,
    # so the two compilations from nothing cost 14 s each and not 32 s
    # (2026-12-18's host)
    cmd = [sys.executable, "-m", "rodmodel.cli", "solve", "--chi", "0.005", "--nodes", "20",
           "--scheme", "box", "--json"]
    first = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert first.returncode == 0
    files = [p for p in cache.rglob("*") if p.is_file()]
    assert files
    # that cold run's cache loads and saves went through relax.jit's lock
    from relax.jit import LOCK_NAME
    assert LOCK_NAME in {p.name for p in files}
    for p in files:
        p.write_bytes(b"garbage\n")
    again = subprocess.run(cmd, env=env, capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    assert "compiling without it" in again.stderr
    assert again.stdout == first.stdout


def test_uncreatable_numba_cache_dir_is_harmless():
    env = dict(os.environ, NUMBA_CACHE_DIR="/dev/null/numba-cache")
    r = subprocess.run([sys.executable, "-m", "rodmodel.cli", "solve", "--chi", "10",
                        "--nodes", "20"], env=env, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_interrupted_phase_leaves_no_file(tmp_path):
    out = tmp_path / "p.h5"
    out.write_bytes(b"previous result")
    cmd = [sys.executable, "-m", "rodmodel.cli", "phase", "--nodes", "200", "-o", str(out)]
    proc = _popen_interruptible(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL)
    time.sleep(2.5)
    proc.send_signal(signal.SIGINT)
    proc.wait(timeout=60)
    assert proc.returncode == 130
    assert out.read_bytes() == b"previous result"
    assert os.listdir(tmp_path) == ["p.h5"]


def test_solve_is_stopped_by_a_signal_during_its_continuation(capsys):
    # twirl solve writes no file, but its continuation to chi takes seconds
    # (here 5 s, on 1000 nodes to chi 1e4): a signal that only raised the
    # flag, checked by nobody, left it running to the end (and exit 0)
    import threading
    previous = signal.signal(signal.SIGINT, lambda *a: None)  # a late timer stays harmless
    timer = threading.Timer(0.5, os.kill, (os.getpid(), signal.SIGINT))
    try:
        t = time.perf_counter()
        timer.start()
        rc = main(["solve", "--chi", "1e4", "--nodes", "1000"])
        took = time.perf_counter() - t
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    out = capsys.readouterr()
    assert rc == 130, out
    assert out.err == "twirl solve: interrupted; no partial output written\n"
    assert out.out == "" and took < 3.0


def test_a_signal_ignored_from_the_start_stays_ignored(capsys):
    # `twirl trace ... &` from a script starts with SIGINT ignored: the
    # run's own handler took it over, and a Ctrl-C meant for the job in
    # the foreground stopped this one as well (exit 130)
    import threading
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
    try:
        timer.start()
        rc = main(["solve", "--chi", "1e4", "--nodes", "200"])
        timer.join()
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, previous)
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert "z_end" in out.out and "interrupted" not in out.err


def test_solve_reports_every_point_of_its_continuations():
    from rodmodel import RodParameters, solve
    rod = RodParameters(chi=5000.0, alpha=np.pi / 2, l1=2 / 3, G=0.0)
    seen = []
    # a true return does not cut the path short: only an exception stops
    sol = solve(rod, nodes=24, progress=lambda v: seen.append(v) or True)
    assert sol.z_end == solve(rod, nodes=24).z_end
    assert seen[-1] == pytest.approx(5000.0, rel=1e-12) and np.all(np.diff(seen) > 0)
    # the second state: the chi trace of its reference rod, then alpha
    seen.clear()
    solve(rod, nodes=24, branch="second", progress=seen.append)
    assert pytest.approx(5000.0, rel=1e-12) in seen and seen[-1] == pytest.approx(np.pi / 2, rel=1e-12)

    class Stop(Exception):
        pass

    def stop_at_third(v):
        seen.append(v)
        if len(seen) == 3:
            raise Stop
    seen.clear()
    with pytest.raises(Stop):
        solve(rod, rtol=1e-6, progress=stop_at_third)  # in the first pilot
    assert len(seen) == 3


def test_library_warnings_are_one_line_on_stderr(monkeypatch, capsys):
    import importlib
    import warnings
    S = importlib.import_module("rodmodel.solve")
    # the parser imports rodmodel.trace, whose own `solve` would be the fake
    # for the rest of the session if that import came under the patch
    importlib.import_module("rodmodel.trace")

    def warn_then_fail(*a, **k):
        warnings.warn("the target\n  was missed", RuntimeWarning)
        raise S.ConvergenceError("not reached", None, 1.0)
    monkeypatch.setattr(S, "solve", warn_then_fail)
    assert main(["solve", "--chi", "1"]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "twirl solve: warning: the target was missed"
    assert len(err) == 2


def _stubborn():
    # a child that does not unwind on SIGTERM
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    time.sleep(60)


def test_a_child_that_does_not_stop_is_killed_after_the_grace_period(monkeypatch):
    """twirl paper's Fig. 4 children: when the parent stops early, a child
    that does not end on SIGTERM (under load one blocked for ever in a
    multiprocessing.Pool's queues, and the parent with it) is killed once
    the grace period is over."""
    from rodmodel.cli import _Side
    monkeypatch.setattr(_Side, "GRACE_S", 0.5)
    t = time.time()
    with pytest.raises(KeyboardInterrupt):
        with _Side(True) as side:
            job = side.submit(_stubborn, ())
            time.sleep(0.5)
            raise KeyboardInterrupt
    assert time.time() - t < 10
    assert not job[0].is_alive() and job[0].exitcode == -signal.SIGKILL


def test_a_reader_that_goes_away_gets_no_traceback():
    # `twirl solve | head -3`: the pipe closes before the summary is written
    proc = subprocess.Popen([sys.executable, "-m", "rodmodel.cli", "solve", "--chi", "10"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 141
    assert err == ""


def test_default_mesh_warning_is_one_line_and_the_result_stands(capsys):
    # rotational drag at chi = 1e3: the default 42 nodes miss twist_held by
    # 6e-6 relative; the result is printed, the warning says so in one line
    argv = ["solve", "--chi", "1e3", "--alpha", "45", "--l1", "0.4", "--kappa-r", "0.1"]
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    assert err.splitlines() == [err.strip()] and "does not resolve this rod" in err
    assert "z_end" in out
    assert main(argv + ["--json"]) == 0  # and in the record, for a reader of stdout only
    out, err = capsys.readouterr()
    (w,) = json.loads(out)["warnings"]
    assert "does not resolve this rod" in w and err == f"twirl solve: warning: {w}\n"
    assert main(argv + ["--nodes", "40", "--json"]) == 0
    out, err = capsys.readouterr()
    assert err == "" and json.loads(out)["warnings"] == []


def test_fold_curve_summary_names_each_end():
    from rodmodel.cli import _ends
    top = "reached the upper bound chi = 10000"
    assert _ends([top, top]) == f"both ends: {top}"
    assert _ends([top, "step budget (9 steps) used"]) == \
        f"one end: {top}; the other: step budget (9 steps) used"
    assert _ends(["closed curve: back at the start after 40 points"]) == \
        "closed curve: back at the start after 40 points"
    low = "reached the lower bound alpha = 0.523599"  # radians, from the library
    assert _ends([low, low]) == "both ends: reached the lower bound alpha = 30 deg"


def test_a_figure_of_an_unresolved_rod_says_so():
    # a PNG travels without the file's notes: where the default mesh's check
    # failed, the figure carries a line saying so, and only there
    from rodmodel.plots import _layout, _pyplot
    from rodmodel.solve import UNRESOLVED
    plt = _pyplot()
    for notes, lines in (("no second branch", 0), (f"the default mesh ... {UNRESOLVED}: x", 1)):
        fig = plt.figure()
        _layout(fig, {"notes": notes})
        assert len([t for t in fig.texts if "does not resolve the rod" in t.get_text()]) == lines
        plt.close(fig)


@pytest.mark.parametrize("command", [
    ["trace", "--chi-max", "100", "--nodes", "40", "--quiet"],
    ["phase", "--chi-max", "3000", "--nodes", "24", "--sweeps", "1500"]])
def test_a_signal_while_the_file_is_written_keeps_the_old_file(tmp_path, monkeypatch, capsys,
                                                               command):
    # the signal handler only raises a flag, and nobody looked at it once the
    # work was done: a SIGTERM during the last 0.3 s of a trace (writing the
    # file) replaced the old file and exited 0.  Here the flag is raised from
    # inside the writer, as the handler would
    import rodmodel.io as io
    from rodmodel._processes import _Signals
    out = tmp_path / "f.h5"
    out.write_bytes(b"previous result")
    attributes = io.root_attributes

    def signalled(*a, **k):
        _Signals.handler(signal.SIGTERM, None)
        return attributes(*a, **k)
    monkeypatch.setattr(io, "root_attributes", signalled)
    assert main(command + ["-o", str(out)]) == 130
    assert "interrupted" in capsys.readouterr().err
    assert out.read_bytes() == b"previous result"
    assert os.listdir(tmp_path) == ["f.h5"]


@pytest.mark.parametrize("code,raised", [(130, KeyboardInterrupt), (3, RuntimeError)])
def test_a_child_gone_without_a_result_is_an_interrupt_or_an_error(code, raised):
    """A SIGTERM to the whole group (timeout -s TERM, docker stop) unwinds
    twirl paper's children, which exit 130 with their pipes unsent: the
    parent raised EOFError from recv() with a traceback and exited 1."""
    from rodmodel.cli import _Side
    from rodmodel._processes import _Signals
    assert not _Signals.pending
    with pytest.raises(raised):
        with _Side(True) as side:
            side.result(side.submit(os._exit, (code,)))


@pytest.mark.parametrize("blocked", ["fig3.png", "fig4.h5", "fig4_gravity.png"])
def test_paper_checks_every_output_before_any_work(tmp_path, capsys, blocked):
    # only fig3.h5 was checked: a directory in the way of fig4_gravity.h5
    # failed after 29 s of work, naming the temporary file, with exit 1
    (tmp_path / blocked).mkdir()
    t = time.time()
    assert main(["paper", "-o", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and blocked in err and "is a directory" in err
    assert time.time() - t < 5
    assert sorted(os.listdir(tmp_path)) == [blocked]


def test_paper_nodes_and_scheme_hold_for_fig4_too(tmp_path, monkeypatch, capsys):
    # they were Fig. 3's only: both diagrams ran on 40 nodes, gauss3
    import types

    import rodmodel.cli as cli
    seen = []
    branch = types.SimpleNamespace(array=lambda k: np.array([1e-2, 1.0, 1e3, 1e4]))
    monkeypatch.setattr(cli, "run_trace", lambda params, args, h5, png: (
        seen.append(("trace", args.nodes, args.scheme)),
        types.SimpleNamespace(branches=[types.SimpleNamespace(branch=branch)]))[1])
    monkeypatch.setattr(cli, "_phase_report", lambda params, pa, h5, png: (
        seen.append(("phase", pa.nodes, pa.scheme)), "")[1])
    assert main(["paper", "-o", str(tmp_path), "--nodes", "60", "--scheme", "gauss4",
                 "--jobs", "1"]) == 0
    assert seen == [("trace", 60, "gauss4"), ("phase", 60, "gauss4"), ("phase", 60, "gauss4")]
    out = capsys.readouterr().out
    assert out.count("N = 60 (62 nodes), scheme gauss4") == 3


def test_a_signal_during_the_plot_ends_the_run_as_one(tmp_path, monkeypatch, capsys):
    # nobody looked at the flag after the file was written: a SIGINT while
    # the figure was drawn exited 0, as if nothing had happened
    pytest.importorskip("matplotlib")
    import rodmodel.plots as plots
    from rodmodel._processes import _Signals
    draw = plots.plot_trace

    def signalled(*a, **k):
        _Signals.handler(signal.SIGINT, None)
        return draw(*a, **k)
    monkeypatch.setattr(plots, "plot_trace", signalled)
    out, png = tmp_path / "t.h5", tmp_path / "t.png"
    png.write_bytes(b"an old figure")
    assert main(["trace", "--chi-max", "100", "--quiet", "-o", str(out), "--plot", str(png)]) == 130
    err = capsys.readouterr().err
    assert err == "twirl trace: interrupted; no partial output written; files finished " \
                  "before it are kept\n"
    with h5py.File(out) as f:  # finished before the signal: whole
        assert f["branches/connected/chi"][-1] == pytest.approx(100.0)
    # the figure, written after it, is not renamed onto the old one
    assert png.read_bytes() == b"an old figure"
    assert sorted(os.listdir(tmp_path)) == ["t.h5", "t.png"]
    assert not _Signals.pending  # (main leaves no flag behind)


@pytest.mark.parametrize("kind", [True, False])
@pytest.mark.parametrize("drop", ["fold_curves/fold_curve_0/chi",
                                  "alpha_sweeps/1500/from_extended/z_end", "alpha_sweeps"])
def test_plot_of_a_damaged_phase_file_is_one_line(tmp_path, capsys, drop, kind):
    # a phase file without one dataset gave h5py's KeyError, 31 lines and
    # exit 1; a trace file so damaged already got one line and exit 2.  One
    # without its `kind` too is read as a phase file (by its groups), not
    # called "not a twirl trace file" (campaign 17, S4)
    path = tmp_path / "p.h5"
    with h5py.File(path, "w") as f:
        if kind:
            f.attrs["kind"] = "twirl phase"
        for name in ("alpha_deg", "chi", "z_end"):
            f[f"fold_curves/fold_curve_0/{name}"] = np.ones(3)
        for name in ("alpha_deg", "z_end"):
            f[f"alpha_sweeps/1500/from_extended/{name}"] = np.ones(3)
        del f[drop]
        if drop == "alpha_sweeps":  # a dataset in place of the group (review 18, D1)
            f[drop] = np.ones(3)
    assert main(["plot", str(path), "-o", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert ("/alpha_sweeps is not a group" if drop == "alpha_sweeps" else
            f"lacks {drop.rsplit('/', 1)[1]!r}") in err, err


@pytest.mark.parametrize("short,says", [
    ("fold_curves/fold_curve_0/z_end", "alpha_deg, chi, z_end are not 1-d arrays of one length"),
    ("alpha_sweeps/1500/from_extended/z_end", "alpha_deg, z_end are not 1-d arrays"),
    ("alpha_sweeps/1500/from_extended/stability/unstable_modes", "index, unstable_modes are"),
    ("alpha_sweeps/1500/from_extended/stability/index", "index must be integers in [0, 2]")])
def test_plot_of_a_phase_file_whose_arrays_do_not_pair_is_one_line(tmp_path, capsys, short,
                                                                    says):
    # arrays that the figure pairs point by point, of other lengths, failed
    # inside matplotlib with a line that named none of them (review 18, S2)
    path = tmp_path / "p.h5"
    with h5py.File(path, "w") as f:
        f.attrs["kind"] = "twirl phase"
        for name in ("alpha_deg", "chi", "z_end"):
            f[f"fold_curves/fold_curve_0/{name}"] = np.ones(3)
        sw = "alpha_sweeps/1500/from_extended"
        for name in ("alpha_deg", "z_end"):
            f[f"{sw}/{name}"] = np.ones(3)
        f[f"{sw}/stability/index"] = np.arange(3)
        f[f"{sw}/stability/unstable_modes"] = np.zeros(3, int)
    # (the same file, undamaged, plots)
    assert main(["plot", str(path), "-o", str(tmp_path / "good.png")]) == 0
    with h5py.File(path, "r+") as f:
        del f[short]
        f[short] = np.array([0, 1, 3]) if short.endswith("index") else np.ones(2)
    assert main(["plot", str(path), "-o", str(tmp_path / "p.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert not (tmp_path / "p.png").exists()


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_after_the_run_still_ends_it_with_130_and_its_line(sig):
    """The command ends its process itself: Python's shutdown (a few
    tenths of a second) put the default handlers back first, and a SIGTERM
    then gave 143 and nothing on stderr (campaign 10, D3).  Up to its
    exit, a signal after the run's last look at its flag gives 130 and
    the line, with the run's output flushed."""
    ends = ("import sys\n"
            "from rodmodel.cli import main\n"
            "main(['solve', '--chi', '1', '--nodes', '8'], exiting=True)\n"
            "print('after the exit')\n")
    r = subprocess.run([sys.executable, "-c", ends], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "z_end" in r.stdout and "after the exit" not in r.stdout
    late = ("import os, signal, sys, time\n"
            "from rodmodel.cli import _late_signal\n"
            f"signal.signal({int(sig)}, _late_signal('trace'))\n"
            "print('the run ends')\n"
            f"os.kill(os.getpid(), {int(sig)})\n"
            "time.sleep(30)\n")
    r = subprocess.run([sys.executable, "-c", late], capture_output=True, text=True, timeout=60)
    assert r.returncode == 130 and r.stdout == "the run ends\n"
    assert r.stderr == ("twirl trace: interrupted; no partial output written; files finished "
                        "before it are kept\n")


def test_a_closed_stdout_or_stderr_is_no_error():
    """With a descriptor closed at the start Python's sys.stdout is None:
    the flush before the command's own exit raised, and every run ended 1
    with a traceback (campaign 11, D1)."""
    import shlex
    cmd = shlex.join([sys.executable, "-m", "rodmodel.cli", "solve", "--chi", "10",
                      "--nodes", "8"])
    for redirect in (">&-", "2>&- >/dev/null"):
        r = subprocess.run(f"{cmd} {redirect}", shell=True, capture_output=redirect == ">&-",
                           timeout=120)
        assert r.returncode == 0, (redirect, r.stderr)


def _damaged_trace(trace_file, path, damage):
    import shutil
    shutil.copy(trace_file, path)
    with h5py.File(path, "r+") as f:
        damage(f)
    return path


@pytest.mark.parametrize("damage,says", [
    (lambda f: f.__delitem__("branches/second/folds/z_end"), "lacks 'z_end'"),
    (lambda f: f.__delitem__("branches/second/folds/twist_held"), "lacks 'twist_held'"),
    (lambda f: (f.__delitem__("branches/second/chi"),
                f.create_dataset("branches/second/chi", data=1.0)), "not 1-d arrays"),
    (lambda f: (f.__delitem__("branches/second/chi"),
                f.create_group("branches/second/chi")), "branch 'second' lacks"),
    # (review 18, S2: folds the figure pairs point by point)
    (lambda f: (f.__delitem__("branches/second/folds/z_end"),
                f.create_dataset("branches/second/folds/z_end", data=np.ones(7))),
     "folds: chi, z_end, twist_held are not 1-d arrays of one length")])
def test_plot_of_a_damaged_trace_file_is_one_line(trace_file, tmp_path, capsys, damage, says):
    # what the figure reads and the file lacks gave a KeyError, IndexError
    # or TypeError traceback and exit 1 (campaign 17, D2)
    path = _damaged_trace(trace_file, tmp_path / "d.h5", damage)
    assert main(["plot", str(path), "-o", str(tmp_path / "d.png")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err, err
    assert not (tmp_path / "d.png").exists()


def test_trace_whose_connected_branch_cannot_start_raises_convergence_error():
    """Continuation options whose corrector refuses the converged rest state
    (xtol = 0, valid for ContinuationOptions) left the connected branch with
    no points, and trace crashed with AttributeError ('Branch' object has no
    attribute 'z_end'); it is a ConvergenceError, as a failed start is."""
    import pytest
    from rodmodel import ConvergenceError, RodParameters
    from rodmodel.trace import default_options, trace
    with pytest.raises(ConvergenceError, match="did not start"):
        trace(RodParameters(chi=0.0), 1e4, nodes=10, scheme="box",
              options=default_options(xtol=0.0))
