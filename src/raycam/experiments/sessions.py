"""Calibration sessions for simulated devices: target poses that sweep the field of view.

Random poses spread all over a wide field of view rarely overlap, but the general calibration
approach (seed section 3.2) needs an initial set of images that share a region and then
images that each overlap what is already calibrated (seed Fig. 2). A session therefore starts
with a few strongly tilted views around one seed pixel, then grows outwards: each next
target is centred on the pixel farthest from the covered region that is still within reach
of it, as a person calibrating a fisheye moves the board across the image.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Pose
from ..sim import project_target_points

__all__ = ["calibration_session"]


def _frame_facing(z: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    a = rng.normal(size=3)
    x = a - (a @ z) * z
    x /= np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z], 1)


def calibration_session(dev, target, n: int, rng: np.random.Generator, *, n_initial: int = 4,
                        distance_radii: tuple[float, float] = (1.5, 4.0), tilt_rad: tuple[float, float] = (0.35, 0.7),
                        reach: float = 0.4, min_visible: float = 0.3, max_tries: int = 200) -> list[Pose]:
    """``n`` poses ``cam_from_target`` that cover the device's field of view with overlap.

    Args:
        dev: a raycam.sim device; target: a raycam.sim target.
        n: number of images; the first ``n_initial`` are around one seed pixel with tilts of
            ``tilt_rad`` in different directions (non-parallel grids for the linear methods).
        distance_radii: target distance along the centre pixel's ray, in target radii.
        reach: a new target centre lies within ``reach`` image radii of the target (as it
            appeared in the first image) from an already used centre, so consecutive targets
            overlap.
        min_visible: fraction of the target's points that must be seen.

    Raises:
        ValueError: if no acceptable pose is found for some image.
    """
    if n < n_initial:
        raise ValueError(f"calibration_session: n must be >= n_initial ({n_initial}), got {n}")
    px = dev.pixels(max(1, min(dev.width, dev.height) // 60))
    rays, ok = dev.rays(px)
    px, o_all, d_all = px[ok], rays.origins[ok], rays.directions[ok]
    # seed: the valid pixel nearest the centroid of the valid region (a mirror's annulus: its
    # nearest point to the centre, so start from the median radius instead)
    centroid = px.mean(axis=0)
    r = np.linalg.norm(px - centroid, axis=1)
    seed = int(np.argmin(np.abs(r - np.percentile(r, 5 if r.min() < 0.05 * r.max() else 50))))

    def pose_at(i: int, tilt: float) -> Pose | None:
        for _ in range(max_tries // 10):
            dist = rng.uniform(*distance_radii) * target.radius
            centre = o_all[i] + dist * d_all[i]
            R0 = _frame_facing(d_all[i], rng)
            z = R0 @ np.array([np.sin(tilt), 0.0, np.cos(tilt)])
            R = _frame_facing(z, rng)
            pose = Pose(R, centre - R @ target.center, check=False)
            seen = np.zeros(len(target.points), dtype=bool)
            for _, vis in project_target_points(dev, target, pose):
                seen |= vis
            if seen.mean() >= min_visible:
                return pose
        return None

    poses, centres = [], []
    image_radius = None
    near_seed = np.flatnonzero(np.linalg.norm(px - px[seed], axis=1) <= np.percentile(np.linalg.norm(px - px[seed], axis=1), 3))
    for k in range(n):
        for _attempt in range(max_tries):
            if k < n_initial:
                i = int(rng.choice(near_seed))
            else:
                used = px[np.array(centres)]
                dmin = np.min(np.linalg.norm(px[:, None, :] - used[None], axis=2), axis=1)
                reachable = np.flatnonzero(dmin <= reach * image_radius)
                pool = reachable[np.argsort(-dmin[reachable])[: max(3, len(reachable) // 10)]]
                i = int(rng.choice(pool))
            pose = pose_at(i, rng.uniform(*tilt_rad))
            if pose is not None:
                break
        else:
            raise ValueError(f"calibration_session: no pose found for image {k} in {max_tries} tries")
        poses.append(pose)
        centres.append(i)
        if image_radius is None:
            pts = np.concatenate([uv[vis] for uv, vis in project_target_points(dev, target, pose)])
            image_radius = max(float(np.max(np.linalg.norm(pts - pts.mean(axis=0), axis=1))), 1.0)
    return poses
