"""Gross outlier corners (a detector's mislabelled or shifted corners): left out of the final
adjustment and named in the warning CORNERS_REJECTED (benchmarks/bench_unseen.py)."""

from __future__ import annotations

import re

import numpy as np
import pytest

import raycam
from raycam.calib import corners as corners_mod
from raycam.calib.corners import GROSS_MAX_SHARE, GROSS_MIN_PX, GROSS_SIGMAS, gross_outliers
from raycam.models import PinholeBrown
from raycam.sim.corner_views import board_points, simulate_corner_views

TRUTH = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


def _views(noise_px=0.2, seed=0):
    cs, _ = simulate_corner_views(TRUTH, 20, np.random.default_rng(seed), board=board_points(10, 10, 20.0),
                                  noise_px=noise_px, min_corners=60, distance=450.0, max_angle_rad=0.35)
    return [{"name": v.name, "pixels": np.array(v.pixels), "points": np.array(v.points)} for v in cs.views]


def _shifted(views, share, rng):
    """``share`` of each view's corners moved 5-50 px (kept in the image); their rows by view."""
    out, bad = [], {}
    for v in views:
        q = v["pixels"].copy()
        idx = rng.choice(len(q), max(1, round(share * len(q))), replace=False)
        a = rng.uniform(0, 2 * np.pi, len(idx))
        q[idx] += rng.uniform(5, 50, (len(idx), 1)) * np.c_[np.cos(a), np.sin(a)]
        out.append({**v, "pixels": np.clip(q, -0.5, [639.5, 479.5])})
        bad[v["name"]] = idx
    return out, bad


def _ray_error_deg(cam) -> float:
    """Median ray angle against the truth over the image's middle (where the boards are);
    an unprojectable pixel counts as 180 deg."""
    q = np.random.default_rng(1).uniform([100, 80], [539, 399], (3000, 2))
    d, d0 = cam.unproject(q)[0], TRUTH.unproject(q)[0]
    a = np.degrees(np.arccos(np.clip(np.sum(d * d0, 1), -1, 1)))
    return float(np.median(np.where(np.isfinite(a), a, 180.0)))


def _flag(e, pixels=None):
    pixels = np.random.default_rng(0).uniform(0, 640, (len(e), 2)) if pixels is None else pixels
    return gross_outliers(np.asarray(e, float), pixels, np.zeros(len(e), np.int64))


def test_gross_outliers_rule():
    rng = np.random.default_rng(3)
    e = np.linalg.norm(rng.normal(size=(200_000, 2)) * 0.3, axis=1)
    assert not _flag(e).any()  # Gaussian noise never reaches 8 sigma
    e[[5, 77]] = [12.0, np.inf]  # an unprojectable corner is not an outlier here
    assert np.flatnonzero(_flag(e)).tolist() == [5]
    # a noise-free fit: the pixel floor, not 8 x 1e-12 px
    tiny = np.full(1000, 1e-12)
    tiny[3] = 0.5 * GROSS_MIN_PX
    assert not _flag(tiny).any()
    # more than GROSS_MAX_SHARE beyond the limit: a misfit model, not bad detections
    wide = np.r_[np.full(1000, 0.2), np.full(int(0.2 * 1000), 30.0)]
    assert 0.2 / 1.2 > GROSS_MAX_SHARE and not _flag(wide).any()
    assert GROSS_SIGMAS >= 5


def test_smooth_misfit_is_no_outlier():
    """A model that does not fit errs smoothly: the image's edge 3-6 px off, its neighbours as
    much; one corner off by as much among small errors is an outlier."""
    g = np.stack(np.meshgrid(np.arange(0.0, 640, 20), np.arange(0.0, 480, 20)), -1).reshape(-1, 2)
    r = np.linalg.norm(g - [320, 240], axis=1)
    e = 0.1 + 6.0 * (r / r.max()) ** 6  # up to 6 px at the image corners, 0.1 px in the middle
    assert (e > 8 * np.median(e) / np.sqrt(2 * np.log(2))).sum() > 0  # the bare threshold would reject them
    assert not _flag(e, g).any()
    i = int(np.argmin(np.linalg.norm(g - [300, 200], axis=1)))
    e[i] = 6.0
    assert np.flatnonzero(_flag(e, g)).tolist() == [i]


@pytest.mark.parametrize("model", ["opencv5", "auto"])
def test_shifted_corners_keep_the_clean_camera(model):
    views = _views()
    clean = raycam.calibrate_corners(views, (640, 480), model=model)
    assert clean.success and "CORNERS_REJECTED" not in clean.warnings
    bad_views, bad = _shifted(views, 0.03, np.random.default_rng(7))
    cal = raycam.calibrate_corners(bad_views, (640, 480), model=model)
    assert cal.success, cal.diagnosis
    e_clean, e_bad = _ray_error_deg(clean.camera), _ray_error_deg(cal.camera)
    # measured with the plain pass on every corner (opencv5): 0.0076 deg for a clean 0.0021;
    # auto's cross-validation scored the shifted corners too (every candidate 5.34 +- 0.27 px,
    # the choice left to chance: a spline 2.1x the floor on held-out views)
    assert e_bad < 1.5 * e_clean + 1e-3, (e_bad, e_clean)
    if model == "auto":  # the held-out scores leave them out (NaN), near the clean set's
        best = min(c.heldout_rms_px for c in cal.candidates if c.state == "scored")
        assert best < 1.1 * min(c.heldout_rms_px for c in clean.candidates if c.state == "scored")
    assert "CORNERS_REJECTED" in cal.warnings
    # the diagnosis names the views and rows of the shifted corners, and no other
    n, n_views = map(int, re.search(r"(\d+) corner\(s\) in (\d+) view\(s\) lie far off", cal.diagnosis).groups())
    total = sum(len(i) for i in bad.values())
    assert 0.95 * total <= n <= total and n_views <= 20
    named = re.findall(r"'(view\d+)' rows ([\d, ]+)", cal.diagnosis)
    assert len(named) == 10  # the first ten views
    for name, rows in named:
        assert set(map(int, rows.split(", "))) <= set(bad[name].tolist()), (name, rows)


def test_without_rejection_the_shift_pulls_the_fit(monkeypatch):
    """The test above can fail: with the rule disabled the same data give a worse camera."""
    views = _views()
    clean = raycam.calibrate_corners(views, (640, 480), model="opencv5")
    bad_views, _ = _shifted(views, 0.03, np.random.default_rng(7))
    monkeypatch.setattr(corners_mod, "GROSS_SIGMAS", np.inf)
    monkeypatch.setattr(corners_mod, "GROSS_MIN_PX", np.inf)
    cal = raycam.calibrate_corners(bad_views, (640, 480), model="opencv5")
    assert "CORNERS_REJECTED" not in cal.warnings
    assert _ray_error_deg(cal.camera) > 1.5 * _ray_error_deg(clean.camera) + 1e-3


def test_mislabelled_corners_named():
    views = _views(seed=2)
    j = 5  # two corners of one view take a neighbouring board point (20 mm off)
    X = views[j]["points"].copy()
    X[[10, 40]] += [20.0, 0.0, 0.0]
    views[j] = {**views[j], "points": X}
    cal = raycam.calibrate_corners(views, (640, 480), model="opencv5")
    assert cal.success and "CORNERS_REJECTED" in cal.warnings
    assert "2 corner(s) in 1 view(s)" in cal.diagnosis and f"'{views[j]['name']}' rows 10, 40" in cal.diagnosis


def test_noise_free_and_clean_sets_reject_nothing():
    for noise in (0.0, 0.5):
        cal = raycam.calibrate_corners(_views(noise_px=noise, seed=5), (640, 480), model="opencv5")
        assert cal.success and "CORNERS_REJECTED" not in cal.warnings


def test_reject_outliers_option():
    views, _ = _shifted(_views(), 0.03, np.random.default_rng(7))
    kept = raycam.calibrate_corners(views, (640, 480), model="opencv5",
                                    options=raycam.calib.corners.CornerOptions(reject_outliers=False))
    # the warning names them either way; the camera is the fit on every corner
    assert "CORNERS_REJECTED" in kept.warnings
    assert _ray_error_deg(kept.camera) > 1.5 * _ray_error_deg(
        raycam.calibrate_corners(views, (640, 480), model="opencv5").camera) + 1e-3
    with pytest.raises(TypeError, match="CornerOptions: reject_outliers must be a bool"):
        raycam.calib.corners.CornerOptions(reject_outliers=1)


# ------------------------------------------------------------------------------ every candidate on the same corners

def _rejected_rows(cal) -> int:
    return int(sum(np.count_nonzero(m) for m in cal.rejected))


def test_rejected_corners_are_not_counted_as_scored():
    """The central candidates' held-out scores leave the gross outliers out (NaN): they are
    counted as rejected, not as scored; the result names them per view (``rejected``)."""
    bad_views, bad = _shifted(_views(), 0.03, np.random.default_rng(7))
    cal = raycam.calibrate_corners(bad_views, (640, 480), model="opencv5")
    n = _rejected_rows(cal)
    assert cal.success and n > 0 and len(cal.rejected) == len(bad_views)
    for v, m in zip(bad_views, cal.rejected):
        assert set(np.flatnonzero(m).tolist()) <= set(bad[v["name"]].tolist())
    c = next(c for c in cal.candidates if c.chosen)
    total = sum(len(v["pixels"]) for v in bad_views)
    assert c.heldout_total == total and c.heldout_rejected == n
    assert c.heldout_scored == total - c.heldout_unscored - n
    assert f"scored {total - n}/{total} ({n} rejected)" in c.line()
    r = next(r for r in cal.report()["candidates"] if r["chosen"])
    assert r["heldout_rejected"] == n and r["heldout_scored"] == total - n
    clean = raycam.calibrate_corners(_views(), (640, 480), model="opencv5")  # nothing rejected
    assert clean.rejected == () and all(c.heldout_rejected == 0 for c in clean.candidates)
    kept = raycam.calibrate_corners(bad_views, (640, 480), model="opencv5",
                                    options=corners_mod.CornerOptions(reject_outliers=False))
    assert kept.rejected == () and "CORNERS_REJECTED" in kept.warnings


def test_noncentral_screen_leaves_out_the_rejected_corners(monkeypatch):
    """The non-central splines' one-fold screen adjusts and scores the corners the central
    candidates do: its errors are NaN at every rejected row (the old screen adjusted every
    corner, outliers included, and scored them)."""
    from raycam.calib import corners_noncentral as cn

    bad_views, _ = _shifted(_views(), 0.03, np.random.default_rng(7))
    seen, real = [], cn.first_fold_errors

    def spy(*a, **k):
        out = real(*a, **k)
        seen.append((a[2], out))
        return out

    monkeypatch.setattr(cn, "first_fold_errors", spy)
    cal = raycam.calibrate_corners(bad_views, (640, 480),
                                   options=corners_mod.CornerOptions(candidates=("opencv5", "spline", "spline-axial")))
    assert cal.success and len(seen) == 1
    cen, (e, views) = seen[0]
    assert _rejected_rows(cen) > 0 and [len(m) for m in cen.rejected] == [len(v["pixels"]) for v in bad_views]
    rej = np.concatenate([cen.rejected[j] for j in np.flatnonzero(cen.posed)])
    first = np.isin(views, np.flatnonzero(cen.posed)[::5])  # the first fold's views
    assert np.all(np.isnan(e[rej])) and rej[first].any()
    assert np.all(np.isfinite(e[first & ~rej])) and np.all(np.isnan(e[~first]))
    # scored on the clean corners, the shifted ones (5-50 px) out: near the noise's level
    assert np.sqrt(np.mean(e[first & ~rej] ** 2)) < 0.5


def test_noncentral_winner_scored_and_named_like_the_central(monkeypatch):
    """A non-central spline chosen over the central model (forced here: no screen, every gain
    clear) is fitted and cross-validated without the rejected corners, counts them as rejected,
    and its diagnosis names their rows as the central one does."""
    monkeypatch.setattr(corners_mod, "NONCENTRAL_FOLD_SCREEN", False)
    monkeypatch.setattr(corners_mod, "_clearly_better", lambda nc, c, g: True)
    bad_views, bad = _shifted(_views(), 0.03, np.random.default_rng(7))
    cal = raycam.calibrate_corners(bad_views, (640, 480),
                                   options=corners_mod.CornerOptions(candidates=("opencv5", "spline", "spline-axial")))
    assert cal.success and cal.model == "spline-axial", cal.diagnosis
    n, total = _rejected_rows(cal), sum(len(v["pixels"]) for v in bad_views)
    assert n > 0 and cal.warnings.count("CORNERS_REJECTED") == 1
    named = re.findall(r"'(view\d+)' rows ([\d, ]+)", cal.diagnosis)
    assert len(named) == 10 and f"{n} corner(s) in" in cal.diagnosis
    for name, rows in named:
        assert set(map(int, rows.split(", "))) <= set(bad[name].tolist()), (name, rows)
    nc = next(c for c in cal.candidates if c.model == "spline-axial")
    cen = next(c for c in cal.candidates if c.model == "opencv5")
    assert nc.chosen and nc.heldout_rejected == cen.heldout_rejected == n and nc.heldout_total == total
    assert nc.heldout_scored == total - n and nc.heldout_unscored == 0
    # its held-out RMS over the clean corners (with the shifted ones scored it was ~5 px)
    assert nc.heldout_rms_px < 1.5 * cen.heldout_rms_px and nc.heldout_rms_px < 0.5


def test_noncentral_start_of_other_corners_refused():
    from dataclasses import replace

    from raycam.calib.corners_noncentral import first_fold_errors

    bad_views, _ = _shifted(_views(), 0.03, np.random.default_rng(7))
    cen = raycam.calibrate_corners(bad_views, (640, 480), model="spline")
    assert _rejected_rows(cen) > 0
    other = replace(cen, rejected=tuple(np.zeros(len(m) + 1, bool) for m in cen.rejected))
    with pytest.raises(ValueError, match="first_fold_errors: central_calibration.rejected does not match"):
        first_fold_errors(bad_views, (640, 480), other, model="spline-axial")


def test_a_forced_noncentral_fit_says_it_keeps_the_start_s_outliers():
    """The forced non-central route keeps every corner (its central start runs with
    reject_outliers False): it warned CORNERS_REJECTED with nothing left out and no note."""
    bad_views, _ = _shifted(_views(), 0.03, np.random.default_rng(7))
    cal = raycam.calibrate_corners(bad_views, (640, 480), model="spline-axial")
    assert "CORNERS_REJECTED" in cal.warnings and cal.rejected == ()
    assert "this fit keeps every corner" in cal.diagnosis
