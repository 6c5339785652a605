"""Sparse targets: from checkerboard corner detections to per-pixel correspondences.

The generic methods need, for each calibrated pixel, the object point it sees. A checkerboard
gives that only at its detected corners. This module interpolates the object point seen by
any sample pixel from the corners around it, so the per-pixel methods apply to corner
detections:

* ``"homography"``: per checkerboard cell, the homography mapping the cell's 4 image corners
  to its 4 object corners, applied to the pixels inside the cell. Exact for a perspective
  (pinhole) camera; biased where the lens bends the image of a cell (fisheye).
* ``"poly"``: per cell, a smooth map image -> object fitted by least squares to the corners of
  the surrounding 4 x 4 corner block, in coordinates centred and scaled on the cell: a
  homography (which makes it exact for a pinhole camera too) plus a bivariate polynomial
  correction of degree 3 (2 near the border of the detections). It follows the distortion
  across neighbouring cells and averages corner noise; its bias on a fisheye is measured in
  docs/calibration_linear.md.

Frames: image points are (u, v) pixels (DESIGN.md); object points are in the target frame
(z = 0). A pixel outside every complete cell (4 detected corners) gets ``valid = False`` and
NaN.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_choice
from .correspondences import Correspondences, ImageCorrespondences

__all__ = ["interpolate_corners", "correspondences_from_corners", "METHODS"]

METHODS = ("homography", "poly")


def _check(func: str, image_points: ArrayLike, grid_indices: ArrayLike, object_points: ArrayLike,
           pixel_positions: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    ip = as_float_array(func, "image_points", image_points, (None, 2))
    gi = np.asarray(grid_indices)
    if gi.ndim != 2 or gi.shape[1] != 2:
        raise ValueError(f"{func}: grid_indices must have shape (N,2), got {gi.shape}")
    if gi.size and not np.issubdtype(gi.dtype, np.integer):
        raise TypeError(f"{func}: grid_indices must hold integers (row, col), got dtype {gi.dtype}")
    gi = gi.astype(np.int64)
    op = as_float_array(func, "object_points", object_points, [(None, 2), (None, 3)])
    if op.shape[1] == 3:
        if np.abs(op[:, 2]).max(initial=0.0) > 0:
            raise ValueError(f"{func}: object_points must lie on the target plane z = 0")
        op = op[:, :2]
    n = ip.shape[0]
    if gi.shape[0] != n or op.shape[0] != n:
        raise ValueError(f"{func}: image_points, grid_indices and object_points must have the same length, "
                         f"got {n}, {gi.shape[0]} and {op.shape[0]}")
    if n and np.unique(gi, axis=0).shape[0] != n:
        raise ValueError(f"{func}: grid_indices must be distinct")
    pp = as_float_array(func, "pixel_positions", pixel_positions, (None, 2))
    return ip, gi, op, pp


def _homographies(src: NDArray[np.float64], dst: NDArray[np.float64]) -> NDArray[np.float64]:
    """(C,3,3) homographies with dst ~ H src from (C,K,2) point sets, K >= 4 (DLT, SVD; least
    squares for K > 4). ``src`` should be normalised (centred, unit scale)."""
    C = src.shape[0]
    x, y = src[..., 0], src[..., 1]
    X, Y = dst[..., 0], dst[..., 1]
    one, zero = np.ones_like(x), np.zeros_like(x)
    r1 = np.stack([x, y, one, zero, zero, zero, -X * x, -X * y, -X], -1)
    r2 = np.stack([zero, zero, zero, x, y, one, -Y * x, -Y * y, -Y], -1)
    A = np.concatenate([r1, r2], axis=1)  # (C,8,9)
    _, _, Vt = np.linalg.svd(A)
    return Vt[:, -1].reshape(C, 3, 3)


def _monomials(x: NDArray[np.float64], y: NDArray[np.float64], degree: int) -> NDArray[np.float64]:
    return np.stack([x**i * y**j for i in range(degree + 1) for j in range(degree + 1 - i)], -1)


def interpolate_corners(image_points: ArrayLike, grid_indices: ArrayLike, object_points: ArrayLike,
                        pixel_positions: ArrayLike, *, method: str = "poly") -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Object point seen by each sample pixel, interpolated from one image's corner detections.

    Args:
        image_points: (K,2) detected corner positions (u, v), sub-pixel.
        grid_indices: (K,2) int (row, col) of each corner in the checkerboard lattice; cells
            are formed by lattice neighbours (r, c), (r+1, c), (r+1, c+1), (r, c+1).
        object_points: (K,2) or (K,3) with z = 0: the corners in the target frame.
        pixel_positions: (P,2) image positions (u, v) of the sample pixels.
        method: ``"homography"`` (per cell) or ``"poly"`` (local polynomial, default).

    Returns:
        points: (P,3) object points (z = 0), NaN where ``valid`` is False.
        valid: (P,) bool: the pixel lies in a cell whose 4 corners were detected.

    Raises:
        ValueError: bad shapes, NaN, repeated grid indices, non-planar object points, an
            unknown method. TypeError: non-integer grid indices.
    """
    func = "interpolate_corners"
    check_choice(func, "method", method, METHODS)
    ip, gi, op, pp = _check(func, image_points, grid_indices, object_points, pixel_positions)
    P = pp.shape[0]
    out = np.full((P, 3), np.nan)
    valid = np.zeros(P, dtype=bool)
    if ip.shape[0] < 4:
        return out, valid
    lookup = {(int(r), int(c)): k for k, (r, c) in enumerate(gi)}
    cells = [(r, c) for (r, c) in lookup if (r + 1, c) in lookup and (r + 1, c + 1) in lookup and (r, c + 1) in lookup]
    if not cells:
        return out, valid
    quad = np.array([[lookup[(r, c)], lookup[(r + 1, c)], lookup[(r + 1, c + 1)], lookup[(r, c + 1)]] for r, c in cells])
    centre = ip[quad].mean(axis=1)  # (C,2)
    size = np.linalg.norm(ip[quad] - centre[:, None], axis=2).mean(axis=1)  # (C,)
    src = (ip[quad] - centre[:, None]) / size[:, None, None]  # cell-normalised image coordinates
    H = _homographies(src, op[quad])
    lo, hi = ip[quad].min(axis=1), ip[quad].max(axis=1)
    for ci, (r, c) in enumerate(cells):
        inbox = np.flatnonzero(np.all((pp >= lo[ci]) & (pp <= hi[ci]), axis=1))
        if inbox.size == 0:
            continue
        xy = (pp[inbox] - centre[ci]) / size[ci]
        XY = _apply_h(H[ci], xy)
        # inside the cell <=> inside the object square spanned by the cell's corners
        corners = op[quad[ci]]
        a, b = corners[1] - corners[0], corners[3] - corners[0]
        st = np.linalg.solve(np.stack([a, b], 1), (XY - corners[0]).T).T
        inside = np.all((st >= -1e-12) & (st <= 1 + 1e-12), axis=1) & ~valid[inbox]
        if not inside.any():
            continue
        idx = inbox[inside]
        if method == "poly":
            XY = _poly_map(ip, op, lookup, r, c, centre[ci], size[ci], pp[idx], XY[inside])
        else:
            XY = XY[inside]
        out[idx, :2] = XY
        out[idx, 2] = 0.0
        valid[idx] = True
    return out, valid


def _poly_map(ip: NDArray[np.float64], op: NDArray[np.float64], lookup: dict, r: int, c: int, centre: NDArray[np.float64],
              size: float, pix: NDArray[np.float64], fallback: NDArray[np.float64]) -> NDArray[np.float64]:
    """Least-squares polynomial image -> object map over a 4 x 4 corner block containing cell
    (r, c), evaluated at ``pix``.

    The block is the centred one (rows r-1..r+2) unless a shifted one (towards the inside of
    the detections) holds more corners. The degree is 3, lowered so that it never exceeds
    (number of distinct lattice rows or columns in the block) - 1 -- a cubic along a
    direction sampled by 3 rows is undetermined -- and the fit needs 2 corners more than
    coefficients; below degree 2 the cell's homography values are kept.
    """
    best: list[int] = []
    for dr in (-1, -2, 0):
        for dc in (-1, -2, 0):
            ks = [lookup[(rr, cc)] for rr in range(r + dr, r + dr + 4) for cc in range(c + dc, c + dc + 4) if (rr, cc) in lookup]
            if len(ks) > len(best):
                best = ks
    rows = {int(k) for k in best}
    lat = np.array([key for key, k in lookup.items() if k in rows])
    degree = min(3, len(np.unique(lat[:, 0])) - 1, len(np.unique(lat[:, 1])) - 1)
    while degree >= 2 and len(best) < (degree + 1) * (degree + 2) // 2 + 2:
        degree -= 1
    if degree < 2:
        return fallback
    xy = (ip[best] - centre) / size
    H = _homographies(xy[None], op[best][None])[0]
    base = _apply_h(H, xy)
    coef = np.linalg.lstsq(_monomials(xy[:, 0], xy[:, 1], degree), op[best] - base, rcond=None)[0]
    q = (pix - centre) / size
    return _apply_h(H, q) + _monomials(q[:, 0], q[:, 1], degree) @ coef


def _apply_h(H: NDArray[np.float64], xy: NDArray[np.float64]) -> NDArray[np.float64]:
    h = np.hstack([xy, np.ones((xy.shape[0], 1))]) @ H.T
    return h[:, :2] / h[:, 2:3]


def correspondences_from_corners(detections: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike]], pixel_positions: ArrayLike, *,
                                 method: str = "poly", metadata: dict | None = None) -> Correspondences:
    """Per-pixel correspondences of a planar target from per-image corner detections.

    Args:
        detections: per image, ``(image_points (K,2), grid_indices (K,2), object_points (K,2|3))``.
        pixel_positions: (P,2) the sample pixels (u, v); pixel id i is row i.
        method: see :func:`interpolate_corners`.
        metadata: stored in the result (the method is added as ``"sparse_method"``).

    Returns:
        A planar :class:`raycam.capture.Correspondences` over the P sample pixels; each image
        lists the pixels that fall inside its detected cells.
    """
    func = "correspondences_from_corners"
    pp = as_float_array(func, "pixel_positions", pixel_positions, (None, 2))
    images = []
    for j, det in enumerate(detections):
        if not isinstance(det, (tuple, list)) or len(det) != 3:
            raise ValueError(f"{func}: detections[{j}] must be (image_points, grid_indices, object_points)")
        pts, ok = interpolate_corners(*det, pp, method=method)
        ids = np.flatnonzero(ok)
        images.append(ImageCorrespondences(ids, pts[ids], image_points=pp[ids]))
    meta = dict(metadata or {})
    meta["sparse_method"] = method
    return Correspondences(tuple(images), pp.shape[0], planar=True, pixel_positions=pp, metadata=meta)
