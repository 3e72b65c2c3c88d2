"""Hopf curves in (alpha, chi): `rodmodel.hopf`."""
import math

import numpy as np
import pytest

from rodmodel import RodParameters, solve
from rodmodel.hopf import hopf_curve
from rodmodel.model import rod_mesh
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
                      other_chi=[2000.0, 5000.0])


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
    chi, alpha = whirl_onset.crossings[0]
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
        # each end's stop reason names the bound that end lies on (swapped
        # in the file, they passed the suite: a deliberate fault, 2026-12-22)
        first, last = c.attrs["stop_reason_first"], c.attrs["stop_reason_last"]
    for reason, i in ((first, 0), (last, -1)):
        bound = float(reason.split(" = ")[1].split()[0])
        on = a[i] if "alpha" in reason else chi[i]
        assert on == pytest.approx(bound, rel=1e-9), (reason, a[i], chi[i])
    k = int(np.argmin(np.abs(whirl_onset.chi - 3000.0)))
    assert seed == pytest.approx(math.degrees(whirl_onset.alpha[k]), abs=1e-6)
    assert len(a) == len(whirl_onset.alpha)
    assert np.allclose(a, np.degrees(whirl_onset.alpha), atol=1e-5)
    assert np.allclose(chi, whirl_onset.chi, rtol=1e-6)
    assert png.stat().st_size > 0
    assert main(["plot", str(out), "-o", str(tmp_path / "again.png")]) == 0


def test_a_curve_that_cannot_land_on_its_bound_says_so():
    """Where no Hopf point is found on the bound the step crossed, the curve
    ends short of it, and says so (it said "reached the bound chi = 10000"
    4 deg short of it; campaign 7)."""
    from rodmodel.hopf import _landed

    class NoLanding:
        def on_axis(self, *args):
            return None
    lo, hi = np.array([0.5, math.log(1000.0)]), np.array([2.5, math.log(1e4)])
    x, xp = np.array([1.9, math.log(9823.0)]), np.array([1.95, math.log(1.1e4)])
    pts, why = _landed(["p"], NoLanding(), x, 0.3j, None, np.array([0.1, 1.0]), xp, lo, hi,
                       (xp < lo) | (xp > hi))
    assert pts == ["p"] and why.startswith("stopped short of the bound chi = 10000 near ")


@pytest.mark.parametrize("change,match", [
    (dict(bounds=((math.radians(100.0), math.radians(110.0)), (1000.0, 5000.0))), "alpha ="),
    (dict(bounds=((math.radians(140.0), math.radians(100.0)), (1000.0, 5000.0))), "bounds"),
    (dict(bounds=((math.radians(100.0), math.radians(140.0)), (0.0, 5000.0))), "bounds"),
    (dict(chi=6000.0), "chi ="),
    (dict(other_chi=[-100.0]), "other_chi"),
    (dict(frequency=float("nan")), "frequency"),
    (dict(Y=np.zeros((3, 15))), "Y has shape")])
def test_hopf_curve_names_the_argument_out_of_range(change, match):
    """(campaign 7: a seed outside the bounds gave a one-point curve, a chi
    bound of 0 a math domain error)"""
    s_mesh = rod_mesh(G0, 40)
    args = dict(params=G0, mesh=s_mesh, scheme="gauss3", alpha=G0.alpha, chi=3000.0,
                Y=np.zeros((s_mesh.nodes, 15)), frequency=0.85, counts=(2, 0),
                bounds=((math.radians(100.0), math.radians(140.0)), (1000.0, 5000.0)),
                other_chi=[2000.0])
    args.update(change)
    with pytest.raises(ValueError, match=match):
        hopf_curve(**args)


def test_a_curve_landing_on_another_sweeps_chi_crosses_it(whirl_onset):
    """The curve lands on its bound chi = 5000: were that another sweep's
    chi, the landing is its crossing, so that sweep's Hopf point starts no
    second copy of the curve (it did, whenever a sweep was at chi_max;
    campaign 7).  (The fixture passes other_chi 2000 and 5000.)"""
    cross = dict(whirl_onset.crossings)
    assert cross[5000.0] == pytest.approx(whirl_onset.alpha[-1], abs=1e-12)
    assert whirl_onset.chi[-1] == pytest.approx(5000.0, rel=1e-12)


def test_the_phase_panel_shows_hopf_curves_below_the_fold_curves(tmp_path, monkeypatch):
    """Without a fold curve the chi axis ran from chi_max / 3: a Hopf curve
    below it, and its seed, fell outside the panel, and it had no legend
    (campaign 7)."""
    pytest.importorskip("matplotlib")
    import matplotlib.pyplot as plt

    from rodmodel.plots import plot_phase
    kept = []
    monkeypatch.setattr(plt, "close", lambda fig: kept.append(fig))
    hopf = {"hopf_curve_0": dict(alpha_deg=np.array([110.0, 122.7, 125.0]),
                                 chi=np.array([1991.0, 3000.0, 3595.0]))}
    plot_phase(dict(chi_max=1e4, alpha_min_deg=110, alpha_max_deg=125), {}, None, {},
               tmp_path / "p.png", hopf=hopf)
    ax = kept[0].axes[0]
    assert ax.get_ylim()[0] <= 1991.0 / 3 * 1.000001
    assert ax.get_legend() is not None


def test_a_hopf_point_that_a_curve_already_passes_starts_no_second_curve(whirl_onset,
                                                                         monkeypatch):
    """Two sweeps that see one Hopf point (from the extended and the
    folded end at one chi, say) start one curve: the second is at that
    curve's seed.  Comparing with the seed as (alpha, chi) instead of
    (chi, alpha) started a copy and passed the suite (a deliberate fault,
    2026-12-22).  hopf_curve is the fixture's, so no curve is traced."""
    from types import SimpleNamespace

    import rodmodel.hopf as H
    from rodmodel.phase import _hopf_curves
    calls = []
    monkeypatch.setattr(H, "hopf_curve", lambda *a: calls.append(a) or whirl_onset)
    alpha, chi = whirl_onset.seed
    hopf = [dict(alpha=alpha, unstable_modes=(0, 2), state=None, frequency=0.5)]
    sweeps = [dict(chi=chi, stability=dict(hopf=hopf)) for _ in ("extended", "folded")]
    out = SimpleNamespace(sweeps=sweeps, alpha_min=math.radians(100.0),
                          alpha_max=math.radians(140.0), chi_max=5000.0, params=G0,
                          mesh=None, scheme="gauss3", notes=[])
    _hopf_curves(out, 1000.0)
    assert len(calls) == 1 and out.hopf_curves == [whirl_onset] and not out.notes
