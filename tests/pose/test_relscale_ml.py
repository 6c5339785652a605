"""The maximum-likelihood two-view estimate of benchmarks/relscale_decompose.py (the lower bound
the relative pose grid's scale errors are judged against): exact on noise-free data, the
expected residual under pixel noise, and no worse than PoseLib's cost on the same inliers."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
bench = pytest.importorskip("bench_relative_pose")
decompose = pytest.importorskip("relscale_decompose")

from raycam.geometry import rotation_angle, so3_exp  # noqa: E402


def test_noise_free_pose_is_recovered_from_a_nearby_start():
    # (the points are triangulated at the start: far from the truth some land behind a camera,
    # a local minimum of the pinhole's reprojection error; the bench starts it at the truth)
    rng = np.random.default_rng(3)
    data, (R, t), _ = bench.surround_problem(rng, n=300, outliers=0.0, noise_px=0.0)
    R0 = so3_exp(np.array([1e-3, -2e-3, 1e-3])) @ R
    Rm, tm, rms = decompose.two_view_ml(data, R0, 1.05 * t + 0.01)
    assert rotation_angle(Rm @ R.T) < 1e-9
    assert np.linalg.norm(tm - t) < 1e-9
    assert rms < 1e-9


def test_residual_is_that_of_the_noise_model():
    # 4 pixel coordinates and 3 point parameters per match: at the minimum the mean squared
    # residual is sigma^2 (4 - 3) / 4 (less the 6 pose parameters' share); the RMS of one
    # problem of 800 matches spreads by ~2.5 % (seed 5: +2 sigma)
    rng = np.random.default_rng(5)
    data, (R, t), _ = bench.surround_problem(rng, n=800, outliers=0.0, noise_px=1.0)
    _, _, rms = decompose.two_view_ml(data, R, t)
    assert rms == pytest.approx(0.5, rel=0.06)


def test_its_cost_is_not_above_the_sampson_fits():
    # the ML estimate minimises the reprojection error; PoseLib's Sampson fit on the same pairs
    # is a first-order approximation: its pose cannot have a lower reprojection cost
    pytest.importorskip("poselib")
    rng = np.random.default_rng(8)
    data, (R, t), inl = bench.surround_problem(rng, n=400, outliers=0.0, noise_px=1.0)
    Rm, tm, rms = decompose.two_view_ml(data, R, t)
    Rs, ts = decompose.poselib_refine(data, inl, R, t)
    _, _, rms_at_sampson = decompose.two_view_ml(data, Rs, ts, pose_fixed=True)
    assert rms <= rms_at_sampson + 1e-12
    # and the two agree to first order: well inside the scale's noise (~1 %)
    assert abs(np.linalg.norm(tm) / np.linalg.norm(ts) - 1.0) < 2e-3


def test_poselib_estimate_is_its_refinement_at_half_the_threshold():
    # what the decomposition says PoseLib minimises (PoseLib 2.0.5): its estimate is a fixed
    # point of the Sampson refinement with a Cauchy loss at half max_epipolar_error on its
    # inliers, and not of the same refinement at 1 px
    pytest.importorskip("poselib")
    rng = np.random.default_rng(11)
    data, (R, t), _ = bench.surround_problem(rng, n=600, outliers=0.3, noise_px=1.0)
    Rp, tp, inl = decompose.poselib_estimate(data, 3.0)
    _, th = decompose.poselib_refine(data, inl, Rp, tp, 1.5)
    _, t1 = decompose.poselib_refine(data, inl, Rp, tp, 1.0)
    assert np.linalg.norm(th - tp) < 1e-6 * np.linalg.norm(tp)
    assert np.linalg.norm(t1 - tp) > 1e-4 * np.linalg.norm(tp)
