"""Simulated checkerboard corner sets: a planar board seen by any central camera model.

:func:`simulate_corner_views` places a board at random across a camera's field of view (up to
beyond 180 degrees), facing the camera with a random tilt, and returns the corners that fall in
the image as a :class:`raycam.capture.CornerSet`, with the true poses.
:func:`simulate_shifted_corner_views` is the degenerate capture of issue 10: the board in one
orientation in every view, only translated (optionally a tiny tilt jitter), which does not
determine the focal length of a pinhole (every view's homography shares ``K r1`` and ``K r2``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, so3_exp

__all__ = ["board_points", "patch_views", "simulate_corner_views", "simulate_shifted_corner_views",
           "simulate_rig_corner_views"]


def board_points(nx: int = 10, ny: int = 8, spacing: float = 30.0) -> NDArray[np.float64]:
    """(nx*ny, 3) corners of a planar board on z = 0, centred on the origin (row-major in y)."""
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny)), -1).reshape(-1, 2) * float(spacing)
    g -= g.mean(axis=0)
    return np.c_[g, np.zeros(len(g))]


def patch_views(views, rng: np.random.Generator, smallest: int = 6, largest: int = 12):
    """Partial detections: each view (``pixels``, ``points``) cut to the ``smallest``-``largest``
    corners (uniform) nearest one of its corners drawn at random: (pixels list, points list)."""
    pixels, points = [], []
    for v in views:
        k = int(rng.integers(smallest, largest + 1))
        c = v.pixels[rng.integers(len(v.pixels))]
        idx = np.argsort(np.linalg.norm(v.pixels - c, axis=1))[:k]
        pixels.append(v.pixels[idx])
        points.append(v.points[idx])
    return pixels, points


def _image_box(width: int, height: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The corners of the image's pixel box: (0, 0) is the centre of the top-left pixel, so the
    image spans [-0.5, width - 0.5] x [-0.5, height - 0.5] (what CornerSet accepts)."""
    return np.array([-0.5, -0.5]), np.array([width - 0.5, height - 0.5])


def _in_box(q: NDArray, lo: NDArray, hi: NDArray) -> NDArray[np.bool_]:
    """(N,) bool: the pixels q (N,2) that are finite and inside [lo, hi] (per coordinate)."""
    with np.errstate(invalid="ignore"):
        return np.all((q >= lo) & (q <= hi), axis=1)


def _board_pose(rng: np.random.Generator, max_angle_rad: float, tilt_rad: float, distance: float, sign: float):
    """A random board pose ``cam_from_target``: its centre ``distance`` away, up to
    ``max_angle_rad`` from the z axis, its normal tilted from the viewing direction."""
    th, ph = np.arccos(1 - rng.uniform(0, 1 - np.cos(max_angle_rad))), rng.uniform(0, 2 * np.pi)
    view = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
    z = so3_exp(rng.normal(size=3) * tilt_rad) @ view * sign  # the board's z axis, camera frame
    a = np.cross(z, rng.normal(size=3))
    x = a / np.linalg.norm(a)
    return np.c_[x, np.cross(z, x), z], distance * view


def simulate_corner_views(camera, n_views: int, rng: np.random.Generator, *, board: NDArray | None = None,
                          max_angle_rad: float = 0.6, distance: float = 500.0, tilt_rad: float = 0.5,
                          noise_px: float = 0.0, min_corners: int = 20, side: str = "-z",
                          max_tries: int = 10000):
    """Corner views of a board seen by ``camera`` (``project(points_cam) -> (pixels, valid)``).

    Args:
        camera: a central camera with ``width``, ``height`` and ``project``.
        n_views: views to return.
        rng: the random generator.
        board: (N,3) target points (default :func:`board_points`).
        max_angle_rad: the board centres lie up to this angle from the optical axis.
        distance: distance of the board centre from the camera (target units).
        tilt_rad: standard deviation of the board normal's tilt away from the viewing direction.
        noise_px: Gaussian pixel noise (standard deviation per coordinate).
        min_corners: a view keeps at least this many corners inside the image.
        side: ``"-z"``: the camera on the board's -z side (OpenCV's boards), ``"+z"`` the other.

    Returns:
        (CornerSet, Pose batch cam_from_target of the views).

    Raises:
        RuntimeError: fewer than ``n_views`` views found in ``max_tries`` attempts.
    """
    X = board_points() if board is None else np.asarray(board, float)
    sign = 1.0 if side == "-z" else -1.0
    return _simulate(camera, n_views, rng, X, lambda: _board_pose(rng, max_angle_rad, tilt_rad, distance, sign),
                     noise_px, min_corners, max_tries, "simulate_corner_views")


def simulate_shifted_corner_views(camera, n_views: int, rng: np.random.Generator, *, board: NDArray | None = None,
                                  rotvec_rad=(0.0, 0.0, 0.0), max_angle_rad: float = 0.3, distance: float = 500.0,
                                  distance_spread: float = 0.0, tilt_jitter_rad: float = 0.0, noise_px: float = 0.0,
                                  min_corners: int = 20, side: str = "-z", max_tries: int = 10000):
    """Corner views of a board shifted, never tilted: one orientation in every view, different
    translations (the degenerate capture of issue 10: a pinhole's focal length is not determined).

    The board's orientation ``cam_from_target`` is ``so3_exp(rotvec_rad)`` applied to the board
    facing the camera (its axes along the camera's, the camera on its ``side``), times a random
    rotation of ``tilt_jitter_rad`` per axis (standard deviation; 0: exactly parallel boards).
    Its centre lies up to ``max_angle_rad`` from the optical axis, ``distance`` (plus a uniform
    ``+-distance_spread``) from the camera. Other arguments as :func:`simulate_corner_views`.

    Returns:
        (CornerSet, Pose batch cam_from_target of the views).
    """
    X = board_points() if board is None else np.asarray(board, float)
    facing = np.eye(3) if side == "-z" else np.diag([1.0, -1.0, -1.0])
    R0 = so3_exp(np.asarray(rotvec_rad, float)) @ facing

    def pose():
        th, ph = np.arccos(1 - rng.uniform(0, 1 - np.cos(max_angle_rad))), rng.uniform(0, 2 * np.pi)
        view = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        R = so3_exp(rng.normal(size=3) * tilt_jitter_rad) @ R0 if tilt_jitter_rad else R0
        return R, (distance + rng.uniform(-1, 1) * distance_spread) * view

    return _simulate(camera, n_views, rng, X, pose, noise_px, min_corners, max_tries, "simulate_shifted_corner_views")


def _simulate(camera, n_views: int, rng: np.random.Generator, X, pose, noise_px: float, min_corners: int,
              max_tries: int, func: str):
    """The views of board ``X`` at the poses ``pose()`` draws (``cam_from_target``) that keep
    ``min_corners`` corners in the image, with pixel noise: (CornerSet, Pose batch)."""
    from ..capture.observations import CornerSet

    lo, hi = _image_box(camera.width, camera.height)
    px, pts, Rs, ts = [], [], [], []
    for _ in range(max_tries):
        if len(px) == n_views:
            break
        R, t = pose()
        q, ok = camera.project(X @ R.T + t)
        ok &= _in_box(q, lo + 0.5, hi - 0.5)  # noise-free corners on the pixel centres' grid extent
        if ok.sum() < min_corners:
            continue
        q = q[ok] + rng.normal(size=(int(ok.sum()), 2)) * noise_px
        inside = _in_box(q, lo, hi)  # the noise may move a corner out
        if inside.sum() < min_corners:
            continue
        px.append(q[inside])
        pts.append(X[ok][inside])
        Rs.append(R)
        ts.append(t)
    if len(px) < n_views:
        raise RuntimeError(f"{func}: found {len(px)} of {n_views} views in {max_tries} tries")
    cs = CornerSet.from_arrays(px, pts, (camera.width, camera.height))
    return cs, Pose(np.array(Rs), np.array(ts), check=False)


def simulate_rig_corner_views(rig, n_views: int, rng: np.random.Generator, *, board: NDArray | None = None,
                              max_angle_rad: float = 0.6, distance: float = 500.0, tilt_rad: float = 0.5,
                              noise_px: float = 0.0, min_corners: int = 20, max_tries: int = 10000):
    """Corner views of a board seen by a multi-camera rig (:class:`raycam.sim.cameras.Rig`):
    one view per rig shot holds every image of every corner in every sub-camera (a corner seen
    by two cameras appears twice, with its two pixels), in the rig image's pixels.

    Args, as :func:`simulate_corner_views` (poses relative to the rig frame); a view keeps at
    least ``min_corners`` corners in all.

    Returns:
        (CornerSet, Pose batch rig_from_target of the views).
    """
    from ..capture.observations import CornerSet

    X = board_points() if board is None else np.asarray(board, float)
    lo, hi = _image_box(rig.width, rig.height)
    px, pts, Rs, ts = [], [], [], []
    for _ in range(max_tries):
        if len(px) == n_views:
            break
        R, t = _board_pose(rng, max_angle_rad, tilt_rad, distance, 1.0)
        q, Y, box_lo, box_hi = [], [], [], []
        for (uv, ok), (u_lo, u_hi) in zip(rig.project_all(X @ R.T + t), rig.sub_image_bounds()):
            ok &= (uv[:, 1] >= 0) & (uv[:, 1] <= rig.height - 1)
            q.append(uv[ok])
            Y.append(X[ok])
            box_lo.append(np.tile([u_lo, lo[1]], (int(ok.sum()), 1)))
            box_hi.append(np.tile([u_hi, hi[1]], (int(ok.sum()), 1)))
        q, Y = np.concatenate(q), np.concatenate(Y)
        if len(q) < min_corners:
            continue
        q = q + rng.normal(size=q.shape) * noise_px
        inside = _in_box(q, np.concatenate(box_lo), np.concatenate(box_hi))  # each in its own sub-image
        if inside.sum() < min_corners:
            continue
        px.append(q[inside])
        pts.append(Y[inside])
        Rs.append(R)
        ts.append(t)
    if len(px) < n_views:
        raise RuntimeError(f"simulate_rig_corner_views: found {len(px)} of {n_views} views in {max_tries} tries")
    return CornerSet.from_arrays(px, pts, (rig.width, rig.height)), Pose(np.array(Rs), np.array(ts), check=False)
