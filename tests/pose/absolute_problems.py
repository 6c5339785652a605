"""Synthetic ray-point problems shared by the pose tests (not a test module)."""

from __future__ import annotations

import numpy as np

from raycam.geometry import Pose

FOCAL_PX = 500.0
SIZE_PX = (640, 480)


def rig_cams_from_rig(n_cams: int = 4, baseline: float = 0.3) -> list[Pose]:
    """n_cams pinholes on a ring of radius `baseline`, looking outward-ish but overlapping."""
    out = []
    for k in range(n_cams):
        yaw = 2 * np.pi * k / n_cams * 0.15  # +-~25 deg fan, so all see the scene ahead
        center = baseline * np.array([np.cos(2 * np.pi * k / n_cams), np.sin(2 * np.pi * k / n_cams), 0.0])
        R = Pose.from_rotvec([0.0, yaw, 0.0]).R
        out.append(Pose(R, -R @ center, check=False))
    return out


def rig_problem(rng, n=1000, outlier_ratio=0.3, noise_px=1.0, n_cams=4, generic=False):
    """A rig (or, with `generic`, one random origin per ray) observing n world points.

    Returns origins, directions (rig frame), points_world, rig_from_world (ground truth) and
    the true inlier mask. Outliers get a random pixel in their camera.
    """
    cams = rig_cams_from_rig(n_cams)
    rig_from_world = Pose.from_rotvec(rng.normal(size=3) * 0.5, rng.normal(size=3))
    cam = rng.integers(0, n_cams, size=n)
    w, h = SIZE_PX
    px = np.stack([rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)], 1)
    depth = rng.uniform(2.0, 10.0, n)
    bearing = np.concatenate([(px - [w / 2, h / 2]) / FOCAL_PX, np.ones((n, 1))], 1)
    Rc = np.stack([c.R for c in cams])[cam]
    tc = np.stack([c.t for c in cams])[cam]
    center = -np.einsum("nji,nj->ni", Rc, tc)  # camera centre in the rig frame
    if generic:
        center = center + rng.normal(size=(n, 3)) * 0.3
    d_true = np.einsum("nji,nj->ni", Rc, bearing)
    Y = center + depth[:, None] * d_true  # rig frame
    X = rig_from_world.inverse().apply(Y)
    noisy = px + rng.normal(size=(n, 2)) * noise_px
    inlier = rng.uniform(size=n) >= outlier_ratio
    noisy[~inlier] = np.stack([rng.uniform(0, w - 1, n), rng.uniform(0, h - 1, n)], 1)[~inlier]
    b = np.concatenate([(noisy - [w / 2, h / 2]) / FOCAL_PX, np.ones((n, 1))], 1)
    d = np.einsum("nji,nj->ni", Rc, b)
    return center, d, X, rig_from_world, inlier
