"""The metric scale's standard deviation of estimate_relative_pose, and scale_observable from it."""

from __future__ import annotations

import numpy as np
import pytest

from raycam import _core
from raycam.geometry import Pose
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose
from raycam.sim.two_view import relpose_problem


def _scale_sigma_reference(o1, d1, o2, d2, pose: Pose, k1=None, k2=None) -> float:
    """NumPy reference of the native relpose_scale_sigma: the Gauss-Newton covariance
    s^2 (J^T J)^-1 of the refinement's residuals in the frame of the pairs' origins (centroid,
    RMS distance), s^2 = |r|^2 / (n - 6), projected on the direction of t there, over |t|."""
    o1, d1, o2, d2 = (np.ascontiguousarray(a) for a in (o1, d1, o2, d2))
    n = len(o1)
    if n <= 6:
        return float("inf")
    O = np.vstack([o1, o2])
    c = O.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((O - c) ** 2, axis=1))))
    if not s > 1e-9 * (1.0 + np.linalg.norm(c)):
        return float("inf")
    R = np.ascontiguousarray(pose.R)
    t = (pose.t - c + R @ c) / s  # the residual kernel normalises the rays it is given alike
    res, J = np.empty(n), np.empty((n, 6))
    _core._relpose_residual_jacobian(o1, d1, o2, d2, R, np.ascontiguousarray(t), res, J,
                                     np.empty(0) if k1 is None else np.ascontiguousarray(k1),
                                     np.empty(0) if k2 is None else np.ascontiguousarray(k2), np.empty((0, 3, 3)),
                                     np.empty((0, 3, 3)))
    norm_t = float(np.linalg.norm(t))
    cov = np.linalg.inv(J.T @ J) * float(res @ res) / (n - 6)
    u = t / norm_t
    return float(np.sqrt(float(u @ cov[3:, 3:] @ u)) / norm_t)


def _noisy(rng, d, sigma):
    d = d + rng.normal(0, sigma, d.shape)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _scale_error(r, gt):
    return abs(np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t) - 1.0)


def test_noise_free_scale_is_exact_and_observable():
    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(0), 200, "rig", max_angle=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-6))
    assert r.success and r.scale_observable
    assert r.scale_sigma < 1e-9 and _scale_error(r, gt) < 1e-9


def test_scale_sigma_matches_the_monte_carlo_spread():
    # one locally central geometry (every pair inside one rig camera), 40 noise draws: the
    # reported sigma is the spread of the scale it estimates, within a factor 1.5
    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(1), 300, "locally-central", max_angle=0.3)
    rng = np.random.default_rng(2)
    noise = 1e-3
    scales, sigmas = [], []
    for _ in range(40):
        r = estimate_relative_pose(o1, _noisy(rng, d1, noise), o2, _noisy(rng, d2, noise),
                                   RelativePoseOptions(max_error_rad=4 * noise))
        assert r.success
        scales.append(np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t))
        sigmas.append(r.scale_sigma)
    spread, reported = float(np.std(scales)), float(np.median(sigmas))
    assert 1 / 1.5 < reported / spread < 1.5, (reported, spread)


def test_a_rig_that_barely_rotates_does_not_claim_its_scale():
    # matches inside one camera and a 0.01 rad rotation: the scale shows only through the
    # rotation; the pose is still right up to scale
    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(3), 300, "locally-central",
                                               noise_rad=1e-3, max_angle=0.01)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=4e-3))
    assert r.success and not r.scale_observable and r.scale_sigma > 0.1
    assert np.degrees(np.linalg.norm(_rotvec(r.pose.R @ gt.R.T))) < 0.2
    # the geometry alone (the former rule) claimed it
    loose = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=4e-3, max_scale_sigma=1e9))
    assert loose.scale_observable and loose.scale_sigma == r.scale_sigma


def _rotvec(R):
    from raycam.geometry import so3_log

    return so3_log(R)


def test_geometry_without_scale_reports_no_sigma():
    o1, d1, o2, d2, _, _, _ = relpose_problem(np.random.default_rng(4), 200, "central", max_angle=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-6))
    assert r.success and not r.scale_observable and np.isnan(r.scale_sigma)


@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan")])
def test_max_scale_sigma_is_checked(bad):
    with pytest.raises(ValueError, match="RelativePoseOptions: max_scale_sigma"):
        RelativePoseOptions(max_scale_sigma=bad)


@pytest.mark.parametrize("kind", ["rig", "locally-central", "generic"])
@pytest.mark.parametrize("scaled", [False, True])
def test_native_scale_sigma_equals_the_numpy_reference(kind, scaled):
    rng = np.random.default_rng(5)
    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 150, kind, noise_rad=1e-3, max_angle=0.3)
    o1, o2 = o1 * 3.0 + 10.0, o2 * 3.0 + 10.0  # far from the origin, not unit scale: the frame matters
    gt = Pose(gt.R, gt.t * 3.0 + 10.0 - gt.R @ np.full(3, 10.0))
    k1, k2 = (rng.uniform(0.5, 1.5, 150), rng.uniform(0.5, 1.5, 150)) if scaled else (None, None)
    pose = Pose(gt.R, gt.t * 1.01)  # off the optimum: residuals of both signs
    ref = _scale_sigma_reference(o1, d1, o2, d2, pose, k1, k2)
    got = _core._relpose_scale_sigma(o1, d1, o2, d2, np.ascontiguousarray(pose.R), np.ascontiguousarray(pose.t),
                                     np.empty(0) if k1 is None else k1, np.empty(0) if k2 is None else k2)
    assert np.isfinite(ref) and ref > 0
    assert abs(got / ref - 1.0) < 1e-9, (got, ref)


def test_native_scale_sigma_degenerate_inputs_are_inf():
    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(6), 20, "rig", max_angle=0.3)
    none = np.empty(0)
    R, t = np.ascontiguousarray(gt.R), np.ascontiguousarray(gt.t)
    # six pairs leave no degree of freedom for the noise variance
    assert _core._relpose_scale_sigma(o1[:6], d1[:6], o2[:6], d2[:6], R, t, none, none) == np.inf
    # one centre for every ray: no metric unit
    z = np.zeros_like(o1)
    assert _core._relpose_scale_sigma(z, d1, z, d2, R, t, none, none) == np.inf


def test_estimator_scale_sigma_is_the_reference_on_its_refinement_pairs():
    # the reported sigma is relpose_scale_sigma on the final refinement's pairs (the window
    # max(tau, 4 sigma) at the final pose), which hold every inlier inside tau
    rng = np.random.default_rng(7)
    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 400, "locally-central", noise_rad=1e-3, max_angle=0.3,
                                               outlier_ratio=0.3)
    for thr in (1e-3, 4e-3):
        inl = np.zeros(len(o1), dtype=bool)
        r = _core.estimate_relative_pose(o1, d1, o2, d2, thr, 100000, 20, 0.999, 0, 20, 3, 6, inl,
                                         np.empty(0), np.empty(0), True, 0, np.empty((0, 3, 3)), np.empty((0, 3, 3)))
        pairs = np.asarray(r["scale_pairs"], dtype=np.int64)
        assert r["scale_observable"] and len(pairs) >= inl.sum() and np.all(np.isin(np.flatnonzero(inl), pairs))
        ref = _scale_sigma_reference(o1[pairs], d1[pairs], o2[pairs], d2[pairs], Pose(np.reshape(r["pose"]["R"], (3, 3)), np.asarray(r["pose"]["t"])))
        assert abs(r["scale_sigma"] / ref - 1.0) < 1e-9
        res = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=thr))
        assert res.scale_sigma == r["scale_sigma"]


def test_scale_sigma_at_a_threshold_near_the_noise_is_not_truncated():
    # threshold = noise level: the inliers inside it are a truncated sample (residuals < tau),
    # whose variance underestimates the noise; the reported sigma uses the refinement's window
    # max(tau, 4 sigma) and stays the spread of the scale, where the inliers alone fall short
    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(1), 300, "locally-central", max_angle=0.3)
    rng = np.random.default_rng(8)
    noise = 1e-3
    scales, sigmas, truncated = [], [], []
    for _ in range(40):
        n1, n2 = _noisy(rng, d1, noise), _noisy(rng, d2, noise)
        r = estimate_relative_pose(o1, n1, o2, n2, RelativePoseOptions(max_error_rad=noise))
        assert r.success
        scales.append(np.linalg.norm(r.pose.t) / np.linalg.norm(gt.t))
        sigmas.append(r.scale_sigma)
        i = r.inliers
        truncated.append(_scale_sigma_reference(o1[i], n1[i], o2[i], n2[i], r.pose))
    spread = float(np.std(scales))
    assert 1 / 1.5 < float(np.median(sigmas)) / spread < 1.5, (np.median(sigmas), spread)
    assert float(np.median(truncated)) < 0.8 * float(np.median(sigmas))


def _scale_shares_reference(o1, d1, o2, d2, pose: Pose):
    """Each pair's Gauss-Newton share of the relative scale over the scale's standard deviation
    (NumPy reference of relpose_scale_influential): g . J_k r_k / sigma, g = H^-1 [0; t/|t|^2]."""
    n = len(o1)
    O = np.vstack([o1, o2])
    c = O.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((O - c) ** 2, axis=1))))
    t = (pose.t - c + pose.R @ c) / s
    res, J = np.empty(n), np.empty((n, 6))
    none = np.empty(0)
    _core._relpose_residual_jacobian(o1, d1, o2, d2, np.ascontiguousarray(pose.R), np.ascontiguousarray(t), res, J, none, none, np.empty((0, 3, 3)), np.empty((0, 3, 3)))
    H = J.T @ J
    g = np.linalg.solve(H, np.concatenate([np.zeros(3), t / (t @ t)]))
    sigma = np.sqrt(float(res @ res) / (n - 6) * g @ H @ g)
    return (J @ g) * res / sigma


def test_influential_pairs_are_those_of_the_reference():
    rng = np.random.default_rng(9)
    o1, d1, o2, d2, gt, _, _ = relpose_problem(rng, 300, "locally-central", noise_rad=1e-3, max_angle=0.05)
    right = _scale_shares_reference(o1, d1, o2, d2, gt)
    # a wrong match: ray 2 of pair 0 turned by 10 noise sigmas about an axis normal to it
    axis = np.cross(d2[0], [0.0, 0.0, 1.0])
    d2 = d2.copy()
    d2[0] = d2[0] + 1e-2 * axis / np.linalg.norm(axis)
    d2[0] /= np.linalg.norm(d2[0])
    shares = _scale_shares_reference(o1, d1, o2, d2, gt)
    assert abs(shares[0]) > 3 * abs(right[0]) and abs(shares[0]) > 5 * np.median(np.abs(shares))
    for max_share in (0.05, 0.1, 0.4):
        got = np.asarray(_core._relpose_scale_influential(o1, d1, o2, d2, np.ascontiguousarray(gt.R),
                                                          np.ascontiguousarray(gt.t), max_share), dtype=np.int64)
        want = np.flatnonzero(np.abs(shares) > max_share)
        np.testing.assert_array_equal(got, want)
        assert max_share == 0.4 or (0 in got and len(got) < 100)


def test_scale_shift_is_zero_without_noise_and_nan_without_scale():
    o1, d1, o2, d2, _, _, _ = relpose_problem(np.random.default_rng(0), 200, "rig", max_angle=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-6))
    assert r.scale_observable and 0.0 <= r.scale_shift < 1e-9
    o1, d1, o2, d2, _, _, _ = relpose_problem(np.random.default_rng(4), 200, "central", max_angle=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-6))
    assert np.isnan(r.scale_shift)



def _weak_scale_rig_with_a_cross_pair(cross: bool):
    """Matches inside the cameras of a rig that barely rotates (the scale shows through the
    rotation only: weak), plus, if ``cross``, one noise-free pair from camera 0 at time 1 to
    camera 1 at time 2, which fixes the scale; and a pose whose scale is 20 % off (in the frame
    of the pairs' origins, where the weak direction is the scale alone)."""
    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(11), 300, "locally-central",
                                               noise_rad=1e-3, max_angle=0.02)
    c1, c2 = np.array([0.3, 0.0, 0.0]), np.array([-0.3, 0.0, 0.0])  # rig cameras 0 and 1
    X1 = np.array([0.5, 0.2, 3.0])
    if cross:
        e1, e2 = X1 - c1, gt.apply(X1[None])[0] - c2
        o1, d1 = np.vstack([o1, c1]), np.vstack([d1, e1 / np.linalg.norm(e1)])
        o2, d2 = np.vstack([o2, c2]), np.vstack([d2, e2 / np.linalg.norm(e2)])
    O = np.vstack([o1, o2])
    c = O.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((O - c) ** 2, axis=1))))
    t_frame = (gt.t - c + gt.R @ c) / s
    wrong = Pose(gt.R, 1.2 * s * t_frame + c - gt.R @ c)
    return o1, d1, o2, d2, gt, wrong


def test_contested_scale_shift_finds_the_scale_one_pair_fixes():
    # at the pose 20 % off the cross pair is far outside the window; moved along the scale's
    # profile to where it fits, the refit takes it in, fits the other pairs as well and pins the
    # scale: the shift is the way back to the truth, |1 / 1.2 - 1| = 0.167
    o1, d1, o2, d2, gt, wrong = _weak_scale_rig_with_a_cross_pair(cross=True)
    from raycam.pose.relative import _pair_squared_errors

    e2 = _pair_squared_errors(wrong, o1, d1, o2, d2)
    assert np.sqrt(e2[-1]) > 3 * 4e-3  # the cross pair is an outlier of the wrong scale
    shift = _core._relpose_contested_scale_shift(o1, d1, o2, d2, np.ascontiguousarray(wrong.R),
                                                 np.ascontiguousarray(wrong.t), 4e-3, 4e-3, 20)
    assert 0.15 < shift < 0.18, shift
    # at the truth the cross pair is inside the window: nothing contests the scale
    assert _core._relpose_contested_scale_shift(o1, d1, o2, d2, np.ascontiguousarray(gt.R), np.ascontiguousarray(gt.t),
                                                4e-3, 4e-3, 20) == 0.0


def test_contested_scale_shift_is_zero_without_a_pair_that_fixes_the_scale():
    o1, d1, o2, d2, _, wrong = _weak_scale_rig_with_a_cross_pair(cross=False)
    assert _core._relpose_contested_scale_shift(o1, d1, o2, d2, np.ascontiguousarray(wrong.R),
                                                np.ascontiguousarray(wrong.t), 4e-3, 4e-3, 20) == 0.0


def test_estimator_with_the_cross_pair_finds_the_scale_and_claims_it():
    o1, d1, o2, d2, gt, _ = _weak_scale_rig_with_a_cross_pair(cross=True)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=4e-3))
    assert r.success and r.inliers[-1]
    assert _scale_error(r, gt) < 0.02 and r.scale_observable and r.scale_shift == 0.0
    # without it the scale is seen through a 0.02 rad rotation only: not claimed
    o1, d1, o2, d2, gt, _ = _weak_scale_rig_with_a_cross_pair(cross=False)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=4e-3))
    assert r.success and not r.scale_observable and r.scale_sigma > 0.06


def test_scale_refit_sigma_gates_the_claim(monkeypatch):
    import raycam.pose.relative as rel

    o1, d1, o2, d2, gt, _, _ = relpose_problem(np.random.default_rng(9), 300, "locally-central", noise_rad=1e-3,
                                               max_angle=0.3)
    opts = RelativePoseOptions(max_error_rad=4e-3)
    r = estimate_relative_pose(o1, d1, o2, d2, opts)
    assert r.success and r.scale_observable and _scale_error(r, gt) < 0.05
    assert np.isfinite(r.scale_refit_sigma) and r.scale_refit_sigma >= 0.9 * r.scale_sigma
    assert r.scale_refit_sigma <= rel._MAX_REFIT_SIGMA * opts.max_scale_sigma
    monkeypatch.setattr(rel, "_MAX_REFIT_SIGMA", 0.5 * r.scale_refit_sigma / opts.max_scale_sigma)
    r2 = estimate_relative_pose(o1, d1, o2, d2, opts)
    assert not r2.scale_observable and r2.scale_sigma == r.scale_sigma and r2.scale_shift == r.scale_shift
    # noise-free: no influential pair, the refit sigma is the sigma; central: NaN
    o1, d1, o2, d2, _, _, _ = relpose_problem(np.random.default_rng(0), 200, "rig", max_angle=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-6))
    assert r.scale_refit_sigma == r.scale_sigma
    o1, d1, o2, d2, _, _, _ = relpose_problem(np.random.default_rng(4), 200, "central", max_angle=0.3)
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=1e-6))
    assert np.isnan(r.scale_refit_sigma)
