"""Rendered images of calibration boards under a known homography, with their exact corners.

Used to test detection (:mod:`raycam.capture.boards`) against ground truth and to time it.
A board point (x, y) in mm maps to the pixel ``H @ (x, y, 1)`` (dehomogenised), pixel (0, 0)
the centre of the top-left pixel. Each pixel is the mean of ``supersample``^2 samples over its
square, so edges are anti-aliased and the corners' sub-pixel positions are unbiased.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["render_board", "board_homography"]


def board_homography(board, width: int, height: int, *, tilt_deg: float = 20.0, roll_deg: float = 10.0,
                     fill: float = 0.6) -> NDArray[np.float64]:
    """A plausible homography: the board centred, ``fill`` of the image wide, turned by
    ``roll_deg`` in the image and tilted by ``tilt_deg`` about its vertical axis (a pinhole
    view). Returns (3,3) mapping board mm to pixels."""
    P = board.points()
    lo, hi = P[:, :2].min(0), P[:, :2].max(0)
    centre, extent = 0.5 * (lo + hi), (hi - lo).max()
    f = 1.2 * width
    z = f * extent / (fill * width)
    t, r = np.radians(tilt_deg), np.radians(roll_deg)
    Ry = np.array([[np.cos(t), 0, np.sin(t)], [0, 1, 0], [-np.sin(t), 0, np.cos(t)]])
    Rz = np.array([[np.cos(r), -np.sin(r), 0], [np.sin(r), np.cos(r), 0], [0, 0, 1]])
    R = Rz @ Ry
    K = np.array([[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]])
    # x_cam = R (x_board - centre) + (0, 0, z), for board points (x, y, 0)
    M = np.c_[R[:, 0], R[:, 1], np.array([0, 0, z]) - R[:, :2] @ centre]
    H = K @ M
    return H / H[2, 2]


def _samples(H: NDArray, width: int, height: int, n: int) -> tuple[NDArray, NDArray]:
    off = (np.arange(n) + 0.5) / n - 0.5
    u = (np.arange(width)[:, None] + off[None, :]).ravel()
    v = (np.arange(height)[:, None] + off[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    Hi = np.linalg.inv(H)
    q = np.stack([uu, vv, np.ones_like(uu)], axis=-1) @ Hi.T
    return q[..., 0] / q[..., 2], q[..., 1] / q[..., 2]


def render_board(board, H: NDArray, width: int, height: int, *, supersample: int = 4,
                 px_per_mm: float = 8.0) -> tuple[NDArray[np.uint8], NDArray[np.float64]]:
    """Render ``board`` (a :class:`~raycam.capture.boards.BoardSpec`) seen through ``H``.

    Args:
        board: chessboard or charuco spec (a quiet zone of one square is drawn white).
        H: (3,3) homography from board mm to pixels.
        width, height: image size.
        supersample: samples per pixel along each axis.
        px_per_mm: resolution of the ChArUco board texture that is sampled.

    Returns:
        image: (height, width) uint8, black 0 and white 255 (dark squares 20, light 235).
        pixels: (N,2) the exact image positions of ``board.points()``.
    """
    import cv2

    from ..capture.boards import parse_board

    board = parse_board(board)
    n = int(supersample)
    x, y = _samples(np.asarray(H, float), width, height, n)
    s = board.square_mm
    if board.kind == "chessboard":
        i, j = np.floor(x / s), np.floor(y / s)
        inside = (i >= -1) & (i <= board.cols - 1) & (j >= -1) & (j <= board.rows - 1)
        dark = inside & ((i + j) % 2 == 0)
        val = np.where(dark, 20.0, 235.0)
    elif board.kind == "charuco":
        ppm = float(px_per_mm)
        size = (int(round(board.cols * s * ppm)), int(round(board.rows * s * ppm)))
        tex = board.charuco_board().generateImage(size, marginSize=0, borderBits=1).astype(np.float32)
        tex = 20 + tex * (215 / 255)
        val = cv2.remap(tex, (x * ppm - 0.5).astype(np.float32), (y * ppm - 0.5).astype(np.float32),
                        cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=235.0).astype(np.float64)
    else:
        raise ValueError(f"render_board: board kind must be chessboard or charuco, got {board.kind!r}")
    img = val.reshape(height, n, width, n).mean(axis=(1, 3))
    P = board.points()
    q = np.c_[P[:, :2], np.ones(len(P))] @ np.asarray(H, float).T
    return np.clip(np.rint(img), 0, 255).astype(np.uint8), q[:, :2] / q[:, 2:]
