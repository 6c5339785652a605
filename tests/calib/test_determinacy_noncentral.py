"""INTRINSICS_UNCERTAIN of non-central and axial winners: the predicted held-out error of a whole
target (raycam.calib.determinacy) under the non-central corner route's own cost and gauge."""

from __future__ import annotations

import re

import numpy as np
import pytest
from _determinacy_sim import KINDS, monte_carlo, views

from raycam.calib.corner_bundle import CornerTable
from raycam.calib.corners import CornerOptions
from raycam.calib.corners_noncentral import NoncentralOptions, calibrate_corners_noncentral
from raycam.calib.determinacy import MAX_PREDICTED_RATIO, predicted_heldout
from raycam.capture.observations import CornerSet

OPTIONS = NoncentralOptions(central=CornerOptions(candidates=("kannala-brandt", "spline"), folds=2))


def _route(kind, n, case, seed):
    P, X, cs, _ = views(kind, n, case, np.random.default_rng(seed))
    cal = calibrate_corners_noncentral(CornerSet.from_arrays(P, X, cs.image_size), model=kind, options=OPTIONS)
    return cal, CornerTable.from_views(P, X)


@pytest.mark.filterwarnings("ignore:calibrate_corners. view")
@pytest.mark.parametrize("kind", KINDS)
def test_whole_boards_do_not_warn_and_patches_do(kind):
    """12 whole boards: the winner's own prediction near the noise (measured 1.07 axial, 1.03
    non-central; the bare spline in the route's default prior, as intrinsics_covariance wraps it,
    within 2 % of that), no warning. 60 views of 6-12 corners each: the same device warns,
    and the note names the model (measured 1.22 axial, 1.35 non-central)."""
    cal, table = _route(kind, 12, "whole", 0)
    assert cal.success and cal.model == kind, cal.diagnosis
    assert "INTRINSICS_UNCERTAIN" not in cal.warnings
    p = predicted_heldout(cal.camera, table, cal.cam_from_target.R, cal.cam_from_target.t)
    assert 0.18 < p.sigma_px < 0.23 and 1.0 <= p.ratio < 1.1
    cal, table = _route(kind, 80, "patch", 0)
    assert cal.success and cal.model == kind, cal.diagnosis
    assert "INTRINSICS_UNCERTAIN" in cal.warnings
    assert f"the corners leave the camera uncertain ({kind}: its own covariance)" in cal.diagnosis
    assert cal.diagnosis.count("leave the camera uncertain") == 1  # its own verdict only, not its start's too
    p = predicted_heldout(cal.camera, table, cal.cam_from_target.R, cal.cam_from_target.t)
    own = float(re.search(r"RMS, ([0-9.]+)x the corner noise", cal.diagnosis).group(1))
    assert own > MAX_PREDICTED_RATIO and abs(p.ratio - own) < 0.02


@pytest.mark.parametrize("kind", KINDS)
def test_prediction_matches_monte_carlo(kind):
    """40 views of 6-12 corners, 8 re-noised copies adjusted from the truth with the route's
    prior: the mean squared error of the whole board at the training poses (noise-free, each
    pose refitted) against the first-order excess^2 of the fits' own predictions. Measured
    sqrt(measured / predicted) 1.09 axial, 1.03 non-central (the central test's tolerance:
    0.75-1.33); the ratios 1.14 and 1.28."""
    pred, meas, preds = monte_carlo(kind, "patch", 40, 8, 0)
    assert 0.75 < np.sqrt(meas / pred) < 1.33
    assert all(0.18 < p.sigma_px < 0.22 and p.ratio > 1.1 for p in preds)


def test_exact_data_and_too_few_views():
    """Noise-free views of the device (the truth, its prior's reference): the noise estimate is
    ~0 and the ratio ~1 (scale-free); one posed view, or none, leaves nothing to predict."""
    P, X, _, poses = views("spline-axial", 6, "whole", np.random.default_rng(2), noise_px=0.0)
    from _determinacy_sim import device

    truth = device("spline-axial").with_support(np.concatenate(P))
    table = CornerTable.from_views(P, X)
    p = predicted_heldout(truth, table, poses.R, poses.t, smoothness=0.1)
    assert p.sigma_px < 1e-6 and p.ratio < 1.05 and p.n_points > 200
    one = CornerTable.from_views(P[:1], X[:1])
    assert predicted_heldout(truth, one, poses.R[:1], poses.t[:1]) is None
    nan = np.full_like(poses.R, np.nan)
    assert predicted_heldout(truth, table, nan, poses.t) is None


def test_a_spline_start_too_sparse_fails_by_name():
    """Views too sparse for the central spline (its forced model falls back to a parametric
    one): the non-central route has no start and fails as TOO_SPARSE (it raised a TypeError)."""
    P, X, cs, _ = views("spline-noncentral", 20, "patch", np.random.default_rng(0))
    cal = calibrate_corners_noncentral(CornerSet.from_arrays(P, X, cs.image_size), model="spline-noncentral",
                                       options=OPTIONS)
    assert not cal.success and cal.status == "TOO_SPARSE" and cal.camera is None
    assert "spline-noncentral starts from a central spline" in cal.diagnosis
