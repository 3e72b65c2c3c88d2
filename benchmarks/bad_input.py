"""Every bad-input case of the test suite, run, with the one line it prints.

Runs the CLI cases of tests/test_validation.py and tests/test_trace_cli.py
in process, and the library cases of tests/test_validation.py, and writes
the table to benchmarks/results/bad_input.md.

Usage: python benchmarks/bad_input.py
"""
import contextlib
import io
import os
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

import test_trace_cli as tc  # noqa: E402
import test_validation as tv  # noqa: E402

from rodmodel import RodParameters  # noqa: E402
from rodmodel.cli import main  # noqa: E402


def run(argv):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
    return code, err.getvalue().strip()


def main_table():
    rows = []
    with tempfile.TemporaryDirectory() as d:
        out = os.path.join(d, "x.h5")
        cases = [a for a, _ in tv.CLI_BAD]
        cases += [tc.TRACE + e + ["-o", out] for e, _ in
                  [(["--chi-max", "1e-3"], 0), (["--chi-min", "0"], 0), (["--chi-max", "nan"], 0),
                   (["--profile-stride", "-1"], 0)]]
        cases += [tc.TRACE + ["-o", os.path.join(d, "no", "such", "t.h5")]]
        cases += [tc.PHASE + e + ["-o", out] for e in
                  (["--alpha-min", "100", "--alpha-max", "90"], ["--alpha-max", "200"],
                   ["--jobs", "0"], ["--chi-max", "5"], ["--l1", "1.5"], ["--gravity", "nan"],
                   ["--nodes", "two"])]
        bad = os.path.join(d, "bad.h5")
        with open(bad, "wb") as f:
            f.write(b"not hdf5 at all")
        cases += [["plot", bad, "-o", os.path.join(d, "x.png")],
                  ["plot", os.path.join(d, "missing.h5"), "-o", os.path.join(d, "x.png")],
                  ["plot", d, "-o", os.path.join(d, "x.png")]]
        cases += [["solve", "--chi", "10", "--rtol", "0"], ["solve", "--chi", "10", "--rtol", "2"],
                  ["solve", "--chi", "10", "--scheme", "rk4"]]
        for argv in cases:
            code, msg = run(argv)
            rows.append(("twirl " + " ".join(a if d not in a else a.replace(d, "DIR")
                                             for a in argv), code,
                         msg.replace(d, "DIR").replace("|", "/")))
    lib = []
    for kwargs, name in tv.BAD:
        try:
            RodParameters(**kwargs)
            lib.append((repr(kwargs), "accepted!"))
        except ValueError as e:
            lib.append((repr(kwargs), f"ValueError: {e}"))
    lines = ["# Bad input: every case tried and what it prints", "",
             "| command | exit | stderr (one line) |", "| --- | --- | --- |"]
    lines += [f"| `{c}` | {code} | {m} |" for c, code, m in rows]
    lines += ["", "| library call RodParameters(...) | raised |", "| --- | --- |"]
    lines += [f"| `{k}` | {m} |" for k, m in lib]
    os.makedirs(os.path.join(HERE, "results"), exist_ok=True)
    with open(os.path.join(HERE, "results", "bad_input.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    ok = all(code == 2 and msg.count("\n") == 0 and msg for _, code, msg in rows)
    print(f"{len(rows)} CLI cases, all exit 2 with one line: {ok}; {len(lib)} library cases")


if __name__ == "__main__":
    main_table()
