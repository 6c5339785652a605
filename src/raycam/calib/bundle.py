"""Ray-point bundle adjustment (seed section 3.3; calibration_math.md section 6).

Refines the projection rays of a generic camera and the poses of the calibration object by
minimising the seed's ray-point cost with the point parameters lambda eliminated in closed form,

    F = 1/2 sum_ij rho(|(I - D_i D_i^T)(R_j P_ij + t_j - C_i)|^2),

the (robustified) squared distance between each ray i and the point P_ij of object position j
that its pixel sees. Frames: ``poses[j]`` is ``ref_from_object`` (``x_ref = R_j P + t_j``) and the
rays are in the reference frame; pose 0 is held fixed and so defines the reference frame (the
SE(3) gauge; there is no scale gauge since object coordinates are metric).

Models:
    * ``"noncentral"``: every ray is a free line (4 DOF: direction on S^2, a point on the
      line perpendicular to it). Only rays with >= 3 observations enter the adjustment (with 2
      the line passes through both points: zero residual, no constraint on the poses).
    * ``"central"``: all rays pass through a common centre O (2 DOF per ray + 3 for O). Only
      rays with >= 2 observations enter.

Rays with fewer observations are re-fitted afterwards from the refined poses: a non-central ray
with 2 observations becomes the line through both points, a central ray with 1 observation the
line from O through its point. Rays that cannot be determined (no observation, or 1 for
non-central) are NaN with ``valid == False``.

The solver (C++, ``raycam/ray_point_ba.h``) is Levenberg-Marquardt with the per-ray blocks
eliminated by the Schur complement, so one step costs O(observations) plus a dense Cholesky of
size 6(n-1) (+3), independent of the number of rays.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import (
    as_float_array,
    as_index_array,
    check_choice,
    check_options,
    check_options_type,
    check_positive,
    check_same_length,
    resolve_threads,
)
from ..geometry import Pose, Rays
from ._common import index_groups

__all__ = [
    "RayPointOptions",
    "RayPointResult",
    "refine_ray_point",
    "ray_point_distances",
    "MIN_OBSERVATIONS",
]

Model = Literal["noncentral", "central"]
MODELS = ("noncentral", "central")
LOSSES = {"squared": 0, "huber": 1, "cauchy": 2}
#: Observations a ray needs to enter the adjustment, per model.
MIN_OBSERVATIONS = {"noncentral": 3, "central": 2}
_STATUS = {
    0: "max_iterations",
    1: "converged_function",
    2: "converged_gradient",
    3: "converged_step",
    4: "no_decrease",
}

#: RayPointResult.stage_cpu_s's keys: Python's preparation, the C++ stages (ray_point_ba.h
#: ``Stage``, in its order), Python's finish.
_STAGES = ("prepare", "linearize", "schur", "solve", "back_substitute", "trial", "cost", "finish")


@dataclass(frozen=True)
class RayPointOptions:
    """Options of :func:`refine_ray_point`.

    Attributes:
        model: ``"noncentral"`` (free 4-DOF lines) or ``"central"`` (rays through one centre).
        loss: ``"squared"``, ``"huber"`` or ``"cauchy"`` on the ray-point distance.
        loss_scale: the robust kernel's scale k, in the unit of the object (distance at which
            Huber turns linear; Cauchy's half-weight distance).
        max_iterations: linear solves (accepted plus rejected steps).
        function_tolerance: stop when an accepted step lowers the cost by less than this
            fraction of it.
        gradient_tolerance: stop when the largest gradient component is below this (cost units
            per parameter unit).
        parameter_tolerance: stop when |step| <= tol * (|theta| + tol), theta the stacked
            translations, ray points and one per unit vector.
        initial_damping: initial Levenberg-Marquardt mu (relative to diag(J^T J)).
        threads: threads over the per-ray blocks (None: all cores, 1: serial); the result is
            bit-identical for any value (fixed blocks, partial sums added in a fixed order).
    """

    model: Model = "noncentral"
    loss: Literal["squared", "huber", "cauchy"] = "squared"
    loss_scale: float = 1.0
    max_iterations: int = 100
    function_tolerance: float = 1e-12
    gradient_tolerance: float = 1e-14
    parameter_tolerance: float = 1e-12
    initial_damping: float = 1e-4
    threads: int | None = None

    def __post_init__(self) -> None:
        fn = "RayPointOptions"
        check_options(self)
        resolve_threads(fn, "threads", self.threads)
        check_choice(fn, "model", self.model, MODELS)
        check_choice(fn, "loss", self.loss, LOSSES)
        check_positive(fn, "loss_scale", self.loss_scale)
        if isinstance(self.max_iterations, bool) or not isinstance(self.max_iterations, (int, np.integer)) or self.max_iterations < 0:
            raise ValueError(f"{fn}: max_iterations must be a non-negative integer, got {self.max_iterations!r}")
        for name in ("function_tolerance", "gradient_tolerance", "parameter_tolerance"):
            check_positive(fn, name, getattr(self, name), allow_zero=True)
        check_positive(fn, "initial_damping", self.initial_damping)


@dataclass(frozen=True)
class RayPointResult:
    """Outcome of :func:`refine_ray_point`. All geometry is in the reference frame (pose 0).

    Attributes:
        rays: refined rays, unit ``directions`` (R,3) with the input's orientation and
            ``origins`` (R,3): the centre (central), or the foot on each line of the point
            closest to all lines (non-central: a point inside the camera, so that the
            observations lie at lambda > 0); NaN rows where not ``valid``.
        valid: (R,) the ray is determined (in the adjustment or re-fitted).
        in_bundle: (R,) the ray had enough observations to enter the adjustment.
        poses: refined ``ref_from_object`` poses, a batch of N; ``poses[0]`` is the input's.
        centre: (3,) refined centre for the central model, else None.
        model: the model refined.
        initial_cost, final_cost: 1/2 sum rho(d^2) over the adjustment's observations.
        distances: (M,) final ray-point distance of every observation (input order); NaN for
            observations of rays that are not valid.
        in_bundle_observation: (M,) the observation was used by the adjustment.
        rms_per_image: (N,) RMS distance over each image's adjustment observations (NaN if none).
        rms_per_ray: (R,) RMS distance over each valid ray's observations (NaN if not valid).
        depth_spread: (R,) standard deviation of the observations' positions along each valid
            ray (NaN if not valid). A non-central ray's direction is only determined by points
            at different depths: a spread near 0 flags an undetermined ray.
        rms: RMS distance over all adjustment observations (NaN if none).
        iterations: linear solves; accepted: accepted steps.
        status: ``converged_function``, ``converged_gradient``, ``converged_step``,
            ``max_iterations``, ``no_decrease`` or ``no_rays`` (nothing to adjust).
        stage_cpu_s: process CPU seconds of the call's stages (a profile, not part of the
            result): ``prepare`` (validation, sorting), the adjustment's ``linearize``,
            ``schur``, ``solve`` (Cholesky of the reduced system), ``back_substitute``,
            ``trial`` (each step's candidate and its cost) and ``cost`` (initial and final),
            and ``finish`` (re-fitted rays, distances, statistics).
    """

    rays: Rays
    valid: NDArray[np.bool_]
    in_bundle: NDArray[np.bool_]
    poses: Pose
    centre: NDArray[np.float64] | None
    model: str
    initial_cost: float
    final_cost: float
    distances: NDArray[np.float64]
    in_bundle_observation: NDArray[np.bool_]
    rms_per_image: NDArray[np.float64]
    rms_per_ray: NDArray[np.float64]
    depth_spread: NDArray[np.float64]
    rms: float
    iterations: int
    accepted: int
    status: str
    stage_cpu_s: dict[str, float] = field(default_factory=dict, compare=False, repr=False)

    @property
    def success(self) -> bool:
        """The solver stopped on a convergence test."""
        return self.status.startswith("converged")


@dataclass(frozen=True)
class _Observations:
    ray_index: NDArray[np.int64]
    pose_index: NDArray[np.int64]
    points: NDArray[np.float64]


def _check_observations(fn: str, n_rays: int, n_poses: int, ray_index: ArrayLike, pose_index: ArrayLike,
                        object_points: ArrayLike) -> _Observations:
    ri = as_index_array(fn, "ray_index", ray_index, n_rays)
    pi = as_index_array(fn, "pose_index", pose_index, n_poses)
    P = as_float_array(fn, "object_points", object_points, (None, 3))
    check_same_length(fn, ray_index=ri, pose_index=pi, object_points=P)
    if ri.size < 2 or np.all((pi[1:] > pi[:-1]) | ((pi[1:] == pi[:-1]) & (ri[1:] > ri[:-1]))):
        # sorted by image, then by ray (a dense session's order): no pair repeats, O(M) without
        # the (rays x images) count
        return _Observations(ri, pi, P)
    key = ri * n_poses + pi
    if n_rays * n_poses <= 16 * max(key.size, 1024):  # a count per (ray, image): O(M), no sort
        counts = np.bincount(key, minlength=n_rays * n_poses)
        dup = np.flatnonzero(counts > 1)
        k = int(dup[0]) if dup.size else -1
    else:
        uniq, counts = np.unique(key, return_counts=True)
        k = int(uniq[np.argmax(counts > 1)]) if np.any(counts > 1) else -1
    if k >= 0:
        raise ValueError(f"{fn}: duplicate observation of ray {k // n_poses} in image {k % n_poses}")
    return _Observations(ri, pi, P)


def _check_rays_poses(fn: str, rays: Rays, poses: Pose) -> None:
    if not isinstance(rays, Rays):
        raise TypeError(f"{fn}: rays must be a raycam.geometry.Rays, got {type(rays).__name__}")
    if not isinstance(poses, Pose) or not poses.is_batch:
        raise TypeError(f"{fn}: poses must be a batch Pose (ref_from_object), got {type(poses).__name__}")


def ray_point_distances(origins: ArrayLike, directions: ArrayLike, poses: Pose, ray_index: ArrayLike,
                        pose_index: ArrayLike, object_points: ArrayLike) -> NDArray[np.float64]:
    """Distance between each observation's posed object point and its ray.

    Args:
        origins, directions: (R,3) rays in the reference frame (directions need not be unit).
        poses: batch of N ``ref_from_object`` poses.
        ray_index, pose_index: (M,) the ray and the image of each observation.
        object_points: (M,3) the object point, in object coordinates.

    Returns:
        (M,) ``|(R_j P + t_j - C_i) x D_i| / |D_i|``.
    """
    fn = "ray_point_distances"
    o = as_float_array(fn, "origins", origins, (None, 3), finite=False)
    d = as_float_array(fn, "directions", directions, (None, 3), finite=False)
    obs = _check_observations(fn, o.shape[0], len(poses), ray_index, pose_index, object_points)
    return _distances(o, d, poses.R, poses.t, obs)


def _posed_points(R: NDArray[np.float64], t: NDArray[np.float64], pose_index: NDArray[np.int64],
                  points: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M,3) ``R_j P + t_j`` of each observation, one pose at a time (no (M,3,3) gather of the
    rotations: 72 bytes per observation for 5 M observations of a dense session)."""
    X = np.empty_like(points)
    for k, rows in index_groups(pose_index):
        X[rows] = points[rows] @ R[k].T + t[k]
    return X


def _distances(o, d, R, t, obs: _Observations) -> NDArray[np.float64]:
    X = _posed_points(R, t, obs.pose_index, obs.points)
    return _line_distances(X - o[obs.ray_index], d[obs.ray_index])


def _line_distances(V: NDArray[np.float64], d: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M,) distance of each point o + V from the line {o + lambda d}."""
    return np.linalg.norm(np.cross(V, d), axis=1) / np.linalg.norm(d, axis=1)


def _group_mean(x: NDArray[np.float64], group: NDArray[np.int64], n: int) -> NDArray[np.float64]:
    """Mean of x over each group 0..n-1 (NaN for empty groups)."""
    counts = np.bincount(group, minlength=n)
    sums = np.bincount(group, weights=x, minlength=n)
    out = np.full(n, np.nan)
    ok = counts > 0
    out[ok] = sums[ok] / counts[ok]
    return out


def _group_rms(sq: NDArray[np.float64], group: NDArray[np.int64], n: int) -> NDArray[np.float64]:
    return np.sqrt(_group_mean(sq, group, n))


def refine_ray_point(
    rays: Rays,
    poses: Pose,
    ray_index: ArrayLike,
    pose_index: ArrayLike,
    object_points: ArrayLike,
    *,
    centre: ArrayLike | None = None,
    options: RayPointOptions | None = None,
) -> RayPointResult:
    """Ray-point bundle adjustment of a generic camera and its calibration-object poses.

    Args:
        rays: initial rays (R of them) in the reference frame. For the central model only the
            directions are used (they are taken from ``centre``).
        poses: initial ``ref_from_object`` poses, a batch of N >= 1; ``poses[0]`` stays fixed.
        ray_index: (M,) int, the ray (pixel) of each observation, in [0, R).
        pose_index: (M,) int, the image (object position) of each observation, in [0, N).
        object_points: (M,3) the matched point on the calibration object, object coordinates.
        centre: (3,) initial optical centre; required for (and only for) the central model.
        options: :class:`RayPointOptions` (default: non-central, squared loss).

    Returns:
        :class:`RayPointResult`. Running out of iterations or failing to decrease is reported in
        ``status``, not raised.

    Raises:
        TypeError: ``rays`` is not a :class:`~raycam.geometry.Rays`, ``poses`` not a batch
            :class:`~raycam.geometry.Pose`, or ``options`` of the wrong type.
        ValueError: bad shapes, NaN/inf, indices out of range, duplicate (ray, image) pairs, a
            missing or superfluous ``centre``, or an image other than the first that sees fewer
            than 3 points of adjustable rays (its pose would be undetermined).
    """
    fn = "refine_ray_point"
    c_start = time.process_time()
    opt = check_options_type(fn, options, RayPointOptions)
    _check_rays_poses(fn, rays, poses)
    n_rays, n_poses = len(rays), len(poses)
    if n_poses < 1:
        raise ValueError(f"{fn}: poses needs at least 1 pose, got 0")
    central = opt.model == "central"
    if central:
        if centre is None:
            raise ValueError(f"{fn}: the central model needs centre (3,)")
        O = as_float_array(fn, "centre", centre, (3,)).copy()
    else:
        if centre is not None:
            raise ValueError(f"{fn}: centre is only used by the central model (options.model='central')")
        O = np.zeros(3)
    obs = _check_observations(fn, n_rays, n_poses, ray_index, pose_index, object_points)
    m = obs.ray_index.shape[0]

    counts = np.bincount(obs.ray_index, minlength=n_rays)
    in_bundle = counts >= MIN_OBSERVATIONS[opt.model]
    use = in_bundle[obs.ray_index]
    per_pose = np.bincount(obs.pose_index[use], minlength=n_poses)
    if np.any(use) and n_poses > 1 and np.any(per_pose[1:] < 3):
        j = 1 + int(np.argmax(per_pose[1:] < 3))
        raise ValueError(
            f"{fn}: image {j} sees {per_pose[j]} points of rays with >= {MIN_OBSERVATIONS[opt.model]} "
            f"observations; its pose needs >= 3"
        )

    # the adjustment's problem: its rays renumbered 0..K-1, observations sorted by ray
    ba_rays = np.flatnonzero(in_bundle)
    renum = np.full(n_rays, -1, dtype=np.int64)
    renum[ba_rays] = np.arange(ba_rays.size)
    obs_ids = np.flatnonzero(use)
    keys = renum[obs.ray_index[obs_ids]]
    in_order = keys.size < 2 or bool(np.all(keys[1:] >= keys[:-1]))  # (a stable sort of sorted keys is the identity)
    if not in_order:
        obs_ids = obs_ids[np.argsort(keys, kind="stable")]
    ray_start = np.concatenate([[0], np.cumsum(counts[ba_rays])]).astype(np.int64)
    if in_order and obs_ids.size == m:  # every observation, in input order: no copies
        obs_pose, obs_point = np.ascontiguousarray(obs.pose_index), np.ascontiguousarray(obs.points)
    else:
        obs_pose = np.ascontiguousarray(obs.pose_index[obs_ids])
        obs_point = np.ascontiguousarray(obs.points[obs_ids])
    D = np.ascontiguousarray(rays.directions[ba_rays])
    C = np.ascontiguousarray(rays.origins[ba_rays] - np.einsum("ij,ij->i", rays.origins[ba_rays], D)[:, None] * D)
    R = poses.R.copy()
    t = poses.t.copy()
    dist_sorted, lam_sorted = np.empty(obs_ids.size), np.empty(obs_ids.size)
    stages = dict.fromkeys(_STAGES, 0.0)
    c_core = time.process_time()
    stages["prepare"] = c_core - c_start
    if ba_rays.size:
        iterations, accepted, F0, F1, code, core_stages = _core.ray_point_ba(
            central, ray_start, obs_pose, obs_point, D, C, R, t, O, dist_sorted, lam_sorted,
            int(opt.max_iterations), LOSSES[opt.loss], float(opt.loss_scale),
            float(opt.function_tolerance), float(opt.gradient_tolerance),
            float(opt.parameter_tolerance), float(opt.initial_damping), resolve_threads(fn, "threads", opt.threads),
        )
        status = _STATUS[code]
        stages.update(zip(_STAGES[1:-1], core_stages))
    else:
        iterations, accepted, F0, F1, status = 0, 0, 0.0, 0.0, "no_rays"
    c_finish = time.process_time()

    # assemble all rays: adjusted ones, then the re-fitted ones from the refined poses
    out_o = np.full((n_rays, 3), np.nan)
    out_d = np.full((n_rays, 3), np.nan)
    out_o[ba_rays] = O if central else C
    out_d[ba_rays] = D
    # the posed points of the observations outside the adjustment only (the adjustment's own
    # distances and positions along the rays come from the core)
    rest = np.flatnonzero(~use)
    ri_rest = obs.ray_index[rest]
    X_rest = _posed_points(R, t, obs.pose_index[rest], obs.points[rest])
    _refit_sparse_rays(central, O, counts, ri_rest, X_rest, rays.directions, in_bundle, out_o, out_d)
    valid = np.isfinite(out_d[:, 0])
    if not central and np.any(valid):
        out_o[valid] = anchor_origins(out_o[valid], out_d[valid])

    distances = np.full(m, np.nan)
    distances[obs_ids] = dist_sorted
    # lambda along each ray: from C_i (the core's) for adjusted rays, from the origin for the
    # others; the depth spread below does not depend on where on its line a ray's origin is
    lam = np.full(m, np.nan)
    lam[obs_ids] = lam_sorted
    ok_rest = valid[ri_rest]
    if np.any(ok_rest):
        ri_o = ri_rest[ok_rest]
        V, d = X_rest[ok_rest] - out_o[ri_o], out_d[ri_o]
        distances[rest[ok_rest]] = _line_distances(V, d)
        lam[rest[ok_rest]] = np.einsum("mi,mi->m", V, d)
    ok_obs = np.isfinite(distances)
    # masks that select everything (a dense session's usual case) as slices: no copies of M rows
    use_sel = slice(None) if use.all() else use
    ok_sel = slice(None) if ok_obs.all() else ok_obs
    sq = distances**2
    rms_per_image = _group_rms(sq[use_sel], obs.pose_index[use_sel], n_poses)
    ri_ok = obs.ray_index[ok_sel]
    rms_per_ray = _group_rms(sq[ok_sel], ri_ok, n_rays)
    rms = float(np.sqrt(np.mean(sq[use_sel]))) if np.any(use) else float("nan")
    lam_ok = lam[ok_sel]
    mean_lam = _group_mean(lam_ok, ri_ok, n_rays)
    mean_sq = _group_mean(lam_ok**2, ri_ok, n_rays)
    depth_spread = np.sqrt(np.maximum(mean_sq - mean_lam**2, 0.0))
    out = Rays.__new__(Rays)
    out.origins, out.directions = out_o, out_d  # NaN rows allowed for invalid rays
    return RayPointResult(
        rays=out, valid=valid, in_bundle=in_bundle, poses=Pose(R, t, check=False),
        centre=O if central else None, model=opt.model, initial_cost=float(F0), final_cost=float(F1),
        distances=distances, in_bundle_observation=use, rms_per_image=rms_per_image,
        rms_per_ray=rms_per_ray, depth_spread=depth_spread, rms=rms, iterations=int(iterations), accepted=int(accepted), status=status,
        stage_cpu_s={**stages, "finish": time.process_time() - c_finish},
    )


def lines_midpoint(origins: NDArray[np.float64], directions: NDArray[np.float64]) -> NDArray[np.float64]:
    """The point closest (least squares) to all lines ``origins + lambda directions`` (unit)."""
    Pi = np.eye(3) - directions[:, :, None] * directions[:, None, :]
    return np.linalg.lstsq(Pi.sum(0), np.einsum("kij,kj->i", Pi, origins), rcond=None)[0]


def anchor_origins(origins: NDArray[np.float64], directions: NDArray[np.float64]) -> NDArray[np.float64]:
    """Slide each line's origin to the foot of the perpendicular from the point closest to all
    lines (a point inside a non-central camera), so that ``lambda >= 0`` means "in front"."""
    m = lines_midpoint(origins, directions)
    return origins + np.einsum("ij,ij->i", m - origins, directions)[:, None] * directions


def _refit_sparse_rays(central: bool, O, counts, ray_index, X, d_in, in_bundle, out_o, out_d) -> None:
    """Rays below the adjustment's observation count, fitted from the posed points ``X`` (M,3):
    a non-central ray with 2 points becomes the line through them (oriented as ``d_in``), a
    central ray with 1 point the line from O through it (:func:`._common.fit_lines`,
    :func:`._common.fit_central`); coincident points (or a point at O) give no ray."""
    from ._common import fit_central, fit_lines

    need = 1 if central else 2
    sparse = ~in_bundle & (counts == need)
    if not np.any(sparse):
        return
    sel = np.flatnonzero(sparse[ray_index])
    order = sel[np.argsort(ray_index[sel], kind="stable")]
    ids = ray_index[order[::need]]
    Xd = X[order].reshape(-1, need, 3).transpose(1, 0, 2)  # (need, rays, 3): each ray's points
    V = np.ones(Xd.shape[:2], bool)
    if central:
        origin, d, _ = fit_central(Xd, V, O)
        spread = np.linalg.norm(Xd[0] - O, axis=1)
        scale = np.linalg.norm(O)
    else:
        origin, d, _ = fit_lines(Xd, V)
        d = d * np.where(np.einsum("ij,ij->i", d, d_in[ids]) < 0, -1.0, 1.0)[:, None]
        spread = np.linalg.norm(Xd[1] - Xd[0], axis=1)
        scale = np.linalg.norm(Xd[0], axis=1)
    good = spread > 1e-12 * (1.0 + scale)
    out_o[ids[good]] = origin[good]
    out_d[ids[good]] = d[good]


@dataclass(frozen=True)
class PoseUncertainty:
    """First-order uncertainty of the object poses of a ray-point bundle adjustment.

    The Gauss-Newton matrix of the adjustment with every ray eliminated (its Schur complement
    over the poses, and the centre for the central model) is the information about the poses;
    its inverse scaled by the residual variance is their covariance. A pose the rays do not
    determine (for example an image whose pixels are each seen by only one other image: a free
    line through two points fits any pose of it exactly) shows as a huge or infinite standard
    deviation, whatever its residual.

    Attributes:
        covariance: (N, 6, 6) covariance of each pose's perturbation (rotation vector applied on
            the left of R, then t), reference frame; zero for the reference pose 0; inf where the
            information is singular.
        rotation_sigma_rad: (N,) square root of the largest eigenvalue of the rotation block
            (inf: undetermined; NaN: no redundancy, so the noise and the sigmas are unknown).
        translation_sigma: (N,) the same for the translation (object units).
        noise_sigma: estimated standard deviation of one ray-point residual coordinate (object
            units): sqrt(sum d^2 / (2 M - parameters)); NaN when there is no redundancy.
    """

    covariance: NDArray[np.float64]
    rotation_sigma_rad: NDArray[np.float64]
    translation_sigma: NDArray[np.float64]
    noise_sigma: float


def pose_uncertainty(result: RayPointResult, ray_index: ArrayLike, pose_index: ArrayLike,
                     object_points: ArrayLike, *, threads: int | None = 1) -> PoseUncertainty:
    """Covariance of the poses refined by :func:`refine_ray_point` (first order, at its optimum).

    Args:
        result: the adjustment's result.
        ray_index, pose_index, object_points: the observations given to the adjustment
            ((M,), (M,), (M,3)); only its ``in_bundle_observation`` ones are used.
        threads: threads over fixed blocks of rays (None: all cores); the result does not
            depend on it.

    Returns:
        :class:`PoseUncertainty`. The noise is estimated from the residuals (squared loss; the
        robust losses' weights are not applied), so noise-free data give zero covariance for
        determined poses and inf for undetermined ones.
    """
    fn = "pose_uncertainty"
    if not isinstance(result, RayPointResult):
        raise TypeError(f"{fn}: result must be a RayPointResult, got {type(result).__name__}")
    n_rays, n_poses = len(result.rays), len(result.poses)
    obs = _check_observations(fn, n_rays, n_poses, ray_index, pose_index, object_points)
    if obs.ray_index.shape[0] != result.in_bundle_observation.shape[0]:
        raise ValueError(f"{fn}: the observations must be those of the adjustment "
                         f"({result.in_bundle_observation.shape[0]}), got {obs.ray_index.shape[0]}")
    central = result.model == "central"
    use = result.in_bundle_observation
    ri, pi, P = obs.ray_index[use], obs.pose_index[use], obs.points[use]
    counts = np.bincount(ri, minlength=n_rays)
    rays_used = np.flatnonzero(counts)
    # the information of the poses (and centre) with the rays eliminated (C++, ray_point_ba.h:
    # S = sum_a G_a^T G_a - sum_i W_i^T (A_i^+ (x) I_2) W_i, each ray's block by its
    # pseudo-inverse: a ray whose points share one depth has a singular A_i, its direction free)
    order = np.argsort(ri, kind="stable")
    ray_start = np.concatenate([[0], np.cumsum(counts[rays_used])]).astype(np.int64)
    D = np.ascontiguousarray(result.rays.directions[rays_used])
    C = np.ascontiguousarray(result.rays.origins[rays_used]) if not central else np.zeros((0, 3))
    O = np.ascontiguousarray(result.centre, dtype=np.float64) if central else np.zeros(3)
    n_free = 6 * (n_poses - 1)
    n_glob = n_free + (3 if central else 0)
    S = np.zeros((n_glob, n_glob))
    cost = _core.ray_point_information(central, ray_start, np.ascontiguousarray(pi[order]),
                                       np.ascontiguousarray(P[order]), D, C,
                                       np.ascontiguousarray(result.poses.R, dtype=np.float64),
                                       np.ascontiguousarray(result.poses.t, dtype=np.float64), O, S,
                                       resolve_threads(fn, "threads", threads))
    dof = 2 * ri.size - (n_glob + (2 if central else 4) * rays_used.size)
    noise2 = 2.0 * cost / dof if dof > 0 else float("nan")
    cov = np.zeros((n_poses, 6, 6))
    if n_free:
        w, Q = np.linalg.eigh(S)
        tiny = w <= 1e-12 * max(w[-1], 1e-300)
        inv = np.where(tiny, 0.0, 1.0 / np.where(tiny, 1.0, w))
        full = (Q * inv) @ Q.T * noise2
        blocks = full[:n_free, :n_free].reshape(n_poses - 1, 6, n_poses - 1, 6)
        cov[1:] = blocks[np.arange(n_poses - 1), :, np.arange(n_poses - 1), :]
        if tiny.any():  # poses touched by an undetermined direction
            null = np.abs(Q[:n_free, tiny]).reshape(n_poses - 1, 6, -1).max(axis=(1, 2)) > 1e-6
            cov[1:][null] = np.inf
    ev_r = np.linalg.eigvalsh(np.nan_to_num(cov[:, :3, :3], posinf=1e300))
    ev_t = np.linalg.eigvalsh(np.nan_to_num(cov[:, 3:, 3:], posinf=1e300))
    rot = np.sqrt(np.maximum(ev_r[:, -1], 0.0))
    tr = np.sqrt(np.maximum(ev_t[:, -1], 0.0))
    inf = np.isinf(cov).any(axis=(1, 2))
    rot[inf], tr[inf] = np.inf, np.inf
    unknown = np.isnan(cov).any(axis=(1, 2)) & ~inf  # no redundancy: the noise is not estimable
    rot[unknown], tr[unknown] = np.nan, np.nan
    return PoseUncertainty(cov, rot, tr, float(np.sqrt(noise2)))

