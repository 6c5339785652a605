"""Per-ray error scales of estimate_relative_pose (ray_scales1/2): the error of a pair in units
of each ray's own noise, e^2 = r^2 / (k1^2 s^2 + k2^2 u^2) (docs/relative_pose.md)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import rotation_angle
from raycam.pose.relative import RelativePoseOptions, _pair_squared_errors, estimate_relative_pose

from rig_problems import F_PX, surround_problem


def _errors(r, gt):
    return float(np.rad2deg(rotation_angle(r.pose.R @ gt.R.T))), abs(np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t) - 1)


def test_unit_scales_give_the_unscaled_result_exactly(rng):
    o1, d1, o2, d2, gt, _ = surround_problem(rng, 400, outliers=0.3, noise_px=1.0)
    opt = RelativePoseOptions(max_error_rad=3 / F_PX, seed=3)
    a = estimate_relative_pose(o1, d1, o2, d2, opt)
    b = estimate_relative_pose(o1, d1, o2, d2, opt, ray_scales1=np.ones(400), ray_scales2=np.ones(400))
    assert a.success and b.success
    np.testing.assert_array_equal(a.pose.R, b.pose.R)
    np.testing.assert_array_equal(a.pose.t, b.pose.t)
    np.testing.assert_array_equal(a.inliers, b.inliers)
    assert a.iterations == b.iterations


def test_noise_free_exact_with_scales(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 400, outliers=0.3)
    k1, k2 = rng.uniform(0.3, 3.0, 400), rng.uniform(0.3, 3.0, 400)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-5, seed=1), ray_scales1=k1, ray_scales2=k2)
    assert r.success and r.scale_observable
    np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-8)
    np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8)
    np.testing.assert_array_equal(r.inliers, inl)


def test_scaled_error_is_the_angle_in_units_of_each_ray():
    # a pair 1 m deep on both rays with the ray-2 direction off by a small angle a: e = a / sqrt(2)
    # unscaled; with k2 = 2 the same gap in units of ray 2's noise: a / sqrt(1 + 4)
    from raycam.geometry import Pose

    a = 1e-4
    o1, d1 = np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 1]])
    o2 = np.array([[1.0, 0, 0]])
    d2 = np.array([[-1.0, a, 1.0]]) / np.sqrt(2.0 + a * a)  # misses the point (0, 0, 1) by ~ a * sqrt(2) * depth
    pose = Pose(np.eye(3), np.zeros(3))
    e_plain = float(np.sqrt(_pair_squared_errors(pose, o1, d1, o2, d2)[0]))
    e_scaled = float(np.sqrt(_pair_squared_errors(pose, o1, d1, o2, d2, None, np.array([2.0]))[0]))
    # depths of the closest points on ray 1 (s ~ 1) and ray 2 (u ~ sqrt(2))
    w, c = o1[0] - o2[0], float(d1[0] @ d2[0])
    bw, aw = float(d2[0] @ w), float(d1[0] @ w)
    s, u = (c * bw - aw) / (1 - c * c), (bw - c * aw) / (1 - c * c)
    assert abs(s - 1) < 1e-3 and abs(u - np.sqrt(2)) < 1e-3
    gap = e_plain * np.hypot(s, u)
    np.testing.assert_allclose(e_scaled, gap / np.hypot(s, 2 * u), rtol=1e-9)


def test_scales_follow_heteroscedastic_noise():
    # half the rays 8x noisier than the rest (0.25 and 2 px): weighting each ray by its noise
    # (the maximum-likelihood weights) must beat the plain angle, whose threshold has to admit
    # the noisy rays too
    rng = np.random.default_rng(20261221)
    plain, scaled = [], []
    for _ in range(6):
        o1, d1, o2, d2, gt, _ = surround_problem(rng, 600, rot_deg=20.0, depth=(2, 10))
        k = np.where(np.arange(600) % 2 == 0, 0.25, 2.0)
        d1 = d1 + rng.normal(0, 1 / F_PX, d1.shape) * k[:, None]
        d2 = d2 + rng.normal(0, 1 / F_PX, d2.shape) * k[:, None]
        a = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 * 2.0 / F_PX, seed=1))
        b = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX, seed=1), ray_scales1=k, ray_scales2=k)
        assert a.success and b.success
        plain.append(_errors(a, gt))
        scaled.append(_errors(b, gt))
    plain, scaled = np.array(plain), np.array(scaled)
    assert np.median(scaled[:, 0]) < 0.7 * np.median(plain[:, 0])
    assert np.median(scaled[:, 1]) < np.median(plain[:, 1])


def test_bad_scales(rng):
    o1, d1, o2, d2, _, _ = surround_problem(rng, 40)
    with pytest.raises(ValueError, match=r"estimate_relative_pose: ray_scales1 must have shape \(40,\)"):
        estimate_relative_pose(o1, d1, o2, d2, ray_scales1=np.ones(39))
    with pytest.raises(ValueError, match=r"estimate_relative_pose: ray_scales2 must be > 0, got 0.0 at row 7"):
        k = np.ones(40)
        k[7] = 0.0
        estimate_relative_pose(o1, d1, o2, d2, ray_scales2=k)
    with pytest.raises(ValueError, match="estimate_relative_pose: ray_scales1"):
        k = np.ones(40)
        k[3] = np.nan
        estimate_relative_pose(o1, d1, o2, d2, ray_scales1=k)


def test_scales_in_the_refinement_only(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 400, outliers=0.3, noise_px=1.0)
    opt = RelativePoseOptions(max_error_rad=3 / F_PX, seed=3)
    plain = estimate_relative_pose(o1, d1, o2, d2, opt)
    # unit scales in the refinement only: the unscaled result exactly
    unit = estimate_relative_pose(o1, d1, o2, d2, opt, ray_scales1=np.ones(400), ray_scales2=np.ones(400),
                                  ray_scales_in="refinement")
    np.testing.assert_array_equal(unit.pose.R, plain.pose.R)
    np.testing.assert_array_equal(unit.pose.t, plain.pose.t)
    np.testing.assert_array_equal(unit.inliers, plain.inliers)
    # other scales: the same search (iterations), the reported inliers on the plain angle of
    # the refined pose, a pose within the noise of the plain one
    k1, k2 = rng.uniform(0.5, 2.0, 400), rng.uniform(0.5, 2.0, 400)
    r = estimate_relative_pose(o1, d1, o2, d2, opt, ray_scales1=k1, ray_scales2=k2, ray_scales_in="refinement")
    assert r.success and r.iterations == plain.iterations
    e2 = _pair_squared_errors(r.pose, o1, d1, o2, d2)
    tau2 = (3 / F_PX) ** 2
    assert r.inliers[e2 < 0.999 * tau2].all() and not r.inliers[e2 > 1.001 * tau2].any()
    assert not np.array_equal(r.pose.t, plain.pose.t)
    assert _errors(r, gt)[0] < 0.1 and _errors(r, gt)[1] < 0.05


def test_scales_in_the_refinement_noise_free_exact(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 400, outliers=0.3)
    k1, k2 = rng.uniform(0.3, 3.0, 400), rng.uniform(0.3, 3.0, 400)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-5, seed=1), ray_scales1=k1,
                               ray_scales2=k2, ray_scales_in="refinement")
    assert r.success
    np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-8)
    np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8)
    np.testing.assert_array_equal(r.inliers, inl)


def test_ray_scales_in_must_be_a_known_choice(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 60, outliers=0.0)
    with pytest.raises(ValueError, match="estimate_relative_pose: ray_scales_in must be one of 'all', 'final', 'refinement', got 'lo'"):
        estimate_relative_pose(o1, d1, o2, d2, ray_scales_in="lo")
