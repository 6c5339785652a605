"""The incremental calibration schedule, its ray fitting and its choice of initial images."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from raycam.calib.bundle import planar_target_problem
from raycam.calib.incremental import (
    IncrementalOptions,
    calibrate_incremental,
    choose_initial_images,
    fit_rays,
)


def pose_errors(pb, res):
    ref = pb.poses_true[res.order[0]].inverse()  # the result's frame: its first image
    ang, dt = (ref @ pb.poses_true)[res.posed].distance_to(res.poses[res.posed])
    return ang, dt, ref


def ray_errors(res, pb, ref):
    d_true = ref.apply_rotation(pb.rays_true.directions)
    o_true = ref.apply(pb.rays_true.origins)
    v = res.valid
    ang = np.arctan2(np.linalg.norm(np.cross(res.rays.directions[v], d_true[v]), axis=1),
                     np.einsum("ij,ij->i", res.rays.directions[v], d_true[v]))
    pos = np.linalg.norm(np.cross(res.rays.origins[v] - o_true[v], d_true[v]), axis=1)
    return ang, pos


def run(pb, central, **kw):
    return calibrate_incremental(len(pb.rays_true), pb.ray_index, pb.pose_index, pb.object_points,
                                 options=IncrementalOptions(model="central" if central else "non-central", **kw))


@pytest.mark.parametrize("central", [False, True])
def test_noise_free_from_scratch_is_exact(rng, central):
    pb = planar_target_problem(rng, 1500, n_poses=7, central=central, noise=0.0)
    steps = []
    res = run(pb, central, progress=steps.append)
    assert res.status == "ok" and res.posed.all() and not res.rejected
    assert len(steps) == 4 and [s.image for s in steps] == list(res.order[3:])
    ang, dt, ref = pose_errors(pb, res)
    assert ang.max() < 1e-9 and dt.max() < 1e-9
    a, p = ray_errors(res, pb, ref)
    assert res.valid.all() and a.max() < 1e-9 and p.max() < 1e-9
    if central:
        assert np.linalg.norm(res.centre - ref.apply(pb.centre_true)) < 1e-9
    # non-central origins lie inside the camera: every observation in front of its ray
    X = np.einsum("mij,mj->mi", res.poses.R[pb.pose_index], pb.object_points) + res.poses.t[pb.pose_index]
    lam = np.einsum("mi,mi->m", X - res.rays.origins[pb.ray_index], res.rays.directions[pb.ray_index])
    assert lam.min() > 0


def test_noisy_accuracy(rng):
    sigma = 1e-4
    pb = planar_target_problem(rng, 1500, n_poses=7, noise=sigma)
    res = run(pb, False)
    assert res.posed.all()
    ang, dt, _ = pose_errors(pb, res)
    assert np.rad2deg(ang.max()) < 0.2 and dt.max() < 1e-3
    assert 0.6 * sigma < res.bundle.rms < 1.4 * sigma
    assert all(s.bundle_rms < 2 * sigma for s in res.steps)


def test_image_with_few_calibrated_pixels_is_not_posed(rng):
    pb = planar_target_problem(rng, 800, n_poses=6, noise=0.0)
    init = choose_initial_images(6, pb.ray_index, pb.pose_index)
    j = next(k for k in range(6) if k not in init)
    keep = (pb.pose_index != j) | (np.cumsum(pb.pose_index == j) <= 10)  # 10 points < min_rays
    res = calibrate_incremental(800, pb.ray_index[keep], pb.pose_index[keep], pb.object_points[keep])
    assert res.status == "ok" and not res.posed[j] and np.isnan(res.poses.R[j]).all()
    assert res.posed.sum() == 5


def test_image_with_wrong_correspondences_is_rejected(rng):
    pb = planar_target_problem(rng, 800, n_poses=6, noise=0.0)
    init = choose_initial_images(6, pb.ray_index, pb.pose_index)
    j = next(k for k in range(6) if k not in init)
    P = pb.object_points.copy()
    sel = np.flatnonzero(pb.pose_index == j)
    P[sel] = P[rng.permutation(sel)]  # scrambled: no pose explains them
    res = calibrate_incremental(800, pb.ray_index, pb.pose_index, P)
    assert not res.posed[j] and j in res.rejected and res.posed.sum() == 5
    ang, dt, _ = pose_errors(pb, res)
    assert ang.max() < 1e-9 and dt.max() < 1e-9  # the others are unaffected


def test_initial_calibration_failure_is_a_result(rng):
    # a central camera given to the non-central linear method: its degeneracy is reported
    pb = planar_target_problem(rng, 600, n_poses=5, central=True, noise=0.0)
    res = run(pb, False)
    assert res.status == "initial_calibration_failed" and "CAMERA_CENTRAL" in res.diagnosis
    assert not res.posed.any() and not res.valid.any()


def test_fit_rays(rng):
    d = rng.normal(size=(4, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 2] = np.abs(d[:, 2]) + 0.5
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = rng.normal(size=(4, 3)) * 0.01
    lam = rng.uniform(1, 2, size=(4, 3))
    X = (o[:, None] + lam[..., None] * d[:, None]).reshape(-1, 3)
    ri = np.repeat(np.arange(4), 3)
    keep = np.ones(12, bool)
    keep[[9, 10]] = False  # ray 3 keeps one point: too few for a line
    fo, fd, ok = fit_rays(5, ri[keep], X[keep])
    assert ok.tolist() == [True, True, True, False, False]
    np.testing.assert_allclose(fd[:3], d[:3], atol=1e-12)  # oriented from the camera to the points
    assert np.max(np.linalg.norm(np.cross(fo[:3] - o[:3], d[:3]), axis=1)) < 1e-12
    assert np.isnan(fd[3:]).all()
    # central: one point is enough; coincident points give no direction
    fo, fd, ok = fit_rays(4, ri[keep], X[keep], centre=np.zeros(3))
    assert ok[3]
    _, _, ok = fit_rays(1, [0, 0], np.ones((2, 3)))
    assert not ok[0]


def test_choose_initial_images_brute_force(rng):
    pb = planar_target_problem(rng, 300, n_poses=6, noise=0.0)
    seen = [set(pb.ray_index[pb.pose_index == j]) for j in range(6)]
    best = max(len(seen[a] & seen[b] & seen[c]) for a, b, c in itertools.combinations(range(6), 3))
    got = choose_initial_images(6, pb.ray_index, pb.pose_index)
    assert len(seen[got[0]] & seen[got[1]] & seen[got[2]]) == best
    assert len(seen[got[0]]) >= len(seen[got[1]]) >= len(seen[got[2]])
    pair = choose_initial_images(6, pb.ray_index, pb.pose_index, size=2)
    assert len(seen[pair[0]] & seen[pair[1]]) == max(len(seen[a] & seen[b]) for a, b in itertools.combinations(range(6), 2))


def test_bad_input(rng):
    pb = planar_target_problem(rng, 100, n_poses=4, noise=0.0)
    args = (100, pb.ray_index, pb.pose_index, pb.object_points)
    with pytest.raises(ValueError, match="calibrate_incremental: initial_images must be distinct"):
        calibrate_incremental(*args, initial_images=[0, 0, 1])
    with pytest.raises(ValueError, match="calibrate_incremental: initial_poses must be a batch of 3 poses"):
        calibrate_incremental(*args, initial_images=[0, 1, 2], initial_poses=pb.poses_true[:2])
    with pytest.raises(ValueError, match="the central model needs initial_centre"):
        calibrate_incremental(*args, initial_images=[0, 1, 2], initial_poses=pb.poses_true[:3],
                              options=IncrementalOptions(model="central"))
    with pytest.raises(ValueError, match="calibrate_incremental: object_points must be finite"):
        P = pb.object_points.copy()
        P[3] = np.inf
        calibrate_incremental(100, pb.ray_index, pb.pose_index, P)
    with pytest.raises(ValueError, match="IncrementalOptions: min_rays must be an integer >= 3"):
        IncrementalOptions(min_rays=2)
    with pytest.raises(ValueError, match="IncrementalOptions: model must be one of"):
        IncrementalOptions(model="axial")
    with pytest.raises(TypeError, match="options must be an IncrementalOptions"):
        calibrate_incremental(*args, options={})
    with pytest.raises(ValueError, match="choose_initial_images: size must be 2 or 3"):
        choose_initial_images(4, pb.ray_index, pb.pose_index, size=4)


def test_bundle_after_each_image_prevents_drift():
    """A chain of partially overlapping target positions (math note 5.4): posing image after
    image from rays fitted to few points drifts; an adjustment after each image holds it."""
    from raycam.calib.bundle import target_chain

    rng = np.random.default_rng(1)
    pb = planar_target_problem(rng, 2500, noise=1e-4, cam_from_target=target_chain(rng, n_positions=7),
                               max_views=6, mean_views=3.6)
    init = choose_initial_images(14, pb.ray_index, pb.pose_index)
    ref = pb.poses_true[init[0]].inverse()
    worst, final = {}, {}
    for every in (1, 0):
        res = calibrate_incremental(2500, pb.ray_index, pb.pose_index, pb.object_points, initial_images=init,
                                    initial_poses=ref @ pb.poses_true[list(init)],
                                    options=IncrementalOptions(bundle_every=every))
        assert res.posed.all()
        truth = ref @ pb.poses_true
        worst[every] = max(truth[s.image].distance_to(s.pose)[0] for s in res.steps)
        final[every] = np.max(truth.distance_to(res.poses)[0])
    assert worst[0] > 3 * worst[1]
    # the final adjustment brings both runs to (nearly) the same accuracy
    assert abs(np.rad2deg(final[0] - final[1])) < 0.05 and np.rad2deg(max(final.values())) < 0.5


@pytest.mark.parametrize("central", [False, True])
def test_estimate_generalized_pose_without_start(rng, central):
    from raycam.calib.bundle import anchor_origins
    from raycam.calib.incremental import estimate_generalized_pose

    pb = planar_target_problem(rng, 400, n_poses=4, central=central, noise=0.0)
    sel = pb.pose_index == 3
    i = pb.ray_index[sel]
    o = pb.rays_true.origins if central else anchor_origins(pb.rays_true.origins, pb.rays_true.directions)
    P = pb.object_points[sel].copy()
    bad = rng.choice(P.shape[0], P.shape[0] // 5, replace=False)  # 20 % wrong matches
    P[bad] = P[rng.permutation(bad)]
    pose, rms, inl = estimate_generalized_pose(o[i], pb.rays_true.directions[i], P)
    ang, dt = pb.poses_true[3].distance_to(pose)
    assert ang < 1e-9 and dt < 1e-9 and rms < 1e-10
    shift = np.linalg.norm(P - pb.object_points[sel], axis=1)  # a permutation may move a few only a little
    assert not inl[shift > 0.05].any() and inl[shift == 0].all()
    pose, rms, inl = estimate_generalized_pose(o[i][:2], pb.rays_true.directions[i][:2], P[:2])
    assert pose is None and np.isnan(rms) and not inl.any()
