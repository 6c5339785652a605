"""``auto`` on a subset of the views: an axial-started spline that wins there is fitted on every
view at the prior weight its folds chose on the compared views (carried as
``CandidateScore.smoothness``, no longer read back out of its setting string)."""

import numpy as np
import pytest

from raycam.calib import corners as cc
from raycam.calib import corners_noncentral as cn
from raycam.models import KannalaBrandtAxial
from raycam.sim.corner_views import simulate_corner_views

# tests/calib/test_noncentral_honest_folds.py's lens: the pupil moves 20 mm over its field (mm)
LENS = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, e=(20.0, -3.0), k=(0.01, -0.002, 0.0, 0.0))
SIZE = (640, 480)


class WarpedLens:
    """LENS with its pixels moved by a smooth warp of about 1 px at the image's corners that no
    Kannala-Brandt model has (not radial): still axial (each pixel keeps LENS's line), so a
    spline started from the Kannala-Brandt axial fit predicts better than that fit."""

    width, height = SIZE

    def project(self, points):
        q, ok = LENS.project(points)
        x, y = (q[..., 0] - 320.0) / 320.0, (q[..., 1] - 240.0) / 320.0
        return q + np.stack([x * y, 0.5 * (x * x - y * y)], -1), ok


@pytest.fixture(scope="module")
def views():
    """0.2 px corners of 12 views, boards at 250 and 500 mm."""
    rng = np.random.default_rng(5)
    out = []
    for d in (250.0, 500.0):
        cs, _ = simulate_corner_views(WarpedLens(), 6, rng, max_angle_rad=0.9, distance=d, noise_px=0.2)
        out += [(v.pixels, v.points) for v in cs.views]
    return out


def test_subset_axial_winner_refitted_at_the_weight_its_folds_chose(views, monkeypatch):
    """Compared on 6 of the 12 views, spline-axial (from the Kannala-Brandt axial start, its
    weight cross-validated) wins; its fit on all 12 views uses that weight. The grid is set so
    that the folds' choice (1) is not the options' default weight (the grid's second, 10): a
    refit at any other weight than the chosen one fails the test."""
    n = sum(len(p) for p, _ in views)
    monkeypatch.setattr(cc, "AUTO_COMPARE_MIN_VIEWS", 4)
    monkeypatch.setattr(cc, "AUTO_COMPARE_CORNERS", n // 2)
    monkeypatch.setattr(cc, "NONCENTRAL_FOLD_SCREEN", False)  # fitted whatever its first fold says
    monkeypatch.setattr(cc, "AXIAL_SMOOTHNESS_GRID", (1.0, 10.0))
    calls, real = [], cn.calibrate_corners_noncentral

    def spy(*a, **k):
        out = real(*a, **k)
        calls.append((k.get("details") is not None, k["options"], out))
        return out

    monkeypatch.setattr(cn, "calibrate_corners_noncentral", spy)
    cal = cc.calibrate_corners(views, SIZE, options=cc.CornerOptions(
        folds=3, candidates=("kannala-brandt", "kannala-brandt-axial", "spline", "spline-axial")))
    assert cal.status == "OK" and cal.model == "spline-axial" and cal.posed.all(), cal.diagnosis
    assert len(cal.compared_views) == 6
    (compared, opts_c, on_subset), (refit, opts_r, on_all) = calls
    assert compared and not refit and opts_c.smoothness_grid == (1.0, 10.0)
    chosen = on_subset.candidates[-1]
    assert chosen.smoothness == 1.0 and chosen.setting.startswith("start=kannala-brandt-axial knots=12 smoothness=1 ")
    assert opts_c.smoothness == 10.0  # the default weight, so a refit at it would differ
    assert opts_r.start == "axial" and opts_r.smoothness_grid is None and opts_r.smoothness == chosen.smoothness
    assert on_all.candidates[-1].smoothness == 1.0
    # the compared fit's score is the one marked chosen (the refit's label lacks the weights' RMS)
    assert [c.label for c in cal.candidates if c.chosen] == [chosen.label]
    assert next(c for c in cal.candidates if c.chosen).smoothness == 1.0
    # the returned camera is that refit's, on every view
    assert cal.rms_px == on_all.rms_px and int(on_all.posed.sum()) == 12


def test_a_weight_grid_with_fold_starts_is_screened_by_its_first_fold(views):
    """With the folds' own starts, every weight of a three-weight grid runs its first fold and the
    two best on it run every fold: the setting names the third by its first-fold RMS, the
    chosen one is a finalist, and its held-out errors (the reported CV) cover every fold."""
    from raycam.calib.corners_noncentral import WEIGHT_FINALISTS, AxialStart, NoncentralOptions

    assert WEIGHT_FINALISTS == 2
    central = cc.CornerOptions(folds=3, candidates=("kannala-brandt", "spline"))
    fold_of = np.arange(len(views)) % 3

    def axial(idx):
        cal = cc.calibrate_corners([views[j] for j in idx], SIZE, model="kannala-brandt-axial", options=central)
        assert cal.success, cal.diagnosis
        R, t = np.full((len(views), 3, 3), np.nan), np.full((len(views), 3), np.nan)
        R[idx], t[idx] = cal.cam_from_target.R, cal.cam_from_target.t
        return AxialStart(cal.camera, R, t)

    folds = {k: axial(np.flatnonzero(fold_of != k)) for k in range(3)}
    cen = cc.calibrate_corners(views, SIZE, model="spline", options=central)
    grid = (0.1, 1.0, 100.0)
    details: dict = {}
    cal = cn.calibrate_corners_noncentral(
        views, SIZE, model="spline-axial", central_calibration=cen, details=details,
        options=NoncentralOptions(start="axial", smoothness=1.0, smoothness_grid=grid, central=central),
        axial_start=axial(np.arange(len(views))), fold_starts=folds)
    assert cal.success, cal.diagnosis
    own = cal.candidates[-1]
    cv = own.setting.split("(cross-validated: ")[1].rstrip(")")
    full, screened = cv.split("; ")
    assert len(full.split(", ")) == 2 and screened.count("first fold") == 1
    assert own.smoothness in grid and f"{own.smoothness:g}: " in full
    e = details["heldout_errors"]
    assert np.isfinite(e).all() and len(e) == sum(len(p) for p, _ in views)  # every fold held out
    assert own.heldout_rms_px == pytest.approx(np.sqrt(np.mean(e ** 2)), rel=1e-12)
