"""Generalized relative pose: 17-point exactness, GEC identity, degeneracies, RANSAC, inputs."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose, hat, plucker_from_rays, rotation_angle
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose, gec_residuals, gen_relpose_17pt
from raycam.sim.two_view import relpose_problem

from rig_problems import random_covariances


def _err(pose, gt):
    return float(rotation_angle(pose.R @ gt.R.T)), float(np.linalg.norm(pose.t - gt.t))


def _baseline_dir_err(pose, gt, c1, c2):
    b, bg = pose.t + pose.R @ c1 - c2, gt.t + gt.R @ c1 - c2
    return float(np.arccos(np.clip(b @ bg / np.linalg.norm(b) / np.linalg.norm(bg), -1, 1)))


def test_gec_identity_matches_6x6_form(rng):
    o1, d1, o2, d2, pose, X, _ = relpose_problem(rng, 30, "generic")
    G = np.block([[hat(pose.t) @ pose.R, pose.R], [pose.R, np.zeros((3, 3))]])
    L1, L2 = plucker_from_rays(o1, d1), plucker_from_rays(o2, d2)
    full = np.einsum("ni,ij,nj->n", L2, G, L1)
    np.testing.assert_allclose(gec_residuals(pose, o1, d1, o2, d2), full, atol=1e-12)
    assert np.abs(full).max() < 1e-12
    wrong = Pose(pose.R, pose.t + [0.1, 0, 0])
    assert np.abs(gec_residuals(wrong, o1, d1, o2, d2)).max() > 1e-3


@pytest.mark.parametrize("kind", ["generic", "rig"])
def test_17pt_exact_on_noise_free_rays(rng, kind):
    for n in (17, 40):
        o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, n, kind)
        r = gen_relpose_17pt(o1, d1, o2, d2)
        assert r.success and r.degeneracy == "none" and r.scale_observable
        eR, et = _err(r.pose, gt)
        assert eR < 1e-9 and et < 1e-9
        if n >= 18:
            assert r.null_dim == 1 == r.expected_null_dim


def test_17pt_origin_anywhere_on_the_ray(rng):
    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 30, "generic")
    o1s = o1 + rng.uniform(-2, 2, (30, 1)) * d1  # same lines, other points on them
    r = gen_relpose_17pt(o1s, d1 * 3.0, o2, d2)
    assert max(_err(r.pose, gt)) < 1e-9


def test_17pt_noisy_statistics(rng):
    errs = []
    for _ in range(20):
        o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 200, "generic", noise_rad=1e-4)
        r = gen_relpose_17pt(o1, d1, o2, d2)
        assert r.success
        errs.append(_err(r.pose, gt)[0])
    med = np.median(errs)
    assert 1e-6 < med < 2e-3, med  # noise-driven, neither exact nor broken


@pytest.mark.parametrize(
    "kind, degeneracy, null_dim, scale",
    [
        ("central", "central", 10, False),
        ("one-pair", "central", 10, False),
        ("axial", "axial", 2, True),
        ("axial-central", "axial", 4, True),
        ("locally-central", "locally-central", 2, True),
    ],
)
def test_degenerate_geometries_flagged_and_reduced(rng, kind, degeneracy, null_dim, scale):
    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 60, kind)
    r = gen_relpose_17pt(o1, d1, o2, d2)
    assert r.degeneracy == degeneracy
    assert r.null_dim == null_dim == r.expected_null_dim
    assert r.scale_observable is scale
    assert r.success
    if scale:
        assert max(_err(r.pose, gt)) < 1e-8
    else:
        # rotation and baseline direction are right; the centres are one unit apart
        c1, c2 = o1[0], o2[0]
        assert _err(r.pose, gt)[0] < 1e-9
        assert _baseline_dir_err(r.pose, gt, c1, c2) < 1e-9
        assert np.isclose(np.linalg.norm(r.pose.t + r.pose.R @ c1 - c2), 1.0)


def test_locally_central_pure_translation_has_no_scale(rng):
    o1, d1, o2, d2, gt, X, _ = relpose_problem(rng, 60, "locally-central", max_angle=0.0)
    r = gen_relpose_17pt(o1, d1, o2, d2)
    assert r.degeneracy == "locally-central"
    assert not r.scale_observable


@pytest.mark.parametrize("seed", range(12))
def test_locally_central_pure_translation_rotation_and_direction(seed):
    # the rotation fit cannot tell R = I from its twist about t, and t's sign is free: choosing
    # by the fit and one sign returned the twist (180 deg off) as a success for seeds 0 and 7,
    # and no pose for seeds 1-4
    o1, d1, o2, d2, gt, X, _ = relpose_problem(np.random.default_rng(seed), 60, "locally-central", max_angle=0.0)
    r = gen_relpose_17pt(o1, d1, o2, d2)
    assert r.success and not r.scale_observable
    assert _err(r.pose, gt)[0] < 1e-9
    assert r.pose.t @ gt.t / (np.linalg.norm(r.pose.t) * np.linalg.norm(gt.t)) > 1 - 1e-12


def test_locally_central_axial_rig_is_reported_without_pose(rng):
    # a moving 2-camera rig (axial) whose matches all stay inside one camera: no reduction
    # here, so the solver must say so instead of answering
    n = 60
    X = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(4, 10, n)])
    gt = Pose.from_rotvec([0.1, -0.2, 0.05], [0.3, 0.1, -0.2])
    c = np.array([[0.0, 0, 0], [0.4, 0, 0]])[rng.integers(0, 2, n)]
    r = gen_relpose_17pt(c, X - c, c, gt.apply(X) - c)
    assert r.side_nullity == (1, 1)
    assert r.degeneracy == "unobservable" and not r.success and r.pose is None


@pytest.mark.parametrize("kind", ["generic", "rig", "axial-central"])
def test_ransac_with_outliers(rng, kind):
    o1, d1, o2, d2, gt, _, inl = relpose_problem(rng, 300, kind, noise_rad=2e-4, outlier_ratio=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3, seed=3))
    assert r.success and r.scale_observable
    eR, et = _err(r.pose, gt)
    assert eR < np.deg2rad(0.1) and et < 0.02
    assert (r.inliers & inl).sum() >= 0.95 * inl.sum()
    assert (r.inliers & ~inl).sum() <= 5
    assert 0 < r.iterations <= 10000


def test_ransac_noise_free_exact(rng):
    o1, d1, o2, d2, gt, _, inl = relpose_problem(rng, 200, "generic", outlier_ratio=0.2)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-4))
    assert max(_err(r.pose, gt)) < 1e-7
    np.testing.assert_array_equal(r.inliers, inl)


@pytest.mark.parametrize("kind", ["central", "one-pair"])
def test_ransac_central_and_one_camera_pair_terminate_flagged(rng, kind):
    o1, d1, o2, d2, gt, _, inl = relpose_problem(rng, 200, kind, noise_rad=2e-4, outlier_ratio=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3, max_iterations=2000))
    assert r.success and not r.scale_observable and r.degeneracy == "central"
    assert r.iterations <= 2000
    assert _err(r.pose, gt)[0] < np.deg2rad(0.2)
    assert _baseline_dir_err(r.pose, gt, o1[0], o2[0]) < np.deg2rad(2.0)


def test_ransac_pure_outliers_terminates(rng):
    o1, d1, o2, d2, _, _, _ = relpose_problem(rng, 100, "generic", outlier_ratio=1.0)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-5, max_iterations=300))
    assert r.iterations <= 300
    assert not r.success or r.inliers.sum() < 30


def test_bad_input():
    rng = np.random.default_rng(0)
    o1, d1, o2, d2, *_ = relpose_problem(rng, 20, "generic")
    with pytest.raises(ValueError, match="gen_relpose_17pt: needs at least 8 ray pairs, got 5"):
        gen_relpose_17pt(o1[:5], d1[:5], o2[:5], d2[:5])
    with pytest.raises(ValueError, match=r"gen_relpose_17pt: origins1 and directions2 must have the same length"):
        gen_relpose_17pt(o1, d1, o2, d2[:10])
    with pytest.raises(ValueError, match=r"directions1 must have shape \(N,3\), got \(20,2\)"):
        gen_relpose_17pt(o1, d1[:, :2], o2, d2)
    bad = d2.copy()
    bad[4, 1] = np.nan
    with pytest.raises(ValueError, match="estimate_relative_pose: directions2 must be finite, got NaN or inf at row 4"):
        estimate_relative_pose(o1, d1, o2, bad)
    z = d1.copy()
    z[2] = 0
    with pytest.raises(ValueError, match="directions1 must be non-zero.*row 2"):
        estimate_relative_pose(o1, z, o2, d2)
    with pytest.raises(TypeError, match="options must be a RelativePoseOptions"):
        estimate_relative_pose(o1, d1, o2, d2, options={"max_error_rad": 1.0})
    with pytest.raises(ValueError, match="max_error_rad must be finite and positive"):
        RelativePoseOptions(max_error_rad=0.0)
    with pytest.raises(ValueError, match="success_prob must be in"):
        RelativePoseOptions(success_prob=1.0)
    with pytest.raises(ValueError, match="min_iterations must be <= max_iterations"):
        RelativePoseOptions(min_iterations=50, max_iterations=10)


def _central_plane_problem(rng, n=300, noise_rad=2e-4, outlier_ratio=0.2, planar=True):
    """Two central cameras viewing points on one plane (or in a volume): rays from the centres."""
    from raycam.geometry import so3_exp

    gt = Pose(so3_exp([0.05, -0.1, 0.03]), np.array([0.4, -0.1, 0.05]))
    xy = rng.uniform(-3, 3, (n, 2))
    z = 6.0 + 0.3 * xy[:, 0] - 0.2 * xy[:, 1] if planar else rng.uniform(4, 10, n)
    X1 = np.c_[xy, z]
    c1, c2 = np.array([0.2, -0.1, 0.3]), np.array([-0.3, 0.2, 0.1])
    d1 = X1 - c1
    d2 = gt.apply(X1) - c2
    d1 += noise_rad * np.linalg.norm(d1, axis=1, keepdims=True) * rng.normal(size=d1.shape)
    d2 += noise_rad * np.linalg.norm(d2, axis=1, keepdims=True) * rng.normal(size=d2.shape)
    k = int(outlier_ratio * n)
    d2[:k] = np.c_[rng.uniform(-3, 3, (k, 2)), rng.uniform(4, 10, k)] - c2
    return np.broadcast_to(c1, (n, 3)), d1, np.broadcast_to(c2, (n, 3)), d2, gt


@pytest.mark.parametrize("seed", range(4))
def test_ransac_central_planar_scene_is_flagged_not_success(seed):
    """Issue 12: on a planar scene the 8-point essential matrix is arbitrary inside a 3-D
    family; the estimator must not report it as a usable pose."""
    rng = np.random.default_rng(seed)
    o1, d1, o2, d2, gt = _central_plane_problem(rng)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3, max_iterations=2000))
    assert not r.success and not r.confident
    assert r.degeneracy == "planar" and r.pose is None and not r.inliers.any()


def test_ransac_central_volume_scene_is_not_flagged(rng):
    o1, d1, o2, d2, gt = _central_plane_problem(rng, planar=False)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3, max_iterations=2000))
    assert r.success and r.degeneracy == "central"
    assert _err(r.pose, gt)[0] < np.deg2rad(0.2)


def test_ransac_central_pure_rotation_is_flagged(rng):
    o1, d1, o2, d2, gt = _central_plane_problem(rng, planar=False, outlier_ratio=0.1)
    # camera 2 at camera 1's centre: d2 = R d1 (no baseline), noise only
    d2 = d1 @ gt.R.T + 2e-4 * rng.normal(size=d1.shape) * np.linalg.norm(d1, axis=1, keepdims=True)
    r = estimate_relative_pose(o1, d1, o1, d2, RelativePoseOptions(max_error_rad=2e-3, max_iterations=2000))
    assert not r.success and r.degeneracy == "planar"


def test_17pt_batch_matches_single_calls(rng):
    from raycam.pose.relative import gen_relpose_17pt_batch

    probs = [relpose_problem(rng, 40, kind) for kind in ("generic", "rig", "generic", "central", "locally-central")]
    o1, d1, o2, d2 = (np.stack([p[i] for p in probs]) for i in range(4))
    R, t, ok, obs, deg = gen_relpose_17pt_batch(o1, d1, o2, d2)
    assert R.shape == (5, 3, 3) and t.shape == (5, 3) and ok.dtype == bool
    for b, p in enumerate(probs):
        single = gen_relpose_17pt(*p[:4])
        assert ok[b] == single.success and deg[b] == single.degeneracy and obs[b] == single.scale_observable
        if single.success:
            np.testing.assert_allclose(R[b], single.pose.R, atol=1e-12)
            np.testing.assert_allclose(t[b], single.pose.t, atol=1e-12)
        else:
            assert np.isnan(R[b]).all() and np.isnan(t[b]).all()
    for b in (0, 1, 2):  # generic and rig rays: exact
        assert max(_err(Pose(R[b], t[b]), probs[b][4])) < 1e-9
    with pytest.raises(ValueError, match=r"gen_relpose_17pt_batch: origins1 and directions2 must have the same shape"):
        gen_relpose_17pt_batch(o1, d1, o2, d2[:, :30])
    with pytest.raises(ValueError, match=r"gen_relpose_17pt_batch: directions1 must have shape \(N,N,3\)|directions1 must have shape"):
        gen_relpose_17pt_batch(o1, d1[0], o2, d2)
    z = d1.copy()
    z[3, 7] = 0
    with pytest.raises(ValueError, match=r"directions1 must be non-zero, got a zero vector at index \(3, 7\)"):
        gen_relpose_17pt_batch(o1, z, o2, d2)
    with pytest.raises(ValueError, match="needs at least 8 ray pairs per problem, got 5"):
        gen_relpose_17pt_batch(o1[:, :5], d1[:, :5], o2[:, :5], d2[:, :5])


@pytest.mark.parametrize("mode", ["plain", "scaled", "covariances", "covariances1", "covariances2"])
def test_refinement_jacobian_matches_finite_differences(rng, mode):
    from raycam import _core
    from raycam.geometry import so3_exp

    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 50, "rig", noise_rad=1e-3)
    R0, t0 = so3_exp([0.01, -0.02, 0.005]) @ gt.R, gt.t * 0.3 + 0.01
    # per-ray error scales (estimate_relative_pose's ray_scales1/2), direction covariances
    # (ray_covariances1/2, on both sides or one), or none
    k1, k2 = (rng.uniform(0.3, 3.0, 50), rng.uniform(0.3, 3.0, 50)) if mode == "scaled" else (np.empty(0), np.empty(0))
    none = np.empty((0, 3, 3))
    c1 = random_covariances(rng, 50) if mode in ("covariances", "covariances1") else none
    c2 = random_covariances(rng, 50, d2) if mode in ("covariances", "covariances2") else none

    def residuals(R, t):
        r, J = np.empty(50), np.empty((50, 6))
        _core._relpose_residual_jacobian(o1, d1, o2, d2, np.ascontiguousarray(R), t, r, J, k1, k2, c1, c2)
        return r, J

    r, J = residuals(R0, t0)
    h = 1e-6
    for k in range(6):
        dx = np.zeros(6)
        dx[k] = h
        fd = (residuals(so3_exp(dx[:3]) @ R0, t0 + dx[3:])[0] - residuals(so3_exp(-dx[:3]) @ R0, t0 - dx[3:])[0]) / (2 * h)
        np.testing.assert_allclose(J[:, k], fd, rtol=1e-5, atol=1e-7 * np.abs(J).max())
    assert np.abs(r).max() > 0 and np.abs(J).max() > 0
    if mode.startswith("covariances"):  # the covariances change the residuals (the test sees them)
        c1, c2 = none, none
        plain = residuals(R0, t0)[0]
        assert np.abs(r - plain).max() > 1e-3 * np.abs(plain).max()


def test_ransac_locally_central_pure_translation(rng):
    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 200, "locally-central", max_angle=0.0, outlier_ratio=0.2)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-4, max_iterations=20000))
    assert r.success and r.degeneracy == "locally-central" and not r.scale_observable
    assert _err(r.pose, gt)[0] < 1e-6
