"""Checkerboard corner detection through OpenCV (the ``vision`` extra).

Gives sparse pixel -> target-point correspondences for a planar checkerboard; the per-pixel
calibration methods use them after interpolation (raycam.capture.corner_interpolation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["CheckerboardDetection", "detect_checkerboard", "checkerboard_points"]


@dataclass(frozen=True)
class CheckerboardDetection:
    """Detected inner corners of a checkerboard in one image.

    Attributes:
        found: whether the whole pattern was found (if False the arrays are empty).
        pixels: (N,2) corner positions (u, v), (0, 0) = centre of the top-left pixel.
        points: (N,3) the matching board points (z = 0), in the unit of ``square_size``.
        point_ids: (N,) int, row-major index of each corner on the board.
    """

    found: bool
    pixels: NDArray[np.float64]
    points: NDArray[np.float64]
    point_ids: NDArray[np.int64]


def checkerboard_points(columns: int, rows: int, square_size: float) -> NDArray[np.float64]:
    """(rows*columns, 3) inner-corner coordinates, row-major, z = 0."""
    u, v = np.meshgrid(np.arange(columns), np.arange(rows))
    return np.c_[u.ravel(), v.ravel(), np.zeros(u.size)] * float(square_size)


def detect_checkerboard(image: ArrayLike, columns: int, rows: int, square_size: float = 1.0) -> CheckerboardDetection:
    """Find the ``columns x rows`` inner corners of a checkerboard.

    Uses OpenCV's sector-based detector (``findChessboardCornersSB``, sub-pixel by design) and
    falls back to the classic detector with ``cornerSubPix`` refinement.

    Args:
        image: (H,W) or (H,W,3) uint8 image.
        columns, rows: number of inner corners along the board's x and y.
        square_size: edge of one square, in the unit the points should have.

    Raises:
        ImportError: if OpenCV is not installed (``pip install "raycam[vision]"``).
        ValueError: bad image or pattern size.
    """
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover - the tests run with the vision extra
        raise ImportError('detect_checkerboard needs OpenCV: pip install "raycam[vision]"') from exc
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] in (3, 4):
        img = cv2.cvtColor(img[..., :3].astype(np.uint8), cv2.COLOR_BGR2GRAY)
    if img.ndim != 2 or img.size == 0:
        raise ValueError(f"detect_checkerboard: image must have shape (H,W) or (H,W,3), got {np.shape(image)}")
    img = np.ascontiguousarray(img, dtype=np.uint8)
    for name, value in (("columns", columns), ("rows", rows)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 2:
            raise ValueError(f"detect_checkerboard: {name} must be an integer >= 2, got {value!r}")
    if not square_size > 0:
        raise ValueError(f"detect_checkerboard: square_size must be positive, got {square_size!r}")
    pattern = (int(columns), int(rows))
    ok, corners = cv2.findChessboardCornersSB(img, pattern, flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    if not ok:
        ok, corners = cv2.findChessboardCorners(img, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        if ok:
            crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-3)
            corners = cv2.cornerSubPix(img, corners, (5, 5), (-1, -1), crit)
    if not ok:
        empty = np.zeros((0, 2))
        return CheckerboardDetection(False, empty, np.zeros((0, 3)), np.zeros(0, dtype=np.int64))
    px = corners.reshape(-1, 2).astype(np.float64)
    pts = checkerboard_points(pattern[0], pattern[1], square_size)
    return CheckerboardDetection(True, px, pts, np.arange(len(px), dtype=np.int64))
