"""Structured-light decoding at camera sizes: camera dtypes (uint8, float32) without a float64
copy of the stack, and the `threads` option (bit-identical results for any thread count)."""

import numpy as np
import pytest

from raycam.capture import structured_light as sl
from raycam.capture.structured_light import ScreenPatterns, decode_screen_patterns, render_screen_patterns
from raycam.geometry import Pose, Rays

SCENE = Pose.from_rotvec([0.05, -0.1, 0.02], [-0.25, -0.12, 0.6])
P = ScreenPatterns(512, 256, period_px=16)


def pinhole_rays(f=300.0, cx=79.5, cy=59.5):
    def rays(px):
        d = np.c_[(px[:, 0] - cx) / f, (px[:, 1] - cy) / f, np.ones(len(px))]
        return Rays(np.zeros((len(px), 3)), d), np.ones(len(px), bool)
    return rays


def _render(dtype, noise=0.0, seed=0):
    return render_screen_patterns(pinhole_rays(), 160, 120, SCENE, P, pixel_pitch=1e-3, noise=noise,
                                  rng=np.random.default_rng(seed), dtype=dtype)


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.uint8])
def test_decode_identical_for_1_2_3_threads(dtype, monkeypatch):
    monkeypatch.setattr(sl, "DECODE_BLOCK_PIXELS", 160 * 7)  # 18 blocks of 7 rows (the last of 1)
    imgs, _ = _render(dtype, noise=0.02)
    out = [decode_screen_patterns(imgs, P, threads=n) for n in (1, 2, 3)]
    assert out[0].valid.mean() > 0.5
    for o in out[1:]:
        assert np.array_equal(o.valid, out[0].valid)
        assert np.array_equal(o.screen_xy_px, out[0].screen_xy_px, equal_nan=True)
        assert np.array_equal(o.modulation, out[0].modulation)


def test_render_float64_is_the_pattern_values():
    imgs, truth = _render(np.float64)
    hit = np.isfinite(truth[..., 0])
    vals = P.values(np.where(hit[..., None], truth, 0.0))
    expect = np.where(hit, 0.05 + 0.9 * vals, 0.05)
    assert np.array_equal(imgs, expect)


def test_render_uint8_is_the_rounded_intensity():
    f64, _ = _render(np.float64)
    u8, _ = _render(np.uint8)
    assert u8.dtype == np.uint8
    assert np.abs(u8.astype(int) - np.clip(np.rint(255 * f64), 0, 255)).max() <= 1


@pytest.mark.parametrize("dtype, noise, tol_px", [(np.uint8, 0.0, 0.05), (np.uint8, 0.02, 0.4), (np.float32, 0.01, 0.15)])
def test_camera_dtypes_decode_sub_pixel(dtype, noise, tol_px):
    imgs, truth = _render(dtype, noise=noise, seed=2)
    code = decode_screen_patterns(imgs, P)
    on = np.isfinite(truth[..., 0])
    assert code.valid[on].mean() > 0.97
    assert not code.valid[~on].any()
    err = np.linalg.norm(code.screen_xy_px[code.valid] - truth[code.valid], axis=1)
    assert np.percentile(err, 99) < tol_px
    assert code.screen_xy_px.dtype == np.float64 and code.modulation.dtype == np.float64


def test_float64_decode_matches_float32_within_noise():
    imgs, _ = _render(np.float64, noise=0.01, seed=4)
    a = decode_screen_patterns(imgs, P)
    b = decode_screen_patterns(imgs.astype(np.float32), P)
    both = a.valid & b.valid
    assert both.sum() > 0.99 * max(a.valid.sum(), b.valid.sum())
    assert np.abs(a.screen_xy_px[both] - b.screen_xy_px[both]).max() < 1e-3


def test_decode_errors():
    imgs, _ = _render(np.float32)
    with pytest.raises(ValueError, match="decode_screen_patterns: threads must be a positive integer or None"):
        decode_screen_patterns(imgs, P, threads=0)
    with pytest.raises(TypeError, match="decode_screen_patterns: captured must be a real numeric array"):
        decode_screen_patterns(imgs.astype(complex), P)
    with pytest.raises(TypeError, match="decode_screen_patterns: captured must be a real numeric array"):
        decode_screen_patterns(imgs > 0.5, P)
    with pytest.raises(ValueError, match=r"decode_screen_patterns: captured must have shape \(42, H, W\), got \(120, 160\)"):
        decode_screen_patterns(imgs[0], P)
    bad = imgs.copy()
    bad[7, 100, 3] = np.inf
    with pytest.raises(ValueError, match="decode_screen_patterns: captured must be finite, got NaN or inf in image 7"):
        decode_screen_patterns(bad, P, threads=2)
    with pytest.raises(ValueError, match="render_screen_patterns: dtype must be float64, float32 or uint8"):
        render_screen_patterns(pinhole_rays(), 16, 12, SCENE, P, pixel_pitch=1e-3, dtype=np.int16)
