"""Central versus non-central model selection and the generalised pose it uses."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib import CalibrationOptions, calibrate, select_camera_model_from
from raycam.calib.bundle import RayPointOptions, anchor_origins
from raycam.sim.ray_point import planar_target_problem
from raycam.calib.selection import (
    SelectionOptions,
    format_model_selection,
    select_camera_model,
)
from raycam.geometry import Pose, so3_exp
from raycam.pose import AbsolutePoseOptions, estimate_absolute_pose, refine_absolute_pose


def observations_of(pb, j):
    sel = pb.pose_index == j
    i = pb.ray_index[sel]
    return pb.rays_true.origins[i], pb.rays_true.directions[i], pb.object_points[sel]


@pytest.mark.parametrize("central", [False, True])
def test_held_out_pose_without_start(rng, central):
    """The held-out pose (raycam.pose, no starting value) on a bundle adjustment's half-rays:
    exact without noise despite 20 % wrong matches, which come out as outliers."""
    pb = planar_target_problem(rng, 400, n_poses=4, central=central, noise=0.0)
    C, D, P0 = observations_of(pb, 3)
    if not central:
        C = anchor_origins(C, D)  # the adjustment's origins: points in front of them
    P = P0.copy()
    bad = rng.choice(P.shape[0], P.shape[0] // 5, replace=False)
    P[bad] = P[rng.permutation(bad)]
    res = estimate_absolute_pose(C, D, P, AbsolutePoseOptions(max_angle_rad=0.01))
    shift = np.linalg.norm(P - P0, axis=1)  # a permutation may move a few only a little
    assert res.success and not res.inliers[shift > 0.05].any() and res.inliers[shift == 0].all()
    ang, dt = pb.poses_true[3].distance_to(res.cam_from_world)
    assert ang < 1e-2 and dt < 1e-2  # exact unless a slightly moved wrong match is an inlier
    inl = shift == 0
    pose = refine_absolute_pose(C[inl], D[inl], P[inl], res.cam_from_world)
    ang, dt = pb.poses_true[3].distance_to(pose)
    assert ang < 1e-9 and dt < 1e-9
    # and from a perturbed start on the inliers
    start = Pose(so3_exp([0.03, -0.02, 0.01]) @ pb.poses_true[3].R, pb.poses_true[3].t + [0.02, -0.01, 0.015])
    ang, dt = pb.poses_true[3].distance_to(refine_absolute_pose(C[inl], D[inl], P[inl], start))
    assert ang < 1e-9 and dt < 1e-9


def run(pb):
    return select_camera_model(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                               options=SelectionOptions(n_folds=3))


def test_central_camera_selects_central(rng):
    """A central camera: non-central fits better (lower RSS) but predicts worse (seed Tables 3-4)."""
    pb = planar_target_problem(rng, 800, n_poses=8, central=True, noise=3e-4)
    res = run(pb)
    assert res.non_central.rss < res.central.rss
    assert res.central.holdout_rms < res.non_central.holdout_rms
    assert res.by_prediction == "central" and res.by_bic == "central"
    assert res.non_central.n_params - 6 * 7 == 4 * np.count_nonzero(res.non_central.full.in_bundle)
    assert res.holdout_observations > 0.8 * np.count_nonzero(pb.pose_index > 0) and res.skipped_folds == ()
    assert np.isnan(res.central.holdout_rms_per_image[0])
    text = format_model_selection(res, scene_size=1.0)
    assert "central" in text and "BIC" in text


def test_non_central_camera_selects_non_central(rng):
    pb = planar_target_problem(rng, 800, n_poses=8, origin_radius=0.05, noise=3e-4)
    res = run(pb)
    assert res.by_prediction == "noncentral" and res.by_bic == "noncentral" and res.by_aic == "noncentral"
    assert res.non_central.holdout_rms < res.central.holdout_rms
    assert res.non_central.rms < 0.2 * res.central.rms


def test_selection_bad_input(rng):
    pb = planar_target_problem(rng, 60, n_poses=3, noise=0.0)
    with pytest.raises(ValueError, match="select_camera_model: needs at least 3 images"):
        select_camera_model(pb.rays_start, pb.poses_start[:2], pb.ray_index[pb.pose_index < 2],
                            pb.pose_index[pb.pose_index < 2], pb.object_points[pb.pose_index < 2])
    with pytest.raises(TypeError, match="select_camera_model: options must be a SelectionOptions"):
        select_camera_model(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                            options=RayPointOptions())
    with pytest.raises(ValueError, match="SelectionOptions: n_folds must be a positive integer"):
        SelectionOptions(n_folds=0)


@pytest.mark.parametrize("central", [True, False])
def test_select_from_calibration(rng, central):
    """From a calibrate() result: the same verdicts as from the raw data."""
    pb = planar_target_problem(rng, 800, n_poses=8, central=central, noise=3e-4)
    corr = pb.correspondences()
    cal = calibrate(corr, model="noncentral" if central else "central")  # either model is a start
    assert cal.success and cal.posed.all()
    res = select_camera_model_from(cal, corr, options=SelectionOptions(n_folds=3))
    want = "central" if central else "noncentral"
    assert res.by_prediction == want and res.by_bic == want
    assert res.non_central.rss < res.central.rss
    assert res.holdout_observations > 0.8 * np.count_nonzero(pb.pose_index != cal.reference_image)


def test_select_from_calibration_bad_input(rng):
    pb = planar_target_problem(rng, 300, n_poses=4, noise=0.0)
    corr = pb.correspondences()
    cal = calibrate(corr, model="noncentral", options=CalibrationOptions(bundle_iterations=5))
    with pytest.raises(TypeError, match="select_camera_model_from: calibration must be a raycam.calib.Calibration"):
        select_camera_model_from(pb, corr)
    with pytest.raises(ValueError, match="select_camera_model_from: corr must be the calibration's data"):
        select_camera_model_from(cal, corr.subset([0, 1, 2]))


def test_selection_options_bounds_are_inclusive():
    """One fold and one pose iteration are valid (the smallest positive integers)."""
    assert SelectionOptions(n_folds=1).n_folds == 1
    assert SelectionOptions(pose_iterations=1).pose_iterations == 1
    with pytest.raises(ValueError, match="SelectionOptions: pose_iterations must be a positive integer"):
        SelectionOptions(pose_iterations=0)


def test_three_images_are_enough(rng):
    """The reference and two others: one to hold out besides the reference (the documented minimum)."""
    pb = planar_target_problem(rng, 300, n_poses=3, central=True, noise=3e-4)
    res = select_camera_model(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                              options=SelectionOptions(n_folds=2))
    assert np.isfinite(res.central.rss) and np.isfinite(res.non_central.rss)


def test_held_out_rms_per_image_is_each_images_own():
    """An image whose points are 10x noisier than the rest has the largest held-out RMS of
    its own under the central model (the per-image score is over that image's observations
    only; the non-central held-out scores are too spread for one image to stand out)."""
    rng = np.random.default_rng(1)
    pb = planar_target_problem(rng, 600, n_poses=6, central=True, noise=1e-4)
    P = pb.object_points.copy()
    bad = pb.pose_index == 4
    P[bad, :2] += rng.normal(scale=1e-3, size=(int(bad.sum()), 2))
    res = select_camera_model(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, P,
                              options=SelectionOptions(n_folds=5))
    per = res.central.holdout_rms_per_image
    assert np.isnan(per[0]) and int(np.nanargmax(per)) == 4, per
    assert per[4] > 3 * np.nanmedian(per), per
