import numpy as np
import pytest

from raycam.capture.structured_light import (
    ScreenPatterns,
    decode_screen_patterns,
    gray_decode,
    gray_encode,
    render_screen_patterns,
)
from raycam.geometry import Pose, Rays


def pinhole_rays(f=300.0, cx=79.5, cy=59.5):
    def rays(px):
        d = np.c_[(px[:, 0] - cx) / f, (px[:, 1] - cy) / f, np.ones(len(px))]
        return Rays(np.zeros((len(px), 3)), d), np.ones(len(px), bool)
    return rays


def test_gray_code_round_trip_and_single_bit_steps():
    n = np.arange(4096)
    g = gray_encode(n)
    assert np.array_equal(gray_decode(g), n)
    flips = np.array([bin(x).count("1") for x in (g[1:] ^ g[:-1])])
    assert np.all(flips == 1)


def test_patterns_shape_and_range():
    p = ScreenPatterns(64, 32, period_px=8)
    imgs = p.images()
    assert imgs.shape == (len(p), 32, 64) == (2 * 6 + 4 + 2 * 5 + 4, 32, 64)
    assert imgs.min() >= 0 and imgs.max() <= 1


def test_screen_images_decode_to_their_own_pixels():
    p = ScreenPatterns(128, 64, period_px=16)
    code = decode_screen_patterns(p.images(), p)
    y, x = np.mgrid[0:64, 0:128]
    assert code.valid.all()
    assert np.allclose(code.screen_xy_px[..., 0], x, atol=1e-9)
    assert np.allclose(code.screen_xy_px[..., 1], y, atol=1e-9)


# 1 % noise: phase sigma ~ 0.01 sqrt(2/4) / 0.45 rad -> 0.04 px at a 16 px period; p99 ~ 0.1 px.
# Fixed seeds (not the per-test rng): seed 4 made the decoder without the consistency check
# accept one off-screen pixel.
@pytest.mark.parametrize("seed", [0, 4])
@pytest.mark.parametrize("noise, tol_px", [(0.0, 1e-6), (0.01, 0.15)])
def test_end_to_end_subpixel(noise, tol_px, seed):
    rng = np.random.default_rng(seed)
    p = ScreenPatterns(512, 256, period_px=16)
    cam_from_screen = Pose.from_rotvec([0.05, -0.1, 0.02], [-0.25, -0.12, 0.6])
    imgs, truth = render_screen_patterns(pinhole_rays(), 160, 120, cam_from_screen, p, pixel_pitch=1e-3,
                                         noise=noise, rng=rng)
    code = decode_screen_patterns(imgs, p)
    on_screen = np.isfinite(truth[..., 0])
    assert on_screen.mean() > 0.5
    # nearly every on-screen pixel decodes, and nothing off-screen does
    assert code.valid[on_screen].mean() > 0.97
    assert not code.valid[~on_screen].any()
    err = np.linalg.norm(code.screen_xy_px[code.valid] - truth[code.valid], axis=1)
    assert np.percentile(err, 99) < tol_px
    pixels, points = code.correspondences(pixel_pitch=1e-3)
    assert pixels.shape[0] == points.shape[0] == code.valid.sum()
    # each metric screen point lies on its pixel's ray
    rays, _ = pinhole_rays()(pixels)
    X = cam_from_screen.apply(points)
    assert np.percentile(rays.distance_to_points(X), 99) < 1e-3 * max(tol_px, 1e-6) * 2


def test_gray_only_resolution_without_phase_would_be_coarse(rng):
    # the phase step is what brings the error from ~0.3 px (pixel quantisation) to ~0.01 px
    p = ScreenPatterns(512, 256, period_px=16)
    cam_from_screen = Pose.from_rotvec([0.05, -0.1, 0.02], [-0.25, -0.12, 0.6])
    imgs, truth = render_screen_patterns(pinhole_rays(), 160, 120, cam_from_screen, p, pixel_pitch=1e-3)
    code = decode_screen_patterns(imgs, p)
    ok = code.valid
    quantised = np.floor(truth[ok] + 0.5)
    assert np.mean(np.abs(quantised - truth[ok])) > 0.1
    assert np.mean(np.abs(code.screen_xy_px[ok] - truth[ok])) < 1e-6


def test_errors():
    with pytest.raises(ValueError, match="n_phase must be >= 3"):
        ScreenPatterns(10, 10, n_phase=2)
    with pytest.raises(ValueError, match="screen_width_px must be a positive integer"):
        ScreenPatterns(0, 10)
    p = ScreenPatterns(16, 16, period_px=4)
    with pytest.raises(ValueError, match=r"decode_screen_patterns: captured must have shape"):
        decode_screen_patterns(np.zeros((3, 4, 4)), p)


SCENE = Pose.from_rotvec([0.05, -0.1, 0.02], [-0.25, -0.12, 0.6])


@pytest.mark.parametrize("noise", [0.01, 0.03, 0.05])
@pytest.mark.parametrize("seed", range(6))
def test_no_off_screen_pixel_is_ever_valid(noise, seed):
    p = ScreenPatterns(512, 256, period_px=16)
    imgs, truth = render_screen_patterns(pinhole_rays(), 160, 120, SCENE, p, pixel_pitch=1e-3, noise=noise,
                                         rng=np.random.default_rng(seed))
    code = decode_screen_patterns(imgs, p)
    on_screen = np.isfinite(truth[..., 0])
    assert not code.valid[~on_screen].any()
    assert code.valid[on_screen].mean() > 0.99
    assert np.isnan(code.screen_xy_px[~code.valid]).all()


@pytest.mark.parametrize("seed", range(3))
def test_pure_noise_decodes_nowhere(seed):
    p = ScreenPatterns(512, 256, period_px=16)
    noise = np.random.default_rng(seed).uniform(size=(len(p), 120, 160))
    assert not decode_screen_patterns(noise, p).valid.any()


def test_inconsistent_patterns_are_invalid():
    # a glint saturates one Gray image over a block: those pixels must not decode to a wrong code
    p = ScreenPatterns(512, 256, period_px=16)
    imgs, truth = render_screen_patterns(pinhole_rays(), 160, 120, SCENE, p, pixel_pitch=1e-3)
    glint = imgs.copy()
    glint[5, 40:60, 60:90] += 1.2  # brighter than the screen: bit 2 of x flips where it was 1
    code = decode_screen_patterns(glint, p)
    ok = code.valid[40:60, 60:90]
    err = np.linalg.norm(code.screen_xy_px[40:60, 60:90][ok] - truth[40:60, 60:90][ok], axis=1)
    assert np.all(err < 1e-6)  # whatever still decodes is right
    assert not ok.any()  # one level no longer explains the pair: the whole block is rejected
    assert np.array_equal(code.valid[:30], decode_screen_patterns(imgs, p).valid[:30])  # elsewhere unchanged


def test_decoder_option_errors():
    p = ScreenPatterns(16, 16, period_px=4)
    imgs = p.images()
    with pytest.raises(TypeError, match="decode_screen_patterns: patterns must be a ScreenPatterns"):
        decode_screen_patterns(imgs, {"screen_width_px": 16})
    with pytest.raises(ValueError, match="decode_screen_patterns: max_inconsistency must be finite and positive"):
        decode_screen_patterns(imgs, p, max_inconsistency=0)
    with pytest.raises(ValueError, match="decode_screen_patterns: captured must be finite"):
        decode_screen_patterns(np.full_like(imgs, np.nan), p)
