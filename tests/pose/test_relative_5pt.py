"""Central 5-point solver and the 5 + 1 sampler of generalized relative pose on a surround rig."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import hat, rotation_angle, so3_exp
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose, gen_relpose_17pt, relpose_5pt

from raycam.sim.two_view import relpose_problem
from rig_problems import F_PX, surround_problem


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _central_sample(rng, motion, view):
    R = so3_exp(_unit(rng.normal(size=3)) * rng.uniform(0.0, 1.5))
    t = {"random": _unit(rng.normal(size=3)), "forward": [0.0, 0.0, 1.0],
         "sideways": [1.0, 0.0, 0.0]}[motion] + (0.0 if motion == "random" else 1e-3 * rng.normal(size=3))
    t = _unit(np.asarray(t, dtype=float))
    if view == "sphere":  # every direction, behind the image plane too
        y1 = _unit(rng.normal(size=(5, 3)))
    else:  # a 77 deg camera looking along z
        y1 = _unit(np.column_stack([rng.uniform(-0.8, 0.8, (5, 2)), np.ones(5)]))
    X = rng.uniform(1.0, 10.0, (5, 1)) * y1
    return y1, _unit(X @ R.T + t), R, t


@pytest.mark.parametrize("view", ["sphere", "fov77"])
@pytest.mark.parametrize("motion", ["random", "forward", "sideways"])
def test_5pt_exact_on_noise_free_samples(rng, motion, view):
    worst = 0.0
    for _ in range(100):
        y1, y2, R, t = _central_sample(rng, motion, view)
        poses = relpose_5pt(y1, y2)
        assert 1 <= len(poses) <= 10
        for p in poses:
            assert np.all(np.isfinite(p.R)) and np.all(np.isfinite(p.t))
            np.testing.assert_allclose(p.R @ p.R.T, np.eye(3), atol=1e-8)
            assert abs(np.linalg.norm(p.t) - 1.0) < 1e-9
        worst = max(worst, min(np.abs(p.R - R).max() + np.abs(p.t - t).max() for p in poses))
    assert worst < 1e-8


def test_5pt_candidates_satisfy_the_epipolar_constraint(rng):
    y1, y2, _, _ = _central_sample(rng, "random", "sphere")
    for p in relpose_5pt(y1, y2):
        E = hat(p.t) @ p.R
        assert np.abs(np.einsum("ni,ij,nj->n", y2, E, y1)).max() < 1e-9


def test_5pt_degenerate_samples_give_no_nan(rng):
    y1 = _unit(rng.normal(size=(5, 3)))
    cases = [(y1, y1.copy()),  # no motion
             (np.repeat(y1[:1], 5, axis=0), np.repeat(y1[1:2], 5, axis=0)),  # one direction
             (y1, _unit(rng.normal(size=(5, 3))))]  # random pairs
    for a, b in cases:
        for p in relpose_5pt(a, b):
            assert np.all(np.isfinite(p.R)) and np.all(np.isfinite(p.t))


def test_5pt_bad_input():
    y = np.eye(3)[[0, 1, 2, 0, 1]] + 0.1
    with pytest.raises(ValueError, match=r"relpose_5pt: bearings1 must have shape \(5, ?3\)"):
        relpose_5pt(y[:4], y)
    with pytest.raises(ValueError, match="relpose_5pt: bearings2 must be non-zero"):
        relpose_5pt(y, np.vstack([y[:4], np.zeros(3)]))
    with pytest.raises(ValueError, match="relpose_5pt: bearings1"):
        relpose_5pt(np.full((5, 3), np.nan), y)


def _errors(r, gt):
    return float(np.rad2deg(rotation_angle(r.pose.R @ gt.R.T))), abs(np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t) - 1)


def test_rig_noise_free_exact_with_metric_scale(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 400, outliers=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-5, seed=1))
    assert r.success and r.scale_observable and r.degeneracy == "locally-central"
    np.testing.assert_allclose(r.pose.R, gt.R, atol=1e-8)
    np.testing.assert_allclose(r.pose.t, gt.t, atol=1e-8)
    np.testing.assert_array_equal(r.inliers, inl)
    # the 5 + 1 sampler: ~log(1e-3) / log(1 - 0.7^6) = 55 samples, where 17 + 1 pairs need ~4e3
    assert r.iterations < 300


@pytest.mark.parametrize("outliers", [0.5, 0.7])
def test_rig_noisy_high_outlier_ratio(outliers):
    # a motion whose metric scale the data fix to ~0.5 % (30 deg, points 2-10 m; the inliers
    # alone give 0.02-0.5 %): 2 % leaves room for the noise, not for a wrong scale
    rng = np.random.default_rng(20261220)
    for _ in range(2):
        o1, d1, o2, d2, gt, inl = surround_problem(rng, 1000, outliers=outliers, noise_px=1.0, rot_deg=30.0, depth=(2, 10))
        r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX, seed=2))
        assert r.success and r.scale_observable
        e_rot, e_scale = _errors(r, gt)
        assert e_rot < 0.1 and e_scale < 0.02
        assert (r.inliers & inl).sum() >= 0.95 * inl.sum() and (r.inliers & ~inl).sum() <= 0.02 * inl.sum()


def test_rig_with_a_few_matches_across_cameras(rng):
    # 1 % of the matches change camera: not locally central any more, still the 5 + 1 sampler
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 1000, outliers=0.7, noise_px=1.0, rot_deg=30.0, depth=(2, 10), cross=10)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX, seed=4))
    assert r.success and r.degeneracy == "none"
    e_rot, e_scale = _errors(r, gt)
    assert e_rot < 0.1 and e_scale < 0.02


def test_rig_one_camera_has_no_scale(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 300, cameras=(2,), outliers=0.3, noise_px=1.0)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX, seed=5))
    assert r.success and not r.scale_observable and r.degeneracy == "central"
    assert _errors(r, gt)[0] < 0.2


def test_rig_pure_translation_has_no_scale(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 300, outliers=0.2, rot_deg=0.0)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-5, seed=6))
    assert r.success and not r.scale_observable
    assert _errors(r, gt)[0] < 1e-6
    cos = r.pose.t @ gt.t / np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t)
    assert cos > 1 - 1e-9


def test_all_outlier_pairs_are_not_a_success_at_the_default_cap():
    # every match of the surround rig wrong: over the default 100000 samples a random pose
    # gathers 22-25 chance inliers, which the estimator returned as a success before the
    # significance test
    o1, d1, o2, d2, _, _ = surround_problem(np.random.default_rng(0), 1000, outliers=1.0)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=4e-3))
    assert not r.success and r.pose is None and not r.inliers.any()


def test_significance_keeps_true_poses_and_scales_with_chance():
    from raycam.pose.relative import _chance_pair_probability

    rng = np.random.default_rng(4)
    p = relpose_problem(rng, 300, "rig", noise_rad=1e-4, outlier_ratio=0.5)
    r = estimate_relative_pose(*p[:4], RelativePoseOptions(max_error_rad=1e-3))
    assert r.success and 6 < r.min_inliers < 0.25 * r.inliers.sum()
    # a looser threshold makes chance inliers likelier
    lo = _chance_pair_probability(r.pose, *p[:4], 1e-3)
    hi = _chance_pair_probability(r.pose, *p[:4], 3e-2)
    assert 0 < lo < hi <= 1


def test_row_groups_match_numpy_unique(rng):
    from raycam.pose.relative import _row_groups

    centres = rng.normal(size=(5, 3))
    centres[0] = 0.0
    centres[1, 0] = -0.0  # equal to 0.0, as np.unique compares
    for a in (np.hstack([centres[rng.integers(0, 5, 500)], centres[rng.integers(0, 5, 500)]]),
              rng.normal(size=(300, 6)), np.zeros((4, 6))):
        expected = np.unique(a, axis=0, return_inverse=True)[1].ravel()
        np.testing.assert_array_equal(_row_groups(a), expected)


def test_estimator_reports_where_its_time_went(rng):
    o1, d1, o2, d2, gt, inl = surround_problem(rng, 400, outliers=0.5, noise_px=1.0)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=3 / F_PX, seed=3))
    assert r.success
    s = r.ransac_stats
    assert set(s) == {"refinements", "models", "solve_s", "score_s", "lo_s", "final_s", "significance_s", "termination_ratio"}
    assert 0.0 < s["termination_ratio"] <= 1.0
    assert 1 <= s["refinements"] <= r.iterations and s["models"] >= 1
    assert all(s[k] >= 0 for k in ("solve_s", "score_s", "lo_s", "final_s", "significance_s"))
    assert s["solve_s"] > 0 and s["score_s"] > 0
    # the linear solver runs no RANSAC
    assert gen_relpose_17pt(o1[inl][:40], d1[inl][:40], o2[inl][:40], d2[inl][:40]).ransac_stats == {}
