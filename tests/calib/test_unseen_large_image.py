"""The spline start on a large sensor (12 MP): its samples are capped, the start still follows the
parametric fit, and images up to 1280 x 1024 are sampled as before (every 4 px)."""

from __future__ import annotations

import numpy as np

from raycam.calib.corners import SPLINE_START_PIXELS, SPLINE_START_STEP_PX, _spline_start
from raycam.models import PinholeBrown
from raycam.models.spline import image_grid


def _camera(w, h, f):
    return PinholeBrown(w, h, f, f, (w - 1) / 2 + 3.0, (h - 1) / 2 - 2.0, dist=(-0.1, 0.02, 0.0005, -0.0005, 0.0))


def _corner_pixels(w, h, rng, n=600):
    """Corner-like pixels over the middle 80 % of the image."""
    return rng.uniform([0.1 * w, 0.1 * h], [0.9 * w, 0.9 * h], (n, 2))


def _start(cam, pixels):
    cache: dict = {}
    spline = _spline_start(cam, pixels, 6, 0.5, cache)
    return spline, cache


def _ray_error_rad(spline, cam, pixels) -> float:
    d, ok = spline.unproject(pixels)
    d0 = cam.unproject(pixels)[0]
    assert ok.all()
    return float(np.max(np.arccos(np.clip(np.sum(d * d0, 1), -1, 1))))


def test_twelve_megapixels_capped_samples_same_start():
    rng = np.random.default_rng(0)
    cam = _camera(4000, 3000, 3200.0)
    q = _corner_pixels(4000, 3000, rng)
    spline, cache = _start(cam, q)
    n_samples = len(cache["samples"][2])
    # before: every 4 px, 751 x 1001 samples (and a nearest-corner query for each of 12e6 pixels)
    assert n_samples <= 1.05 * SPLINE_START_PIXELS / SPLINE_START_STEP_PX ** 2
    assert n_samples < 0.2 * len(image_grid("t", cam, "unproject", SPLINE_START_STEP_PX)[2])
    # the start still follows the parametric camera where the corners are (a few microradians)
    assert _ray_error_rad(spline, cam, q) < 2e-5
    # and its domain covers them: the support is counted in 4 px samples whatever the step
    assert spline.in_domain(q).all()


def test_vga_sampled_every_four_pixels():
    rng = np.random.default_rng(1)
    cam = _camera(640, 480, 500.0)
    q = _corner_pixels(640, 480, rng, 300)
    spline, cache = _start(cam, q)
    W, H, grid = image_grid("t", cam, "unproject", 4.0)
    np.testing.assert_array_equal(cache["samples"][2], grid)
    assert _ray_error_rad(spline, cam, q) < 2e-5 and spline.in_domain(q).all()
    # the mask is set at the samples within the margin of a corner and nowhere else
    m = cache["mask"]
    assert m.any() and not m[1::4, :].any() and not m[:, 1::4].any()
