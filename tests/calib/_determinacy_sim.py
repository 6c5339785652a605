"""Shared by the non-central determinacy tests and benchmarks/bench_determinacy_noncentral.py:
the simulated non-central devices, their whole or patchy corner views, and the seeded Monte
Carlo of the whole-target held-out error at the training poses."""

from __future__ import annotations

import numpy as np

import raycam.sim as sim
from raycam.calib.corner_bundle import ILL_CONDITIONED_DAMPING, CornerTable, adjust
from raycam.calib.corners import _pose_views
from raycam.calib.determinacy import predicted_heldout
from raycam.calib.ray_uncertainty import corner_cost_model
from raycam.models import SplineAxial, SplineNoncentral
from raycam.sim.corner_views import board_points, patch_views, simulate_corner_views

BOARD = board_points(8, 6, 0.03)
KINDS = ("spline-axial", "spline-noncentral")
NOISE_PX = 0.2


def device(kind: str):
    """A coarse (4-knot) axial or non-central spline fitted to a non-central fisheye (its
    entrance pupil moves 1 cm along the axis; 160 x 120, 100 deg): a device of the model's class."""
    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.01)
    if kind == "spline-axial":
        return SplineAxial.from_camera(dev, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=4).with_support(None)
    return SplineNoncentral.from_camera(dev, grid=4).with_support(None)


def views(kind: str, n: int, case: str, rng, noise_px: float = NOISE_PX):
    """``n`` views of the board 0.25 m away, whole or (``case="patch"``) cut to 6-12 corners:
    (pixels list, points list, CornerSet of the whole views, true poses)."""
    cs, poses = simulate_corner_views(device(kind), n, rng, board=BOARD, distance=0.25, max_angle_rad=0.6,
                                      tilt_rad=0.6, noise_px=noise_px, min_corners=20)
    if case == "patch":
        pixels, points = patch_views(cs.views, rng)
    else:
        pixels, points = [v.pixels for v in cs.views], [v.points for v in cs.views]
    return list(pixels), list(points), cs, poses


def monte_carlo(kind: str, case: str, n: int, samples: int, seed: int, predictions: int = 3):
    """The first-order prediction against a seeded Monte Carlo: noise-free views of the device,
    ``samples`` re-noised copies each adjusted from the truth with the route's prior (weight 0.1,
    reference the truth), then the whole board at the true training poses (noise-free, through
    the device) posed with each fit fixed. Returns (mean predicted excess^2 over the first
    ``predictions`` fits (:func:`predicted_heldout` of the route's model), mean measured squared
    error (px^2), the predictions)."""
    rng = np.random.default_rng(seed)
    P, X, cs, poses = views(kind, n, case, rng, noise_px=0.0)
    truth = device(kind).with_support(np.concatenate(P))
    prior = corner_cost_model(truth, CornerTable.from_views(P, X), poses.R, poses.t, 0.1)[0]
    wp, wx = [], []
    for R, t in zip(poses.R, poses.t):
        q, ok = truth.project(BOARD @ R.T + t)[:2]
        wp.append(q[ok])
        wx.append(BOARD[ok])
    whole = CornerTable.from_views(wp, wx)
    ms, pred = [], []
    for it in range(samples):
        tab = CornerTable.from_views([p + rng.normal(0.0, NOISE_PX, p.shape) for p in P], X)
        res = adjust(prior.with_observed(tab.pixels), tab, poses.R, poses.t, loss="squared", max_iterations=100,
                     tolerance=1e-12, min_damping=ILL_CONDITIONED_DAMPING)
        e = _pose_views(res.model.with_observed(whole.pixels), whole, res.R, res.t, linear=False)[2]
        ms.append(float(np.mean(e[np.isfinite(e)] ** 2)))
        if it < predictions:
            pred.append(predicted_heldout(res.model, tab, res.R, res.t))
    return float(np.mean([p.excess_px ** 2 for p in pred])), float(np.mean(ms)), pred
