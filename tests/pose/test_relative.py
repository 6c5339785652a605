"""Generalized relative pose: 17-point exactness, GEC identity, degeneracies, RANSAC, inputs."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose, hat, plucker_from_rays, rotation_angle
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose, gec_residuals, gen_relpose_17pt
from raycam.sfm._toy import relpose_problem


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
