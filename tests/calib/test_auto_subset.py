"""``model="auto"`` on a large corner set compares its candidates on a spread subset of the posed
views (raycam.calib.corners.AUTO_COMPARE_CORNERS), then fits the chosen model on every view."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib import corners as cc
from raycam.calib.corner_bundle import CornerTable
from raycam.models import PinholeBrown
from raycam.sim.corner_views import simulate_corner_views

TRUTH = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


def _table(counts):
    return CornerTable.from_views([np.zeros((n, 2)) for n in counts], [np.zeros((n, 3)) for n in counts])


def test_compared_views_all_below_the_threshold_spread_above(monkeypatch):
    assert np.array_equal(cc._compared_views(_table([1000] * 20)), np.arange(20))  # 2e4 corners: all
    v = cc._compared_views(_table([1000] * 100))  # 1e5 corners: 20 views, first and last, evenly spread
    assert len(v) == 20 and v[0] == 0 and v[-1] == 99 and np.ptp(np.diff(v)) <= 1
    v = cc._compared_views(_table([1000] * 1000))
    assert len(v) == 20 and v[0] == 0 and v[-1] == 999
    v = cc._compared_views(_table([50] * 2000))  # many small views: about AUTO_COMPARE_CORNERS corners
    assert len(v) == 400 and np.array_equal(v, cc._compared_views(_table([50] * 2000)))  # deterministic
    assert np.array_equal(cc._compared_views(_table([50_000] * 15)), np.arange(15))  # never fewer than the minimum
    monkeypatch.setattr(cc, "AUTO_COMPARE_MIN_VIEWS", 3)
    assert len(cc._compared_views(_table([50_000] * 15))) == 3


def test_index_ranges():
    assert cc._index_ranges([0, 5, 10, 15, 20]) == "0, 5, ..., 20 (every 5th)"
    assert cc._index_ranges(range(3, 9)) == "3-8"
    assert cc._index_ranges([0, 2, 7]) == "0, 2, 7"


def _small_threshold(monkeypatch, cs):
    """The candidates compared on 8 of the 24 views: a third of the corners."""
    monkeypatch.setattr(cc, "AUTO_COMPARE_CORNERS", cs.n_corners // 3)
    monkeypatch.setattr(cc, "AUTO_COMPARE_MIN_VIEWS", 4)


def test_subset_comparison_then_the_chosen_model_on_all_views(rng, monkeypatch):
    cs, _ = simulate_corner_views(TRUTH, 24, rng)  # noise-free
    _small_threshold(monkeypatch, cs)
    lines = []
    opts = cc.CornerOptions(candidates=("opencv5", "kannala-brandt", "per-pixel"))
    cal = cc.calibrate_corners(cs, options=opts, progress=lines.append)
    assert cal.status == "OK" and cal.posed.all() and cal.model == "opencv5"
    # every view in the final fit, exact against the truth; the comparison on 8 views spread over the 24
    assert np.allclose(cal.camera.params, TRUTH.params, rtol=1e-7, atol=1e-9) and cal.rms_px < 1e-6
    assert all(np.all(np.isfinite(e)) for e in cal.view_errors_px)
    names = [v.name for v in cs.views]
    assert len(cal.compared_views) == 8 and cal.compared_views[0] == names[0] and cal.compared_views[-1] == names[-1]
    assert cal.report()["compared_views"] == list(cal.compared_views)
    assert "candidates were compared on 8 of the 24 posed views" in cal.diagnosis
    assert any(line.startswith("auto: comparing the candidates on 8 of the 24 posed views") for line in lines)
    assert any(line.startswith("opencv5: fitting on all 24 posed views") for line in lines)
    scored = [c for c in cal.candidates if c.state == "scored"]
    assert {c.model for c in scored} == {"opencv5", "kannala-brandt"}
    assert all(c.heldout_total == sum(len(cs.views[names.index(n)].pixels) for n in cal.compared_views)
               for c in scored)
    pp = next(c for c in cal.candidates if c.model == "per-pixel")
    assert pp.state == "not applicable" and "subset of the views" in pp.note


def test_subset_spline_fitted_on_every_corner(rng, monkeypatch):
    cs, _ = simulate_corner_views(TRUTH, 24, rng, noise_px=0.2)
    full = cc.calibrate_corners(cs, options=cc.CornerOptions(candidates=("opencv5",)))
    _small_threshold(monkeypatch, cs)
    cal = cc.calibrate_corners(cs, options=cc.CornerOptions(candidates=("opencv5", "spline")))
    assert cal.status == "OK" and cal.posed.all() and cal.compared_views != ()
    assert cal.model in ("spline", "opencv5")
    # the chosen model over all 24 views: every corner projected, no worse than the parametric fit there
    assert all(np.all(np.isfinite(e)) for e in cal.view_errors_px)
    assert cal.rms_px <= full.rms_px * 1.01


def test_small_sets_and_forced_models_compare_on_every_view(rng, monkeypatch):
    cs, _ = simulate_corner_views(TRUTH, 24, rng, noise_px=0.2)
    _small_threshold(monkeypatch, cs)
    cal = cc.calibrate_corners(cs, model="opencv5")  # a forced model: no comparison to shorten
    assert cal.compared_views == () and "compared on" not in cal.diagnosis
    monkeypatch.setattr(cc, "AUTO_COMPARE_CORNERS", 10**6)
    cal = cc.calibrate_corners(cs, options=cc.CornerOptions(candidates=("opencv5",)))
    assert cal.compared_views == () and cal.report()["compared_views"] == []


@pytest.mark.parametrize("n_views", [1, 6])
def test_compared_views_keeps_every_view_of_few_views(n_views):
    assert np.array_equal(cc._compared_views(_table([10**5] * n_views)), np.arange(n_views))


def test_subset_non_central_winner_refitted_on_every_view(rng, monkeypatch):
    """A non-central spline that wins on the compared views (forced here: no screen, every gain
    clear) is fitted on every posed view from the central spline fitted there, silently."""
    import warnings

    cs, _ = simulate_corner_views(TRUTH, 12, rng, noise_px=0.2)
    monkeypatch.setattr(cc, "AUTO_COMPARE_MIN_VIEWS", 4)
    monkeypatch.setattr(cc, "AUTO_COMPARE_CORNERS", cs.n_corners // 2)
    monkeypatch.setattr(cc, "NONCENTRAL_FOLD_SCREEN", False)
    monkeypatch.setattr(cc, "_clearly_better", lambda nc, c, g: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "could not be posed" for the views left out of the comparison
        cal = cc.calibrate_corners(cs, options=cc.CornerOptions(candidates=("opencv5", "spline", "spline-axial")))
    assert cal.model == "spline-axial" and cal.status == "OK" and cal.posed.all()
    assert len(cal.compared_views) == 6 and "candidates were compared on 6 of the 12 posed views" in cal.diagnosis
    assert all(np.all(np.isfinite(e)) for e in cal.view_errors_px) and cal.rms_px < 0.35


def test_subset_screen_start_names_no_view_as_not_posed(rng, monkeypatch):
    """On a subset the non-central screens start from the central spline of the compared views:
    the views left out on purpose are not in its warnings as VIEWS_NOT_POSED (they used to be,
    the Python warning hidden by a filter), and its compared_views names the subset."""
    import warnings

    from raycam.calib import corners_noncentral as cn

    cs, _ = simulate_corner_views(TRUTH, 12, rng, noise_px=0.2)
    monkeypatch.setattr(cc, "AUTO_COMPARE_MIN_VIEWS", 4)
    monkeypatch.setattr(cc, "AUTO_COMPARE_CORNERS", cs.n_corners // 2)
    seen, real = [], cn.first_fold_errors
    monkeypatch.setattr(cn, "first_fold_errors", lambda *a, **k: seen.append(a[2]) or real(*a, **k))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        cal = cc.calibrate_corners(cs, options=cc.CornerOptions(candidates=("opencv5", "spline", "spline-axial")))
    assert cal.success and len(cal.compared_views) == 6 and len(seen) == 1
    cen = seen[0]
    assert int(cen.posed.sum()) == 6 and cen.compared_views == cal.compared_views
    assert "VIEWS_NOT_POSED" not in cen.warnings and "not posed" not in cen.diagnosis


def test_subset_failed_non_central_refit_falls_back_to_the_central_model(rng, monkeypatch):
    """A non-central winner of the compared views whose fit on every view fails is not returned:
    the central model is, fitted on every view, with the warning NONCENTRAL_REFIT_FAILED and a
    note saying why."""
    from dataclasses import replace

    from raycam.calib import corners_noncentral as cn

    cs, _ = simulate_corner_views(TRUTH, 12, rng, noise_px=0.2)
    monkeypatch.setattr(cc, "AUTO_COMPARE_MIN_VIEWS", 4)
    monkeypatch.setattr(cc, "AUTO_COMPARE_CORNERS", cs.n_corners // 2)
    monkeypatch.setattr(cc, "NONCENTRAL_FOLD_SCREEN", False)
    monkeypatch.setattr(cc, "_clearly_better", lambda nc, c, g: True)
    real = cn.calibrate_corners_noncentral

    def failing_refit(*a, details=None, **k):
        if details is not None:  # the candidate's fit on the compared views
            return real(*a, details=details, **k)
        return replace(k["central_calibration"], status="NONCENTRAL_UNDETERMINED", diagnosis="refused for the test")

    monkeypatch.setattr(cn, "calibrate_corners_noncentral", failing_refit)
    cal = cc.calibrate_corners(cs, options=cc.CornerOptions(candidates=("opencv5", "spline", "spline-axial")))
    assert cal.status == "OK" and cal.model in ("opencv5", "spline") and cal.posed.all()
    assert "NONCENTRAL_REFIT_FAILED" in cal.warnings and len(cal.compared_views) == 6
    assert "its fit on all 12 posed views failed (NONCENTRAL_UNDETERMINED: refused for the test)" in cal.diagnosis
    nc = next(c for c in cal.candidates if c.model == "spline-axial")
    assert not nc.chosen and "failed (NONCENTRAL_UNDETERMINED" in nc.note
    assert next(c for c in cal.candidates if c.chosen).model == cal.model
    assert all(np.all(np.isfinite(e)) for e in cal.view_errors_px) and cal.rms_px < 0.35
