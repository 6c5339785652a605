"""Calibration statistics in the form of the seed's Table 3.

The seed reports, per camera and model, the number of images, of rays, of points (ray-point
observations used) and the RMS ray-point distance of the bundle adjustment as a percentage of
the scene size: the largest pairwise distance between points on the calibration objects, in
the reference frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, as_index_array, check_same_length
from ..geometry import Pose
from ._common import index_groups
from .bundle import RayPointResult

__all__ = ["BundleStatistics", "bundle_statistics", "scene_size", "format_table3"]


@dataclass(frozen=True)
class BundleStatistics:
    """One row of the seed's Table 3.

    Attributes:
        model: ``"central"`` or ``"noncentral"``.
        images: object positions with at least one adjustment observation.
        rays: rays in the adjustment.
        points: ray-point observations in the adjustment.
        rms: RMS ray-point distance (object units).
        scene_size: largest distance between two observed object points, reference frame.
        rms_percent: ``100 * rms / scene_size``.
        rms_per_image: (N,) RMS per image (NaN for images without observations).
        rms_per_ray: (R,) RMS per ray (NaN for invalid rays).
    """

    model: str
    images: int
    rays: int
    points: int
    rms: float
    scene_size: float
    rms_percent: float
    rms_per_image: NDArray[np.float64]
    rms_per_ray: NDArray[np.float64]


def _hull_vertices(Q: NDArray[np.float64]) -> NDArray[np.float64]:
    """Vertices of the convex hull of points Q (K,3) (all points if it is degenerate)."""
    from scipy.spatial import ConvexHull, QhullError

    if Q.shape[0] <= 8:
        return Q
    centred = Q - Q.mean(axis=0)
    # the singular values and right vectors of the (K,3) points from those of its QR factor's
    # 3x3 R (the same up to rounding; no K x 3 U is formed)
    _, s, Vt = np.linalg.svd(np.linalg.qr(centred, mode="r"))
    rank = int(np.sum(s > 1e-9 * max(s[0], 1e-300)))
    if rank < 2:  # collinear: the two extreme points along the line
        u = centred @ Vt[0]
        return Q[[int(np.argmin(u)), int(np.argmax(u))]]
    try:
        coords = centred @ Vt[:rank].T  # planar points hull in their plane
        return Q[ConvexHull(coords).vertices]
    except QhullError:  # pragma: no cover - numerically degenerate
        return Q


def scene_size(object_points: ArrayLike, pose_index: ArrayLike, poses: Pose) -> float:
    """Largest pairwise distance between the observed object points, posed in the reference frame.

    The diameter of a point set is attained between vertices of its convex hull, and the hull of
    a rigidly moved object is the moved hull; so each object position's hull is computed in
    object coordinates (in its plane for planar targets), its vertices are posed, and the
    diameter is taken over all posed vertices.

    Args:
        object_points: (M,3) observed points, object coordinates.
        pose_index: (M,) the image of each point.
        poses: batch of N ``ref_from_object`` poses.

    Returns:
        The diameter (0 for fewer than 2 distinct points).
    """
    fn = "scene_size"
    P = as_float_array(fn, "object_points", object_points, (None, 3))
    j = as_index_array(fn, "pose_index", pose_index, len(poses))
    check_same_length(fn, object_points=P, pose_index=j)
    # repeated points are no hull vertices twice, so they are not removed first
    verts = [poses[k].apply(_hull_vertices(P[rows])) for k, rows in index_groups(j)]
    if not verts:
        return 0.0
    V = np.concatenate(verts)
    best = 0.0
    for a in range(0, V.shape[0], 2048):  # chunks bound the memory of the pairwise distances
        d2 = np.sum((V[a:a + 2048, None, :] - V[None, :, :]) ** 2, axis=-1)
        best = max(best, float(d2.max()))
    return float(np.sqrt(best))


def bundle_statistics(result: RayPointResult, object_points: ArrayLike, pose_index: ArrayLike) -> BundleStatistics:
    """The seed's Table 3 row for a bundle adjustment result.

    Args:
        result: from :func:`~raycam.calib.bundle.refine_ray_point`.
        object_points, pose_index: (M,3), (M,) the observations given to it.

    Returns:
        :class:`BundleStatistics` over the adjustment's observations (the scene size over all
        observed points).
    """
    fn = "bundle_statistics"
    P = as_float_array(fn, "object_points", object_points, (None, 3))
    j = as_index_array(fn, "pose_index", pose_index, len(result.poses))
    if P.shape[0] != result.distances.shape[0]:
        raise ValueError(
            f"{fn}: object_points has {P.shape[0]} rows but the result has {result.distances.shape[0]} observations"
        )
    size = scene_size(P, j, result.poses)
    use = result.in_bundle_observation
    return BundleStatistics(
        model=result.model,
        images=int(np.unique(j[use]).size),
        rays=int(np.count_nonzero(result.in_bundle)),
        points=int(np.count_nonzero(use)),
        rms=result.rms,
        scene_size=size,
        rms_percent=100.0 * result.rms / size if size > 0 else float("nan"),
        rms_per_image=result.rms_per_image,
        rms_per_ray=result.rms_per_ray,
    )


def format_table3(rows: Mapping[str, BundleStatistics] | Iterable[tuple[str, BundleStatistics]]) -> str:
    """Plain-text table in the seed's Table 3 layout: camera (model), images, rays, points, RMS (%).

    Args:
        rows: (label, statistics) pairs, or a mapping label -> statistics; the model tag
            (C) or (NC) is appended to the label.
    """
    pairs = list(rows.items()) if isinstance(rows, Mapping) else list(rows)
    width = max([24] + [len(label) + 7 for label, _ in pairs])
    lines = [f"{'camera':<{width}}{'images':>8}{'rays':>10}{'points':>10}{'RMS (%)':>10}"]
    for label, s in pairs:
        tag = "C" if s.model == "central" else "NC"
        lines.append(f"{label + ' (' + tag + ')':<{width}}{s.images:>8d}{s.rays:>10d}{s.points:>10d}{s.rms_percent:>10.3f}")
    return "\n".join(lines)
