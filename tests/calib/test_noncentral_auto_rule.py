"""``calibrate_corners(model="auto")`` and the non-central splines: the paired parsimony rule
(``_paired_gain``, ``_clearly_better``), the one-fold screen (``first_fold_errors``), and no
false non-central choice on central cameras."""

from __future__ import annotations

import numpy as np
import pytest

from raycam import sim
from raycam.calib.corners import (
    CORNER_MODELS,
    NONCENTRAL_MIN_GAIN_SE,
    CandidateScore,
    CornerOptions,
    PairedGain,
    _clearly_better,
    _paired_gain,
    calibrate_corners,
)
from raycam.calib.corners_noncentral import NoncentralOptions, first_fold_errors
from raycam.models import PinholeBrown
from raycam.sim.corner_views import board_points, simulate_corner_views

NC = ("spline-axial", "spline-noncentral")


def _paired_se(a, b, view):
    """The paired standard error of RMS(a) - RMS(b), written out: per view the difference of
    the mean squared errors, weighted by corner count, its spread over views (delta method)."""
    vs = np.unique(view)
    n = np.array([np.sum(view == v) for v in vs], float)
    d = np.array([np.mean(a[view == v] ** 2) - np.mean(b[view == v] ** 2) for v in vs])
    w = n / n.sum()
    mean = w @ d
    var = len(vs) / (len(vs) - 1) * np.sum(w ** 2 * (d - mean) ** 2)
    return np.sqrt(var) / (np.sqrt(np.mean(a ** 2)) + np.sqrt(np.mean(b ** 2)))


def test_paired_gain_pairs_the_same_corners_of_the_common_views(rng):
    """Two tables of different views (a view only one holds, a view whose corner count differs,
    a corner one cannot project): the gain and its standard error on the corners of the views
    both hold, paired one to one, against the formula written out."""
    counts = {2: 30, 5: 40, 7: 25, 9: 35, 11: 20}
    ref_views = np.concatenate([np.full(counts[v], v) for v in (2, 5, 7, 9)])
    e_ref = rng.uniform(0.1, 0.5, len(ref_views)) * np.where(ref_views == 7, 3.0, 1.0)
    # the candidate: views 5, 7, 9 of the same corners (lower by 10 % and noise), view 11 extra
    nc_views = np.concatenate([np.full(counts[v], v) for v in (5, 7, 9, 11)])
    e_nc = np.concatenate([0.9 * e_ref[ref_views == v] + rng.normal(0, 0.01, counts[v]) for v in (5, 7, 9)]
                          + [rng.uniform(0, 1, counts[11])])
    e_nc[3] = np.inf  # view 5's fourth corner: not projectable
    g = _paired_gain(e_nc, nc_views, e_ref, ref_views)
    keep = np.isin(ref_views, (5, 7, 9))
    a, b, view = e_nc[np.isin(nc_views, (5, 7, 9))], e_ref[keep], ref_views[keep]
    ok = np.isfinite(a)
    assert g.n_views == 3 and g.n_corners == 99
    assert g.rms == pytest.approx(np.sqrt(np.mean(a[ok] ** 2)), rel=1e-12)
    assert g.rms_ref == pytest.approx(np.sqrt(np.mean(b[ok] ** 2)), rel=1e-12)
    assert g.se == pytest.approx(_paired_se(a[ok], b[ok], view[ok]), rel=1e-12)
    assert g.gain == pytest.approx(g.rms_ref - g.rms) and g.gain > 0
    # a view whose corner counts differ is left out (its corners cannot be paired)
    cut = np.flatnonzero(nc_views == 9)[:-1]
    g2 = _paired_gain(np.r_[e_nc[nc_views != 9], e_nc[cut]], np.r_[nc_views[nc_views != 9], nc_views[cut]],
                      e_ref, ref_views)
    assert g2.n_views == 2 and g2.n_corners == 64
    # nothing in common
    g0 = _paired_gain(e_nc[nc_views == 11], nc_views[nc_views == 11], e_ref, ref_views)
    assert g0.n_views == 0 and np.isnan(g0.gain)


def _score(state="scored", unscored=0, rms=0.30, se=0.02):
    return CandidateScore("spline-noncentral", 100, 0.2, rms, unscored, rms, setting="grid=central",
                          heldout_se_px=se, heldout_total=1000, state=state)


def test_clearly_better_is_the_paired_rule():
    """Chosen only when scored, with no more unprojectable corners, on >= 2 common views, and a
    gain above NONCENTRAL_MIN_GAIN_SE paired standard errors."""
    c = _score(rms=0.31)
    k = NONCENTRAL_MIN_GAIN_SE
    assert _clearly_better(_score(), c, PairedGain(0.30, 0.31, 0.01 / (k + 0.1), 900, 10))
    assert not _clearly_better(_score(), c, PairedGain(0.30, 0.31, 0.01 / (k - 0.1), 900, 10))
    assert not _clearly_better(_score(), c, PairedGain(0.32, 0.31, 1e-6, 900, 10))  # worse
    assert not _clearly_better(_score(unscored=3), c, PairedGain(0.30, 0.31, 1e-6, 900, 10))
    assert not _clearly_better(_score(state="screened"), c, PairedGain(0.30, 0.31, 1e-6, 900, 10))
    assert not _clearly_better(_score(), c, PairedGain(0.30, 0.31, float("nan"), 90, 1))


def test_paired_rule_sees_a_gain_the_unpaired_one_cannot(rng):
    """Views of very different difficulty (an error per view both models share) and a candidate
    that removes a small share of the per-corner error on every view: the unpaired standard
    errors (the views' spread, the old rule) swamp the gain, the paired one does not."""
    from raycam.calib.corners import _rms_standard_error

    view = np.repeat(np.arange(12), 50)
    shared = rng.normal(0, 1.0, 12)[view]  # each view's own offset
    n = rng.normal(0, 0.3, len(view))
    e_ref, e_nc = shared + n, shared + 0.8 * n
    g = _paired_gain(e_nc, view, e_ref, view)
    unpaired = np.hypot(_rms_standard_error(e_nc, view), _rms_standard_error(e_ref, view))
    assert g.gain > 3 * NONCENTRAL_MIN_GAIN_SE * g.se
    assert g.gain < unpaired  # the old rule refused it
    assert _clearly_better(_score(rms=g.rms), _score(rms=g.rms_ref), g)


@pytest.fixture(scope="module")
def pinhole_set():
    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 10, np.random.default_rng(4), board=board_points(10, 10, 20.0),
                                  noise_px=0.2, min_corners=60, distance=450.0, max_angle_rad=0.35)
    return cs


def test_first_fold_errors_score_only_the_first_fold(pinhole_set):
    """The screen's errors: finite on the first fold's views (0, 5 with 5 folds), NaN on the
    others, every corner of the posed views listed with its view; no better than the noise."""
    cs = pinhole_set
    opts = CornerOptions(candidates=("opencv5", "spline"))
    cen = calibrate_corners(cs, model="spline", options=opts)
    assert cen.success and cen.posed.all()
    e, views = first_fold_errors(cs, None, cen, model="spline-axial", options=NoncentralOptions(central=opts))
    assert e.shape == views.shape == (cs.n_corners,)
    first = np.isin(views, (0, 5))
    assert np.all(np.isfinite(e[first])) and np.all(np.isnan(e[~first]))
    np.testing.assert_array_equal(views, np.concatenate([np.full(len(v.pixels), j) for j, v in enumerate(cs.views)]))
    rms = np.sqrt(np.mean(e[first] ** 2))
    assert 0.2 < rms < 0.4  # 0.2 px per coordinate: ~0.28 px held out
    with pytest.raises(TypeError, match="first_fold_errors: options must be"):
        first_fold_errors(cs, None, cen, model="spline-axial", options=opts)


def _fisheye_set(seed):
    cs, _ = simulate_corner_views(sim.device("fisheye"), 20, np.random.default_rng(seed),
                                  board=board_points(10, 8, 0.03), distance=0.5, max_angle_rad=1.5, noise_px=0.2)
    return cs


def _corners_20x100(seed):
    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 20, np.random.default_rng(seed), board=board_points(10, 10, 20.0),
                                  noise_px=0.2, min_corners=100, distance=450.0, max_angle_rad=0.35)
    return cs


@pytest.mark.parametrize("make, seed", [(_corners_20x100, 0), (_corners_20x100, 1), (_corners_20x100, 2),
                                        (_fisheye_set, 0), (_fisheye_set, 1)])
def test_auto_keeps_a_central_model_on_central_devices(make, seed):
    """Central devices (bench_corners.py's 20 x 100 set, bench_spline_sim.py's fisheye) at
    0.2 px noise, several seeds: ``auto`` (its default candidates) keeps a central model, and each
    non-central spline says why: screened by its first fold, or not clearly better."""
    cs = make(seed)
    cal = calibrate_corners(cs)
    assert cal.success and cal.model in CORNER_MODELS, cal.diagnosis
    for c in (c for c in cal.candidates if c.model in NC):
        assert c.state in ("screened", "scored", "failed") and not c.chosen
        if c.state == "screened":
            assert "no better than" in c.note and "folds not run" in c.note, c.note
        elif c.state == "scored":
            assert c.note.startswith("not clearly better than") and "paired standard errors" in c.note, c.note
