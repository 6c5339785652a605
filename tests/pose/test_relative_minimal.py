"""Near-minimal generalized relative pose (gen_relpose_minimal) and the estimator sampling it."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from raycam.geometry import Pose, rotation_angle, so3_exp
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose, gec_residuals, gen_relpose_minimal
from raycam.sim.two_view import relpose_problem


def _turned(R, rng, deg):
    ax = rng.normal(size=3)
    return so3_exp(ax * np.deg2rad(deg) / np.linalg.norm(ax)) @ R


def _at_truth(r, gt, tol=1e-9):
    return r.success and rotation_angle(r.pose.R @ gt.R.T) < tol and np.linalg.norm(r.pose.t - gt.t) < tol


@pytest.mark.parametrize("kind", ["generic", "rig"])
def test_minimal_six_pairs_exact_solutions(rng, kind):
    # Six pairs (the minimal problem, up to 64 solutions): from a start 1 deg off, most runs
    # reach the true pose (measured ~0.87); the rest stop at another exact solution (all six
    # GECs vanish) or at a local minimum of the cost, which RANSAC's probe pair rejects.
    hits = exact = 0
    for _ in range(30):
        o1, d1, o2, d2, gt, *_ = relpose_problem(rng, 6, kind)
        r = gen_relpose_minimal(o1, d1, o2, d2, _turned(gt.R, rng, 1.0))
        hits += _at_truth(r, gt)
        exact += r.success and np.abs(gec_residuals(r.pose, o1, d1, o2, d2)).max() < 1e-10
    assert hits >= 21 and exact >= hits


@pytest.mark.parametrize("kind", ["generic", "rig"])
def test_minimal_eight_pairs_recovers_truth(rng, kind):
    # Eight pairs over-determine the pose: the zero-cost solution is the true one.
    hits = 0
    for _ in range(20):
        o1, d1, o2, d2, gt, *_ = relpose_problem(rng, 8, kind)
        r = gen_relpose_minimal(o1, d1, o2, d2, _turned(gt.R, rng, 1.0))
        hits += _at_truth(r, gt)
    assert hits >= 19


def test_minimal_identity_start_small_rotation(rng):
    o1, d1, o2, d2, gt, *_ = relpose_problem(rng, 10, "generic", max_angle=0.05)
    r = gen_relpose_minimal(o1, d1, o2, d2)
    assert _at_truth(r, gt)


def test_minimal_noisy_error_scales_with_noise(rng):
    # Started at the truth, the error of the 8-pair solution grows linearly with the noise.
    med = {}
    for noise in (1e-4, 1e-3):
        e = []
        for _ in range(40):
            o1, d1, o2, d2, gt, *_ = relpose_problem(rng, 8, "generic", noise_rad=noise)
            r = gen_relpose_minimal(o1, d1, o2, d2, gt.R)
            e.append(rotation_angle(r.pose.R @ gt.R.T) if r.success else np.inf)
        med[noise] = np.median(e)
    assert med[1e-3] < np.deg2rad(1.0)
    assert 4.0 < med[1e-3] / med[1e-4] < 25.0


def test_minimal_frame_invariance(rng):
    # Moving the frames of both cameras changes the pose by the same conjugation.
    o1, d1, o2, d2, gt, *_ = relpose_problem(rng, 8, "generic")
    a, b = Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3)), Pose(so3_exp(rng.normal(size=3)), rng.normal(size=3))
    r = gen_relpose_minimal(a.apply(o1), d1 @ a.R.T, b.apply(o2), d2 @ b.R.T, b.R @ gt.R @ a.R.T)
    R_exp = b.R @ gt.R @ a.R.T
    t_exp = b.R @ gt.t + b.t - R_exp @ a.t
    assert rotation_angle(r.pose.R @ R_exp.T) < 1e-9 and np.linalg.norm(r.pose.t - t_exp) < 1e-8


@pytest.mark.parametrize("kind", ["generic", "rig"])
def test_estimator_any_rotation_with_outliers(rng, kind):
    # Rotations uniform on SO(3): the cube-group starts reach them; far fewer samples than 17-pt.
    o1, d1, o2, d2, gt, _, inl = relpose_problem(rng, 300, kind, noise_rad=2e-4, outlier_ratio=0.3)
    Q = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    o2, d2 = o2 @ Q.T, d2 @ Q.T
    gt = Pose(Q @ gt.R, Q @ gt.t)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3, seed=1))
    assert r.success and r.degeneracy == "none" and r.scale_observable
    assert rotation_angle(r.pose.R @ gt.R.T) < np.deg2rad(0.1) and np.linalg.norm(r.pose.t - gt.t) < 0.02
    assert (r.inliers & inl).sum() >= 0.95 * inl.sum()
    assert r.iterations < 1000


def test_samplers_agree_and_minimal_needs_fewer_samples(rng):
    o1, d1, o2, d2, gt, _, inl = relpose_problem(rng, 300, "rig", noise_rad=2e-4, outlier_ratio=0.3)
    res = {s: estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3, sampler=s)) for s in ("minimal", "17pt")}
    for r in res.values():
        assert r.success and rotation_angle(r.pose.R @ gt.R.T) < np.deg2rad(0.1)
    assert res["minimal"].iterations * 10 < res["17pt"].iterations


def test_minimal_bad_input(rng):
    o1, d1, o2, d2, *_ = relpose_problem(rng, 20, "generic")
    with pytest.raises(ValueError, match="gen_relpose_minimal: needs at least 6 ray pairs, got 5"):
        gen_relpose_minimal(o1[:5], d1[:5], o2[:5], d2[:5])
    with pytest.raises(ValueError, match="gen_relpose_minimal: takes at most 16 ray pairs, got 20"):
        gen_relpose_minimal(o1, d1, o2, d2)
    with pytest.raises(ValueError, match=r"gen_relpose_minimal: rotation0 must have shape \(3,3\)"):
        gen_relpose_minimal(o1[:8], d1[:8], o2[:8], d2[:8], np.eye(4))
    with pytest.raises(ValueError, match="gen_relpose_minimal: max_iterations must be finite and positive"):
        gen_relpose_minimal(o1[:8], d1[:8], o2[:8], d2[:8], max_iterations=0)
    with pytest.raises(ValueError, match="RelativePoseOptions: sampler must be one of 'minimal', '17pt', got 'six'"):
        RelativePoseOptions(sampler="six")
    with pytest.raises(ValueError, match=r"RelativePoseOptions: minimal_pairs must be in \[6, 16\], got 5"):
        RelativePoseOptions(minimal_pairs=5)
    with pytest.raises(ValueError, match="minimal_pairs must be a non-negative integer"):
        RelativePoseOptions(minimal_pairs=6.5)


def test_estimator_sixty_percent_outliers(rng):
    # 6 + 1 pairs: ~4300 samples at 40 % inliers; the 17-pair sampler would need ~1e7.
    o1, d1, o2, d2, gt, _, inl = relpose_problem(rng, 300, "rig", noise_rad=2e-4, outlier_ratio=0.6)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=2e-3))
    assert r.success and rotation_angle(r.pose.R @ gt.R.T) < np.deg2rad(0.2)
    assert (r.inliers & inl).sum() >= 0.95 * inl.sum() and (r.inliers & ~inl).sum() <= 5


def test_confidence_flags_the_17pt_sampler_at_high_outlier_ratios(rng):
    p = relpose_problem(rng, 1000, "rig", noise_rad=1e-3, outlier_ratio=0.6)
    fast = estimate_relative_pose(*p[:4], RelativePoseOptions(max_error_rad=4e-3))
    assert fast.success and fast.confident and fast.iterations < 10000
    slow = estimate_relative_pose(*p[:4], RelativePoseOptions(max_error_rad=4e-3, sampler="17pt", max_iterations=10000))
    # 0.4^18 per sample: the adaptive count is ~1e7, far above a 10000 cap
    assert slow.success and slow.iterations == 10000 and not slow.confident
