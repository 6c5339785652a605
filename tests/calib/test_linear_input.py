"""Bad input to the linear methods raises ValueError/TypeError naming function and argument."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import cloud_data, planar_data, single_blas_thread  # noqa: F401 (autouse fixture)

from raycam.calib import (
    LinearOptions,
    calibrate_axial_3d,
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_linear,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
)
from raycam.capture import Correspondences, ImageCorrespondences

FNS3 = [calibrate_noncentral_3d, calibrate_axial_3d, calibrate_noncentral_planar]


@pytest.mark.parametrize("fn", FNS3, ids=lambda f: f.__name__)
def test_wrong_number_of_images(rng, fn):
    pts = [rng.normal(size=(30, 3))] * 2
    with pytest.raises(ValueError, match=rf"{fn.__name__}: object_points must hold exactly 3 images, got 2"):
        fn(pts)


def test_too_few_images_for_the_central_methods(rng):
    with pytest.raises(ValueError, match=r"calibrate_central_3d: object_points must hold exactly 2 images, got 1"):
        calibrate_central_3d([rng.normal(size=(30, 3))])
    with pytest.raises(ValueError, match=r"calibrate_central_planar: object_points must hold at least 3 images, got 2"):
        calibrate_central_planar([rng.normal(size=(30, 2))] * 2)


def test_nan_at_a_valid_entry_is_rejected(rng):
    d = cloud_data(rng, "noncentral", 40)
    pts = d.points.copy()
    pts[1, 7, 2] = np.nan
    with pytest.raises(ValueError, match=r"calibrate_noncentral_3d: object_points\[1\] must be finite where valid, got NaN or inf at row 7"):
        calibrate_noncentral_3d(list(pts))
    valid = np.ones((3, 40), bool)
    valid[1, 7] = False  # NaN where not valid is the convention for a missing observation
    assert calibrate_noncentral_3d(list(pts), valid).ok


def test_mismatched_shapes(rng):
    with pytest.raises(ValueError, match=r"object_points\[2\] must have 30 rows like object_points\[0\], got 29"):
        calibrate_noncentral_3d([rng.normal(size=(30, 3))] * 2 + [rng.normal(size=(29, 3))])
    with pytest.raises(ValueError, match=r"object_points\[0\] must have shape \(N,3\), got \(30,2\)"):
        calibrate_noncentral_3d([rng.normal(size=(30, 2))] * 3)
    with pytest.raises(ValueError, match=r"valid must have shape \(3,30\), got \(30,3\)"):
        calibrate_noncentral_3d([rng.normal(size=(30, 3))] * 3, np.ones((30, 3), bool))
    with pytest.raises(TypeError, match=r"valid must be a bool array"):
        calibrate_noncentral_3d([rng.normal(size=(30, 3))] * 3, np.ones((3, 30)))
    with pytest.raises(TypeError, match=r"calibrate_central_3d: object_points must be a sequence"):
        calibrate_central_3d("points")


def test_planar_points_must_lie_on_z0(rng):
    pts = [np.hstack([rng.normal(size=(30, 2)), np.full((30, 1), 0.1)])] * 3
    with pytest.raises(ValueError, match=r"calibrate_central_planar: object_points\[0\] must lie on z = 0"):
        calibrate_central_planar(pts)


def test_planar_accepts_two_columns(rng):
    d = planar_data(rng, "central", 100, 3)
    assert calibrate_central_planar([p[:, :2] for p in d.points]).ok


def test_options_are_validated():
    with pytest.raises(ValueError, match=r"LinearOptions: gap_threshold must be positive"):
        LinearOptions(gap_threshold=0.0)
    with pytest.raises(ValueError, match=r"LinearOptions: near_degenerate must be finite"):
        LinearOptions(near_degenerate=float("nan"))
    with pytest.raises(ValueError, match=r"max_rms_residual must be positive or None"):
        LinearOptions(max_rms_residual=-1.0)


def _corr(data, planar, drop=()):
    ims = []
    for j in range(data.points.shape[0]):
        keep = np.setdiff1d(np.arange(data.points.shape[1]), drop)
        ims.append(ImageCorrespondences(keep, data.points[j, keep]))
    return Correspondences(tuple(ims), data.points.shape[1], planar=planar)


def test_calibrate_linear_front_end(rng):
    d = cloud_data(rng, "noncentral", 80)
    res = calibrate_linear(_corr(d, False, drop=[3, 5]), model="noncentral")
    assert res.ok and res.valid.all() and len(res.rays) == 78
    np.testing.assert_array_equal(res.pixel_ids, np.setdiff1d(np.arange(80), [3, 5]))
    np.testing.assert_allclose(res.rays.directions, np.delete(calibrate_noncentral_3d(list(d.points)).rays.directions,
                                                              [3, 5], axis=0), atol=1e-9)
    dc = planar_data(rng, "central", 80, 4)
    assert calibrate_linear(_corr(dc, True), model="central").ref_from_object.R.shape == (4, 3, 3)
    assert calibrate_linear(_corr(dc, True), model="central", images=[2, 0, 1]).ok
    with pytest.raises(ValueError, match=r"calibrate_linear: model must be one of"):
        calibrate_linear(_corr(d, False), model="pinhole")
    with pytest.raises(TypeError, match=r"calibrate_linear: corr must be a Correspondences"):
        calibrate_linear(d, model="central")
    with pytest.raises(ValueError, match=r"Correspondences.dense: images must index 0..2, got 5"):
        calibrate_linear(_corr(d, False), model="noncentral", images=[0, 1, 5])
    with pytest.raises(ValueError, match=r"calibrate_linear: corr must hold at least 3 images"):
        calibrate_linear(_corr(d, False).subset([0, 1]), model="noncentral")


def test_pixel_ids_are_checked(rng):
    d = cloud_data(rng, "noncentral", 30)
    res = calibrate_noncentral_3d(list(d.points), pixel_ids=np.arange(100, 130))
    np.testing.assert_array_equal(res.pixel_ids, np.arange(100, 130))
    with pytest.raises(ValueError, match=r"calibrate_noncentral_3d: pixel_ids must have 30 entries"):
        calibrate_noncentral_3d(list(d.points), pixel_ids=np.arange(29))
    with pytest.raises(TypeError, match=r"calibrate_central_planar: pixel_ids must hold integers"):
        calibrate_central_planar([p[:, :2] for p in planar_data(rng, "central", 30).points], pixel_ids=np.full(30, 0.5))
