"""The bundle adjustment's `threads` option: fixed ray blocks, partial sums added in a fixed
order, so the result is bit-identical for any thread count (issue 14, section 3)."""

import numpy as np
import pytest

from raycam import _core
from raycam.calib import RayPointOptions, refine_ray_point
from raycam.sim.ray_point import planar_target_problem
from raycam.calib.pipeline import CalibrationOptions, calibrate

# 2048 rays a block (ray_point_ba.h kMinBlockRays): 7000 rays are 4 blocks
N_RAYS = 7000


def _same_result(a, b):
    assert a.status == b.status and a.iterations == b.iterations and a.accepted == b.accepted
    assert a.final_cost == b.final_cost and a.initial_cost == b.initial_cost
    assert np.array_equal(a.rays.directions, b.rays.directions, equal_nan=True)
    assert np.array_equal(a.rays.origins, b.rays.origins, equal_nan=True)
    assert np.array_equal(a.poses.R, b.poses.R) and np.array_equal(a.poses.t, b.poses.t)
    assert np.array_equal(a.distances, b.distances, equal_nan=True)


@pytest.mark.parametrize("central", [False, True])
def test_refine_ray_point_identical_for_1_2_3_threads(central):
    pb = planar_target_problem(np.random.default_rng(11), N_RAYS, n_poses=8, central=central, noise=1e-4)
    model = "central" if central else "noncentral"
    kw = dict(centre=pb.centre_true + 0.002 if central else None)
    runs = [refine_ray_point(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                             options=RayPointOptions(model=model, max_iterations=8, threads=n), **kw)
            for n in (1, 2, 3)]
    assert runs[0].accepted >= 2  # the steps did something
    # and something right: the poses moved towards the truth (noise 0.1 mm, start 2 deg / 2 cm off)
    err0 = np.linalg.norm(pb.poses_start.t - pb.poses_true.t, axis=1)[1:].mean()
    err1 = np.linalg.norm(runs[0].poses.t - pb.poses_true.t, axis=1)[1:].mean()
    assert err1 < 0.2 * err0
    for r in runs[1:]:
        _same_result(runs[0], r)


def test_one_step_identical_for_threads():
    pb = planar_target_problem(np.random.default_rng(3), N_RAYS, n_poses=5, noise=1e-4)
    order = np.argsort(pb.ray_index, kind="stable")
    ray_start = np.concatenate([[0], np.cumsum(np.bincount(pb.ray_index, minlength=N_RAYS))]).astype(np.int64)
    D = np.ascontiguousarray(pb.rays_start.directions)
    C = np.ascontiguousarray(pb.rays_start.origins - np.einsum("ij,ij->i", pb.rays_start.origins, D)[:, None] * D)
    out = []
    for n in (1, 2):
        d_rays, d_glob = np.zeros((N_RAYS, 4)), np.zeros(6 * 4)
        F, ok = _core.ray_point_ba_step(False, ray_start, np.ascontiguousarray(pb.pose_index[order]),
                                        np.ascontiguousarray(pb.object_points[order]), D.copy(), C.copy(),
                                        pb.poses_start.R.copy(), pb.poses_start.t.copy(), np.zeros(3), 0, 1.0,
                                        1e-4, d_rays, d_glob, threads=n)
        assert ok
        out.append((F, d_rays, d_glob))
    assert out[0][0] == out[1][0]
    assert np.array_equal(out[0][1], out[1][1]) and np.array_equal(out[0][2], out[1][2])
    assert np.abs(out[0][2]).max() > 1e-3  # a real step (the start is 2 cm / 2 deg off)


def test_calibrate_identical_for_1_and_2_threads():
    pb = planar_target_problem(np.random.default_rng(5), 5000, n_poses=6, noise=1e-4, mean_views=4.0)
    corr = pb.correspondences()
    cals = [calibrate(corr, model="noncentral", options=CalibrationOptions(threads=n, bundle_iterations=10))
            for n in (1, 2)]
    a, b = cals
    assert a.success and b.success
    assert a.n_calibrated > 4000
    assert np.array_equal(a.rays.directions, b.rays.directions, equal_nan=True)
    assert np.array_equal(a.rays.origins, b.rays.origins, equal_nan=True)
    assert np.array_equal(a.ref_from_object.R, b.ref_from_object.R, equal_nan=True)
    assert np.array_equal(a.ref_from_object.t, b.ref_from_object.t, equal_nan=True)
    assert a.statistics.rms == b.statistics.rms


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, "2"])
def test_threads_option_errors(bad):
    with pytest.raises(ValueError, match="RayPointOptions: threads must be a positive integer or None"):
        RayPointOptions(threads=bad)
    with pytest.raises(ValueError, match="CalibrationOptions: threads must be a positive integer or None"):
        CalibrationOptions(threads=bad)


def test_threads_default_is_all_cores():
    import os

    assert RayPointOptions().threads is None
    from raycam._validate import resolve_threads

    assert resolve_threads("f", "threads", None) == len(os.sched_getaffinity(0))
    assert resolve_threads("f", "threads", 3) == 3
