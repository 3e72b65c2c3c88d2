"""Hopf curves in (alpha, chi): `rodmodel.hopf`."""
import math

import numpy as np
import pytest

from rodmodel import RodParameters, solve
from rodmodel.hopf import hopf_curve
from rodmodel.stability import trace_stability
from rodmodel.trace import trace

G0 = RodParameters(chi=3000.0, alpha=math.radians(122.6), G=0.0)


@pytest.fixture(scope="module")
def whirl_onset():
    """The curve where the folded state starts to whirl, through alpha
    122.6786 deg at chi 3000 (where the folded state is the only one,
    so `solve` finds it), between the bounds alpha 100 deg and chi 5000."""
    s = solve(G0)
    bounds = ((math.radians(100.0), math.radians(140.0)), (1000.0, 5000.0))
    return hopf_curve(G0, s.mesh, s.scheme, G0.alpha, 3000.0, s.state, 0.85, (2, 0), bounds,
                      other_chi=[2000.0])


def test_the_hopf_curve_runs_from_bound_to_bound_through_its_seed(whirl_onset):
    cv = whirl_onset
    assert cv.stop_reasons == ("reached the bound alpha = 100 deg", "reached the bound chi = 5000")
    assert math.degrees(cv.alpha[0]) == pytest.approx(100.0, abs=1e-9)
    assert cv.chi[-1] == pytest.approx(5000.0, rel=1e-12)
    # the seed, corrected in alpha from the 122.6 deg given
    k = int(np.argmin(np.abs(cv.chi - 3000.0)))
    assert cv.chi[k] == pytest.approx(3000.0, rel=1e-12)
    assert 122.6 < math.degrees(cv.alpha[k]) < 122.8
    assert np.all(cv.frequency > 0.4)  # a pair far from turning real
    # chords of at most the step (0.1 in (rad, log chi)) and the
    # corrector's move along the normal, a few % of it
    steps = np.hypot(np.diff(cv.alpha), np.diff(np.log(cv.chi)))
    assert steps.max() < 0.105


def test_a_trace_in_chi_crosses_the_hopf_curve_where_it_says(whirl_onset):
    """Where the curve crosses chi = 2000 (located on it by secant in
    alpha), a trace in chi at that alpha, an independent path (continuation
    in chi, regula falsi on the crossing pair's real part), finds its Hopf
    point, 0 -> 2 unstable modes, at chi = 2000."""
    ((chi, alpha),) = whirl_onset.crossings
    assert chi == 2000.0 and 100.0 < math.degrees(alpha) < 122.6
    res = trace(G0.replace(chi=0.0, alpha=alpha), 2600.0, profile_stride=1)
    trace_stability(res)
    found = [h for rb in res.branches for h in rb.stability["hopf"] if "error" not in h]
    assert any(abs(h["chi"] - 2000.0) < 1e-6 * 2000.0 and sorted(h["unstable_modes"]) == [0, 2]
               for h in found), [(h["chi"], h["unstable_modes"]) for h in found]


def test_cli_phase_hopf_curves(tmp_path, capsys, whirl_onset):
    """`phase --hopf-curves`: the sweep from the folded end at chi 3000
    finds the whirl's onset by regula falsi in alpha, and the
    curve through it is written, printed and drawn.  The seed agrees with
    the fixture's, corrected by secant on Re lambda from 122.6 deg, to
    1e-6 deg; so does the whole curve, traced alike between the same
    bounds."""
    pytest.importorskip("matplotlib")
    import h5py

    from rodmodel.cli import main
    out, png = tmp_path / "h.h5", tmp_path / "h.png"
    assert main(["phase", "--alpha-min", "100", "--alpha-max", "140", "--chi-max", "5000",
                 "--sweeps", "3000", "--hopf-curves", "-o", str(out), "--plot", str(png)]) == 0
    printed = capsys.readouterr().out
    assert "hopf_curve_0 from alpha = 122.6786 deg" in printed
    assert "ends: reached the bound alpha = 100 deg; reached the bound chi = 5000" in printed
    with h5py.File(out) as f:
        assert list(f["hopf_curves"]) == ["hopf_curve_0"]
        c = f["hopf_curves/hopf_curve_0"]
        assert c.attrs["unstable_modes"].tolist() == [0, 2]
        assert c.attrs["seed_chi"] == 3000.0
        seed = float(c.attrs["seed_alpha_deg"])
        a, chi = c["alpha_deg"][()], c["chi"][()]
    k = int(np.argmin(np.abs(whirl_onset.chi - 3000.0)))
    assert seed == pytest.approx(math.degrees(whirl_onset.alpha[k]), abs=1e-6)
    assert len(a) == len(whirl_onset.alpha)
    assert np.allclose(a, np.degrees(whirl_onset.alpha), atol=1e-5)
    assert np.allclose(chi, whirl_onset.chi, rtol=1e-6)
    assert png.stat().st_size > 0
    assert main(["plot", str(out), "-o", str(tmp_path / "again.png")]) == 0
