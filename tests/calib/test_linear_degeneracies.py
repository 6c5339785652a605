"""Degeneracies of the linear methods (note section 7): each is reported by its status, never
as a confident wrong answer."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import cloud_data, corner_data, planar_data, pose_errors, single_blas_thread  # noqa: F401 (autouse fixture)

from raycam.calib import (
    LinearOptions,
    calibrate_axial_3d,
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
)
from raycam.calib.linear import noncentral_3d_design


def _run(fn, data, **kw):
    return fn(list(data.points), data.valid, **kw)


def _assert_failed(res, status):
    assert res.status == status, (res.status, res.diagnosis)
    assert not res.ok and res.ref_from_object is None and res.rays is None
    assert not res.valid.any()
    assert res.diagnosis


# ---------------------------------------------------------------- D2 / D3: camera class

@pytest.mark.parametrize("obj", ["cloud", "corner"])
def test_central_camera_given_to_noncentral_3d(rng, obj):
    data = cloud_data(rng, "central") if obj == "cloud" else corner_data(rng, "central")
    res = _run(calibrate_noncentral_3d, data)
    _assert_failed(res, "CAMERA_CENTRAL")
    assert res.nullity == 11  # note D2
    assert res.gap_ratio > 0.2


@pytest.mark.parametrize("kind", ["axial", "rig2"])
def test_axial_camera_given_to_noncentral_3d(rng, kind):
    res = _run(calibrate_noncentral_3d, cloud_data(rng, kind))
    _assert_failed(res, "CAMERA_AXIAL")
    assert res.nullity == 4  # note D3


def test_axial_camera_given_to_noncentral_3d_with_noise(rng):
    res = _run(calibrate_noncentral_3d, cloud_data(rng, "rig2", sigma=1e-4))
    assert res.status == "CAMERA_AXIAL", res.diagnosis


def test_null_vectors_keep_rotation_blocks_for_axial_and_central_data(rng):
    """The fact the axial method rests on (note D2/D3): every null vector's R' and R'' blocks
    are multiples of the true rotations."""
    for kind, k in (("axial", 4), ("central", 11)):
        data = cloud_data(rng, kind)
        _, s, Vt = np.linalg.svd(noncentral_3d_design(*data.points))
        R1, R2 = data.ref_from_object.R[1], data.ref_from_object.R[2]
        for v in Vt[-k:]:
            a = v[:21].reshape(3, 7)
            for blk, R in ((a[:, :3], R1), (-a[:, 3:6], R2)):
                c = np.sum(blk * R) / 3.0
                assert np.abs(blk - c * R).max() < 1e-10


@pytest.mark.parametrize("kind,status,nullity", [("central", "CAMERA_CENTRAL", 8), ("axial", "CAMERA_AXIAL", 3),
                                                 ("rig2", "CAMERA_AXIAL", 3)])
def test_central_and_axial_cameras_given_to_noncentral_planar(rng, kind, status, nullity):
    res = _run(calibrate_noncentral_planar, planar_data(rng, kind, 300))
    _assert_failed(res, status)
    assert res.nullity == nullity


def test_noncentral_camera_given_to_central_3d_is_a_model_mismatch(rng):
    data = cloud_data(rng, "noncentral", 200, 2)
    res = _run(calibrate_central_3d, data, options=LinearOptions(max_rms_residual=1e-3))
    assert res.status == "MODEL_MISMATCH" and res.rms_residual > 1e-3  # D14
    ok = _run(calibrate_central_3d, cloud_data(rng, "central", 200, 2, sigma=1e-4), options=LinearOptions(max_rms_residual=1e-3))
    assert ok.ok


def test_near_central_camera_warns(rng):
    """D4: ray origins spread over 1e-3 of the depth: s_{N-1}/s_1 ~ 7e-5 -> NEAR_DEGENERATE."""
    res = _run(calibrate_noncentral_3d, cloud_data(rng, "noncentral", radius=0.003))
    assert res.ok and "NEAR_DEGENERATE" in res.warnings, (res.status, res.singular_values[-2] / res.singular_values[0])
    assert "NEAR_DEGENERATE" not in _run(calibrate_noncentral_3d, cloud_data(rng, "noncentral")).warnings


# ---------------------------------------------------------------- D6: two-plane objects

def test_two_plane_object_never_gives_a_confident_wrong_answer(rng):
    statuses = []
    for _ in range(10):
        data = corner_data(rng, "noncentral", 400, faces=2)
        res = _run(calibrate_noncentral_3d, data)
        statuses.append(res.status)
        if res.ok:
            rot, tr = pose_errors(res, data)
            assert rot < 1e-8 and tr < 1e-7
        else:
            assert res.status in ("RANK_DEFICIENT", "OBJECT_PLANAR_IN_IMAGE"), res.diagnosis
    assert statuses.count("RANK_DEFICIENT") >= 3  # the note observed 80 %
    three = _run(calibrate_noncentral_3d, corner_data(rng, "noncentral", 400, faces=3))
    assert three.ok


def test_two_plane_object_given_to_the_axial_method(rng):
    for _ in range(6):
        data = corner_data(rng, "rig2", 400, faces=2)
        res = _run(calibrate_axial_3d, data)
        if res.ok:
            rot, tr = pose_errors(res, data)
            assert rot < 1e-8 and tr < 1e-7
        else:
            assert res.status in ("RANK_DEFICIENT", "OBJECT_PLANAR_IN_IMAGE"), res.diagnosis


def test_planar_object_given_to_a_3d_method(rng):
    data = planar_data(rng, "noncentral", 100)
    _assert_failed(_run(calibrate_noncentral_3d, data), "OBJECT_PLANAR_IN_IMAGE")
    _assert_failed(_run(calibrate_axial_3d, data), "OBJECT_PLANAR_IN_IMAGE")
    data2 = planar_data(rng, "central", 100, 2)
    _assert_failed(_run(calibrate_central_3d, data2), "OBJECT_PLANAR_IN_IMAGE")


# ------------------------------------------------------------------ D7-D9: parallel grids

def test_grid_parallel_to_reference(rng):
    data = planar_data(rng, "central", 200, 3, parallel=((1, 0),))
    _assert_failed(_run(calibrate_central_planar, data), "GRID_PARALLEL_TO_REFERENCE")
    data = planar_data(rng, "noncentral", 200, 3, parallel=((1, 0),))
    _assert_failed(_run(calibrate_noncentral_planar, data), "GRID_PARALLEL_TO_REFERENCE")


def test_grid_parallel_to_reference_is_harmless_with_enough_other_grids(rng):
    data = planar_data(rng, "central", 200, 4, parallel=((1, 0),))
    res = _run(calibrate_central_planar, data)
    assert res.ok
    rot, tr = pose_errors(res, data)
    assert rot < 1e-9 and tr < 1e-8


def test_grids_parallel_to_each_other(rng):
    data = planar_data(rng, "central", 200, 3, parallel=((2, 1),))
    _assert_failed(_run(calibrate_central_planar, data), "GRIDS_PARALLEL")
    data = planar_data(rng, "noncentral", 200, 3, parallel=((2, 1),))
    _assert_failed(_run(calibrate_noncentral_planar, data), "GRIDS_PARALLEL")


def test_all_grids_parallel(rng):
    data = planar_data(rng, "central", 200, 4, parallel=((1, 0), (2, 0), (3, 0)))
    _assert_failed(_run(calibrate_central_planar, data), "GRID_PARALLEL_TO_REFERENCE")


# ------------------------------------------------------------------ D1, D13: counts, motion

@pytest.mark.parametrize("fn,make,minimum", [
    (calibrate_noncentral_3d, lambda r, n: cloud_data(r, "noncentral", n), 23),
    (calibrate_axial_3d, lambda r, n: cloud_data(r, "axial", n), 23),
    (calibrate_central_3d, lambda r, n: cloud_data(r, "central", n, 2), 8),
    (calibrate_noncentral_planar, lambda r, n: planar_data(r, "noncentral", n), 11),
    (calibrate_central_planar, lambda r, n: planar_data(r, "central", n, 3), 4),
], ids=["nc3d", "axial3d", "c3d", "ncplanar", "cplanar"])
def test_too_few_pixels(rng, fn, make, minimum):
    _assert_failed(_run(fn, make(rng, minimum - 1)), "TOO_FEW_POINTS")
    assert _run(fn, make(rng, minimum + 2)).ok


def test_too_few_pixels_counts_only_pixels_seen_in_every_image(rng):
    data = cloud_data(rng, "noncentral", 60)
    data.valid[2, 20:] = False
    data.points[2, 20:] = np.nan
    _assert_failed(_run(calibrate_noncentral_3d, data), "TOO_FEW_POINTS")


def test_object_not_moved(rng):
    data = cloud_data(rng, "noncentral", 100)
    data.points[1] = data.points[0]
    _assert_failed(_run(calibrate_noncentral_3d, data), "NO_MOTION")
    pdata = planar_data(rng, "central", 100, 3)
    pdata.points[2] = pdata.points[0]
    _assert_failed(_run(calibrate_central_planar, pdata), "NO_MOTION")
