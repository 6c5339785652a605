"""Dense correspondences of square boards set around a camera's optical axis: a capture whose
images overlap little (each board sees its own part of the image), where the seed's linear
start cannot reach every image (:func:`raycam.calib.starts.parametric`, the parametric start)."""

from __future__ import annotations

import numpy as np

from ..geometry import Pose, so3_exp

__all__ = ["ring_poses", "board_correspondences"]


def ring_poses(rng: np.random.Generator, n: int, *, spread: float = 0.6, depth: float = 1.0,
               tilt: float = 0.3) -> Pose:
    """``cam_from_board`` poses of ``n`` boards around the optical axis, their centres
    ``spread`` rad off it at ``depth``, each facing the camera (the camera on the boards' -z
    side) and tilted at random (``tilt`` rad per axis, standard deviation)."""
    R, t = [], []
    for j in range(n):
        a = 2 * np.pi * j / n
        z = np.array([np.sin(spread) * np.cos(a), np.sin(spread) * np.sin(a), np.cos(spread)])
        x = np.cross([0.0, 1.0, 0.0], z)
        x /= np.linalg.norm(x)
        R.append(np.stack([x, np.cross(z, x), z], 1) @ so3_exp(rng.normal(size=3) * tilt))
        t.append(depth * z)
    return Pose(np.stack(R), np.stack(t))


def board_correspondences(camera, poses: Pose, half: float, *, step: int = 4, scale: float = 1.0):
    """Noise-free dense correspondences: the ray of every ``step``-th pixel of a central
    ``camera`` (``rays``, ``width``, ``height``) meets each square board (side ``2 half``,
    z = 0, poses ``cam_from_board``) at its object point; ``scale`` multiplies the object's
    unit. Returns a planar :class:`raycam.capture.Correspondences` with pixel positions and the
    image size."""
    from ..capture import Correspondences
    from ..capture.correspondences import ImageCorrespondences

    us = np.arange(step // 2, camera.width, step, dtype=np.float64)
    vs = np.arange(step // 2, camera.height, step, dtype=np.float64)
    U, W = np.meshgrid(us, vs)
    px = np.c_[U.ravel(), W.ravel()]
    rays, ok = camera.rays(px)
    ims = []
    for R, t in zip(poses.R, poses.t):
        o, d = -R.T @ t, rays.directions @ R  # the rays in the board frame
        with np.errstate(divide="ignore", invalid="ignore"):
            lam = -o[2] / d[:, 2]
        X = o + lam[:, None] * d
        seen = ok & (lam > 0) & np.all(np.abs(X[:, :2]) <= half, axis=1)
        X[:, 2] = 0.0
        ids = np.flatnonzero(seen)
        ims.append(ImageCorrespondences(ids, scale * X[ids]))
    return Correspondences(tuple(ims), len(px), planar=True, pixel_positions=px,
                           metadata={"image_size": [int(camera.width), int(camera.height)]})
