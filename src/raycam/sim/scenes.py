"""Scenes: target poses around a device and pixel -> target-point observations.

Poses are ``cam_from_target`` (x_cam = R x_target + t), the device frame being the camera
frame. Observations are what a calibration procedure measures: for each image, pixels and
the target points they see (target frame), dense (structured light: every pixel on a grid
that sees the target) or sparse (grid corners).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._validate import as_float_array, check_positive
from ..geometry import Pose, Rays
from .cameras import Device
from .targets import Target

__all__ = ["Observation", "intersect_target", "project_target_points", "random_target_poses", "observe"]

_F = NDArray[np.float64]
_I = NDArray[np.int64]


@dataclass(frozen=True)
class Observation:
    """The correspondences of one image.

    Attributes:
        pixels: (N,2) pixel positions (u, v) as reported (dense: integer pixels; sparse: the
            corners' projections plus pixel noise).
        points_target: (N,3) the target points seen, target frame (plus target noise).
        patch_ids: (N,) the target plane of each point.
        pixel_ids: (N,) row-major ids ``v * width + u`` of dense integer pixels; None if sparse.
        point_ids: (N,) indices into ``target.points`` for sparse observations; None if dense.
        image_index: index of the image (of the pose) in the sequence.
        cam_from_target: the true pose of the target for this image.
    """

    pixels: _F
    points_target: _F
    patch_ids: _I
    pixel_ids: _I | None
    point_ids: _I | None
    image_index: int
    cam_from_target: Pose

    def __len__(self) -> int:
        return len(self.pixels)


def intersect_target(rays_target: Rays, target: Target) -> tuple[_F, _I, _F]:
    """Nearest front-facing hit of each ray on the target's patches.

    Args:
        rays_target: N rays in the target frame (NaN rows allowed: no hit).
        target: the target.

    Returns:
        points (N,3) (NaN where the ray misses), patch ids (N,) (-1 on a miss), ray
        parameters lambda (N,) (NaN on a miss). Only patches seen from their front
        (ray direction . front normal < 0) and hits with lambda > 0 count.
    """
    o, d = rays_target.origins, rays_target.directions
    n = target.normals  # (P,3)
    with np.errstate(invalid="ignore", divide="ignore"):
        den = d @ n.T  # (N,P)
        lam = np.einsum("pk,npk->np", n, target.origins[None] - o[:, None]) / den
        hit = o[:, None] + lam[..., None] * d[:, None]  # (N,P,3)
        rel = hit - target.origins[None]
        a = np.einsum("npk,pk->np", rel, target.e1)
        b = np.einsum("npk,pk->np", rel, target.e2)
    ok = (den < 0) & (lam > 0) & (a >= 0) & (a <= target.sizes[:, 0]) & (b >= 0) & (b <= target.sizes[:, 1])
    lam = np.where(ok, lam, np.inf)
    k = np.argmin(lam, axis=1)
    best = lam[np.arange(len(o)), k]
    found = np.isfinite(best)
    pts = np.where(found[:, None], hit[np.arange(len(o)), k], np.nan)
    return pts, np.where(found, k, -1), np.where(found, best, np.nan)


def project_target_points(dev: Device, target: Target, cam_from_target: Pose) -> list[tuple[_F, NDArray[np.bool_]]]:
    """Images of the target's feature points that are really seen (front-facing, unoccluded).

    Returns one (pixels (M,2), valid (M,)) per sub-camera (see ``Device.project_all``):
    a corner is valid when it projects, and the ray of its pixel hits the target first at
    that corner (not another plane, not the patch's back).
    """
    X = cam_from_target.apply(target.points)
    target_from_cam = cam_from_target.inverse()
    scale = max(target.radius, 1e-300)
    out = []
    for uv, ok in dev.project_all(X):
        if ok.any():
            rays, rv = dev.rays(uv[ok])
            hit, _, _ = intersect_target(rays.transform(target_from_cam), target)
            seen = rv & (np.linalg.norm(hit - target.points[ok], axis=1) <= 1e-7 * scale)
            ok = ok.copy()
            ok[np.nonzero(ok)[0][~seen]] = False
        out.append((np.where(ok[:, None], uv, np.nan), ok))
    return out


def _dense_hits(dev: Device, target: Target, cam_from_target: Pose, pixels: _F) -> tuple[_F, _I, NDArray[np.bool_]]:
    """Target points (target frame) seen by the pixels, their patches and a hit mask."""
    rays, valid = dev.rays(pixels)
    pts = np.full((len(pixels), 3), np.nan)
    pid = np.full(len(pixels), -1, dtype=np.int64)
    if valid.any():
        pts[valid], pid[valid], _ = intersect_target(rays[valid].transform(cam_from_target.inverse()), target)
    return pts, pid, pid >= 0


def _visible_fraction(dev: Device, target: Target, pose: Pose) -> float:
    if dev.is_1d:  # a line sensor sees no corners: count hit pixels instead
        _, _, ok = _dense_hits(dev, target, pose, dev.pixels(1))
        return float(ok.sum() >= 20)
    seen = np.zeros(len(target.points), dtype=bool)
    for _, ok in project_target_points(dev, target, pose):
        seen |= ok
    return float(seen.mean())


def _orthonormal_frame(z: _F, rng: np.random.Generator) -> _F:
    """A random rotation whose third column is unit z (random in-plane angle)."""
    a = rng.normal(size=3)
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1)


def random_target_poses(dev: Device, target: Target, n: int, rng: np.random.Generator, *,
                        distance_range: tuple[float, float] = (2.5, 5.0), max_tilt_rad: float = 0.6,
                        min_visible: float = 0.5, max_tries: int = 500) -> list[Pose]:
    """Random, plausible ``cam_from_target`` poses that keep the target in view.

    Each pose puts the target centre on the ray of a random seen pixel, at a distance of
    ``distance_range`` target radii from the ray's origin, facing that ray (the target's
    viewing axis along the ray) up to a random tilt of ``max_tilt_rad`` and a random
    rotation about the axis. For panoramic devices the poses are thus spread all around the
    device. A pose is kept when at least ``min_visible`` of the target's feature points are
    seen (front-facing, unoccluded); line sensors need 20 hit pixels instead.

    Raises:
        ValueError: bad arguments, or no acceptable pose found within ``max_tries`` draws.
    """
    func = "random_target_poses"
    if not isinstance(dev, Device):
        raise TypeError(f"{func}: dev must be a raycam.sim Device, got {type(dev).__name__}")
    if not isinstance(target, Target):
        raise TypeError(f"{func}: target must be a raycam.sim Target, got {type(target).__name__}")
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{func}: n must be a positive integer, got {n!r}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{func}: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    lo, hi = (check_positive(func, "distance_range", v) for v in distance_range)
    if lo > hi:
        raise ValueError(f"{func}: distance_range must be (low, high) with low <= high, got {distance_range!r}")
    check_positive(func, "max_tilt_rad", max_tilt_rad, allow_zero=True)
    if not 0 <= min_visible <= 1:
        raise ValueError(f"{func}: min_visible must be in [0, 1], got {min_visible!r}")
    px = dev.pixels(max(1, min(dev.width, dev.height) // 40))
    rays, _ = dev.rays(px)
    poses: list[Pose] = []
    for _ in range(max_tries):
        i = rng.integers(len(px))
        o, d = rays.origins[i], rays.directions[i]
        centre_cam = o + rng.uniform(lo, hi) * target.radius * d
        tilt = rng.uniform(0.0, max_tilt_rad)
        R0 = _orthonormal_frame(d, rng)
        z = R0 @ np.array([np.sin(tilt), 0.0, np.cos(tilt)])
        R = _orthonormal_frame(z, rng)
        pose = Pose(R, centre_cam - R @ target.center, check=False)
        if _visible_fraction(dev, target, pose) >= min_visible:
            poses.append(pose)
            if len(poses) == n:
                return poses
    raise ValueError(f"{func}: found only {len(poses)} of {n} poses with min_visible={min_visible} "
                     f"in {max_tries} tries; relax distance_range or min_visible")


def _coverage_keep(pixels: _F, coverage: float, rng: np.random.Generator) -> NDArray[np.bool_]:
    """Keep the pixels on one side of a random image line, a fraction ``coverage`` of them."""
    if coverage >= 1.0 or len(pixels) == 0:
        return np.ones(len(pixels), dtype=bool)
    ang = rng.uniform(0, 2 * np.pi)
    s = pixels @ np.array([np.cos(ang), np.sin(ang)])
    return s <= np.quantile(s, coverage)


def _in_plane_noise(target: Target, pid: _I, sigma: float, rng: np.random.Generator) -> _F:
    e1, e2 = target.in_plane_axes(pid)
    g = rng.normal(scale=sigma, size=(len(pid), 2))
    return g[:, :1] * e1 + g[:, 1:] * e2


def observe(dev: Device, target: Target, poses: list[Pose], rng: np.random.Generator, *,
            dense: bool = True, step: int = 4, pixels: _F | None = None, pixel_noise_px: float = 0.0,
            target_noise: float = 0.0, coverage: float = 1.0) -> list[Observation]:
    """Simulated correspondences pixel -> target point, one Observation per pose.

    Dense: every pixel of ``dev.pixels(step)`` (or of the given integer ``pixels``) whose ray
    hits the target (nearest front-facing hit, within a patch); with pixel noise the point
    reported is the one seen by the ray of the pixel displaced by N(0, pixel_noise_px^2) per
    axis (as a decoding error of structured light), the pixel stays integer.
    Sparse: the feature points that are seen (``project_target_points``; every sub-image of
    a rig contributes), pixels = projections + N(0, pixel_noise_px^2).
    Target noise adds N(0, target_noise^2) per in-plane axis to the reported points (they
    stay on the nominal planes). ``coverage < 1`` keeps only the observations on one side
    of a random image line (that fraction of them), as a partly visible target.

    Args:
        dev: the device; target: the target; poses: ``cam_from_target`` per image.
        rng: the random generator (all randomness comes from it).

    Returns:
        list of Observation (one per pose, possibly empty).
    """
    func = "observe"
    if not isinstance(dev, Device):
        raise TypeError(f"{func}: dev must be a raycam.sim Device, got {type(dev).__name__}")
    if not isinstance(target, Target):
        raise TypeError(f"{func}: target must be a raycam.sim Target, got {type(target).__name__}")
    if isinstance(poses, Pose):
        poses = [poses[i] for i in range(len(poses))] if poses.is_batch else [poses]
    if not all(isinstance(p, Pose) and not p.is_batch for p in poses):
        raise TypeError(f"{func}: poses must be a list of single Pose objects")
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"{func}: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    sig_px = check_positive(func, "pixel_noise_px", pixel_noise_px, allow_zero=True)
    sig_t = check_positive(func, "target_noise", target_noise, allow_zero=True)
    coverage = check_positive(func, "coverage", coverage)
    if coverage > 1:
        raise ValueError(f"{func}: coverage must be in (0, 1], got {coverage!r}")
    if pixels is not None and not dense:
        raise ValueError(f"{func}: pixels can only be given for dense observations (sparse ones are the corners)")
    if dense:
        if pixels is None:
            grid = dev.pixels(step)
        else:
            grid = as_float_array(func, "pixels", pixels, (None, 2))
            if np.any(grid != np.round(grid)):
                raise ValueError(f"{func}: pixels must be integer pixel positions for dense observations")
    out = []
    for k, pose in enumerate(poses):
        if dense:
            seen_by = grid + rng.normal(scale=sig_px, size=grid.shape) if sig_px > 0 else grid
            pts, pid, ok = _dense_hits(dev, target, pose, seen_by)
            # points are in the target frame already (intersect_target works there)
            uv, X, pid = grid[ok], pts[ok], pid[ok]
            ids = (uv[:, 1] * dev.width + uv[:, 0]).astype(np.int64)
            point_ids = None
        else:
            uvs, Xs, pids, qids = [], [], [], []
            for uv_all, ok in project_target_points(dev, target, pose):
                uvs.append(uv_all[ok])
                Xs.append(target.points[ok])
                pids.append(target.point_patch[ok])
                qids.append(np.nonzero(ok)[0])
            uv, X, pid, point_ids = (np.concatenate(uvs), np.concatenate(Xs), np.concatenate(pids),
                                     np.concatenate(qids).astype(np.int64))
            if sig_px > 0:
                uv = uv + rng.normal(scale=sig_px, size=uv.shape)
            ids = None
        keep = _coverage_keep(uv, coverage, rng)
        if sig_t > 0:
            X = X + _in_plane_noise(target, pid, sig_t, rng)
        out.append(Observation(
            pixels=uv[keep], points_target=X[keep], patch_ids=pid[keep],
            pixel_ids=None if ids is None else ids[keep], point_ids=None if point_ids is None else point_ids[keep],
            image_index=k, cam_from_target=pose))
    return out
