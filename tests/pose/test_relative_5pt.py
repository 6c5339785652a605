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


def test_5pt_any_array_like_gives_the_same_poses(rng):
    # the float64 (5, 3) fast path and as_float_array's coercions agree; each pose owns its arrays
    y1, y2, R, _ = _central_sample(rng, "random", "fov77")
    ref = relpose_5pt(y1, y2)
    assert len(ref) >= 1
    wide = np.zeros((5, 6))
    wide[:, ::2] = y2
    for a, b in ((y1.tolist(), y2.tolist()), (y1, wide[:, ::2]), (3.0 * y1, y2)):
        got = relpose_5pt(a, b)
        assert len(got) == len(ref)
        for p, q in zip(got, ref):
            np.testing.assert_allclose(p.R, q.R, atol=1e-12)
            np.testing.assert_allclose(p.t, q.t, atol=1e-12)
    for p in ref:
        assert p.R.shape == (3, 3) and p.t.shape == (3,) and p.R.flags.c_contiguous and p.R.base is None
    with pytest.raises(ValueError, match=r"relpose_5pt: bearings2 must be finite, got NaN or inf at row 2"):
        bad = y2.copy()
        bad[2, 1] = np.inf
        relpose_5pt(y1, bad)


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


# A reference of the 5-point solver's maths in NumPy (the null space by SVD, the ten cubic
# constraints by explicit polynomial products, the action matrix's eigenvalues by LAPACK and
# each root's essential decomposed by SVD): independent numerics, the same real solutions.
_EXPS = [(a, b, d - a - b) for d in range(4) for a in range(d, -1, -1) for b in range(d - a, -1, -1)]
_IDX = {e: i for i, e in enumerate(_EXPS)}


def _pmul(p, q):
    r = np.zeros(20)
    for i in np.flatnonzero(p):
        for j in np.flatnonzero(q):
            r[_IDX[tuple(np.add(_EXPS[i], _EXPS[j]))]] += p[i] * q[j]
    return r


def _reference_5pt_pose_counts(y1, y2, far=1000.0):
    """(sure, marginal): roots whose pose has all five points in front, and those where only
    points farther than ``far`` baselines decide it (their depth's sign is ill-conditioned)."""
    A = np.array([np.outer(b, a).ravel() for a, b in zip(y1, y2)])  # y2^T E y1, E row-major
    N = np.linalg.svd(A)[2][5:]  # E = x N0 + y N1 + z N2 + N3
    E = [np.zeros(20) for _ in range(9)]
    for e in range(9):
        E[e][[1, 2, 3, 0]] = N[:, e]
    at = lambda r, c: E[3 * r + c]  # noqa: E731
    EEt = [[sum(_pmul(at(r, k), at(c, k)) for k in range(3)) for c in range(3)] for r in range(3)]
    tr = EEt[0][0] + EEt[1][1] + EEt[2][2]
    rows = [2 * sum(_pmul(EEt[r][k], at(k, c)) for k in range(3)) - _pmul(tr, at(r, c)) for r in range(3) for c in range(3)]
    rows.append(sum(s * _pmul(at(0, c0), _pmul(at(1, c1), at(2, c2)))
                    for (c0, c1, c2), s in [((0, 1, 2), 1), ((1, 2, 0), 1), ((2, 0, 1), 1), ((0, 2, 1), -1), ((1, 0, 2), -1), ((2, 1, 0), -1)]))
    M = np.array(rows)
    G = -np.linalg.solve(M[:, 10:], M[:, :10])
    act = np.zeros((10, 10))
    act[0, 1] = act[1, 4] = act[2, 5] = act[3, 6] = 1.0
    act[4:] = G[:6]
    lam, vec = np.linalg.eig(act)
    sure = marginal = 0
    for k in np.flatnonzero(np.abs(lam.imag) <= 1e-8 * (1 + np.abs(lam.real))):
        b = vec[:, k].real / vec[0, k].real
        Ek = (b[1] * N[0] + b[2] * N[1] + b[3] * N[2] + N[3]).reshape(3, 3)
        U, _, Vt = np.linalg.svd(Ek)
        U, Vt = U * np.linalg.det(U), Vt * np.linalg.det(Vt)
        W = np.array([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]])
        kinds = set()
        for R in (U @ W @ Vt, U @ W.T @ Vt):
            for t in (U[:, 2], -U[:, 2]):
                # depths s, u with s R y1 + t = u y2 (least squares)
                d = np.array([np.linalg.lstsq(np.column_stack([R @ a, -b2]), -t, rcond=None)[0] for a, b2 in zip(y1, y2)])
                near = np.abs(d).max(axis=1) <= far
                if (d[near] > 0).all():
                    kinds.add("sure" if near.all() else "marginal")
        sure += "sure" in kinds
        marginal += kinds == {"marginal"}
    return sure, marginal


@pytest.mark.parametrize("case", ["generic", "near-planar", "small-baseline", "forward", "sideways", "planar"])
def test_5pt_as_many_real_solutions_as_the_reference(case):
    # near-degenerate samples where the solutions are still isolated: the C++ root finding
    # (characteristic polynomial, Sturm chain, bracketed Newton) keeps every real root that the
    # eigenvalues of the action matrix give, and the cheirality test keeps the same ones
    rng = np.random.default_rng(["generic", "near-planar", "small-baseline", "forward", "sideways", "planar"].index(case))
    agree, n = 0, 60
    for _ in range(n):
        R = so3_exp(_unit(rng.normal(size=3)) * rng.uniform(0.0, 0.5))
        t = {"forward": [0.0, 0.0, 1.0], "sideways": [1.0, 0.0, 0.0]}.get(case, _unit(rng.normal(size=3)))
        t = np.asarray(t) * (0.05 if case == "small-baseline" else 1.0)
        X = np.column_stack([rng.uniform(-2, 2, (5, 2)), 5.0 + rng.normal(size=5)])
        if case in ("near-planar", "planar"):
            X[:, 2] = 5.0 + (1e-6 if case == "near-planar" else 0.0) * rng.normal(size=5)
        y1, y2 = _unit(X), _unit(X @ R.T + t)
        poses = relpose_5pt(y1, y2)
        sure, marginal = _reference_5pt_pose_counts(y1, y2)
        agree += sure <= len(poses) <= sure + marginal
        # and the true motion is among them
        assert min(rotation_angle(p.R @ R.T) for p in poses) < 1e-6
    # exactly planar scenes: 1 sample in 60 has 5 real roots (and a complex pair) within 0.2 of
    # each other, whose count from the characteristic polynomial changes with 1e-14 changes of
    # the input (4, 5 or 6 poses; the solver before the issue-14 kernels alike)
    assert agree >= n - (1 if case == "planar" else 0), f"{n - agree} of {n} samples with another number of solutions"
