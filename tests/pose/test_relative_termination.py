"""The estimator's adaptive iteration count on the estimated true inliers
(``RelativePoseOptions.noise_corrected_ratio``) and the final refinement's pair window at a
threshold near the noise level (cpp/include/raycam/ransac.h, cpp/src/relative_pose.cc)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import rotation_angle
from raycam.pose.relative import RelativePoseOptions, _pair_squared_errors, estimate_relative_pose

from rig_problems import F_PX, surround_problem


def _run(problem, thr_px, **kw):
    o1, d1, o2, d2, gt, inl = problem
    return estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=thr_px / F_PX, seed=1, **kw))


def test_termination_ratio_estimates_the_true_inliers_at_a_tight_threshold():
    # 1 px noise, 1 px threshold: a third of the true inliers (50 % of the pairs) fall outside
    # the threshold; the estimate finds the true share, the threshold count does not
    its_new = its_old = 0
    for seed in range(4):
        rng = np.random.default_rng(100 + seed)
        prob = surround_problem(rng, 600, outliers=0.5, noise_px=1.0)
        o1, d1, o2, d2, gt, inl = prob
        inside = float(np.mean(_pair_squared_errors(gt, o1, d1, o2, d2) < (1.0 / F_PX) ** 2))
        assert inside < 0.38  # the premise: the threshold count misses the true inliers
        new, old = _run(prob, 1.0), _run(prob, 1.0, noise_corrected_ratio=False)
        assert new.success and old.success
        w_new, w_old = new.ransac_stats["termination_ratio"], old.ransac_stats["termination_ratio"]
        assert 0.42 < w_new < 0.52, w_new  # the best model's estimate (0.49 at the truth)
        assert abs(w_old - inside) < 0.04, (w_old, inside)
        its_new += new.iterations
        its_old += old.iterations
        for r in (new, old):
            assert np.rad2deg(rotation_angle(r.pose.R @ gt.R.T)) < 0.2
            assert r.confident
    # (w_old / w_new)^6 of the samples: 6388 against 29135 over these four
    assert its_new * 2.5 < its_old, (its_new, its_old)


def test_termination_ratio_at_a_loose_threshold_is_the_inlier_share():
    # 0.5 px noise, 4 px threshold: every true inlier is inside; the chance pairs of the
    # 3-4 tau band are subtracted, so the estimate does not exceed the true share by more
    # than their count's noise
    rng = np.random.default_rng(7)
    prob = surround_problem(rng, 600, outliers=0.4, noise_px=0.5)
    r = _run(prob, 4.0)
    assert r.success
    assert abs(r.ransac_stats["termination_ratio"] - 0.6) < 0.03
    assert r.ransac_stats["termination_ratio"] >= r.inliers.mean() - 0.02


def test_all_outliers_still_end_unsuccessful():
    rng = np.random.default_rng(3)
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 300, outliers=1.0, noise_px=1.0)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1 / F_PX, max_iterations=3000))
    assert not r.success and r.pose is None


def test_noise_corrected_ratio_must_be_a_bool():
    with pytest.raises(TypeError, match="RelativePoseOptions: noise_corrected_ratio must be a bool, got int"):
        RelativePoseOptions(noise_corrected_ratio=1)


def test_refinement_keeps_the_true_inliers_outside_a_tight_threshold():
    # 1 px threshold at 1 px noise: the refinement on the pairs inside the threshold only
    # (kRefineWindowSigmas = 0) gave a median rotation error of 0.119 deg over these 8
    # problems and scale errors up to 42 %; within 4 sigma 0.034 deg and at most 4.4 %
    rot, scale = [], []
    for seed in range(8):
        rng = np.random.default_rng(200 + seed)
        o1, d1, o2, d2, gt, inl = surround_problem(rng, 500, outliers=0.5, noise_px=1.0)
        r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1 / F_PX, seed=1))
        assert r.success
        rot.append(np.rad2deg(rotation_angle(r.pose.R @ gt.R.T)))
        scale.append(abs(np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t) - 1))
        # the reported inliers stay those inside the threshold
        e2 = _pair_squared_errors(r.pose, o1, d1, o2, d2)
        tau2 = (1 / F_PX) ** 2
        assert r.inliers[e2 < 0.999 * tau2].all() and not r.inliers[e2 > 1.001 * tau2].any()
    assert np.median(rot) < 0.06, rot
    assert max(scale) < 0.1, scale
