"""Robust generalized absolute pose: LO-RANSAC over gp3p with angular scoring."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from absolute_problems import FOCAL_PX, rig_problem
from raycam.geometry import Pose
from raycam.pose import AbsolutePoseOptions, AbsolutePoseResult, estimate_absolute_pose, refine_absolute_pose

OPTS = AbsolutePoseOptions(max_angle_rad=3.0 / FOCAL_PX)


def oracle(o, d, X, gt, inlier):
    """Refinement started at the ground truth on the true inliers."""
    return refine_absolute_pose(o[inlier], d[inlier], X[inlier], gt)


def test_noise_free_exact(rng):
    o, d, X, gt, inl = rig_problem(rng, n=200, outlier_ratio=0.0, noise_px=0.0)
    res = estimate_absolute_pose(o, d, X, OPTS)
    er, et = res.cam_from_world.distance_to(gt)
    assert res.success and res.n_inliers == 200
    assert er < 1e-10 and et < 1e-9
    assert res.rms_angle_rad < 1e-10


def test_convention_cam_from_world(rng):
    o, d, X, gt, inl = rig_problem(rng, n=100, outlier_ratio=0.0, noise_px=0.0)
    res = estimate_absolute_pose(o, d, X, OPTS)
    # x_cam = R x_world + t lies on the ray o + lambda d with lambda > 0
    v = res.cam_from_world.apply(X) - o
    assert np.allclose(np.cross(v, d / np.linalg.norm(d, axis=1, keepdims=True)), 0, atol=1e-8)
    assert np.all(np.einsum("ij,ij->i", v, d) > 0)
    # and not its inverse
    assert not np.allclose(res.cam_from_world.inverse().t, gt.t, atol=1e-3)


@pytest.mark.parametrize("generic", [False, True], ids=["rig", "generic-rays"])
@pytest.mark.parametrize("outliers", [0.3, 0.5])
def test_outliers_found_oracle_accuracy(rng, generic, outliers):
    ratios_r, ratios_t = [], []
    for _ in range(4):
        o, d, X, gt, inl = rig_problem(rng, n=500, outlier_ratio=outliers, noise_px=1.0, generic=generic)
        res = estimate_absolute_pose(o, d, X, OPTS)
        assert res.success
        # outliers are uniform in the image: a few fall within 3 px by chance
        assert np.sum(res.inliers & ~inl) <= 3
        assert np.sum(~res.inliers & inl) <= 0.03 * inl.sum()
        er, et = res.cam_from_world.distance_to(gt)
        eo, eto = oracle(o, d, X, gt, inl).distance_to(gt)
        ratios_r.append(er / eo)
        ratios_t.append(et / eto)
        assert er < 3 * eo + 1e-5 and et < 3 * eto + 1e-4
    assert np.median(ratios_r) < 1.5 and np.median(ratios_t) < 1.5


def test_noisy_statistics(rng):
    # Seeded Monte Carlo: error of the estimator vs the oracle over 10 problems.
    err, err_oracle = [], []
    for _ in range(10):
        o, d, X, gt, inl = rig_problem(rng, n=300, outlier_ratio=0.3, noise_px=1.0)
        res = estimate_absolute_pose(o, d, X, OPTS)
        err.append(res.cam_from_world.distance_to(gt)[0])
        err_oracle.append(oracle(o, d, X, gt, inl).distance_to(gt)[0])
        # the RMS angle of the inliers reflects the 1 px noise (sqrt(2) px for 2-D noise)
        assert 0.8 < res.rms_angle_rad * FOCAL_PX < 1.8
    assert np.mean(err) < 1.3 * np.mean(err_oracle)


def test_reproducible_with_seed(rng):
    o, d, X, gt, inl = rig_problem(rng, n=300, outlier_ratio=0.4)
    a = estimate_absolute_pose(o, d, X, OPTS)
    b = estimate_absolute_pose(o, d, X, OPTS)
    assert np.array_equal(a.cam_from_world.R, b.cam_from_world.R) and np.array_equal(a.inliers, b.inliers)


def test_refine_flag_off_is_plain_msac(rng):
    o, d, X, gt, inl = rig_problem(rng, n=300, outlier_ratio=0.3)
    res = estimate_absolute_pose(o, d, X, dataclasses.replace(OPTS, refine=False))
    ref = estimate_absolute_pose(o, d, X, OPTS)
    assert res.success
    assert ref.score <= res.score  # refinement can only lower the MSAC score


def test_all_outliers_fail_or_weak(rng):
    o, d, X, gt, inl = rig_problem(rng, n=200, outlier_ratio=1.0)
    res = estimate_absolute_pose(o, d, X, dataclasses.replace(OPTS, max_iterations=500))
    # pure noise: whatever consensus RANSAC finds is tiny
    assert res.n_inliers < 20
    assert res.iterations <= 500


def test_collinear_points_fail(rng):
    n = 50
    X = np.outer(np.linspace(-1, 1, n), [1.0, 2.0, 0.5]) + [0, 0, 5]
    o = rng.normal(size=(n, 3)) * 0.1
    d = X - o
    res = estimate_absolute_pose(o, d, X, OPTS)
    assert isinstance(res, AbsolutePoseResult)
    assert not res.success and res.n_inliers == 0 and not res.inliers.any()
    assert res.cam_from_world is None and np.isnan(res.rms_angle_rad)


def test_points_behind_are_outliers(rng):
    o, d, X, gt, inl = rig_problem(rng, n=300, outlier_ratio=0.0, noise_px=0.5)
    d[:30] *= -1  # these rays now point away from their points
    res = estimate_absolute_pose(o, d, X, OPTS)
    assert res.success and not res.inliers[:30].any() and res.inliers[30:].mean() > 0.95


def test_bad_inputs():
    o = np.zeros((5, 3))
    d = np.tile([0.0, 0, 1], (5, 1))
    X = np.random.default_rng(0).normal(size=(5, 3))
    with pytest.raises(ValueError, match="estimate_absolute_pose: needs at least 3 correspondences, got 2"):
        estimate_absolute_pose(o[:2], d[:2], X[:2])
    with pytest.raises(ValueError, match="estimate_absolute_pose: origins and points_world must have the same length"):
        estimate_absolute_pose(o, d, X[:4])
    with pytest.raises(ValueError, match=r"estimate_absolute_pose: directions must have shape \(N,3\)"):
        estimate_absolute_pose(o, d[:, :2], X)
    Xn = X.copy()
    Xn[3, 1] = np.nan
    with pytest.raises(ValueError, match="estimate_absolute_pose: points_world must be finite, got NaN or inf at row 3"):
        estimate_absolute_pose(o, d, Xn)
    dz = d.copy()
    dz[2] = 0
    with pytest.raises(ValueError, match="estimate_absolute_pose: directions must be non-zero, got a zero vector at row 2"):
        estimate_absolute_pose(o, dz, X)
    with pytest.raises(TypeError, match="estimate_absolute_pose: options must be an AbsolutePoseOptions"):
        estimate_absolute_pose(o, d, X, {"max_angle_rad": 0.1})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"max_angle_rad": 0.0}, "max_angle_rad must be in"),
        ({"max_angle_rad": 2.0}, "max_angle_rad must be in"),
        ({"max_angle_rad": float("nan")}, "max_angle_rad must be finite"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"min_iterations": 50, "max_iterations": 10}, "min_iterations <= max_iterations"),
        ({"success_prob": 1.0}, "success_prob must be in"),
        ({"seed": -1}, "seed must be a non-negative integer"),
        ({"refine": "yes"}, "refine must be a bool"),
    ],
)
def test_options_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AbsolutePoseOptions(**kwargs)


def test_options_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        OPTS.max_angle_rad = 1.0  # type: ignore[misc]


def test_refine_absolute_pose_converges_from_perturbed(rng):
    o, d, X, gt, inl = rig_problem(rng, n=200, outlier_ratio=0.0, noise_px=0.0)
    start = Pose.from_rotvec([0.02, -0.01, 0.03]) @ gt
    start = Pose(start.R, start.t + [0.05, 0.0, -0.05])
    out = refine_absolute_pose(o, d, X, start)
    er, et = out.distance_to(gt)
    assert er < 1e-10 and et < 1e-9


def test_three_correspondences_are_ambiguous(rng):
    # Three exact correspondences leave up to 8 poses: reported as no confident model.
    o, d, X, gt, inl = rig_problem(rng, n=3, outlier_ratio=0.0, noise_px=0.0)
    res = estimate_absolute_pose(o, d, X, OPTS)
    assert not res.success and res.cam_from_world is None and res.n_inliers == 0


def test_confidence_says_when_max_iterations_stopped_the_search(rng):
    o, d, X, gt, inl = rig_problem(rng, n=500, outlier_ratio=0.3, noise_px=1.0)
    r = estimate_absolute_pose(o, d, X, AbsolutePoseOptions(max_angle_rad=3 / FOCAL_PX))
    assert r.success and r.confident and r.iterations < 1000
    # 95 % outliers: the required count (~3.7e4 for p = 0.999 at w = 0.05) exceeds the cap
    o, d, X, gt, inl = rig_problem(rng, n=500, outlier_ratio=0.95, noise_px=1.0)
    r = estimate_absolute_pose(o, d, X, AbsolutePoseOptions(max_angle_rad=3 / FOCAL_PX, max_iterations=200))
    assert r.iterations == 200 and not r.confident


# --- success means trustworthy (issue 12) -------------------------------------------------


@pytest.mark.parametrize("seed", range(3))
def test_all_outliers_never_success(seed):
    o, d, X, gt, inl = rig_problem(np.random.default_rng(seed), n=200, outlier_ratio=1.0)
    res = estimate_absolute_pose(o, d, X, dataclasses.replace(OPTS, seed=seed))
    assert not res.success and res.cam_from_world is None and not res.inliers.any()
    assert res.reason in ("not_significant", "not_confident")
    assert res.min_inliers >= 6


def test_all_outliers_with_unbounded_iterations_not_success():
    # a huge cap lets the adaptive loop run until "confident" on a chance consensus of 5
    o, d, X, gt, inl = rig_problem(np.random.default_rng(7), n=200, outlier_ratio=1.0)
    res = estimate_absolute_pose(o, d, X, dataclasses.replace(OPTS, max_iterations=10**9))
    assert res.iterations > 10000  # it did run long
    assert not res.success and res.reason == "not_significant"
    assert res.min_inliers > 5


def test_rays_pointing_away_not_success(rng):
    o, d, X, gt, inl = rig_problem(rng, n=200, outlier_ratio=0.0, noise_px=0.5)
    res = estimate_absolute_pose(o, -d, X, OPTS)
    assert not res.success and res.reason in ("no_model", "not_significant", "not_confident")


@pytest.mark.parametrize("outliers, expect", [(0.0, True), (0.5, True), (0.85, True), (0.99, False), (1.0, False)])
def test_success_against_outlier_ratio(outliers, expect):
    rng = np.random.default_rng(int(outliers * 100))
    o, d, X, gt, inl = rig_problem(rng, n=1000, outlier_ratio=outliers, noise_px=0.5)
    res = estimate_absolute_pose(o, d, X, dataclasses.replace(OPTS, max_iterations=100000))
    assert res.success == expect, (res.reason, res.n_inliers, res.min_inliers, inl.sum())
    if expect:
        er, et = res.cam_from_world.distance_to(gt)
        assert er < 1e-2 and et < 1e-1 and res.confident


def test_few_exact_correspondences_succeed(rng):
    # noise-free, 6 points: the count is significant since C(6,3) = 20 samples cannot fake it
    o, d, X, gt, inl = rig_problem(rng, n=6, outlier_ratio=0.0, noise_px=0.0)
    res = estimate_absolute_pose(o, d, X, OPTS)
    assert res.success and res.n_inliers == 6 and res.reason == ""
    assert res.cam_from_world.distance_to(gt)[0] < 1e-8


def test_min_significant_inliers_grows_with_chance_and_iterations():
    from raycam.pose.absolute import min_significant_inliers

    assert min_significant_inliers(3, 1e-5, 100) == 4
    assert min_significant_inliers(200, 1e-4, 10**4) < min_significant_inliers(200, 1e-4, 10**6)
    assert min_significant_inliers(200, 1e-5, 10**4) < min_significant_inliers(200, 1e-3, 10**4)
    # certain chance: every point is an inlier, nothing is significant
    assert min_significant_inliers(50, 1.0, 100) == 51


@pytest.mark.parametrize("scale", [1e-3, 1e6, 1e150, 1e-150])
def test_unit_of_the_scene_does_not_matter(scale):
    o, d, X, gt, inl = rig_problem(np.random.default_rng(3), n=300, outlier_ratio=0.3, noise_px=0.5)
    ref = estimate_absolute_pose(o, d, X, OPTS)
    res = estimate_absolute_pose(o * scale, d * 1e-200, X * scale, OPTS)
    assert res.success and np.array_equal(res.inliers, ref.inliers)
    assert np.allclose(res.cam_from_world.R, ref.cam_from_world.R, atol=1e-9)
    assert np.allclose(res.cam_from_world.t / scale, ref.cam_from_world.t, atol=1e-8)
    out = refine_absolute_pose(o[inl] * scale, d[inl], X[inl] * scale, Pose(gt.R, gt.t * scale))
    assert np.allclose(out.t / scale, oracle(o, d, X, gt, inl).t, atol=1e-8)


def test_refine_with_zero_iterations_returns_the_start(rng):
    # the wrapper's centring and scaling round-trips the pose exactly (kills a sign mutant)
    o, d, X, gt, inl = rig_problem(rng, n=50, outlier_ratio=0.0, noise_px=0.5)
    start = Pose.from_rotvec([0.01, 0.02, -0.01]) @ gt
    out = refine_absolute_pose(o + [5.0, -3.0, 2.0], d, X * 1.0, start, max_iterations=0)
    np.testing.assert_allclose(out.R, start.R, atol=1e-12)
    np.testing.assert_allclose(out.t, start.t, atol=1e-12)


def test_collinear_result_reports_no_iterations():
    X = np.outer(np.linspace(1, 2, 10), [0.0, 0, 1])
    res = estimate_absolute_pose(np.zeros((10, 3)), X, X)
    assert res.reason == "collinear" and res.iterations == 0 and res.score == np.inf
