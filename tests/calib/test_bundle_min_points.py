"""refine_ray_point: an image must see at least 3 points of adjustable rays (issue 12: an image
seeing 2 points was accepted by a mutant and came back 6 degrees off, unnoticed)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib.bundle import MIN_OBSERVATIONS, refine_ray_point
from raycam.sim.ray_point import planar_target_problem


def _keep_k_points_of_image(pb, image, k):
    """Observations with image ``image`` reduced to k points of rays that stay in the bundle."""
    counts = np.bincount(pb.ray_index, minlength=len(pb.rays_start))
    mine = np.flatnonzero(pb.pose_index == image)
    # rays with one observation to spare, so dropping this image's view keeps them adjustable
    spare = mine[counts[pb.ray_index[mine]] > MIN_OBSERVATIONS["noncentral"]]
    drop = np.setdiff1d(mine, spare[:k])
    keep = np.ones(pb.ray_index.size, bool)
    keep[drop] = False
    return pb.ray_index[keep], pb.pose_index[keep], pb.object_points[keep]


@pytest.mark.parametrize("k", [1, 2])
def test_image_seeing_fewer_than_3_points_is_refused(rng, k):
    pb = planar_target_problem(rng, 60, n_poses=5, noise=0.0)
    ri, pj, P = _keep_k_points_of_image(pb, 3, k)
    assert np.count_nonzero(pj == 3) == k
    with pytest.raises(ValueError, match=f"refine_ray_point: image 3 sees {k} points of rays with >= 3 observations"):
        refine_ray_point(pb.rays_start, pb.poses_start, ri, pj, P)


def test_image_seeing_3_points_is_adjusted(rng):
    pb = planar_target_problem(rng, 60, n_poses=5, noise=0.0, pose_start=(0.0, 0.0), ray_start=(0.0, 0.0))
    ri, pj, P = _keep_k_points_of_image(pb, 3, 3)
    res = refine_ray_point(pb.rays_start, pb.poses_start, ri, pj, P)
    assert res.poses.R.shape == (5, 3, 3)
