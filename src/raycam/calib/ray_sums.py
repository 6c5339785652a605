"""Per-pixel running moment sums of the posed points, for incremental ray fits.

The incremental calibration (:mod:`raycam.calib.pipeline`) fits one ray per pixel to the
pixel's points mapped into the reference frame by the posed images. Refitting every ray from
every posed image after each added image costs O(posed images x pixels) per image; the fits
need only each pixel's count, first and second moments, which an added image updates in
O(its observations). While the poses of the summed images (and the central model's centre)
stay as they were, :class:`RaySums` adds images and refits only the rays that gained points;
when a pose changes (a bundle adjustment) the caller starts new sums.

The fits are those of :func:`raycam.calib._common.fit_central` and
:func:`raycam.calib._common.fit_lines` (with the ``min_extent`` test of
``tests/calib/test_ray_sums._fit_rays``), computed from the moments: central, ``S = sum (X - O)(X - O)^T``
summed directly (the points are shifted by O); non-central, each pixel's points shifted by its
first point ``c`` (``S = s2 - s1 s1^T / n``, no cancellation at the scale of the scene), so the
rays agree with the batch fits to rounding (tests/calib/test_ray_sums.py).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .. import _core
from .._validate import resolve_threads
from ._common import top_eigen

#: relative margin of the span bounds below which a non-central ray's extent is measured from
#: its points rather than decided from its variance
_SPAN_MARGIN = 1e-7


class RaySums:
    """Moment sums of each pixel's reference-frame points over a set of posed images.

    Args:
        model: ``"central"`` or ``"noncentral"``.
        P: (n_images, n_pixels, 3) object points; V: (n_images, n_pixels) observed.
        centre: (3,) the optical centre (central; the sums are valid for this centre only).
        min_extent: non-central rays whose points span less than this along the line get no ray.
        min_points: observations a non-central ray needs.
        threads: threads of the fits' eigen decompositions (None: all cores; the rays do not
            depend on it).
    """

    def __init__(self, model: str, P: NDArray[np.float64], V: NDArray[np.bool_],
                 centre: NDArray[np.float64] | None, min_extent: float = 0.0, min_points: int = 2,
                 threads: int | None = 1):
        self.model, self.P, self.V = model, P, V
        self.threads = resolve_threads("RaySums", "threads", threads)
        self.central = model == "central"
        self.centre = None if centre is None else np.array(centre, dtype=np.float64)
        self.min_extent, self.min_points = float(min_extent), int(min_points)
        n_pix = V.shape[1]
        self.images: list[int] = []
        self.poses: dict[int, tuple[NDArray[np.float64], NDArray[np.float64]]] = {}
        self.n = np.zeros(n_pix, np.int64)
        self.c = np.zeros((n_pix, 3)) if self.central else np.full((n_pix, 3), np.nan)
        if self.central:
            self.c[:] = self.centre
        self.s1 = np.zeros((n_pix, 3))
        self.s2 = np.zeros((n_pix, 3, 3))
        # the fits (non-central: before anchoring) of the rays, refreshed where dirty
        self.o = np.full((n_pix, 3), np.nan)
        self.d = np.full((n_pix, 3), np.nan)
        self.ok = np.zeros(n_pix, bool)
        self.dirty = np.zeros(n_pix, bool)

    def holds(self, order: list[int], R: NDArray[np.float64], t: NDArray[np.float64],
              centre: NDArray[np.float64] | None) -> bool:
        """Whether every summed image is still in ``order`` with the pose it was summed with
        (and, central, the centre is the same): then only images need adding."""
        if self.central and (centre is None or not np.array_equal(centre, self.centre)):
            return False
        posed = set(order)
        return all(j in posed and np.array_equal(R[j], self.poses[j][0]) and np.array_equal(t[j], self.poses[j][1])
                   for j in self.images)

    def add(self, j: int, R: NDArray[np.float64], t: NDArray[np.float64]) -> None:
        """Add image ``j`` posed by ``ref_from_object = (R, t)``: O(its pixels), in one C++ pass
        (``raycam/ray_sums.h``: each observed point posed, shifted, added to the pixel's sums)."""
        R, t = np.ascontiguousarray(R, dtype=np.float64), np.ascontiguousarray(t, dtype=np.float64)
        _core.ray_sums_add(np.ascontiguousarray(self.P[j], dtype=np.float64), np.ascontiguousarray(self.V[j]), R, t,
                           self.central, self.n, self.c, self.s1, self.s2, self.dirty)
        self.images.append(int(j))
        self.poses[int(j)] = (np.array(R, dtype=np.float64), np.array(t, dtype=np.float64))

    def sum_points(self) -> NDArray[np.float64]:
        """(n_pixels, 3) sum of each pixel's points (zero where unobserved)."""
        return np.where(self.n[:, None] > 0, self.s1 + self.n[:, None] * np.nan_to_num(self.c), 0.0)

    def fit(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
        """Origins, directions, valid of every pixel's ray (copies); refits the dirty rays only.
        Non-central lines are not anchored (``engine._anchor_lines``)."""
        idx = np.flatnonzero(self.dirty)
        self.dirty[idx] = False
        enough = self.n[idx] >= (1 if self.central else self.min_points)
        few = idx[~enough]
        self.o[few] = self.d[few] = np.nan
        self.ok[few] = False
        if enough.any():
            self._fit(idx[enough], self.n[idx[enough]])
        return self.o.copy(), self.d.copy(), self.ok.copy()

    def _fit(self, idx: NDArray[np.int64], n: NDArray[np.int64]) -> None:
        s1 = self.s1[idx]
        if self.central:
            d = top_eigen(self.s2[idx], self.threads)[1]
            sgn = np.sign(np.einsum("na,na->n", s1, d))
            sgn[sgn == 0] = 1.0
            self.d[idx] = d * sgn[:, None]
            self.o[idx] = self.centre
            self.ok[idx] = True
            return
        m = s1 / n[:, None]
        S = self.s2[idx] - s1[:, :, None] * m[:, None, :]
        lam_max, d = top_eigen(S, self.threads)
        mean = self.c[idx] + m
        o = mean - np.einsum("na,na->n", mean, d)[:, None] * d
        keep = np.ones(idx.size, bool)
        if self.min_extent > 0:
            keep = self._spans_enough(idx, n, d, lam_max)
        o[~keep] = np.nan
        d[~keep] = np.nan
        self.o[idx], self.d[idx], self.ok[idx] = o, d, keep

    def _spans_enough(self, idx, n, d, lam_max) -> NDArray[np.bool_]:
        """Whether the points of each ray span >= min_extent along d. The range R of n values of
        variance s^2 satisfies 2 s <= R <= s sqrt(2 n): only rays between the bounds are
        measured from their points."""
        sigma = np.sqrt(np.maximum(lam_max, 0.0) / n)
        lo, hi = 2.0 * sigma, sigma * np.sqrt(2.0 * n)
        strong = lo >= self.min_extent * (1 + _SPAN_MARGIN)
        weak = hi < self.min_extent * (1 - _SPAN_MARGIN)
        amb = np.flatnonzero(~strong & ~weak)
        if amb.size:
            rows = idx[amb]
            top = np.full(amb.size, -np.inf)
            bottom = np.full(amb.size, np.inf)
            for j in self.images:
                sel = np.flatnonzero(self.V[j, rows])
                R, t = self.poses[j]
                lam = np.einsum("na,na->n", self.P[j, rows[sel]] @ R.T + t, d[amb[sel]])
                top[sel] = np.maximum(top[sel], lam)
                bottom[sel] = np.minimum(bottom[sel], lam)
            strong[amb] = (top - bottom) >= self.min_extent
        return strong
