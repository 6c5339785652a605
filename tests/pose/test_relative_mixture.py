"""The final fit of estimate_relative_pose: EM on a mixture of Gaussian inliers and uniform chance
pairs (relpose_refine_mixture, cpp/include/raycam/relative_pose.h)."""

from __future__ import annotations

import numpy as np

from raycam import _core
from raycam.geometry import Pose, rotation_angle, so3_exp
from raycam.pose.relative import RelativePoseOptions, _pair_squared_errors, estimate_relative_pose

from rig_problems import F_PX, surround_problem


def _mixture(o1, d1, o2, d2, pose: Pose, tau: float, iterations: int = 20):
    c = np.ascontiguousarray
    r = _core._relpose_refine_mixture(c(o1), c(d1), c(o2), c(d2), c(pose.R), c(pose.t), tau, iterations)
    return Pose(np.asarray(r["R"]).reshape(3, 3), np.asarray(r["t"]), check=False), float(r["sigma"])


def _scale(pose: Pose, gt: Pose) -> float:
    return float(np.linalg.norm(pose.t) / np.linalg.norm(gt.t) - 1.0)


def test_noise_free_fit_is_exact_among_chance_pairs():
    # 70 % outliers, from a start 0.01 deg and 1 % off: the fit lands on the truth and sigma
    # falls to its floor (1e-6 tau)
    o1, d1, o2, d2, gt, _ = surround_problem(np.random.default_rng(3), 600, outliers=0.7)
    tau = 3.0 / F_PX
    start = Pose(so3_exp([2e-4, -1e-4, 1e-4]) @ gt.R, 1.01 * gt.t, check=False)
    p, sigma = _mixture(o1, d1, o2, d2, start, tau)
    assert rotation_angle(p.R @ gt.R.T) < 1e-9 and np.linalg.norm(p.t - gt.t) < 1e-9
    assert sigma <= 1.01e-6 * tau


def test_sigma_is_the_noise_level_at_70_percent_outliers():
    # 1 px noise, a 4 px threshold: the robust sigma of the pairs inside tau is inflated by the
    # chance pairs there; the mixture's sigma is the true inliers' RMS residual within 5 %
    rng = np.random.default_rng(4)
    for _ in range(3):
        o1, d1, o2, d2, gt, inl = surround_problem(rng, 1000, outliers=0.7, noise_px=1.0)
        tau = 4.0 / F_PX
        p, sigma = _mixture(o1, d1, o2, d2, gt, tau)
        ref = float(np.sqrt(np.mean(_pair_squared_errors(p, o1[inl], d1[inl], o2[inl], d2[inl]))))
        e2 = _pair_squared_errors(gt, o1, d1, o2, d2)
        robust = 1.4826 * float(np.sqrt(np.median(e2[e2 < tau * tau])))
        assert abs(sigma / ref - 1.0) < 0.05, (sigma, ref)
        assert robust > 1.05 * ref  # (the start the EM corrects)


def test_without_chance_pairs_the_fit_is_the_cauchy_fit_at_tau():
    # only inliers: no pair in the chance band, every posterior weight is 1, so the result is the
    # Cauchy fit of scale tau on the pairs within max(tau, 4 sigma): its gradient vanishes there
    # (the refinement's residuals and Jacobians, in the normalised frame of the data)
    o1, d1, o2, d2, gt, _ = surround_problem(np.random.default_rng(5), 300, noise_px=1.0)
    tau = 3.0 / F_PX
    p, sigma = _mixture(o1, d1, o2, d2, gt, tau)
    assert 0.7 / F_PX < sigma < 1.3 / F_PX
    O = np.vstack([o1, o2])
    c = O.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((O - c) ** 2, axis=1))))
    t = (p.t - c + p.R @ c) / s
    n = len(o1)
    res, J = np.empty(n), np.empty((n, 6))
    _core._relpose_residual_jacobian(*(np.ascontiguousarray(a) for a in ((o1 - c) / s, d1, (o2 - c) / s, d2, p.R, t)),
                                     res, J, np.empty(0), np.empty(0), np.empty((0, 3, 3)), np.empty((0, 3, 3)))
    win = np.abs(res) < max(tau, 4 * sigma)
    assert win.mean() > 0.99
    w = 1.0 / (1.0 + (res[win] / tau) ** 2)
    g = J[win].T @ (w * res[win])
    assert np.linalg.norm(g) < 1e-6 * np.linalg.norm(np.abs(J[win]).T @ np.abs(res[win]))


def test_chance_pairs_lose_their_weight_where_they_are_dense():
    # 1 px noise, 300 inliers and 700 wrong matches whose time-2 ray is turned by up to 0.05 rad
    # per axis (~100 of them inside a 4 px threshold), from the truth: the Cauchy fit at tau on
    # the pairs inside tau (the mixture fit of those pairs alone: no chance pair in the band,
    # every weight 1; the estimator's final fit before the mixture) follows the chance pairs
    # among them; the mixture fit of all pairs stays nearer the same fit of the true inliers
    rng = np.random.default_rng(9)
    tau = 4.0 / F_PX
    cauchy, mixture = [], []
    for _ in range(12):
        o1, d1, o2, d2, gt, _ = surround_problem(rng, 1000, noise_px=1.0)
        inl = np.ones(1000, dtype=bool)
        bad = rng.choice(1000, 700, replace=False)
        inl[bad] = False
        d2 = d2.copy()
        d2[bad] += rng.uniform(-0.05, 0.05, (700, 3))
        d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
        ref, _ = _mixture(o1[inl], d1[inl], o2[inl], d2[inl], gt, tau)
        inside = _pair_squared_errors(gt, o1, d1, o2, d2) < tau * tau
        plain, _ = _mixture(o1[inside], d1[inside], o2[inside], d2[inside], gt, tau)
        mix, _ = _mixture(o1, d1, o2, d2, gt, tau)
        cauchy.append(abs(_scale(plain, ref)))
        mixture.append(abs(_scale(mix, ref)))
    cauchy, mixture = np.array(cauchy), np.array(mixture)
    assert np.median(mixture) < 0.8 * np.median(cauchy), (np.median(mixture), np.median(cauchy))
    assert np.sqrt(np.mean(mixture**2)) < np.sqrt(np.mean(cauchy**2))


def test_estimator_final_pose_is_a_mixture_fixed_point():
    # the estimator ends on relpose_refine_mixture: refitting its pose moves it by a small
    # fraction of the noise-limited spread
    o1, d1, o2, d2, gt, _ = surround_problem(np.random.default_rng(8), 1000, outliers=0.7, noise_px=1.0)
    tau = 3.0 / F_PX
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=tau))
    assert r.success
    p, _ = _mixture(o1, d1, o2, d2, r.pose, tau)
    assert rotation_angle(p.R @ r.pose.R.T) < 1e-3 * np.deg2rad(0.02)
    assert abs(_scale(p, r.pose)) < 1e-3 * 0.02
