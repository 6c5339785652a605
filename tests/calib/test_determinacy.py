"""The predicted held-out error of a whole target (raycam.calib.determinacy) and the warning
INTRINSICS_UNCERTAIN: views of a few corners each calibrate at the noise in cross-validation
yet leave the camera between them uncertain."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib.corner_bundle import CornerTable
from raycam.calib.corners import _pose_views, calibrate_corners
from raycam.calib.determinacy import MAX_PREDICTED_RATIO, HeldoutPrediction, predicted_heldout
from raycam.capture.observations import CornerSet
from raycam.models import PinholeBrown
from raycam.sim.corner_views import patch_views, simulate_corner_views

TRUTH = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))


def _patches(views, rng):
    """Each view cut to a contiguous patch of 6-12 corners around a random corner."""
    return list(zip(*patch_views(views, rng)))


def _heldout_ms(camera, views, poses) -> float:
    """Mean squared Euclidean error of whole held-out boards, each pose refitted (from the truth)."""
    table = CornerTable.from_views([v.pixels for v in views], [v.points for v in views])
    _, _, e = _pose_views(camera, table, poses.R, poses.t)
    return float(np.mean(e ** 2))


def test_patches_warn_and_the_prediction_follows_whole_boards():
    """24 views of 6-12 corners: every seed warns, and the predicted whole-board held-out RMS is
    within 0.75-1.33x the measured one over 4 seeds (first order: measured 13 % above the
    prediction over 8 seeds); the same seeds' whole boards predict the noise and do not warn."""
    pred, meas = [], []
    for seed in range(4):
        rng = np.random.default_rng(seed)
        cs, poses = simulate_corner_views(TRUTH, 36, rng, noise_px=0.2)
        train, test = cs.views[:24], cs.views[24:]
        part = _patches(train, rng)
        cal = calibrate_corners(CornerSet.from_arrays([p for p, _ in part], [x for _, x in part], cs.image_size),
                                model="opencv5")
        assert cal.success
        assert "INTRINSICS_UNCERTAIN" in cal.warnings, seed
        assert "predicted to reproject at" in cal.diagnosis
        table = CornerTable.from_views([p for p, _ in part], [x for _, x in part])
        p = predicted_heldout(cal.camera, table, cal.cam_from_target.R, cal.cam_from_target.t)
        assert p.ratio > MAX_PREDICTED_RATIO
        pred.append(p.heldout_px ** 2)
        meas.append(_heldout_ms(cal.camera, test, poses[24:]))
        whole = calibrate_corners(CornerSet.from_arrays([v.pixels for v in train], [v.points for v in train],
                                                        cs.image_size), model="opencv5")
        assert whole.success and "INTRINSICS_UNCERTAIN" not in whole.warnings, seed
        tw = CornerTable.from_views([v.pixels for v in train], [v.points for v in train])
        assert predicted_heldout(whole.camera, tw, whole.cam_from_target.R, whole.cam_from_target.t).ratio < 1.05
    assert 0.75 < np.sqrt(np.mean(meas) / np.mean(pred)) < 1.33


def test_prediction_is_the_noise_for_exact_data_and_none_without_residual_freedom():
    cs, _ = simulate_corner_views(TRUTH, 6, np.random.default_rng(5), noise_px=0.0)
    cal = calibrate_corners(cs, model="opencv5")
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    p = predicted_heldout(cal.camera, table, cal.cam_from_target.R, cal.cam_from_target.t)
    assert p.sigma_px < 1e-6 and p.ratio < 1.05  # scale-free: exact data are not "uncertain"
    assert HeldoutPrediction(0.0, 0.0, 10).ratio == 1.0
    one = CornerTable.from_views([cs.views[0].pixels], [cs.views[0].points])
    R, t = cal.cam_from_target.R[:1], cal.cam_from_target.t[:1]
    assert predicted_heldout(cal.camera, one, R, t) is None  # one posed view
    nan = np.full_like(cal.cam_from_target.R, np.nan)
    assert predicted_heldout(cal.camera, table, nan, cal.cam_from_target.t) is None


@pytest.mark.parametrize("model", ["opencv5", "unified"])
def test_whole_boards_of_few_views_do_not_warn(model):
    """Few but whole boards are determined (FEW_VIEWS speaks for two views; three are enough)."""
    cs, _ = simulate_corner_views(TRUTH, 4, np.random.default_rng(11), noise_px=0.3)
    cal = calibrate_corners(cs, model=model)
    assert cal.success and "INTRINSICS_UNCERTAIN" not in cal.warnings
