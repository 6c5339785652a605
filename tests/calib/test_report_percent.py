"""Table 3's RMS in % of the scene size, on noisy data (issue 12: the existing check ran on
noise-free data, where any factor times an RMS of 0 passes)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib.bundle import refine_ray_point
from raycam.sim.ray_point import planar_target_problem
from raycam.calib.report import bundle_statistics, scene_size


def test_rms_percent_is_100_rms_over_scene_size(rng):
    pb = planar_target_problem(rng, 120, n_poses=5, noise=1e-3)
    res = refine_ray_point(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points)
    st = bundle_statistics(res, pb.object_points, pb.pose_index)
    size = scene_size(pb.object_points, pb.pose_index, res.poses)
    assert res.rms > 1e-5 and st.scene_size == pytest.approx(size)
    assert st.rms_percent == pytest.approx(100.0 * res.rms / size, rel=1e-12)
