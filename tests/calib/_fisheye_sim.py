"""A small equidistant fisheye and a checkerboard, private to the sparse-target tests (the
simulator's devices are not on this branch). Camera frame: x right, y down, z forward."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from raycam.geometry import Pose, so3_exp


@dataclass
class Fisheye:
    """Equidistant model r = f * theta, image (width, height), principal point (cx, cy)."""

    f: float = 300.0
    cx: float = 499.5
    cy: float = 499.5
    width: int = 1000
    height: int = 1000

    def project(self, X):
        X = np.asarray(X, float)
        theta = np.arctan2(np.linalg.norm(X[:, :2], axis=1), X[:, 2])
        phi = np.arctan2(X[:, 1], X[:, 0])
        r = self.f * theta
        return np.stack([self.cx + r * np.cos(phi), self.cy + r * np.sin(phi)], 1)

    def unproject(self, uv):
        uv = np.asarray(uv, float)
        du, dv = uv[:, 0] - self.cx, uv[:, 1] - self.cy
        theta = np.hypot(du, dv) / self.f
        phi = np.arctan2(dv, du)
        return np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], 1)


@dataclass
class Pinhole(Fisheye):
    def project(self, X):
        X = np.asarray(X, float)
        return np.stack([self.cx + self.f * X[:, 0] / X[:, 2], self.cy + self.f * X[:, 1] / X[:, 2]], 1)

    def unproject(self, uv):
        uv = np.asarray(uv, float)
        d = np.stack([(uv[:, 0] - self.cx) / self.f, (uv[:, 1] - self.cy) / self.f, np.ones(len(uv))], 1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def board(rows=8, cols=11, square=0.03):
    """Corner lattice: grid indices (K,2) as (row, col) and object points (K,3), z = 0."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    gi = np.stack([r.ravel(), c.ravel()], 1)
    op = np.stack([gi[:, 1] * square, gi[:, 0] * square, np.zeros(len(gi))], 1)
    return gi, op


def board_poses(rng, n, *, distance=0.25, tilt=0.6, rows=8, cols=11, square=0.03):
    """cam_from_target poses: the board centred near the optical axis, camera on its -z side."""
    centre = np.array([(cols - 1) * square / 2, (rows - 1) * square / 2, 0.0])
    R, t = [], []
    for _ in range(n):
        ax = rng.normal(size=3)
        ax[2] = 0
        ax /= np.linalg.norm(ax)
        Rj = so3_exp(ax * rng.uniform(0.3, 1.0) * tilt) @ so3_exp([0, 0, rng.uniform(-0.5, 0.5)])
        tj = np.array([rng.uniform(-0.08, 0.08), rng.uniform(-0.08, 0.08), distance * rng.uniform(0.8, 1.2)]) - Rj @ centre
        R.append(Rj)
        t.append(tj)
    return Pose(np.stack(R), np.stack(t))


def detect(cam, cam_from_target, gi, op, sigma_px=0.0, rng=None):
    """Corner 'detections': the projections of the corners in front of the camera, in the image."""
    Xc = cam_from_target.apply(op)
    uv = cam.project(Xc)
    ok = (Xc[:, 2] > 0) & (uv[:, 0] >= 0) & (uv[:, 0] <= cam.width - 1) & (uv[:, 1] >= 0) & (uv[:, 1] <= cam.height - 1)
    if sigma_px:
        uv = uv + sigma_px * rng.normal(size=uv.shape)
    return uv[ok], gi[ok], op[ok]


def true_points(cam, cam_from_target, pixels, rows=8, cols=11, square=0.03):
    """Exact object point seen by each pixel (ray / target-plane intersection), NaN off the board."""
    d = cam.unproject(pixels)
    inv = cam_from_target.inverse()
    o_t, d_t = inv.t, inv.apply_rotation(d)
    lam = -o_t[2] / d_t[:, 2]
    X = o_t + lam[:, None] * d_t
    X[:, 2] = 0.0
    on = (lam > 0) & (X[:, 0] >= 0) & (X[:, 0] <= (cols - 1) * square) & (X[:, 1] >= 0) & (X[:, 1] <= (rows - 1) * square)
    X[~on] = np.nan
    return X, on


def sample_pixels(cam, step=5):
    u, v = np.meshgrid(np.arange(0, cam.width, step), np.arange(0, cam.height, step))
    return np.stack([u.ravel(), v.ravel()], 1).astype(float)
