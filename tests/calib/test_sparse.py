"""Sparse targets: interpolation of corner detections to per-pixel object points."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import single_blas_thread  # noqa: F401 (autouse fixture)
from _fisheye_sim import Fisheye, Pinhole, board, board_poses, detect, sample_pixels, true_points

from raycam.calib import calibrate_linear, correspondences_from_corners, interpolate_corners

GI, OP = board()


def _errors(cam, pose, method, step=8):
    pix = sample_pixels(cam, step)
    X, on = true_points(cam, pose, pix)
    Y, ok = interpolate_corners(*detect(cam, pose, GI, OP), pix, method=method)
    both = ok & on
    return np.linalg.norm(Y[both] - X[both], axis=1), ok, on, Y


@pytest.mark.parametrize("method", ["homography", "poly"])
def test_exact_for_a_pinhole_camera(rng, method):
    cam = Pinhole(f=500.0)
    for pose in board_poses(rng, 3):
        e, ok, on, Y = _errors(cam, pose, method)
        assert e.size > 1000 and e.max() < 1e-12
        assert not (ok & ~on).any()  # never a point off the board
        assert np.isnan(Y[~ok]).all() and (Y[ok, 2] == 0).all()


def test_fisheye_bias_and_poly_beats_homography(rng):
    """Measured bias on an equidistant fisheye (f = 300 px, 30 mm squares at ~0.25 m)."""
    cam = Fisheye()
    med = {"homography": [], "poly": []}
    for pose in board_poses(rng, 3):
        for m in med:
            e, *_ = _errors(cam, pose, m)
            med[m].append(np.median(e))
    h, p = np.median(med["homography"]), np.median(med["poly"])
    assert 2e-5 < h < 5e-4  # 0.02 - 0.5 mm: visible, a fraction of a percent of a square
    assert p < h / 4


def test_missing_corner_leaves_a_hole(rng):
    cam = Pinhole(f=500.0)
    pose = board_poses(rng, 1)[0]
    uv, gi, op = detect(cam, pose, GI, OP)
    keep = ~((gi[:, 0] == 3) & (gi[:, 1] == 4))
    pix = sample_pixels(cam, 4)
    X, on = true_points(cam, pose, pix)
    for method in ("homography", "poly"):
        Y, ok = interpolate_corners(uv[keep], gi[keep], op[keep], pix, method=method)
        hole = on & (np.abs(X[:, 0] / 0.03 - 4) < 0.9) & (np.abs(X[:, 1] / 0.03 - 3) < 0.9)
        assert hole.sum() > 20 and not ok[hole].any()
        assert np.abs(Y[ok] - X[ok]).max() < 1e-12


def test_too_few_corners_gives_no_points(rng):
    Y, ok = interpolate_corners([[0, 0], [1, 0], [0, 1]], [[0, 0], [0, 1], [1, 0]], [[0, 0], [1, 0], [0, 1]], [[0.2, 0.2]])
    assert not ok.any() and np.isnan(Y).all()


def test_calibration_from_corners_pinhole_exact_fisheye_biased(rng):
    for cam, tol in ((Pinhole(f=500.0), 1e-9), (Fisheye(), 5e-3)):
        poses = board_poses(rng, 4)
        pix = sample_pixels(cam, 10)
        corr = correspondences_from_corners([detect(cam, p, GI, OP) for p in poses], pix, method="poly")
        assert corr.planar and corr.metadata["sparse_method"] == "poly" and corr.n_pixels == len(pix)
        res = calibrate_linear(corr, model="central")
        assert res.ok, res.diagnosis
        centre_true = poses[0].inverse().t  # the camera centre in the frame of board 0
        assert np.linalg.norm(res.center - centre_true) < tol * 0.25


def test_bad_input():
    with pytest.raises(ValueError, match=r"interpolate_corners: method must be one of 'homography', 'poly', got 'spline'"):
        interpolate_corners(np.zeros((4, 2)), np.zeros((4, 2), int), np.zeros((4, 2)), np.zeros((1, 2)), method="spline")
    with pytest.raises(ValueError, match=r"interpolate_corners: image_points, grid_indices and object_points must have the same length"):
        interpolate_corners(np.zeros((4, 2)), np.zeros((3, 2), int), np.zeros((4, 2)), np.zeros((1, 2)))
    with pytest.raises(TypeError, match=r"interpolate_corners: grid_indices must hold integers"):
        interpolate_corners(np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((4, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"interpolate_corners: grid_indices must be distinct"):
        interpolate_corners(np.zeros((2, 2)), np.zeros((2, 2), int), np.zeros((2, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"interpolate_corners: object_points must lie on the target plane z = 0"):
        interpolate_corners(np.zeros((1, 2)), np.zeros((1, 2), int), [[0, 0, 1.0]], np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"interpolate_corners: image_points must be finite"):
        interpolate_corners([[np.nan, 0]], np.zeros((1, 2), int), np.zeros((1, 2)), np.zeros((1, 2)))
    with pytest.raises(ValueError, match=r"interpolate_corners: pixel_positions must have shape \(N,2\)"):
        interpolate_corners(np.zeros((1, 2)), np.zeros((1, 2), int), np.zeros((1, 2)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"correspondences_from_corners: detections\[0\] must be"):
        correspondences_from_corners([np.zeros((4, 2))], np.zeros((1, 2)))


def test_bias_on_the_simulators_fisheye(rng):
    sim = pytest.importorskip("raycam.sim")
    dev = sim.device("fisheye")
    grid = sim.PlanarGrid(10, 8, 0.03)
    poses = sim.random_target_poses(dev, grid, 2, rng, distance_range=(1.5, 3.0))
    pix = dev.pixels(6).astype(float)
    row = {tuple(p): k for k, p in enumerate(pix.astype(int))}
    med = {"homography": [], "poly": []}
    for sp, de in zip(sim.observe(dev, grid, poses, rng, dense=False), sim.observe(dev, grid, poses, rng, pixels=pix)):
        gi = np.stack([sp.point_ids // grid.nx, sp.point_ids % grid.nx], 1)
        truth = np.full((len(pix), 3), np.nan)
        truth[[row[tuple(p)] for p in de.pixels.astype(int)]] = de.points_target
        for m in med:
            Y, ok = interpolate_corners(sp.pixels, gi, sp.points_target, pix, method=m)
            both = ok & np.isfinite(truth[:, 0])
            assert both.sum() > 20
            med[m].append(np.median(np.linalg.norm(Y[both] - truth[both], axis=1)))
    assert 2e-5 < np.median(med["homography"]) < 1e-3  # 0.02-1 mm on 30 mm squares
    assert np.median(med["poly"]) < np.median(med["homography"]) / 10
