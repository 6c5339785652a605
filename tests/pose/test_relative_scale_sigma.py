"""The metric scale's standard deviation of estimate_relative_pose, and scale_observable from it."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose
from raycam.sim.two_view import relpose_problem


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
