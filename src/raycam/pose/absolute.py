"""Absolute pose of generic cameras: the minimal gp3p solver and the robust estimator.

Convention (DESIGN.md): the pose is ``cam_from_world`` with ``o_i + lambda_i d_i = R X_i + t``,
the ray origins o_i and directions d_i in the camera (or rig) frame, the points X_i in the
world frame and ``lambda_i > 0``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import as_float_array
from ..geometry import Pose

__all__ = ["gp3p", "gp3p_batch"]


def _check_directions(fn: str, d: NDArray[np.float64]) -> None:
    norms = np.linalg.norm(d, axis=-1)
    if np.any(norms == 0):
        bad = np.argwhere(norms == 0)[0]
        where = f"row {bad[-1]}" if d.ndim == 2 else f"index {tuple(int(b) for b in bad)}"
        raise ValueError(f"{fn}: directions must be non-zero, got a zero vector at {where}")


def gp3p_batch(
    origins: ArrayLike, directions: ArrayLike, points_world: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Generalized three-point pose for N problems at once (seed section 4.1).

    Each problem has three rays (origin o_i, direction d_i in the camera frame) and the world
    points X_i they see; every ``cam_from_world = (R, t)`` with ``o_i + lambda_i d_i = R X_i + t``
    and all ``lambda_i > 0`` is returned (up to 8; central triples, with coinciding origins,
    have at most 4). The solver eliminates the pose through the three pairwise point distances
    to an octic in the first depth (see ``cpp/include/raycam/gp3p.h``).

    Args:
        origins: (N,3,3) ray origins o_i, camera frame.
        directions: (N,3,3) ray directions d_i, camera frame; any non-zero length.
        points_world: (N,3,3) the points X_i, world frame.

    Returns:
        R: (N,8,3,3) rotations of cam_from_world, NaN beyond each problem's count.
        t: (N,8,3) translations, NaN beyond the count.
        n_solutions: (N,) int64 number of solutions, 0 for a degenerate problem (collinear or
            coincident points) or when no pose puts all three points in front of their rays.

    Raises:
        ValueError: bad shapes, NaN/inf, zero directions.
    """
    fn = "gp3p_batch"
    o = as_float_array(fn, "origins", origins, (None, 3, 3))
    d = as_float_array(fn, "directions", directions, (None, 3, 3))
    X = as_float_array(fn, "points_world", points_world, (None, 3, 3))
    if not (o.shape[0] == d.shape[0] == X.shape[0]):
        raise ValueError(
            f"{fn}: origins, directions and points_world must have the same length, "
            f"got {o.shape[0]}, {d.shape[0]} and {X.shape[0]}"
        )
    _check_directions(fn, d)
    n = o.shape[0]
    R = np.empty((n, 8, 3, 3))
    t = np.empty((n, 8, 3))
    count = np.empty(n, dtype=np.int64)
    _core.gp3p_batch(o, d, X, R, t, count)
    return R, t, count


def gp3p(origins: ArrayLike, directions: ArrayLike, points_world: ArrayLike) -> list[Pose]:
    """Generalized three-point pose of one problem (seed section 4.1).

    Finds every ``cam_from_world = (R, t)`` with ``o_i + lambda_i d_i = R X_i + t`` and
    ``lambda_i > 0``, i = 1..3: up to 8 poses for generic rays, up to 4 when the origins
    coincide (central P3P). See :func:`gp3p_batch`.

    Args:
        origins: (3,3) ray origins o_i (rows), camera frame.
        directions: (3,3) ray directions d_i (rows), camera frame; any non-zero length.
        points_world: (3,3) the points X_i (rows), world frame.

    Returns:
        The solutions as ``Pose`` objects (cam_from_world), possibly empty: collinear or
        coincident points are degenerate (a rotation about their line is free) and give none.

    Raises:
        ValueError: bad shapes, NaN/inf, zero directions.

    Example:
        >>> X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])   # world
        >>> cam_from_world = Pose(np.eye(3), [0, 0, 5])          # camera 5 units behind
        >>> o = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]])  # three ray origins (cam)
        >>> d = cam_from_world.apply(X) - o
        >>> any(np.allclose(p.t, [0, 0, 5]) for p in gp3p(o, d, X))
        True
    """
    fn = "gp3p"
    o = as_float_array(fn, "origins", origins, (3, 3))
    d = as_float_array(fn, "directions", directions, (3, 3))
    X = as_float_array(fn, "points_world", points_world, (3, 3))
    _check_directions(fn, d)
    R = np.empty((1, 8, 3, 3))
    t = np.empty((1, 8, 3))
    count = np.empty(1, dtype=np.int64)
    _core.gp3p_batch(o[None], d[None], X[None], R, t, count)
    return [Pose(R[0, k], t[0, k], check=False) for k in range(int(count[0]))]
