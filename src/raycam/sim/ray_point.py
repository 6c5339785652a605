"""Synthetic ray-point problems: rays of a camera-like region seeing a planar target in several
positions, with the truth and a perturbed start, for the ray-point bundle adjustment
(:func:`raycam.calib.bundle.refine_ray_point`) and the calibration pipeline's tests and
benchmarks.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Rays, so3_exp

__all__ = ["RayPointProblem", "planar_target_problem", "target_chain"]


@dataclass(frozen=True)
class RayPointProblem:
    """A synthetic ray-point problem (see :func:`planar_target_problem`); reference frame = the
    frame of target position 0.

    Attributes:
        rays_true, poses_true, centre_true: the ground truth (``centre_true`` None if non-central).
        rays_start, poses_start: the perturbed start (``poses_start[0] == poses_true[0]``).
        ray_index, pose_index, object_points: the (M,) observations; ``object_points`` (M,3)
            carry the noise.
        size: (width, height) of the planar target.
    """

    rays_true: Rays
    poses_true: Pose
    centre_true: NDArray[np.float64] | None
    rays_start: Rays
    poses_start: Pose
    ray_index: NDArray[np.int64]
    pose_index: NDArray[np.int64]
    object_points: NDArray[np.float64]
    size: tuple[float, float]

    def correspondences(self):
        """The observations as a :class:`raycam.capture.Correspondences` (planar target; pixel
        id = ray index), the input of :func:`raycam.calib.calibrate`."""
        from ..capture import Correspondences, ImageCorrespondences

        images = tuple(ImageCorrespondences(self.ray_index[self.pose_index == j], self.object_points[self.pose_index == j])
                       for j in range(len(self.poses_true)))
        return Correspondences(images, len(self.rays_true), planar=True)


def _rotate_by(rng: np.random.Generator, v: NDArray[np.float64], angle: float) -> NDArray[np.float64]:
    """Rotate each row of v by ``angle`` about a random axis perpendicular to it."""
    axis = np.cross(v, rng.normal(size=v.shape))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    return np.einsum("nij,nj->ni", so3_exp(axis * angle), v)


def target_chain(rng: np.random.Generator, *, n_positions: int = 9, step_deg: float = 15.0,
                 depths: tuple[float, ...] = (0.7, 1.0), tilt_rad: float = 0.25) -> Pose:
    """``cam_from_target`` poses of a chain for :func:`planar_target_problem`: the target at
    ``n_positions`` yaw angles ``step_deg`` apart around the camera's y axis, at each of
    ``depths``, randomly tilted (std ``tilt_rad`` per axis); neighbours overlap, distant
    positions share no pixel (the partial-coverage case of the incremental approach)."""
    yaw = np.deg2rad(step_deg) * (np.arange(n_positions) - (n_positions - 1) / 2)
    R, t = [], []
    for a in yaw:
        for depth in depths:
            R.append(so3_exp([0.0, a, 0.0]) @ so3_exp(rng.normal(size=3) * tilt_rad))
            t.append(depth * np.array([np.sin(a), 0.0, np.cos(a)]))
    return Pose(np.array(R), np.array(t))


def planar_target_problem(
    rng: np.random.Generator,
    n_rays: int,
    *,
    n_poses: int = 20,
    size: tuple[float, float] = (0.4, 0.3),
    central: bool = False,
    origin_radius: float = 0.05,
    max_views: int = 11,
    mean_views: float = 5.6,
    noise: float = 1e-4,
    pose_start: tuple[float, float] = (np.deg2rad(2.0), 0.02),
    ray_start: tuple[float, float] = (np.deg2rad(0.3), 0.003),
    cam_from_target: Pose | None = None,
) -> RayPointProblem:
    """Random rays in front of a camera-like region seeing ``n_poses`` positions of a planar target.

    Rays start in a ball of radius ``origin_radius`` (or at one centre when ``central``) and
    point forward (+z of the camera region); target positions are 0.7-1.1 units in front,
    tilted up to 35 degrees, their centres within ~11 degrees of the axis. Each ray keeps a
    random subset of its target hits of size 3 + Binomial(max_views - 3, p), p chosen for a mean
    of ``mean_views``; a ray that hits fewer targets than its size is redrawn (so the mean holds). The target lies in its z = 0 plane,
    centred on its origin. Observed object points get Gaussian in-plane noise ``noise`` (std per
    axis). The start perturbs poses 1.. by a rotation of ``pose_start[0]`` rad and a translation
    of length ``pose_start[1]``, and each ray by ``ray_start[0]`` rad in direction and
    ``ray_start[1]`` sideways (non-central); a central start moves the centre by ``ray_start[1]``.
    ``cam_from_target`` (a batch) replaces the random target positions (``n_poses`` is then its
    length); the camera region is the frame "cam" with the rays pointing to the targets.
    """
    w, h = size
    if cam_from_target is not None:
        n_poses = len(cam_from_target)
    # targets in the camera-like frame "cam": cam_from_obj
    tilt_axis = np.concatenate([rng.normal(size=(n_poses, 2)), np.zeros((n_poses, 1))], axis=1)
    tilt_axis /= np.linalg.norm(tilt_axis, axis=1, keepdims=True)
    tilt = tilt_axis * rng.uniform(0.0, np.deg2rad(35.0), size=(n_poses, 1))
    spin = np.zeros((n_poses, 3))
    spin[:, 2] = rng.uniform(-0.3, 0.3, size=n_poses)
    R_co = so3_exp(tilt) @ so3_exp(spin)
    depth = rng.uniform(0.7, 1.1, size=n_poses)
    t_co = np.stack([rng.uniform(-0.12, 0.12, n_poses) * depth, rng.uniform(-0.09, 0.09, n_poses) * depth, depth], 1)
    if cam_from_target is not None:
        R_co, t_co = cam_from_target.R, cam_from_target.t
    n_co = R_co[:, :, 2]  # target normals in cam

    # each ray slot wants 3 + Binomial(max_views - 3, p) views; a slot is redrawn until its ray
    # hits that many targets (if a layout makes that rare, the wish drops by one every 200 rounds)
    want = 3 + rng.binomial(max_views - 3, (mean_views - 3.0) / (max_views - 3), size=n_rays)
    origins = np.empty((n_rays, 3))
    dirs = np.empty((n_rays, 3))
    hits_P: list[NDArray[np.float64]] = []
    hits_j: list[NDArray[np.int64]] = []
    hits_i: list[NDArray[np.int64]] = []
    pending = np.arange(n_rays)
    rounds = 0
    while pending.size:
        rounds += 1
        if rounds % 200 == 0:
            if np.all(want[pending] <= 3):
                raise ValueError("planar_target_problem: the target layout gives too few rays seeing 3 targets")
            want[pending] = np.maximum(3, want[pending] - 1)
        slots = pending[:200_000]  # chunks bound the memory
        k = slots.size
        if central:
            o = np.zeros((k, 3))
        else:
            u = rng.normal(size=(k, 3))
            o = u / np.linalg.norm(u, axis=1, keepdims=True) * origin_radius * rng.uniform(0, 1, (k, 1)) ** (1 / 3)
        # aim at a random point of a random target
        j0 = rng.integers(0, n_poses, size=k)
        q = np.stack([rng.uniform(-w / 2, w / 2, k), rng.uniform(-h / 2, h / 2, k), np.zeros(k)], 1)
        d = np.einsum("kij,kj->ki", R_co[j0], q) + t_co[j0] - o
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        # intersections with every target plane, in target coordinates
        lam = np.einsum("jc,kjc->kj", n_co, t_co[None] - o[:, None]) / np.einsum("jc,kc->kj", n_co, d)
        X = o[:, None] + lam[..., None] * d[:, None]
        Q = np.einsum("jci,kjc->kji", R_co, X - t_co[None])
        hit = (lam > 0) & (np.abs(Q[..., 0]) <= w / 2) & (np.abs(Q[..., 1]) <= h / 2)
        views = want[slots]
        keep = np.flatnonzero(hit.sum(1) >= views)
        # a random subset of the wanted size of each kept ray's hits
        score = np.where(hit, rng.uniform(size=hit.shape), -1.0)
        rank = np.argsort(np.argsort(-score, axis=1), axis=1)
        hit &= rank < views[:, None]
        ii, jj = np.nonzero(hit[keep])
        hits_i.append(slots[keep][ii])
        hits_j.append(jj)
        hits_P.append(Q[keep][ii, jj])
        origins[slots[keep]] = o[keep]
        dirs[slots[keep]] = d[keep]
        done = np.zeros(n_rays, bool)
        done[slots[keep]] = True
        pending = pending[~done[pending]]
    ray_index = np.concatenate(hits_i).astype(np.int64)
    pose_index = np.concatenate(hits_j).astype(np.int64)
    P = np.concatenate(hits_P)
    P[:, 2] = 0.0
    P_noisy = P.copy()
    P_noisy[:, :2] += noise * rng.normal(size=(P.shape[0], 2))

    # express everything in the frame of target 0: ref_from_obj_j = obj0_from_cam @ cam_from_obj_j
    cam_from_obj = Pose(R_co, t_co, check=False)
    ref_from_cam = cam_from_obj[0].inverse()
    poses_true = ref_from_cam @ cam_from_obj
    o_ref = ref_from_cam.apply(origins)
    d_ref = ref_from_cam.apply_rotation(dirs)
    c_ref = o_ref - np.einsum("ij,ij->i", o_ref, d_ref)[:, None] * d_ref
    centre = ref_from_cam.apply(np.zeros(3)) if central else None
    rays_true = Rays(np.broadcast_to(centre, d_ref.shape) if central else c_ref, d_ref)

    # perturbed start
    rot = rng.normal(size=(n_poses, 3))
    rot *= pose_start[0] / np.linalg.norm(rot, axis=1, keepdims=True)
    dt = rng.normal(size=(n_poses, 3))
    dt *= pose_start[1] / np.linalg.norm(dt, axis=1, keepdims=True)
    rot[0] = dt[0] = 0.0
    poses_start = Pose(so3_exp(rot) @ poses_true.R, poses_true.t + dt, check=False)
    d0 = _rotate_by(rng, d_ref, ray_start[0])
    if central:
        shift = rng.normal(size=3)
        c0 = np.broadcast_to(centre + ray_start[1] * shift / np.linalg.norm(shift), d0.shape)
    else:
        side = np.cross(d0, rng.normal(size=d0.shape))
        c0 = c_ref + ray_start[1] * side / np.linalg.norm(side, axis=1, keepdims=True)
    return RayPointProblem(
        rays_true=rays_true, poses_true=poses_true, centre_true=centre, rays_start=Rays(c0, d0),
        poses_start=poses_start, ray_index=ray_index, pose_index=pose_index, object_points=P_noisy,
        size=(float(w), float(h)),
    )
