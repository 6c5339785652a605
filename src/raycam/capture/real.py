"""Real corner detections -> generic calibration data, and the held-out evaluation.

The generic (per-pixel) calibration needs the *same* pixel to see the target in several
images. Checkerboard corners land on different pixels in every image, so a corner id is not
a pixel. Instead we fix a regular grid of sample pixels over the image and, in every view,
interpolate the target point each sample pixel sees from the detected corners around it
(:func:`raycam.capture.corner_interpolation.interpolate_corners`). A sample pixel outside the view's detected
cells simply has no observation in that view.

Frames and units: target points in the target frame, in the data set's unit (mm or cm);
pixels (u, v) in raycam's convention (DESIGN.md), which the loaders' data already follow
(tests/capture/test_datasets.py settles it by reprojection). A planar target seen from its +z
side is turned by 180 degrees about x (see :func:`dataset_correspondences`, ``side``), because
the planar methods would otherwise return the mirror image of the camera.

The evaluation follows BabelCalib's protocol: keep the calibration fixed, estimate the pose
of each held-out view from its corners (rays of the calibrated camera at the corner pixels
-> generalized absolute pose), project the target points with the calibrated camera
(:meth:`raycam.models.GenericCamera.project`) and report the RMS pixel distance to the
detected corners.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from .._validate import check_choice
from ..geometry import Pose
from .corner_interpolation import METHODS, interpolate_corners
from .correspondences import Correspondences, ImageCorrespondences
from .datasets import TargetDataset, TargetView

__all__ = [
    "lattice_indices",
    "sample_grid",
    "camera_side",
    "board_frames",
    "dataset_correspondences",
    "ViewError",
    "HeldOutEvaluation",
    "evaluate_held_out",
    "rig_centres",
]


def lattice_indices(points: NDArray[np.float64], spacing: float | None = None) -> NDArray[np.int64]:
    """(row, col) lattice indices of planar checkerboard points (z = 0, square lattice).

    Args:
        points: (K,3) target points on z = 0, on a square lattice aligned with x and y.
        spacing: the lattice step; default the smallest non-zero coordinate difference.

    Returns:
        (K,2) int64 (row along y, col along x), counted from the smallest coordinate.

    Raises:
        ValueError: points off z = 0, or not on the lattice (an off-lattice point would
            silently form wrong cells).
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"lattice_indices: points must have shape (K,3), got {P.shape}")
    if np.abs(P[:, 2]).max(initial=0.0) > 1e-9:
        raise ValueError("lattice_indices: points must lie on z = 0 (a planar target)")
    xy = P[:, :2] - P[:, :2].min(axis=0)
    if spacing is None:
        steps = np.concatenate([np.diff(np.unique(np.round(xy[:, k], 9))) for k in (0, 1)])
        steps = steps[steps > 1e-9]
        if steps.size == 0:
            raise ValueError("lattice_indices: points do not span a lattice")
        spacing = float(steps.min())
    ij = xy / spacing
    idx = np.rint(ij)
    if np.abs(ij - idx).max(initial=0.0) > 1e-3:
        raise ValueError(f"lattice_indices: points are not on a square lattice of step {spacing:g}")
    return idx[:, ::-1].astype(np.int64)


def sample_grid(width: int, height: int, step: int) -> NDArray[np.float64]:
    """(P,2) sample pixels (u, v) every ``step`` pixels, starting at (step//2, step//2); pixel
    id = row-major index (v slowest)."""
    if step < 1:
        raise ValueError(f"sample_grid: step must be >= 1, got {step}")
    us = np.arange(step // 2, width, step, dtype=np.float64)
    vs = np.arange(step // 2, height, step, dtype=np.float64)
    U, V = np.meshgrid(us, vs)
    return np.stack([U.ravel(), V.ravel()], axis=1)


def camera_side(dataset: TargetDataset) -> str:
    """Which side of a planar target the camera is on, from the orientation of its images.

    A camera whose image is not mirrored (a lens: pinhole, fisheye) sees the target's x and y
    axes with the orientation det(d(u,v)/d(x,y)) < 0 from the +z side and > 0 from the -z
    side (camera frame x right, y down, z forward). The sign is taken from a least-squares
    affine map target -> image per view, by majority over the views.

    Returns:
        ``"+z"`` or ``"-z"``. For an image formed through one mirror reflection
        (catadioptric) the physical side is the other one.
    """
    dets = []
    for v in dataset.views:
        if len(v.points) < 3:
            continue
        A = np.c_[v.points[:, :2], np.ones(len(v.points))]
        M = np.linalg.lstsq(A, v.pixels, rcond=None)[0][:2].T  # (2,2) d(u,v)/d(x,y)
        dets.append(np.sign(np.linalg.det(M)))
    return "+z" if np.sum(dets) < 0 else "-z"


#: rotation of the target frame by 180 degrees about x: (x, y, z) -> (x, -y, -z)
_FLIP = np.diag([1.0, -1.0, -1.0])


def dataset_correspondences(datasets: TargetDataset | Sequence[TargetDataset], *, step: int = 8,
                            views: Sequence[int] | None = None, method: str = "poly",
                            side: str = "auto") -> Correspondences:
    """Per-pixel correspondences for the generic calibration from corner detections.

    Args:
        datasets: one :class:`TargetDataset` (planar, or several planar boards such as
            BabelCalib's cube, split by :func:`board_frames`), or several with the same number of views
            taken at the same instants (a synchronised rig, e.g. Bouguet's stereo pair): their
            images are put side by side (the k-th data set's pixels shifted by the sum of the
            widths before it) and calibrated as ONE camera.
        step: sample pixel spacing in pixels.
        views: indices of the views to use (default all), e.g. a training split.
        method: corner interpolation, see :func:`raycam.capture.corner_interpolation.interpolate_corners`.
        side: planar targets only: the side of the target the camera is on, ``"+z"``,
            ``"-z"`` or ``"auto"`` (:func:`camera_side` of the first data set). raycam's planar
            methods assume the camera on the -z side (:class:`Correspondences`); from the +z
            side they return the MIRROR IMAGE of the camera (the two are indistinguishable
            from planar data), so for ``"+z"`` the target frame is turned by 180 degrees about
            x, ``(x, y, z) -> (x, -y, -z)``: the object points of the result are in that
            frame (``metadata["target_frame_rotation"]``). Give it explicitly for a
            catadioptric camera (one mirror reflection makes ``"auto"`` pick the wrong side).

    Returns:
        A :class:`Correspondences` (planar when every target is) whose pixel ids index ``pixel_positions`` (the sample
        grid of the side-by-side image); metadata names the data sets, views, step and widths.

    Raises:
        ValueError: rigs with different view counts, a bad step or method, a board that is
            not a square lattice.
    """
    check_choice("dataset_correspondences", "method", method, METHODS)
    dss = [datasets] if isinstance(datasets, TargetDataset) else list(datasets)
    if not dss or not all(isinstance(d, TargetDataset) for d in dss):
        raise TypeError("dataset_correspondences: datasets must be a TargetDataset or a sequence of them")
    n_views = len(dss[0].views)
    if any(len(d.views) != n_views for d in dss):
        raise ValueError("dataset_correspondences: the data sets of a rig must have the same number of views, got "
                         + ", ".join(str(len(d.views)) for d in dss))
    views = list(range(n_views)) if views is None else [int(j) for j in views]
    if any(not 0 <= j < n_views for j in views):
        raise ValueError(f"dataset_correspondences: views must be in [0, {n_views}), got {views}")
    planar = all(np.abs(d.target_points[:, 2]).max() <= 1e-9 for d in dss)
    check_choice("dataset_correspondences", "side", side, ("auto", "+z", "-z"))
    if side == "auto":
        side = camera_side(dss[0]) if planar else "-z"
    turn = _FLIP if planar and side == "+z" else np.eye(3)
    grids, offsets, u0 = [], [0], 0
    for d in dss:
        g = sample_grid(d.width, d.height, step)
        grids.append(g + [u0, 0.0])
        offsets.append(offsets[-1] + len(g))
        u0 += d.width
    pixels = np.concatenate(grids)
    images = []
    for j in views:
        ids, pts = [], []
        for k, d in enumerate(dss):
            v = d.views[j]
            local = grids[k] - [sum(x.width for x in dss[:k]), 0.0]  # the sample pixels in this image
            P, ok = _interpolate_view(v, local, method, planar)
            ids.append(offsets[k] + np.flatnonzero(ok))
            pts.append(P[ok] @ turn.T)
        ids_a = np.concatenate(ids)
        images.append(ImageCorrespondences(ids_a, np.concatenate(pts), image_points=pixels[ids_a]))
    meta = {"datasets": [d.name for d in dss], "views": [dss[0].views[j].image for j in views], "step": int(step),
            "widths": [d.width for d in dss], "unit": dss[0].unit, "sparse_method": method,
            "target_frame_rotation": turn.tolist(), "image_size": [int(u0), int(max(d.height for d in dss))]}
    if planar:  # after the turn the camera is on the -z side (raycam.calib: board_side)
        meta["board_side"] = "-z"
    return Correspondences(tuple(images), len(pixels), planar=planar, pixel_positions=pixels, metadata=meta)


def board_frames(points: NDArray[np.float64]) -> list[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]]:
    """Split the corners of a multi-board 3D target (e.g. BabelCalib's cube) into its boards.

    Two corners are lattice neighbours when they are at most 1.25 lattice steps apart (the
    step is the smallest distance between two corners); a board is a connected set of
    neighbours. Boards must be farther apart than that, as on a cube whose boards keep a
    margin from the edges.

    Args:
        points: (K,3) target points of one view, target frame.

    Returns:
        Per board with >= 4 corners: ``(indices (k,), origin (3,), axes (2,3))`` with unit
        lattice-aligned ``axes``, so that ``points[indices] = origin + local @ axes`` for the
        board's local coordinates ``local`` (k,2).

    Raises:
        ValueError: a board whose corners are not coplanar.
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    P = np.asarray(points, dtype=np.float64)
    D = np.linalg.norm(P[:, None] - P[None], axis=2)
    step = D[D > 1e-9].min()
    n, label = connected_components(csr_matrix((D > 1e-9) & (D < 1.25 * step)), directed=False)
    out = []
    for b in range(n):
        idx = np.flatnonzero(label == b)
        if idx.size < 4:
            continue
        Q = P[idx] - P[idx[0]]
        normal = np.linalg.svd(Q)[2][2]
        if np.abs(Q @ normal).max() > 1e-3 * step:
            raise ValueError("board_frames: the corners of a board are not coplanar")
        nb = idx[np.argmin(np.where(D[idx[0], idx] > 1e-9, D[idx[0], idx], np.inf))]
        e1 = (P[nb] - P[idx[0]]) / np.linalg.norm(P[nb] - P[idx[0]])
        e2 = np.cross(normal, e1)
        out.append((idx, P[idx[0]].copy(), np.stack([e1, e2])))
    return out


def _interpolate_view(v: TargetView, pixels: NDArray[np.float64], method: str, planar: bool):
    """Target point seen by each sample pixel in one view: (P,3) points, (P,) valid."""
    if planar:
        return interpolate_corners(v.pixels, lattice_indices(v.points), v.points, pixels, method=method)
    out = np.full((len(pixels), 3), np.nan)
    valid = np.zeros(len(pixels), dtype=bool)
    for idx, origin, axes in board_frames(v.points):
        local = np.c_[(v.points[idx] - origin) @ axes.T, np.zeros(idx.size)]
        Q, ok = interpolate_corners(v.pixels[idx], lattice_indices(local), local, pixels, method=method)
        ok &= ~valid  # a pixel inside cells of two boards keeps the first
        out[ok] = origin + Q[ok, :2] @ axes
        valid |= ok
    return out, valid


@dataclass(frozen=True)
class ViewError:
    """Held-out error of one view.

    Attributes:
        image: the view's image name.
        success: a pose was found and at least one target point projected.
        cam_from_target: the estimated pose (camera = calibration reference frame), or None.
        rms_px: RMS distance between projected target points and detected corners (NaN if not
            ``success``).
        residuals_px: (K,) per-corner distance, NaN where the ray or the projection failed.
        n_corners: detected corners in the view.
    """

    image: str
    success: bool
    cam_from_target: Pose | None
    rms_px: float
    residuals_px: NDArray[np.float64]
    n_corners: int


@dataclass(frozen=True)
class HeldOutEvaluation:
    """Held-out reprojection errors of a calibrated camera (BabelCalib's protocol).

    Attributes:
        views: one :class:`ViewError` per evaluated view.
        rms_px: RMS over all projected corners of all views.
        n_points: corners that entered ``rms_px``; n_missing: corners whose ray or projection
            failed (outside the calibrated region).
    """

    views: tuple[ViewError, ...]
    rms_px: float
    n_points: int
    n_missing: int


def evaluate_held_out(camera, views: Sequence[TargetView], *, pixel_offset: tuple[float, float] = (0.0, 0.0),
                      max_angle_rad: float = 0.01) -> HeldOutEvaluation:
    """Fix the calibration, estimate each view's pose from its corners, report reprojection.

    Args:
        camera: a :class:`raycam.models.GenericCamera` (e.g. ``Calibration.to_camera``).
        views: held-out :class:`TargetView` s.
        pixel_offset: added to the views' pixels (the right image of a side-by-side rig).
        max_angle_rad: inlier threshold of the pose RANSAC (the final pose is refined on the
            inliers; the RMS is over all corners, outliers included).

    Returns:
        A :class:`HeldOutEvaluation`.
    """
    from ..pose import AbsolutePoseOptions, estimate_absolute_pose

    out, all_res = [], []
    for v in views:
        px = v.pixels + np.asarray(pixel_offset, dtype=np.float64)
        rays, ok = camera.rays(px)
        res = np.full(len(px), np.nan)
        pose = None
        if ok.sum() >= 6:
            est = estimate_absolute_pose(rays.origins[ok], rays.directions[ok], v.points[ok],
                                         AbsolutePoseOptions(max_angle_rad=max_angle_rad))
            if est.success:
                pose = est.cam_from_world
                proj, pok = camera.project(pose.apply(v.points))  # invalid outside the calibrated region
                res[pok] = np.linalg.norm(proj[pok] - px[pok], axis=1)
        fin = np.isfinite(res)
        rms = float(np.sqrt(np.mean(res[fin] ** 2))) if fin.any() else float("nan")
        out.append(ViewError(v.image, bool(fin.any()), pose, rms, res, len(px)))
        all_res.append(res)
    r = np.concatenate(all_res) if all_res else np.zeros(0)
    fin = np.isfinite(r)
    return HeldOutEvaluation(tuple(out), float(np.sqrt(np.mean(r[fin] ** 2))) if fin.any() else float("nan"),
                             int(fin.sum()), int((~fin).sum()))


def rig_centres(calibration, corr: Correspondences, *, min_observations: int = 3) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Centre of each camera of a side-by-side rig calibrated as one non-central camera.

    The sample pixels are split by the image widths stored in ``corr.metadata["widths"]``
    (see :func:`dataset_correspondences`); each group's centre is the point closest to its
    rays (seed section 5 mid-point). Only rays observed in at least ``min_observations``
    posed images are used: the pipeline gives rays with fewer observations their estimate
    under the central start, which would pull every centre towards the single centre.

    Args:
        calibration: a :class:`raycam.calib.pipeline.Calibration` of ``corr``.
        corr: the correspondences it was calibrated from.
        min_observations: observations a ray needs to be used.

    Returns:
        centres: (G,3) in the calibration's reference frame, NaN where a group has < 2 rays.
        rms_distance: (G,) RMS distance of the group's rays from its centre (object units).
        n_rays: (G,) rays used per group.
    """
    from ..triangulate import triangulate_midpoint

    widths = corr.metadata.get("widths") if corr.metadata else None
    if not widths or corr.pixel_positions is None:
        raise ValueError("rig_centres: corr must come from dataset_correspondences (metadata['widths'])")
    _, V = corr.dense()
    seen = V[np.asarray(calibration.posed)].sum(axis=0)
    use = np.asarray(calibration.valid) & (seen >= min_observations)
    edges = np.concatenate([[0.0], np.cumsum(widths)])
    u = corr.pixel_positions[:, 0]
    G = len(widths)
    centres, rms, count = np.full((G, 3), np.nan), np.full(G, np.nan), np.zeros(G, np.int64)
    for g in range(G):
        sel = use & (u >= edges[g]) & (u < edges[g + 1])
        count[g] = sel.sum()
        if count[g] < 2:
            continue
        o, d = calibration.rays.origins[sel], calibration.rays.directions[sel]
        X, ok = triangulate_midpoint(o, d, track=np.zeros(count[g], np.int64))
        if ok[0]:
            centres[g] = X[0]
            rms[g] = float(np.sqrt(np.mean(np.sum(np.cross(X[0] - o, d) ** 2, axis=1))))
    return centres, rms, count
