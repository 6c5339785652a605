"""Two-view problems: generalized relative-pose problems of rays, and scene points seen by small
stand-in cameras (pinhole, equidistant fisheye, rig), for the relative-pose and SfM tests, the
benchmarks and the hybrid-SfM experiment. Cameras expose ``rays(pixels) -> (Rays, valid)`` and
``project(points) -> (pixels, valid)`` in their own frame (x right, y down, z forward), like the
devices of :mod:`raycam.sim`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Rays, so3_exp
from ..models.camera import in_image

__all__ = ["ToyPinhole", "ToyFisheye", "ToyRig", "relpose_problem", "RELPOSE_KINDS", "perturb_directions", "observe", "hybrid_scene"]


class ToyPinhole:
    """Pinhole: pixel (u, v) -> ray from the centre through ((u - cx)/f, (v - cy)/f, 1)."""

    def __init__(self, f: float = 500.0, width: int = 640, height: int = 480, center=(0.0, 0.0, 0.0)):
        self.f, self.width, self.height = float(f), int(width), int(height)
        self.c = np.asarray(center, dtype=np.float64)
        self.cx, self.cy = (width - 1) / 2.0, (height - 1) / 2.0

    def rays(self, pixels) -> tuple[Rays, NDArray[np.bool_]]:
        q = np.asarray(pixels, dtype=np.float64)
        d = np.column_stack([(q[:, 0] - self.cx) / self.f, (q[:, 1] - self.cy) / self.f, np.ones(len(q))])
        return Rays(np.broadcast_to(self.c, d.shape), d), np.ones(len(q), dtype=bool)

    def project(self, points) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        X = np.asarray(points, dtype=np.float64) - self.c
        z = X[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.column_stack([self.f * X[:, 0] / z + self.cx, self.f * X[:, 1] / z + self.cy])
        valid = (z > 1e-9) & in_image(q, self.width, self.height)
        q[~valid] = np.nan
        return q, valid


class ToyFisheye:
    """Equidistant fisheye: radius r = f * theta (theta the angle to the optical axis)."""

    def __init__(self, f: float = 200.0, width: int = 800, height: int = 800, max_theta: float = np.deg2rad(95)):
        self.f, self.width, self.height, self.max_theta = float(f), int(width), int(height), float(max_theta)
        self.cx, self.cy = (width - 1) / 2.0, (height - 1) / 2.0

    def rays(self, pixels) -> tuple[Rays, NDArray[np.bool_]]:
        q = np.asarray(pixels, dtype=np.float64)
        x, y = q[:, 0] - self.cx, q[:, 1] - self.cy
        r = np.hypot(x, y)
        theta = r / self.f
        phi = np.arctan2(y, x)
        d = np.column_stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)])
        return Rays(np.zeros_like(d), d), theta <= self.max_theta

    def project(self, points) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        X = np.asarray(points, dtype=np.float64)
        n = np.linalg.norm(X, axis=1)
        theta = np.arccos(np.clip(X[:, 2] / np.maximum(n, 1e-300), -1, 1))
        phi = np.arctan2(X[:, 1], X[:, 0])
        q = np.column_stack([self.f * theta * np.cos(phi) + self.cx, self.f * theta * np.sin(phi) + self.cy])
        valid = (n > 0) & (theta <= self.max_theta)
        q[~valid] = np.nan
        return q, valid


class ToyRig:
    """Rig of pinholes side by side along x (a stereo rig: a non-central, axial camera).

    Pixels of camera k are encoded as (u + k * width, v): one image holding the views next to
    each other, so a rig is one camera with one pixel grid.
    """

    def __init__(self, baseline: float = 0.3, n_cameras: int = 2, f: float = 500.0, width: int = 640, height: int = 480):
        self.cams = [ToyPinhole(f, width, height, center=(k * baseline, 0.0, 0.0)) for k in range(n_cameras)]
        self.width, self.height = width * n_cameras, height
        self.sub_width = width

    def rays(self, pixels) -> tuple[Rays, NDArray[np.bool_]]:
        q = np.asarray(pixels, dtype=np.float64)
        k = np.clip(np.floor((q[:, 0] + 0.5) / self.sub_width).astype(int), 0, len(self.cams) - 1)
        o = np.empty((len(q), 3))
        d = np.empty((len(q), 3))
        for j, cam in enumerate(self.cams):
            sel = k == j
            r, _ = cam.rays(q[sel] - [j * self.sub_width, 0])
            o[sel], d[sel] = r.origins, r.directions
        return Rays(o, d), np.ones(len(q), dtype=bool)

    def project_all(self, points) -> list[tuple[NDArray[np.float64], NDArray[np.bool_]]]:
        """Pixels of the points in each sub-camera (in rig pixel coordinates)."""
        out = []
        for j, cam in enumerate(self.cams):
            q, v = cam.project(points)
            out.append((q + [j * self.sub_width, 0], v))
        return out


RELPOSE_KINDS = ("generic", "central", "axial", "axial-central", "rig", "locally-central", "one-pair")


def perturb_directions(rng: np.random.Generator, d: NDArray[np.float64], sigma_rad: float) -> NDArray[np.float64]:
    """Rotate each direction by a random small rotation (each axis component ~ N(0, sigma))."""
    if sigma_rad == 0:
        return d
    return np.einsum("nij,nj->ni", so3_exp(rng.normal(0.0, sigma_rad, d.shape)), d)


def relpose_problem(rng: np.random.Generator, n: int, kind: str = "generic", *, noise_rad: float = 0.0,
                    outlier_ratio: float = 0.0, max_angle: float = 0.5, baseline: float = 1.0):
    """Ray pairs of n points seen by two cameras whose rays have the geometry ``kind``.

    kinds: ``generic`` (one random origin per ray), ``central`` (two central cameras, centres
    away from the frame origins), ``axial`` (both sides a 2-camera rig along x, any camera
    pair), ``axial-central`` (2-camera rig, then a central camera), ``rig`` (a 4-camera
    non-axial rig, matches between any two of its cameras), ``locally-central`` (the same rig,
    every match inside one camera), ``one-pair`` (the same rig, all matches in camera 0).

    Returns:
        o1, d1, o2, d2: (n,3) rays in frames 1 and 2 (unit directions); cam2_from_cam1 (Pose);
        X1: (n,3) points in frame 1; inlier (n,) bool.
    """
    pose = Pose(so3_exp(rng.normal(size=3) * max_angle / np.sqrt(3)), rng.normal(size=3) * baseline / np.sqrt(3))
    X1 = np.column_stack([rng.uniform(-3, 3, n), rng.uniform(-3, 3, n), rng.uniform(4, 10, n)])
    X2 = pose.apply(X1)
    rig4 = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.25, 0.1], [0.0, -0.2, -0.15]])
    rig2 = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0]])
    if kind == "generic":
        c1, c2 = rng.uniform(-1, 1, (n, 3)), rng.uniform(-1, 1, (n, 3))
    elif kind == "central":
        c1 = np.broadcast_to([0.2, -0.1, 0.3], (n, 3))
        c2 = np.broadcast_to([-0.3, 0.2, 0.1], (n, 3))
    elif kind == "axial":
        c1, c2 = rig2[rng.integers(0, 2, n)], rig2[rng.integers(0, 2, n)]
    elif kind == "axial-central":
        c1, c2 = rig2[rng.integers(0, 2, n)], np.zeros((n, 3))
    elif kind == "rig":
        c1, c2 = rig4[rng.integers(0, 4, n)], rig4[rng.integers(0, 4, n)]
    elif kind == "locally-central":
        k = rng.integers(0, 4, n)
        c1, c2 = rig4[k], rig4[k]
    elif kind == "one-pair":
        c1 = c2 = np.broadcast_to(rig4[0], (n, 3))
    else:
        raise ValueError(f"relpose_problem: kind must be one of {RELPOSE_KINDS}, got {kind!r}")
    c1, c2 = np.array(c1, dtype=float), np.array(c2, dtype=float)
    d1 = X1 - c1
    d2 = X2 - c2
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    d1, d2 = perturb_directions(rng, d1, noise_rad), perturb_directions(rng, d2, noise_rad)
    inlier = np.ones(n, dtype=bool)
    n_out = int(round(outlier_ratio * n))
    if n_out:
        idx = rng.choice(n, n_out, replace=False)
        # a random point in front of camera 2 instead of the true one
        Y = np.column_stack([rng.uniform(-3, 3, n_out), rng.uniform(-3, 3, n_out), rng.uniform(4, 10, n_out)])
        d2[idx] = Y - c2[idx]
        d2[idx] /= np.linalg.norm(d2[idx], axis=1, keepdims=True)
        inlier[idx] = False
    return c1, d1, c2, d2, pose, X1, inlier


def observe(camera, points_cam: NDArray[np.float64], rng: np.random.Generator, noise_px: float = 0.0):
    """Pixels (K,2) and point ids (K,) of the points (in the camera frame) the camera sees.

    A rig sees a point once per sub-camera that sees it (so possibly several times).
    """
    views = camera.project_all(points_cam) if hasattr(camera, "project_all") else [camera.project(points_cam)]
    q = np.vstack([v[0][v[1]] for v in views])
    ids = np.concatenate([np.nonzero(v[1])[0] for v in views])
    return q + rng.normal(0.0, noise_px, q.shape) if noise_px else q, ids


def hybrid_scene(rng: np.random.Generator, n_points: int = 200):
    """Points (n,3) in frame 1 on two walls and a floor, 3-8 units in front of camera 1."""
    k = rng.integers(0, 3, n_points)
    u, v = rng.uniform(-1, 1, n_points), rng.uniform(-1, 1, n_points)
    X = np.where(k[:, None] == 0, np.column_stack([3 * u, 2 * v, 7 + 0 * u]),
                 np.where(k[:, None] == 1, np.column_stack([-3 + 0 * u, 2 * v, 5.5 + 1.5 * u]),
                          np.column_stack([3 * u, 2 + 0 * u, 5.5 + 1.5 * v])))
    return X
