"""Central versus non-central model selection and the generalised pose it uses."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib.bundle import RayPointOptions, planar_target_problem
from raycam.calib.incremental import refine_generalized_pose
from raycam.calib.selection import (
    SelectionOptions,
    format_model_selection,
    select_camera_model,
)
from raycam.geometry import Pose, so3_exp


def observations_of(pb, j):
    sel = pb.pose_index == j
    i = pb.ray_index[sel]
    return pb.rays_true.origins[i], pb.rays_true.directions[i], pb.object_points[sel]


@pytest.mark.parametrize("central", [False, True])
def test_generalized_pose_noise_free_exact(rng, central):
    pb = planar_target_problem(rng, 300, n_poses=4, central=central, noise=0.0)
    C, D, P = observations_of(pb, 2)
    truth = pb.poses_true[2]
    start = Pose(so3_exp([0.03, -0.02, 0.01]) @ truth.R, truth.t + [0.02, -0.01, 0.015], check=False)
    pose, rms, ok = refine_generalized_pose(C, D, P, start)
    ang, dt = truth.distance_to(pose)
    assert ok and ang < 1e-10 and dt < 1e-10 and rms < 1e-12


def test_generalized_pose_degenerate_and_bad_input(rng):
    pb = planar_target_problem(rng, 50, n_poses=3, noise=0.0)
    C, D, P = observations_of(pb, 1)
    pose, rms, ok = refine_generalized_pose(C[:2], D[:2], P[:2], pb.poses_start[1])
    assert not ok and np.isnan(rms)
    with pytest.raises(ValueError, match="refine_generalized_pose: origins, directions and object_points must have the same shape"):
        refine_generalized_pose(C, D, P[:-1], pb.poses_start[1])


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
    assert res.by_prediction == "non-central" and res.by_bic == "non-central" and res.by_aic == "non-central"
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
