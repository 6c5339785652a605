"""The spline's setting by the one-standard-error rule (calib.corners._one_standard_error): the
most regularised grid point (strongest prior, then fewest knots) whose held-out RMS exceeds
the best one's by at most one standard error of the difference, paired over the held-out views.

Cause measured (benchmarks/RESULTS.md, "w-r" and "w-onese"): on the simulated 190 deg fisheye,
seed 1, the lowest held-out RMS chose smoothness 0.5 (0.2789 px) over smoothness 5 (0.2793 px,
paired standard error of the difference 0.0006 px), and left 2.3 mrad of ray error against
1.6: the poses absorb it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import raycam
import raycam.sim as sim
from raycam.calib.corners import CandidateScore, CornerOptions, _one_standard_error, _rms, _rms_standard_error
from raycam.sim.corner_views import board_points, simulate_corner_views
from test_spline_reference import _ray_error  # the RMS ray angle after the best rotation


#: six views of 20 corners; the best setting's held-out error is 1 px at every corner
VIEW = np.repeat(np.arange(6), 20)
BASE = np.ones(len(VIEW))


def _errors(shift):
    """Held-out errors whose per-view mean squared error is 1 + shift[view]."""
    return np.sqrt(1.0 + np.asarray(shift, float)[VIEW])


#: both raise the held-out RMS by the same 0.0025 px (to 1.0025): IN with a spread of +-0.015
#: between views (paired standard error 0.0034 px), OUT with +-0.001 (0.00022 px)
IN = _errors([0.02, -0.01, 0.02, -0.01, 0.02, -0.01])
OUT = _errors([0.006, 0.004, 0.006, 0.004, 0.006, 0.004])


def _table(*rows):
    """(scores, held-out errors): rows of (knots, smoothness, errors[, unscored])."""
    scores, heldout = [], {}
    for knots, smooth, e, *unscored in rows:
        sc = CandidateScore("spline", 10 * knots, 0.9, _rms(e), unscored[0] if unscored else 0, _rms(e),
                            setting=f"knots={knots} smoothness={smooth:g}",
                            heldout_se_px=_rms_standard_error(e, VIEW))
        scores.append(sc)
        heldout[sc.label] = e
    return scores, heldout


def test_paired_standard_error_of_a_difference():
    assert _rms(IN) == pytest.approx(1.0025, abs=1e-4) and _rms(OUT) == pytest.approx(_rms(IN), abs=1e-12)
    # per-view differences +0.02 / -0.01: weighted variance 6/5 * 6 * (1/6)^2 * 0.015^2
    assert _rms_standard_error(IN, VIEW, BASE) == pytest.approx(np.sqrt(6 / 5 / 6 * 0.015 ** 2) / (1 + _rms(IN)))
    assert _rms_standard_error(OUT, VIEW, BASE) < 0.1 * _rms_standard_error(IN, VIEW, BASE)
    assert _rms_standard_error(BASE, VIEW, BASE) == 0.0
    assert np.isnan(_rms_standard_error(BASE[:20], VIEW[:20], BASE[:20]))  # one view


def test_rule_picks_the_stronger_prior_within_one_standard_error():
    scores, heldout = _table((10, 0.5, BASE), (10, 5.0, IN), (6, 5.0, 1.05 * BASE))
    chosen, best, margin = _one_standard_error(scores, heldout, VIEW)
    assert (chosen, best) == ("spline (knots=10 smoothness=5)", "spline (knots=10 smoothness=0.5)")
    assert margin[chosen] == pytest.approx(_rms_standard_error(IN, VIEW, BASE))


def test_rule_keeps_the_best_when_the_stronger_prior_is_outside():
    # the same rise of the held-out RMS, but the same on every view: a real loss
    scores, heldout = _table((10, 0.5, BASE), (10, 5.0, OUT))
    assert _one_standard_error(scores, heldout, VIEW)[:2] == ("spline (knots=10 smoothness=0.5)",) * 2


def test_rule_order_prior_first_then_fewest_knots():
    rows = [(10, 0.5, BASE), (6, 0.5, IN), (10, 5.0, IN), (6, 5.0, IN)]
    pick = [_one_standard_error(*_table(*r), VIEW)[0] for r in (rows, rows[:3], rows[:2])]
    assert pick == ["spline (knots=6 smoothness=5)", "spline (knots=10 smoothness=5)", "spline (knots=6 smoothness=0.5)"]


def test_rule_never_picks_a_setting_with_more_unprojectable_corners():
    scores, heldout = _table((10, 0.5, BASE), (10, 5.0, 0.9 * BASE, 3))
    assert _one_standard_error(scores, heldout, VIEW)[0] == "spline (knots=10 smoothness=0.5)"


def test_rule_without_a_standard_error_or_held_out_views():
    # one view held out: no standard error, only an exact tie may move the choice
    one = VIEW[:20]
    scores, heldout = _table((10, 0.5, BASE), (10, 5.0, IN))
    heldout = {k: v[:20] for k, v in heldout.items()}
    assert _one_standard_error(scores, heldout, one)[0] == "spline (knots=10 smoothness=0.5)"
    # nothing held out (one posed 3D view): the lowest training RMS, as before
    nothing = [CandidateScore("spline", 60, tr, float("nan"), 0, float("nan"), setting=f"knots=6 smoothness={s:g}")
               for tr, s in ((0.30, 0.5), (0.29, 5.0))]
    nan = {sc.label: np.full(10, np.nan) for sc in nothing}
    assert _one_standard_error(nothing, nan, VIEW[:10])[:2] == ("spline (knots=6 smoothness=5)",) * 2


def test_simulated_fisheye_chooses_the_stronger_prior():
    """Seeded (benchmarks/bench_spline_sim.py's fisheye, seed 1: 20 views of a 10 x 8 board,
    0.2 px): the rule chooses smoothness 5 where the lowest held-out RMS is smoothness 0.5,
    says so in the diagnosis, and the chosen spline's rays are closer to the device's."""
    dev = sim.device("fisheye")
    cs, _ = simulate_corner_views(dev, 20, np.random.default_rng(1), board=board_points(10, 8, 0.03), distance=0.5,
                                  max_angle_rad=1.5, noise_px=0.2)
    opts = CornerOptions(candidates=("kannala-brandt", "spline"), folds=3)
    cal = raycam.calibrate_corners(cs, model="spline", options=opts)
    assert cal.success
    splines = {c.setting: c for c in cal.candidates if c.model == "spline"}
    chosen = next(c for c in cal.candidates if c.chosen)
    best = min(splines.values(), key=lambda c: c.heldout_scored_rms_px)
    assert chosen.setting == "knots=10 smoothness=5" and best.setting == "knots=10 smoothness=0.5"
    assert best.heldout_scored_rms_px < chosen.heldout_scored_rms_px <= best.heldout_scored_rms_px + 0.001
    assert "within one standard error of knots=10 smoothness=0.5" in cal.diagnosis
    assert "is more regularised" in best.note
    # the lowest held-out setting (CornerOptions.spline_rule="lowest"): its rays are farther
    weak = raycam.calibrate_corners(cs, model="spline", options=replace(opts, spline_rule="lowest"))
    assert next(c for c in weak.candidates if c.chosen).setting == "knots=10 smoothness=0.5"
    assert "one standard error" not in weak.diagnosis
    e_chosen, e_weak = _ray_error(cal.camera, dev), _ray_error(weak.camera, dev)
    print(f"ray error chosen {e_chosen:.3e} rad, smoothness 0.5 {e_weak:.3e} rad")
    assert e_chosen < 0.8 * e_weak, (e_chosen, e_weak)


def test_rule_is_stated_in_the_diagnosis():
    """Whichever setting the rule chooses, the diagnosis states it and the rule."""
    dev = sim.device("pinhole")
    cs, _ = simulate_corner_views(dev, 12, np.random.default_rng(0), board=board_points(10, 8, 0.03),
                                  distance=0.5, max_angle_rad=0.45, noise_px=0.2)
    cal = raycam.calibrate_corners(cs, model="spline", options=CornerOptions(candidates=("opencv5", "spline"),
                                                                             folds=3))
    chosen = next(c for c in cal.candidates if c.chosen)
    assert chosen.model == "spline"
    assert f"spline: {chosen.setting} chosen:" in cal.diagnosis and "one standard error" in cal.diagnosis
    # a parametric model forced: no spline sentence
    assert "one standard error" not in raycam.calibrate_corners(cs, model="opencv5").diagnosis


def test_spline_rule_option_is_checked():
    with pytest.raises(ValueError, match="CornerOptions: spline_rule"):
        CornerOptions(spline_rule="fewest")


def test_a_better_candidate_passed_over_for_a_forced_model_says_so():
    # before: "within parsimony of spline ..., which has fewer parameters" for a model with fewer
    # parameters and a lower held-out RMS than the forced spline
    from raycam.calib.corners import CandidateScore, _with_notes

    kb = CandidateScore("kannala-brandt", 8, 0.30, 0.31, 0, 0.31)
    small = CandidateScore("opencv5", 9, 0.30, 0.32, 0, 0.32)
    spline = CandidateScore("spline", 364, 0.29, 0.33, 0, 0.33, setting="knots=10 smoothness=5")
    notes = {sc.model: sc.note for sc in _with_notes((kb, small, spline), spline.label)}
    assert notes["spline"] == ""
    assert notes["kannala-brandt"] == ("held-out RMS below spline (knots=10 smoothness=5)'s (0.31 vs 0.33 px), "
                                       "but model 'spline' was requested")
    # the parsimony note stays for a candidate that lost to a model with fewer parameters
    auto = {sc.model: sc.note for sc in _with_notes((kb, spline), kb.label)}
    assert auto["spline"].startswith("held-out RMS above that of kannala-brandt (")
    tie = CandidateScore("unified", 9, 0.30, 0.305, 0, 0.305)
    assert _with_notes((kb, tie), kb.label)[1].note == "within parsimony of kannala-brandt, which has fewer parameters"


def test_other_families_are_compared_with_the_splines_lowest_setting_by_name():
    # the rule chose knots=6 but the parametric note named knots=10 as if it were the chosen one
    from raycam.calib.corners import CandidateScore, _with_notes

    kb = CandidateScore("kannala-brandt", 8, 0.30, 0.35, 0, 0.35)
    low = CandidateScore("spline", 364, 0.29, 0.330, 0, 0.330, setting="knots=10 smoothness=5")
    pick = CandidateScore("spline", 148, 0.29, 0.332, 0, 0.332, setting="knots=6 smoothness=5")
    notes = {sc.label: sc.note for sc in _with_notes((kb, low, pick), pick.label, low.label, {pick.label: 0.01})}
    assert notes[kb.label] == ("held-out RMS above that of spline (knots=10 smoothness=5) (0.35 vs 0.33 px); "
                               "knots=10 smoothness=5 is the spline's lowest setting, from which the "
                               "one-standard-error rule chose knots=6 smoothness=5")
    assert notes[pick.label] == ""


# ------------------------------------------------------------------ the most flexible setting, fitted only where the curve has not turned

def _setting(knots, smooth, rms, unscored=0):
    return CandidateScore("spline", 10 * knots, rms, rms, unscored, rms, setting=f"knots={knots} smoothness={smooth:g}")


def test_most_flexible_setting_left_out_where_both_neighbours_predict_no_better():
    from raycam.calib.corners import _spline_turned

    ref, knots, prior = _setting(6, 5, 0.30), _setting(10, 5, 0.301), _setting(6, 0.5, 0.30)
    why = _spline_turned([ref, knots, prior])
    assert why.startswith("screened (not fitted): the held-out curve has turned at knots=6 smoothness=5 (0.3 px)")
    assert "knots=10 smoothness=5: 0.301 px" in why and "knots=6 smoothness=0.5: 0.3 px" in why
    # either neighbour predicting better (or projecting more held-out corners): fitted
    assert _spline_turned([ref, _setting(10, 5, 0.2999), prior]) == ""
    assert _spline_turned([ref, knots, _setting(6, 0.5, 0.2999)]) == ""
    assert _spline_turned([_setting(6, 5, 0.30, unscored=3), knots, prior]) == ""
    assert _spline_turned([ref, knots, _setting(6, 0.5, 0.2, unscored=1)]) != ""  # more unprojectable: no better
    assert _spline_turned([ref, knots]) == ""  # a neighbour missing (too few corners): fitted
    assert _spline_turned([ref, knots, replace(prior, heldout_scored_rms_px=float("nan"))]) == ""


def test_leaving_out_the_most_flexible_setting_keeps_the_calibration(monkeypatch):
    """The 20 x 100 set of benchmarks/bench_corners.py: the setting is left out, the report keeps
    the grid's order, and the calibration is the one with every setting fitted, bit for bit."""
    from raycam.calib import corners as cc
    from raycam.models import PinholeBrown

    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 20, np.random.default_rng(0), board=board_points(10, 10, 20.0), noise_px=0.2,
                                  min_corners=100, distance=450.0, max_angle_rad=0.35)
    opts = CornerOptions(candidates=("opencv5", "spline"))
    cal = raycam.calibrate_corners(cs, options=opts)
    monkeypatch.setattr(cc, "SPLINE_SKIP_TURNED", False)
    every = raycam.calibrate_corners(cs, options=opts)
    assert [c.setting for c in cal.candidates] == [c.setting for c in every.candidates]  # the grid's order
    left = next(c for c in cal.candidates if c.setting == "knots=10 smoothness=0.5")
    assert left.state == "screened" and "the held-out curve has turned" in left.note and not left.chosen
    assert next(c for c in every.candidates if c.setting == "knots=10 smoothness=0.5").state == "scored"
    assert cal.model == every.model and np.array_equal(cal.camera.params, every.camera.params)
    assert cal.rms_px == every.rms_px and cal.status == every.status == "OK"
    assert [c.heldout_rms_px for c in cal.candidates if c.state == "scored"] == \
        [c.heldout_rms_px for c in every.candidates if c.state == "scored" and c.setting != "knots=10 smoothness=0.5"]
