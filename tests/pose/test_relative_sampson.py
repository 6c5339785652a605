"""Per-ray direction covariances of estimate_relative_pose (ray_covariances1/2): the Sampson error
of the generalized epipolar constraint under anisotropic ray noise, e^2 = g^2 / (s^2 N1 + u^2 N2)
with N_j the variance of ray j along the common normal (docs/relative_pose.md, "Sampson error"),
and their conversion from pixel noise (raycam.pose.relative_noise)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam import _core
from raycam.geometry import Pose, rotation_angle, so3_exp
from raycam.models import PinholeBrown
from raycam.pose.relative import RelativePoseOptions, _pair_squared_errors, estimate_relative_pose
from raycam.pose.relative_noise import ray_covariances, ray_covariances_from_jacobians

from rig_problems import CENTRES, F_PX, RIG_FROM_CAM, random_covariances, surround_problem

NONE = np.empty((0, 3, 3))


def _native_residuals(o1, d1, o2, d2, pose, k1=np.empty(0), k2=np.empty(0), c1=NONE, c2=NONE):
    """The refinement's residuals (the error e with its sign) at a pose in the original frame (the
    kernel normalises the rays it is given: shift to the centroid of the origins, RMS scale)."""
    o = np.vstack([o1, o2])
    c = o.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((o - c) ** 2, axis=1))))
    t = (pose.t - c + pose.R @ c) / s
    r, J = np.empty(len(o1)), np.empty((len(o1), 6))
    _core._relpose_residual_jacobian(o1, d1, o2, d2, np.ascontiguousarray(pose.R), t, r, J, k1, k2, c1, c2)
    return r


def _tangent(u):
    a = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return np.column_stack([a, np.cross(u, a)])


def test_sampson_error_of_one_pair_by_hand():
    rng = np.random.default_rng(5)
    pose = Pose(so3_exp([0.1, -0.2, 0.05]), np.array([0.4, -0.1, 0.2]))
    o1, o2 = np.array([[0.3, 0.0, 0.1]]), np.array([[-0.2, 0.1, 0.0]])
    X = np.array([2.0, 1.0, 6.0])  # frame 1
    d1 = (X - o1) / np.linalg.norm(X - o1)
    d2 = pose.apply(X[None])[0] - o2 + np.array([[0.0, 2e-3, -1e-3]])  # the rays miss by ~1e-3 rad
    d2 /= np.linalg.norm(d2)
    C1, C2 = random_covariances(rng, 1), random_covariances(rng, 1, d2)
    # by hand: closest points o1' + s a and o2 + u b, gap r along the unit common normal m
    a, b, p = pose.R @ d1[0], d2[0], pose.R @ o1[0] + pose.t
    (s, u), *_ = np.linalg.lstsq(np.column_stack([a, -b]), o2[0] - p, rcond=None)
    m = np.cross(a, b) / np.linalg.norm(np.cross(a, b))
    r = float(m @ (p + s * a - o2[0] - u * b))
    N1, N2 = m @ pose.R @ C1[0] @ pose.R.T @ m, m @ C2[0] @ m
    e2 = r * r / (s * s * N1 + u * u * N2)
    assert s > 0 and u > 0 and abs(r) > 1e-4
    np.testing.assert_allclose(_pair_squared_errors(pose, o1, d1, o2, d2, c1=C1, c2=C2), [e2], rtol=1e-10)
    np.testing.assert_allclose(_native_residuals(o1, d1, o2, d2, pose, c1=C1, c2=C2) ** 2, [e2], rtol=1e-10)
    # against the exact ML: the smallest Mahalanobis move of the two directions (on their
    # tangent planes, covariances C1, C2 there) that makes the lines meet (iterated linearisation
    # of the constraint from the measured rays; converges to the constrained minimum)
    T1, T2 = _tangent(d1[0]), _tangent(d2[0])
    S = np.zeros((4, 4))
    S[:2, :2], S[2:, 2:] = T1.T @ C1[0] @ T1, T2.T @ C2[0] @ T2

    def gap(x):
        e, f = d1[0] + T1 @ x[:2], d2[0] + T2 @ x[2:]
        return float((p - o2[0]) @ np.cross(pose.R @ e / np.linalg.norm(e), f / np.linalg.norm(f)))

    x = np.zeros(4)
    for _ in range(20):
        G = np.array([(gap(x + h) - gap(x - h)) / 2e-7 for h in 1e-7 * np.eye(4)])
        x = -S @ G * (gap(x) - G @ x) / (G @ S @ G)
    assert abs(gap(x)) < 1e-12
    ml = float(x @ np.linalg.solve(S, x))
    np.testing.assert_allclose(e2, ml, rtol=2e-3)
    # the plain angle (and any isotropic weighting) is another number for this pair
    assert abs(_pair_squared_errors(pose, o1, d1, o2, d2)[0] / ml - 1) > 0.05


def test_isotropic_covariances_are_the_ray_scales(rng):
    o1, d1, o2, d2, gt, _ = surround_problem(rng, 300, outliers=0.3, noise_px=1.0)
    k1, k2 = rng.uniform(0.3, 3.0, 300), rng.uniform(0.3, 3.0, 300)
    c1, c2 = k1[:, None, None] ** 2 * np.eye(3), k2[:, None, None] ** 2 * np.eye(3)
    pose = Pose(so3_exp([0.01, 0.0, -0.01]) @ gt.R, gt.t * 1.1)
    e_k = _pair_squared_errors(pose, o1, d1, o2, d2, k1, k2)
    np.testing.assert_allclose(_pair_squared_errors(pose, o1, d1, o2, d2, c1=c1, c2=c2), e_k, rtol=1e-12)
    np.testing.assert_allclose(_native_residuals(o1, d1, o2, d2, pose, c1=c1, c2=c2),
                               _native_residuals(o1, d1, o2, d2, pose, k1, k2), rtol=1e-12)
    opt = RelativePoseOptions(max_error_rad=3 / F_PX, seed=2)
    a = estimate_relative_pose(o1, d1, o2, d2, opt, ray_scales1=k1, ray_scales2=k2)
    b = estimate_relative_pose(o1, d1, o2, d2, opt, ray_covariances1=c1, ray_covariances2=c2)
    assert a.success and b.success
    np.testing.assert_array_equal(a.inliers, b.inliers)
    np.testing.assert_allclose(b.pose.R, a.pose.R, atol=1e-10)
    np.testing.assert_allclose(b.pose.t, a.pose.t, atol=1e-10)
    assert a.iterations == b.iterations and a.scale_observable == b.scale_observable


def test_absent_covariances_are_the_plain_estimator_bit_for_bit(rng):
    o1, d1, o2, d2, _, _ = surround_problem(rng, 300, outliers=0.3, noise_px=1.0, cross=20)
    opt = RelativePoseOptions(max_error_rad=2 / F_PX, seed=4)
    a = estimate_relative_pose(o1, d1, o2, d2, opt)
    b = estimate_relative_pose(o1, d1, o2, d2, opt, ray_covariances1=None, ray_covariances2=None)
    inl = np.zeros(300, dtype=bool)
    n = _core.estimate_relative_pose(o1, d1, o2, d2, opt.max_error_rad, opt.max_iterations, opt.min_iterations,
                                     opt.success_prob, opt.seed, opt.refine_iterations, opt.lo_iterations,
                                     opt.minimal_pairs, inl, np.empty(0), np.empty(0), True, 0, NONE, NONE)
    assert a.success
    for r in (b,):
        np.testing.assert_array_equal(r.pose.R, a.pose.R)
        np.testing.assert_array_equal(r.pose.t, a.pose.t)
        np.testing.assert_array_equal(r.inliers, a.inliers)
        assert (r.scale_sigma, r.scale_shift, r.iterations) == (a.scale_sigma, a.scale_shift, a.iterations)
    np.testing.assert_array_equal(np.reshape(n["pose"]["R"], (3, 3)), a.pose.R)
    np.testing.assert_array_equal(inl, a.inliers)
    # the native errors without covariances: the plain angle (the NumPy reference of today's;
    # the residual of a pair behind a camera is finite, its squared error kBehind)
    e2 = _pair_squared_errors(a.pose, o1, d1, o2, d2)
    front = np.isfinite(e2)
    np.testing.assert_allclose(_native_residuals(o1, d1, o2, d2, a.pose)[front] ** 2, e2[front], rtol=1e-9)


@pytest.mark.parametrize("where", ["all", "final", "refinement"])
def test_noise_free_exact_with_random_anisotropic_covariances(rng, where):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 400, outliers=0.3)
    c1, c2 = random_covariances(rng, 400), random_covariances(rng, 400, d2)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-5, seed=1), ray_covariances1=c1,
                               ray_covariances2=c2, ray_scales_in=where)
    assert r.success and r.scale_observable and r.scale_refused_by == ()
    np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-8)
    np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8)
    np.testing.assert_array_equal(r.inliers, inl)


def test_final_stage_covariances_search_on_the_plain_angle(rng):
    # ray_scales_in="final": RANSAC's model is the plain estimator's (same samples, same count),
    # the reported inliers are those of the Sampson error at the final pose
    o1, d1, o2, d2, _, _ = surround_problem(rng, 300, outliers=0.3, noise_px=1.0)
    c1, c2 = random_covariances(rng, 300, d1), random_covariances(rng, 300, d2)
    opt = RelativePoseOptions(max_error_rad=3 / F_PX, seed=5)
    plain = estimate_relative_pose(o1, d1, o2, d2, opt)
    r = estimate_relative_pose(o1, d1, o2, d2, opt, ray_covariances1=c1, ray_covariances2=c2, ray_scales_in="final")
    ref = estimate_relative_pose(o1, d1, o2, d2, opt, ray_covariances1=c1, ray_covariances2=c2, ray_scales_in="refinement")
    assert plain.success and r.success and r.iterations == plain.iterations == ref.iterations
    assert r.ransac_stats["models"] == plain.ransac_stats["models"]
    e2 = _pair_squared_errors(r.pose, o1, d1, o2, d2, c1=c1, c2=c2)
    np.testing.assert_array_equal(r.inliers, e2 < opt.max_error_rad**2)
    assert np.abs(r.pose.t - plain.pose.t).max() > 1e-4  # the covariances weigh in the fit
    np.testing.assert_array_equal(ref.inliers, _pair_squared_errors(ref.pose, o1, d1, o2, d2) < opt.max_error_rad**2)


def _pinhole_rig_pairs(rng, cam, n=3000, noise_px=1.0):
    """Pairs of pixel-noisy rays of the surround rig's cameras (PinholeBrown, f = 800) at the truth
    and the truth, with their direction covariances from ray_covariances (rig frame)."""
    o1, d1, o2, d2, gt, _ = surround_problem(rng, n)
    k = np.repeat(np.arange(4), -(-n // 4))[:n]
    out = []
    for o, d in ((o1, d1), (o2, d2)):
        dc = np.einsum("nji,nj->ni", RIG_FROM_CAM[k], d)  # the camera frame
        px = cam.project(dc)[0] + rng.normal(0, noise_px, (n, 2))
        rays, ok = cam.rays(px)
        assert ok.all()
        dn = rays.directions / np.linalg.norm(rays.directions, axis=1, keepdims=True)
        C = ray_covariances(cam, dn, pixel_sigma=noise_px)
        out += [CENTRES[k], np.einsum("nij,nj->ni", RIG_FROM_CAM[k], dn),
                RIG_FROM_CAM[k] @ C @ RIG_FROM_CAM[k].transpose(0, 2, 1)]
    assert np.allclose(o1, out[0]) and np.allclose(o2, out[3])
    return out, gt


def test_pixel_noise_gives_unit_sampson_errors():
    # 1 px image noise through the pinholes: the Sampson error in units of 1 / f is a unit normal
    # at the truth (E[e^2] f^2 = 1), where the plain angle undercounts the off-axis pixels
    rng = np.random.default_rng(11)
    cam = PinholeBrown(1280, 960, F_PX, F_PX, 639.5, 479.5)
    (o1, d1, c1, o2, d2, c2), gt = _pinhole_rig_pairs(rng, cam)
    e2 = _pair_squared_errors(gt, o1, d1, o2, d2, c1=c1, c2=c2) * F_PX**2
    plain = _pair_squared_errors(gt, o1, d1, o2, d2) * F_PX**2  # 0.74: off-axis pixels are smaller angles
    assert abs(e2.mean() - 1.0) < 0.08 and abs(np.median(e2) - 0.455) < 0.05  # chi-square(1): mean 1, median 0.455
    assert plain.mean() < 0.85


def test_ray_covariances_of_a_pinhole_by_hand():
    cam = PinholeBrown(1280, 960, 800.0, 800.0, 639.5, 479.5)
    d = np.array([[0.0, 0.0, 1.0], [0.6, 0.0, 1.0], [0.3, -0.4, 1.0]])
    C = ray_covariances(cam, d, pixel_rad=1 / 800.0)
    # the default reference: 1 / f from the angle of the axis pixel's neighbours (focal_on_axis)
    np.testing.assert_allclose(ray_covariances(cam, d), C, rtol=1e-6)
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    np.testing.assert_allclose(C[0], np.diag([1.0, 1.0, 0.0]), atol=1e-9)
    for i in (1, 2):
        cos = u[i, 2]
        radial = np.cross(np.cross(u[i], [0, 0, 1.0]), u[i])
        radial /= np.linalg.norm(radial)
        tangential = np.cross(u[i], radial)
        np.testing.assert_allclose(radial @ C[i] @ radial, cos**4, rtol=1e-7)  # cos^2(theta) / f radially
        np.testing.assert_allclose(tangential @ C[i] @ tangential, cos**2, rtol=1e-7)  # cos(theta) / f across
        np.testing.assert_allclose(radial @ C[i] @ tangential, 0.0, atol=1e-9)
        np.testing.assert_allclose(C[i] @ u[i], 0.0, atol=1e-9)
    # one home: the same from the Jacobians, scaled by the noise and the reference angle
    J = cam.project(u, return_jacobian=True)[2]
    np.testing.assert_allclose(ray_covariances_from_jacobians(J, d, pixel_rad=1 / 1600.0, pixel_sigma=2.0), 16 * C, rtol=1e-12)


def test_bad_covariances_raise_naming_the_argument(rng):
    o1, d1, o2, d2, _, _ = surround_problem(rng, 40)
    good = random_covariances(rng, 40)
    with pytest.raises(ValueError, match=r"estimate_relative_pose: ray_covariances1 must have shape \(40,3,3\), got \(40,3\)"):
        estimate_relative_pose(o1, d1, o2, d2, ray_covariances1=np.ones((40, 3)))
    with pytest.raises(ValueError, match=r"estimate_relative_pose: ray_covariances2 must have shape \(40,3,3\), got \(39,3,3\)"):
        estimate_relative_pose(o1, d1, o2, d2, ray_covariances2=good[:39])
    bad = good.copy()
    bad[3, 0, 1] += 1.0
    with pytest.raises(ValueError, match="estimate_relative_pose: ray_covariances2 must be symmetric, got an asymmetric matrix at row 3"):
        estimate_relative_pose(o1, d1, o2, d2, ray_covariances2=bad)
    along = d1[:, :, None] * d1[:, None, :]  # variance along the ray only: nothing across it
    with pytest.raises(ValueError, match="estimate_relative_pose: ray_covariances1 must be positive across each ray.* at row 0"):
        estimate_relative_pose(o1, d1, o2, d2, ray_covariances1=along)
    nan = good.copy()
    nan[5, 2, 2] = np.nan
    with pytest.raises(ValueError, match="estimate_relative_pose: ray_covariances1 must be finite"):
        estimate_relative_pose(o1, d1, o2, d2, ray_covariances1=nan)
    with pytest.raises(ValueError, match="estimate_relative_pose: give ray_scales1/2 or ray_covariances1/2, not both"):
        estimate_relative_pose(o1, d1, o2, d2, ray_scales1=np.ones(40), ray_covariances2=good)
    with pytest.raises(ValueError, match=r"ray_covariances_from_jacobians: dpixel_dpoint must have shape \(40,2,3\)"):
        ray_covariances_from_jacobians(np.zeros((40, 3, 3)), d1, pixel_rad=1e-3)
    with pytest.raises(ValueError, match="ray_covariances_from_jacobians: dpixel_dpoint must be invertible across its ray"):
        ray_covariances_from_jacobians(np.zeros((40, 2, 3)), d1, pixel_rad=1e-3)
    with pytest.raises(ValueError, match="ray_covariances_from_jacobians: pixel_rad must be"):
        ray_covariances_from_jacobians(np.ones((40, 2, 3)), d1, pixel_rad=0.0)
    cam = PinholeBrown(1280, 960, 800.0, 800.0, 639.5, 479.5)
    with pytest.raises(ValueError, match="ray_covariances: the camera does not project the ray at row 1"):
        ray_covariances(cam, np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]))


def test_scale_refused_by_names_the_refusing_tests(rng):
    # a pure translation of a rig whose cameras each match with themselves: the scale is seen
    # through the rotation only, which is none: its sigma refuses it
    o1, d1, o2, d2, gt, _ = surround_problem(rng, 400, noise_px=1.0, rot_deg=0.5)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX))
    assert r.success and not r.scale_observable
    assert "sigma" in r.scale_refused_by and r.scale_sigma > RelativePoseOptions().max_scale_sigma
    ok = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX, max_scale_sigma=1e9))
    assert ok.scale_observable and ok.scale_refused_by == ()
    assert float(np.rad2deg(rotation_angle(ok.pose.R @ gt.R.T))) < 0.1
