"""Simulated corner sets (raycam.sim.corner_views): every corner inside the image's pixel box
[-0.5, w - 0.5] x [-0.5, h - 0.5] ((0, 0) the centre of the top-left pixel) at any noise, rig
corners inside their own sub-image, noise-free corners exact, noise of the asked size."""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from raycam.sim.corner_views import (board_points, simulate_corner_views, simulate_rig_corner_views,
                                     simulate_shifted_corner_views)

BOARD = board_points(10, 8, 0.03)
SEEDS = range(12)
NOISES = (0.0, 0.2, 1.0)
_CACHE: dict[str, sim.Device] = {}


def dev(name: str) -> sim.Device:
    if name not in _CACHE:
        _CACHE[name] = sim.device(name)
    return _CACHE[name]


def _generate(kind: str, name: str, seed: int, noise: float, n_views: int = 12):
    rng = np.random.default_rng(seed)
    d = dev(name)
    if kind == "rig":
        return simulate_rig_corner_views(d, n_views, rng, board=BOARD, distance=0.5, noise_px=noise)
    if kind == "shifted":
        return simulate_shifted_corner_views(d, n_views, rng, board=BOARD, distance=0.5, max_angle_rad=0.5,
                                             tilt_jitter_rad=0.05, noise_px=noise)
    return simulate_corner_views(d, n_views, rng, board=BOARD, distance=0.5, max_angle_rad=0.6, noise_px=noise)


CASES = [("rig", "stereo-rig"), ("rig", "three-camera-rig"), ("free", "pinhole"), ("free", "fisheye"),
         ("shifted", "pinhole")]


def _box_ok(q: np.ndarray, lo, hi) -> np.ndarray:
    return np.all(np.isfinite(q), axis=1) & np.all((q >= lo) & (q <= hi), axis=1)


@pytest.mark.parametrize("noise", NOISES)
@pytest.mark.parametrize("kind,name", CASES)
def test_every_corner_inside_the_pixel_box(kind, name, noise):
    d = dev(name)
    lo, hi = np.array([-0.5, -0.5]), np.array([d.width - 0.5, d.height - 0.5])
    edge = 0.0  # how far the corners go past the outermost pixel centres
    for seed in SEEDS:
        cs, poses = _generate(kind, name, seed, noise)  # CornerSet refuses a corner outside the image
        assert len(cs.views) == len(poses) == 12
        for view in cs.views:
            assert len(view.pixels) >= 20 and len(view.pixels) == len(view.points)
            assert _box_ok(view.pixels, lo, hi).all(), (name, seed, noise)
            edge = max(edge, float(np.max(view.pixels - [d.width - 1, d.height - 1])),
                       float(np.max(-view.pixels)))
    if noise and name != "fisheye":  # (the fisheye's image circle stays clear of the border)
        assert edge > 0.1  # the noise takes corners past the outermost pixel centres: the bound is exercised


@pytest.mark.parametrize("noise", NOISES)
@pytest.mark.parametrize("name", ["stereo-rig", "three-camera-rig"])
def test_rig_corners_stay_in_their_own_sub_image(name, noise):
    """A noisy corner never lands in a gap (the rig route would drop it) or in a neighbour."""
    d = dev(name)
    bounds = d.sub_image_bounds()
    for seed in SEEDS:
        cs, poses = _generate("rig", name, seed, noise)
        for j, view in enumerate(cs.views):
            k = d.camera_of(view.pixels)
            assert (k >= 0).all(), (name, seed, noise)
            Xc = view.points @ poses.R[j].T + poses.t[j]
            truth = d.project_all(Xc)
            q0 = np.array([truth[c][0][i] for i, c in enumerate(k)])  # the noise-free image in that camera
            assert np.isfinite(q0).all()
            err = view.pixels - q0
            assert np.abs(err).max() <= (1e-9 if noise == 0 else 6 * noise)
            lo = np.array([bounds[c][0] for c in k])
            assert ((q0[:, 0] >= lo - 1e-9) | (noise > 0)).all()


@pytest.mark.parametrize("kind,name", CASES)
def test_noise_free_exact_and_noise_of_the_asked_size(kind, name):
    d = dev(name)
    for noise in (0.0, 0.2):
        errs = []
        for seed in range(4):
            cs, poses = _generate(kind, name, seed, noise)
            for j, view in enumerate(cs.views):
                Xc = view.points @ poses.R[j].T + poses.t[j]
                if kind == "rig":
                    k = d.camera_of(view.pixels)
                    truth = d.project_all(Xc)
                    q0 = np.array([truth[c][0][i] for i, c in enumerate(k)])
                else:
                    q0, ok = d.project(Xc)
                    assert ok.all()
                errs.append(view.pixels - q0)
        e = np.concatenate(errs)
        if noise == 0:
            assert np.abs(e).max() < 1e-9
        else:  # seeded: thousands of corners, the per-coordinate std within 5 % of the noise
            assert len(e) > 1000
            assert abs(e.std() / noise - 1) < 0.05
            assert np.abs(e.mean(axis=0)).max() < 0.02


def test_views_keep_min_corners_after_the_noise():
    cs, _ = simulate_rig_corner_views(dev("three-camera-rig"), 10, np.random.default_rng(3), board=BOARD,
                                      distance=0.5, noise_px=1.0, min_corners=60)
    assert min(len(v.pixels) for v in cs.views) >= 60


@pytest.mark.parametrize("func", [simulate_corner_views, simulate_rig_corner_views])
def test_no_view_in_the_image_raises(func):
    d = dev("three-camera-rig" if func is simulate_rig_corner_views else "pinhole")
    with pytest.raises(RuntimeError, match=f"{func.__name__}: found 0 of 2 views in 50 tries"):
        func(d, 2, np.random.default_rng(0), board=BOARD, distance=0.5, min_corners=1000, max_tries=50)
