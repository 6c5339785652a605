"""Dense pixel -> screen correspondences from structured-light images of a flat screen.

The seed's footnote: "a flat screen as calibration grid, taking images of several black & white
patterns that together uniquely encode the position of pixels on the screen". raycam encodes
each screen axis with a binary reflected Gray code (each bit shown with its inverse, so the
per-pixel threshold needs no calibration) and refines the integer code with a sinusoidal
phase shift (``n_phase`` images of period ``period_px``) to a sub-pixel screen position.

    patterns = ScreenPatterns(screen_width_px=1920, screen_height_px=1080)
    stack = patterns.images()                  # (K, 1080, 1920) float in [0, 1]: show these
    captured = ...                             # (K, H, W) camera images, in the same order
    code = decode_screen_patterns(captured, patterns)
    code.screen_xy_px, code.valid              # (H, W, 2) screen pixel per camera pixel

``render_screen_patterns`` simulates the captures for any ray source (a simulated device) so
the whole chain is tested end to end.
"""

from __future__ import annotations

from dataclasses import dataclass
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterator

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_ndarray, check_positive, resolve_threads

__all__ = ["ScreenPatterns", "ScreenDecoding", "decode_screen_patterns", "render_screen_patterns", "gray_encode", "gray_decode"]


def gray_encode(n: ArrayLike) -> NDArray[np.int64]:
    """Binary reflected Gray code of non-negative integers."""
    n = np.asarray(n, dtype=np.int64)
    return n ^ (n >> 1)


def gray_decode(g: ArrayLike) -> NDArray[np.int64]:
    """Inverse of :func:`gray_encode`."""
    g = np.asarray(g, dtype=np.int64).copy()
    shift = g >> 1
    while np.any(shift):
        g ^= shift
        shift >>= 1
    return g


@dataclass(frozen=True)
class ScreenPatterns:
    """The pattern sequence for a screen of ``screen_width_px x screen_height_px`` pixels.

    Order of the sequence, for axis x then axis y: for each Gray-code bit (most significant
    first) the pattern and its inverse, then ``n_phase`` sinusoids shifted by 2 pi k / n_phase.
    """

    screen_width_px: int
    screen_height_px: int
    period_px: int = 16
    n_phase: int = 4

    def __post_init__(self):
        for name in ("screen_width_px", "screen_height_px", "period_px", "n_phase"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"ScreenPatterns: {name} must be a positive integer, got {v!r}")
        if self.n_phase < 3:
            raise ValueError(f"ScreenPatterns: n_phase must be >= 3, got {self.n_phase}")
        if self.period_px < 4:
            raise ValueError(f"ScreenPatterns: period_px must be >= 4, got {self.period_px}")

    def bits(self, axis: int) -> int:
        size = self.screen_width_px if axis == 0 else self.screen_height_px
        return max(1, int(np.ceil(np.log2(size))))

    def __len__(self) -> int:
        return sum(2 * self.bits(a) + self.n_phase for a in (0, 1))

    def values(self, screen_xy_px: ArrayLike) -> NDArray[np.float64]:
        """Intensities (K, ...) of every pattern at continuous screen positions (..., 2).

        Gray-code patterns are constant over each screen pixel (pixel i covers [i - 0.5, i + 0.5));
        the sinusoids are evaluated at the continuous position.
        """
        return np.stack(list(self.iter_values(screen_xy_px)))

    def iter_values(self, screen_xy_px: ArrayLike) -> Iterator[NDArray[np.float64]]:
        """The rows of :meth:`values` one pattern at a time (K arrays of shape ``(...)``)."""
        s = np.asarray(screen_xy_px, dtype=np.float64)
        for axis in (0, 1):
            c = s[..., axis]
            code = gray_encode(np.floor(c + 0.5).astype(np.int64).clip(0, None))
            for b in reversed(range(self.bits(axis))):
                bit = ((code >> b) & 1).astype(np.float64)
                yield bit
                yield 1.0 - bit
            for k in range(self.n_phase):
                yield 0.5 + 0.5 * np.cos(2 * np.pi * c / self.period_px - 2 * np.pi * k / self.n_phase)

    def images(self) -> NDArray[np.float64]:
        """(K, screen_height_px, screen_width_px) patterns to display, values in [0, 1]."""
        y, x = np.mgrid[0:self.screen_height_px, 0:self.screen_width_px]
        return self.values(np.stack([x, y], -1).astype(np.float64))


@dataclass(frozen=True)
class ScreenDecoding:
    """Per camera pixel: the screen position it sees.

    Attributes:
        screen_xy_px: (H, W, 2) screen position in screen pixels (NaN where not valid).
        valid: (H, W) bool: enough contrast in every bit, consistent code and phase.
        modulation: (H, W) amplitude of the decoded sinusoid (a confidence).
    """

    screen_xy_px: NDArray[np.float64]
    valid: NDArray[np.bool_]
    modulation: NDArray[np.float64]

    def correspondences(self, pixel_pitch: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Valid pixels (N,2) (u, v) and the screen points (N,3) in metric units (z = 0)."""
        v, u = np.nonzero(self.valid)
        xy = self.screen_xy_px[v, u] * float(pixel_pitch)
        return np.c_[u, v].astype(np.float64), np.c_[xy, np.zeros(len(xy))]


#: camera pixels decoded at a time (one task of the thread pool); fixed, so that the result does
#: not depend on the number of threads
DECODE_BLOCK_PIXELS = 1 << 15


def _as_stack(fn: str, captured: ArrayLike, k: int) -> NDArray:
    """The (K, H, W) real stack as it is (uint8, float32, ... kept: no float64 copy of it all)."""
    img = as_ndarray(fn, "captured", captured)
    if img.dtype == bool or not (np.issubdtype(img.dtype, np.integer) or np.issubdtype(img.dtype, np.floating)):
        raise TypeError(f"{fn}: captured must be a real numeric array, got dtype {img.dtype}")
    if img.ndim != 3 or img.shape[0] != k:
        raise ValueError(f"{fn}: captured must have shape ({k}, H, W), got {img.shape}")
    return img


def _for_blocks(n_threads: int, blocks: list[tuple[int, int]], work: Callable[[int, int], None]) -> None:
    """work(r0, r1) for every row block, on a pool of n_threads (NumPy releases the GIL)."""
    if n_threads == 1 or len(blocks) == 1:
        for r0, r1 in blocks:
            work(r0, r1)
        return
    with ThreadPoolExecutor(max_workers=n_threads) as pool:
        for f in [pool.submit(work, r0, r1) for r0, r1 in blocks]:
            f.result()  # re-raises a block's error


def decode_screen_patterns(captured: ArrayLike, patterns: ScreenPatterns, *, min_contrast: float = 0.1,
                           max_code_phase_disagreement_px: float = 1.0,
                           max_inconsistency: float = 0.35, threads: int | None = None) -> ScreenDecoding:
    """Decode a captured pattern stack into screen positions.

    A pixel is valid only when every test of a lit, consistent screen pixel passes:

    - contrast: each Gray bit differs from its inverse by more than ``min_contrast`` of the
      pixel's own dynamic range AND of the stack's (the 99th percentile of the per-pixel
      ranges), so a pixel that only sees noise around the ambient level never decodes;
    - consistency: a bit and its inverse sum to the same level for every bit
      (``I + I' = dark + bright``) with the same swing ``|I - I'|``, and the sinusoids oscillate
      about that level; deviations above ``max_inconsistency`` of the swing mark the pixel
      invalid (raise it for optics that blur the finest bits);
    - the code lies on the screen and the phase-refined position agrees with it to within
      ``max_code_phase_disagreement_px``.

    The stack is decoded in blocks of :data:`DECODE_BLOCK_PIXELS` camera pixels (whole rows),
    converted one block at a time: float64 captures are decoded in float64, every other dtype
    (uint8, uint16, float32 as a camera gives them) in float32, so the memory beyond the stack
    itself is that of the outputs. The blocks run on ``threads`` threads; the result is
    identical for any number of threads (the blocks do not depend on it).

    Args:
        captured: (K, H, W) camera images of the K patterns, in the order of
            :class:`ScreenPatterns` (any intensity scale, integer or floating dtype).
        patterns: the sequence that was shown.
        min_contrast: see above (a fraction in (0, 1)).
        max_code_phase_disagreement_px: the phase-refined position must lie within this distance
            of the Gray-code pixel; larger disagreements (wrong bits) are marked invalid.
        max_inconsistency: tolerance of the consistency test, a fraction of the bit swing.
        threads: worker threads (None: all cores, 1: serial).

    Returns:
        A :class:`ScreenDecoding`.

    Raises:
        ValueError: a stack of the wrong length, NaN/inf, non-positive tolerances, threads < 1.
        TypeError: ``patterns`` is not a ScreenPatterns; a non-numeric stack.
    """
    fn = "decode_screen_patterns"
    if not isinstance(patterns, ScreenPatterns):
        raise TypeError(f"{fn}: patterns must be a ScreenPatterns, got {type(patterns).__name__}")
    img = _as_stack(fn, captured, len(patterns))
    check_positive(fn, "min_contrast", min_contrast)
    check_positive(fn, "max_code_phase_disagreement_px", max_code_phase_disagreement_px)
    check_positive(fn, "max_inconsistency", max_inconsistency)
    n_threads = resolve_threads(fn, "threads", threads)
    work = np.float64 if img.dtype == np.float64 else np.float32
    h, w = img.shape[1:]
    rows = max(1, DECODE_BLOCK_PIXELS // max(w, 1))
    blocks = [(r, min(r + rows, h)) for r in range(0, h, rows)]
    span = np.empty((h, w), dtype=work)

    def span_block(r0: int, r1: int) -> None:
        b = img[:, r0:r1]
        if work is np.float64 or np.issubdtype(img.dtype, np.floating):
            bad = ~np.isfinite(b).all(axis=(1, 2))
            if bad.any():
                raise ValueError(f"{fn}: captured must be finite, got NaN or inf in image {int(np.argmax(bad))}")
        np.subtract(b.max(axis=0), b.min(axis=0), out=span[r0:r1], dtype=work)

    _for_blocks(n_threads, blocks, span_block)
    stack_span = float(np.percentile(span, 99)) if span.size else 0.0
    xy = np.empty((h, w, 2))
    valid = np.empty((h, w), dtype=bool)
    mod = np.empty((h, w))
    tol = (float(min_contrast), float(max_code_phase_disagreement_px), float(max_inconsistency))

    def decode_block(r0: int, r1: int) -> None:
        xy[r0:r1], valid[r0:r1], mod[r0:r1] = _decode_block(img[:, r0:r1].astype(work), span[r0:r1], stack_span,
                                                            patterns, *tol)

    _for_blocks(n_threads, blocks, decode_block)
    return ScreenDecoding(xy, valid, mod)


def _median_min_max(a: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """np.median(a, axis=0) (the same numbers), a.min(axis=0) and a.max(axis=0), from one sort
    of the pixels' values made contiguous (4x faster than np.median's partition on axis 0,
    and 1.6x faster again than sorting along axis 0)."""
    s = np.ascontiguousarray(np.moveaxis(a, 0, -1))
    s.sort(axis=-1)
    m = a.shape[0] // 2
    med = s[..., m] if a.shape[0] % 2 else 0.5 * (s[..., m - 1] + s[..., m])
    return med, s[..., 0], s[..., -1]


def _decode_block(img: NDArray, span: NDArray, stack_span: float, patterns: ScreenPatterns, min_contrast: float,
                  max_code_phase_disagreement_px: float, max_inconsistency: float):
    """decode_screen_patterns on one block (K, h, w) of the stack, its per-pixel span (h, w)."""
    rng = np.maximum(span, np.finfo(span.dtype).tiny)
    valid = span > min_contrast * stack_span
    contrast = min_contrast * np.maximum(rng, stack_span)
    xy = np.empty(img.shape[1:] + (2,))
    mod = np.full(img.shape[1:], np.inf, dtype=img.dtype)
    sums, swings = [], []
    k = 0
    shifts = 2 * np.pi * np.arange(patterns.n_phase) / patterns.n_phase
    for axis in (0, 1):
        nb = patterns.bits(axis)
        code = np.zeros(img.shape[1:], dtype=np.int32)  # < 2^31 for any screen: half the int64 traffic
        for _ in range(nb):
            diff = img[k] - img[k + 1]
            swing = np.abs(diff)
            valid &= swing > contrast
            sums.append(img[k] + img[k + 1])
            swings.append(swing)
            code = (code << 1) | (diff > 0)
            k += 2
        integer = gray_decode(code).astype(np.float64)
        ph = img[k:k + patterns.n_phase]
        k += patterns.n_phase
        # I_k = a + b cos(phi - s_k): phi = atan2(sum I_k sin s_k, sum I_k cos s_k), summed in a
        # fixed order (no BLAS: its blocking may depend on the thread count)
        sn = sum(float(np.sin(s)) * ph[q] for q, s in enumerate(shifts))
        cs = sum(float(np.cos(s)) * ph[q] for q, s in enumerate(shifts))
        phi = np.arctan2(sn, cs)
        amplitude = 2.0 * np.hypot(sn, cs) / patterns.n_phase
        mod = np.minimum(mod, amplitude / rng)
        sums.append(2.0 * ph.mean(axis=0))  # the sinusoids' mean level, as a bit-pair sum
        frac = phi.astype(np.float64) / (2 * np.pi) * patterns.period_px  # position modulo the period
        # the refined position nearest the Gray-code pixel with the measured phase
        refined = frac + patterns.period_px * np.round((integer - frac) / patterns.period_px)
        valid &= np.abs(refined - integer) <= max_code_phase_disagreement_px
        size = patterns.screen_width_px if axis == 0 else patterns.screen_height_px
        valid &= (integer >= 0) & (integer < size)
        xy[..., axis] = refined
    # consistency: one dark level and one bright level explain every pattern of the pixel
    # |x - m| <= c for every x of a pixel iff it holds for its smallest and largest x (rounding
    # is monotonic and fl(x - m) = -fl(m - x)): the same test as on every x
    swing, lo, hi = _median_min_max(np.stack(swings))
    tol = max_inconsistency * swing
    valid &= (hi - swing <= tol) & (swing - lo <= tol)
    level, lo, hi = _median_min_max(np.stack(sums))
    valid &= (hi - level <= tol) & (level - lo <= tol)
    valid &= mod > min_contrast
    xy[~valid] = np.nan
    return xy, valid, mod


def render_screen_patterns(
    rays_of_pixels: Callable[[NDArray[np.float64]], tuple[object, NDArray[np.bool_]]],
    width: int,
    height: int,
    cam_from_screen,
    patterns: ScreenPatterns,
    pixel_pitch: float,
    *,
    noise: float = 0.0,
    ambient: float = 0.05,
    rng: np.random.Generator | None = None,
    dtype: type = np.float64,
) -> tuple[NDArray, NDArray[np.float64]]:
    """Simulate the camera images of the screen showing each pattern.

    Each camera pixel's ray (``rays_of_pixels(pixels (N,2)) -> (Rays, valid)``, in the camera
    frame) is intersected with the screen plane z = 0 of the screen frame; pixels that miss the
    screen see only the ambient level. The images are made one pattern at a time, so the memory
    beyond the output is a few arrays of one image.

    Args:
        width, height: camera image size.
        cam_from_screen: raycam Pose of the screen in the camera frame.
        pixel_pitch: screen pixel size in metric units.
        noise: Gaussian noise sigma on the [0, 1] intensities.
        dtype: of the images: ``np.float64`` (the default; intensities in [0, 1] plus noise),
            ``np.float32`` (the same, its noise drawn in float32), or ``np.uint8`` (a camera's
            8 bits: ``round(255 * intensity)`` clipped to [0, 255]).

    Returns:
        captured: (K, height, width) images.
        truth_xy_px: (height, width, 2) the true screen position per camera pixel (NaN off screen).
    """
    fn = "render_screen_patterns"
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float64), np.dtype(np.float32), np.dtype(np.uint8)):
        raise ValueError(f"{fn}: dtype must be float64, float32 or uint8, got {dt}")
    rng = np.random.default_rng(0) if rng is None else rng
    v, u = np.mgrid[0:height, 0:width]
    px = np.c_[u.ravel(), v.ravel()].astype(np.float64)
    rays, ok = rays_of_pixels(px)
    screen_from_cam = cam_from_screen.inverse()
    R, t = np.asarray(screen_from_cam.R), np.asarray(screen_from_cam.t)
    o = np.nan_to_num(rays.origins) @ R.T + t
    d = np.nan_to_num(rays.directions) @ R.T
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = -o[:, 2] / d[:, 2]
    hit = ok & np.isfinite(lam) & (lam > 0)
    P = o + lam[:, None] * d
    s = P[:, :2] / pixel_pitch
    hit &= np.all((s >= -0.5) & (s < [patterns.screen_width_px - 0.5, patterns.screen_height_px - 0.5]), axis=1)
    s[~hit] = 0.0
    out = np.empty((len(patterns), height * width), dtype=dt)
    work = np.float64 if dt == np.float64 else np.float32
    gain = np.where(hit, 1 - 2 * ambient, 0.0).astype(work)  # off the screen: the ambient level only
    for k, val in enumerate(patterns.iter_values(s)):
        val = ambient + gain * val.astype(work, copy=False)
        if noise > 0:
            if dt == np.float64:
                val = val + noise * rng.normal(size=val.shape)
            else:
                val = val + noise * rng.standard_normal(size=val.shape, dtype=np.float32)
        if dt == np.uint8:
            val = np.rint(val * 255, out=val)
            np.clip(val, 0, 255, out=val)
        out[k] = val
    truth = np.where(hit[:, None], s, np.nan).reshape(height, width, 2)
    return out.reshape(len(patterns), height, width), truth
