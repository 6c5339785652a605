"""Private generator of calibration data for the linear-calibration tests (no simulator needed).

A camera is a set of rays in its own frame (x right, y down, z forward): central (through O),
axial (meeting a line) or non-central (origins in a ball). Object positions are poses
``cam_from_object_j``; each ray is intersected with the object (a planar grid z = 0 seen from
its -z side, a point cloud at random depth, or a polyhedral corner). The ground truth is then
expressed in the reference frame (object frame of image 0), as the calibration returns it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from raycam.geometry import Pose, so3_exp


def cone_directions(rng, n, half_angle=0.6):
    """Unit directions around +z within ``half_angle`` (rad)."""
    th = np.arccos(rng.uniform(np.cos(half_angle), 1.0, n))
    ph = rng.uniform(0, 2 * np.pi, n)
    return np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], 1)


def camera_rays(rng, kind, n, *, radius=0.3, half_angle=0.6):
    """(origins, directions) in the camera frame for kind central / axial / noncentral / rig2."""
    d = cone_directions(rng, n, half_angle)
    if kind == "central":
        o = np.tile([0.1, -0.2, 0.05], (n, 1))
    elif kind == "axial":
        axis_d = np.array([1.0, 0.3, 0.2]) / np.linalg.norm([1.0, 0.3, 0.2])
        o = np.array([0.05, 0.1, 0.0]) + rng.uniform(-radius, radius, (n, 1)) * axis_d
    elif kind == "rig2":  # two pinholes: axial (both centres lie on one line)
        c = np.array([[-0.2, 0.0, 0.0], [0.25, 0.05, 0.0]])
        o = c[rng.integers(0, 2, n)]
    elif kind == "rig3":  # three pinholes, not collinear: non-central
        c = np.array([[-0.2, 0.0, 0.0], [0.25, 0.05, 0.0], [0.0, 0.3, 0.1]])
        o = c[rng.integers(0, 3, n)]
    elif kind == "noncentral":
        v = rng.normal(size=(n, 3))
        o = v / np.linalg.norm(v, axis=1, keepdims=True) * radius * rng.uniform(0, 1, (n, 1)) ** (1 / 3)
    else:
        raise ValueError(kind)
    return o, d


def grid_poses(rng, n, *, depth=5.0, tilt=0.5, parallel=()):
    """cam_from_object poses of planar grids facing the camera (camera on their -z side).

    ``parallel`` holds pairs (j, k), k < j: grid j gets the normal of grid k."""
    R, t = [], []
    par = dict(parallel)
    for j in range(n):
        if j in par:
            Rj = R[par[j]] @ so3_exp([0, 0, rng.uniform(-1, 1)])
        else:
            ax = rng.normal(size=3)
            ax[2] = 0
            ax /= np.linalg.norm(ax)
            Rj = so3_exp(ax * rng.uniform(0.25, 1.0) * tilt) @ so3_exp([0, 0, rng.uniform(-np.pi, np.pi)])
        R.append(Rj)
        t.append(np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5), depth * rng.uniform(0.8, 1.3)]))
    return Pose(np.stack(R), np.stack(t))


@dataclass
class Data:
    points: np.ndarray  # (n,N,3) object points per image
    valid: np.ndarray  # (n,N)
    ref_from_object: Pose  # ground truth, reference = object frame of image 0
    origins: np.ndarray  # (N,3) ray origins in the reference frame
    directions: np.ndarray  # (N,3)
    center: np.ndarray | None  # optical centre in the reference frame (central)


def _finish(o, d, cam_from_obj, Q, valid, central):
    ref_from_cam = cam_from_obj[0].inverse()
    ref_from_obj = Pose(ref_from_cam.R @ cam_from_obj.R, np.einsum("ab,jb->ja", ref_from_cam.R, cam_from_obj.t) + ref_from_cam.t)
    o_ref, d_ref = ref_from_cam.apply(o), ref_from_cam.apply_rotation(d)
    Q = np.where(valid[..., None], Q, np.nan)
    return Data(Q, valid, ref_from_obj, o_ref, d_ref, o_ref[0].copy() if central else None)


def planar_data(rng, kind, n_pixels=300, n_images=3, *, sigma=0.0, parallel=(), poses=None):
    """Rays hitting planar grids z = 0 (object frame); noise sigma on x, y."""
    o, d = camera_rays(rng, kind, n_pixels)
    P = poses if poses is not None else grid_poses(rng, n_images, parallel=parallel)
    Q = np.zeros((n_images, n_pixels, 3))
    for j in range(n_images):
        oo, dd = P[j].inverse().apply(o), P[j].inverse().apply_rotation(d)
        lam = -oo[:, 2] / dd[:, 2]
        Q[j] = oo + lam[:, None] * dd
        Q[j, :, 2] = 0.0
        Q[j, :, :2] += sigma * rng.normal(size=(n_pixels, 2))
    return _finish(o, d, P, Q, np.ones((n_images, n_pixels), bool), kind == "central")


def cloud_data(rng, kind, n_pixels=200, n_images=3, *, sigma=0.0, depth=(4.0, 8.0), radius=0.3):
    """A generic 3D object: each ray meets the object at a random depth in each image."""
    o, d = camera_rays(rng, kind, n_pixels, radius=radius)
    P = Pose.random(rng, n_images, max_angle=0.8, translation_scale=1.0)
    Q = np.zeros((n_images, n_pixels, 3))
    for j in range(n_images):
        X = o + rng.uniform(*depth, (n_pixels, 1)) * d
        Q[j] = P[j].inverse().apply(X) + sigma * rng.normal(size=(n_pixels, 3))
    return _finish(o, d, P, Q, np.ones((n_images, n_pixels), bool), kind == "central")


def corner_data(rng, kind, n_pixels=400, n_images=3, *, faces=3, size=6.0, sigma=0.0):
    """A polyhedral object: the inside of a cube corner with ``faces`` of the planes x=0, y=0,
    z=0 (each a size x size square), seen from the positive octant."""
    o, d = camera_rays(rng, kind, n_pixels, half_angle=0.5)
    look = np.array([1.0, 1.0, 1.0]) / np.sqrt(3)
    R, t = [], []
    for _ in range(n_images):
        # object z-axis... build cam_from_obj with the camera on the corner's diagonal
        z_cam = -look  # object's diagonal points towards the camera: cam z axis = -look in object frame
        x_cam = np.cross([0.0, 0.0, 1.0], z_cam)
        x_cam /= np.linalg.norm(x_cam)
        y_cam = np.cross(z_cam, x_cam)
        obj_from_cam_R = np.stack([x_cam, y_cam, z_cam], 1) @ so3_exp(rng.normal(size=3) * 0.15)
        centre = look * 8.0 + rng.normal(size=3) * 0.5 + np.array([1.5, 1.5, 1.5])
        R.append(obj_from_cam_R.T)
        t.append(-obj_from_cam_R.T @ centre)
    P = Pose(np.stack(R), np.stack(t))
    Q = np.full((n_images, n_pixels, 3), np.nan)
    valid = np.zeros((n_images, n_pixels), bool)
    for j in range(n_images):
        oo, dd = P[j].inverse().apply(o), P[j].inverse().apply_rotation(d)
        best = np.full(n_pixels, np.inf)
        for f in range(faces):
            with np.errstate(divide="ignore", invalid="ignore"):
                lam = -oo[:, f] / dd[:, f]
            X = oo + lam[:, None] * dd
            inside = (lam > 0) & np.all((X > -1e-12) & (X < size), axis=1)
            better = inside & (lam < best)
            best[better] = lam[better]
            X[:, f] = 0.0
            Q[j, better] = X[better]
        valid[j] = np.isfinite(best)
        Q[j, valid[j]] += sigma * rng.normal(size=(int(valid[j].sum()), 3))
    return _finish(o, d, P, Q, valid, kind == "central")


def ray_errors(res, data):
    """Max angle (rad) and max distance between recovered and true rays over valid pixels."""
    ok = res.valid
    d, dt = res.rays.directions[ok], data.directions[ok]
    ang = np.arcsin(np.clip(np.linalg.norm(np.cross(d, dt), axis=1), 0, 1))
    # distance of the true ray's origin to the recovered line
    v = data.origins[ok] - res.rays.origins[ok]
    dist = np.linalg.norm(np.cross(v, d), axis=1)
    return float(ang.max()), float(dist.max())


def pose_errors(res, data):
    rot, tr = res.ref_from_object.distance_to(data.ref_from_object)
    return float(np.max(rot)), float(np.max(tr))


def with_noise(data, noise, scale):
    """A copy of ``data`` with ``scale * noise`` (n,N,3) added to the valid object points
    (planar data: keep z = 0 by passing noise with a zero z column)."""
    from copy import copy

    out = copy(data)
    out.points = np.where(data.valid[..., None], data.points + scale * noise, np.nan)
    return out


@pytest.fixture(autouse=True, scope="module")
def single_blas_thread():
    """Pin BLAS to one thread: the small SVDs here are ~50x slower with 2 OpenBLAS threads on
    a loaded 2-core machine (measured). Import this fixture into a test module to use it."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is in the test extra
        yield
        return
    with threadpool_limits(1):
        yield


# ---------------------------------------------------------------- raycam.sim devices


def _frame(z, angle):
    a = np.array([1.0, 0, 0]) if abs(z[0]) < 0.9 else np.array([0, 1.0, 0])
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1) @ so3_exp([0, 0, angle])


def overlapping_poses(dev, target, n, rng, tilt=0.5):
    """cam_from_target poses around ONE viewing ray, so that the images share pixels (the
    simulator's random_target_poses spreads them around panoramic devices)."""
    px = dev.pixels(max(1, min(dev.width, dev.height) // 40))
    rays, ok = dev.rays(px)
    if "mirror" in dev.name:  # the image centre sees the camera itself
        i = rng.integers(ok.sum())
    else:
        i = np.argmin(np.linalg.norm(px[ok] - px[ok].mean(0), axis=1))
    o, d = rays.origins[ok][i], rays.directions[ok][i]
    poses = []
    for _ in range(n):
        ax = np.cross(d, rng.normal(size=3))
        z = so3_exp(ax / np.linalg.norm(ax) * rng.uniform(0.2, 1.0) * tilt) @ d
        R = _frame(z, rng.uniform(-np.pi, np.pi))
        poses.append(Pose(R, o + rng.uniform(2.0, 3.5) * target.radius * d - R @ target.center, check=False))
    return poses
