"""Synthetic ray correspondences for the tensor tests and the counts in docs/tensors.md.

Each view sees world points Q_j through one ray, expressed in its camera frame: a generic
non-central ray (random origin near the camera), an axial ray (meets the camera's z-axis),
an x-slit ray (meets the two slits ``z-axis`` and ``{y = b, z = 0}`` with direction x), or a
central ray (through a fixed centre c). These are the camera classes of seed section 2 in the
canonical frames used by docs/tensors.md.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_choice
from ..geometry.lines import plucker_from_rays
from ..geometry.poses import Pose

__all__ = ["KINDS", "XSLIT_OFFSET", "rays_through_points", "random_views", "perturb_lines"]

KINDS = ("noncentral", "axial", "xslit", "central")
#: the second slit of the canonical x-slit camera: the line {y = XSLIT_OFFSET, z = 0} along x.
XSLIT_OFFSET = 0.3


def rays_through_points(points_cam: ArrayLike, kind: str, rng: np.random.Generator, *,
                        spread: float = 0.5, center: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
    """[d, m] lines (N,6) through points (N,3) of a camera frame, for a camera of ``kind``.

    Args:
        points_cam: (N,3) points in the camera frame.
        kind: "noncentral" (origin uniform in a cube of half-size ``spread``), "axial"
            (origin on the z-axis, z uniform in [-spread, spread]), "xslit" (the line
            through the point meeting the z-axis and the line y = XSLIT_OFFSET, z = 0
            along x), "central" (origin ``center``).
        rng: random generator.
    """
    fn = "rays_through_points"
    X = as_float_array(fn, "points_cam", points_cam, (None, 3))
    check_choice(fn, "kind", kind, KINDS)
    N = X.shape[0]
    if kind == "noncentral":
        o = rng.uniform(-spread, spread, size=(N, 3))
    elif kind == "axial":
        o = np.zeros((N, 3))
        o[:, 2] = rng.uniform(-spread, spread, size=N)
    elif kind == "central":
        o = np.broadcast_to(as_float_array(fn, "center", center, (3,)), (N, 3))
    else:  # x-slit: intersect the planes (slit_k, X)
        u1, p1 = np.array([0.0, 0.0, 1.0]), np.zeros(3)
        u2, p2 = np.array([1.0, 0.0, 0.0]), np.array([0.0, XSLIT_OFFSET, 0.0])
        n1 = np.cross(u1, X - p1)
        n2 = np.cross(u2, X - p2)
        d = np.cross(n1, n2)
        return plucker_from_rays(X, d)
    return plucker_from_rays(o, X - o)


def random_views(rng: np.random.Generator, n_views: int, n_points: int, kind: str = "noncentral", *,
                 points_world: ArrayLike | None = None) -> tuple[Pose, NDArray[np.float64], NDArray[np.float64]]:
    """Random cameras around a point cloud and the rays of every point in every view.

    Returns:
        cams_from_world: batched Pose (n_views); camera i looks at the cloud from ~4 units.
        lines: (n_views, n_points, 6) [d, m] lines in each camera's frame (rays of point j).
        points_world: (n_points, 3).
    """
    Q = rng.uniform(-1.0, 1.0, size=(n_points, 3)) if points_world is None else as_float_array(
        "random_views", "points_world", points_world, (None, 3))
    poses = Pose.random(rng, n_views, max_angle=0.6, translation_scale=0.5)
    poses = Pose(poses.R, poses.t + np.array([0.0, 0.0, 4.0]), check=False)
    lines = np.stack([rays_through_points(poses[i].apply(Q), kind, rng) for i in range(n_views)])
    return poses, lines, Q


def perturb_lines(lines: ArrayLike, rng: np.random.Generator, *, angle_sigma_rad: float, offset_sigma: float) -> NDArray[np.float64]:
    """Noisy copies of [d, m] lines (..., 6): each direction rotated by a random small angle
    (Gaussian per tangent axis, ``angle_sigma_rad``) about the line's point nearest the origin,
    which is moved by Gaussian noise ``offset_sigma`` (scene units) per axis."""
    L = as_float_array("perturb_lines", "lines", lines)
    d = L[..., :3] / np.linalg.norm(L[..., :3], axis=-1, keepdims=True)
    p = np.cross(d, L[..., 3:])
    d = d + rng.normal(scale=angle_sigma_rad, size=d.shape)
    p = p + rng.normal(scale=offset_sigma, size=p.shape)
    return plucker_from_rays(p, d)
