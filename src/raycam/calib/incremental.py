"""The general (incremental) calibration approach (seed section 3.2, calibration_math.md 5).

Images with partial coverage: start from an initial calibration of a few images that share a
covered region, then repeat

    (a) pose the un-posed image with the most already-calibrated pixels (generalised absolute
        pose: LO-RANSAC over gP3P, :func:`raycam.pose.estimate_absolute_pose`, then
        Gauss-Newton on the ray-point cost), rejecting it if its RMS ray-point distance is too
        large;
    (b) fit a ray to every pixel with enough posed observations (non-central: the
        orthogonal-regression line of >= 2 points; central: the line through O closest to
        >= 1 point), re-fitting the calibrated ones with their new observations;
    (c) bundle-adjust everything posed so far (:func:`raycam.calib.bundle.refine_ray_point`),

until no image has enough calibrated pixels. Without (c) the math note measured a 15 degree
drift on a 9-image non-central chain. A final adjustment and ray re-fit end the run.

The reference frame is that of the first initial image.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_options, check_positive
from ..geometry import Pose, Rays, hat, so3_exp
from .bundle import MIN_OBSERVATIONS, RayPointOptions, RayPointResult, _check_observations, lines_midpoint, refine_ray_point

__all__ = [
    "IncrementalOptions",
    "IncrementalStep",
    "IncrementalResult",
    "calibrate_incremental",
    "choose_initial_images",
    "estimate_generalized_pose",
    "fit_rays",
    "refine_generalized_pose",
]


# --------------------------------------------------------------------------------------------
# generalised pose refinement and ray fitting (note 5.2, 5.3)


def refine_generalized_pose(
    origins: ArrayLike,
    directions: ArrayLike,
    object_points: ArrayLike,
    initial: Pose,
    *,
    iterations: int = 20,
) -> tuple[Pose, float, bool]:
    """Pose of an object seen by calibrated rays: min sum |(I - D D^T)(R P + t - C)|^2.

    Gauss-Newton over (dw, dt) with ``R <- exp([dw]x) R`` (math note 5.2), from ``initial``,
    with step halving so the cost never increases.

    Args:
        origins, directions: (K,3) the rays of the observations, reference frame (unit directions).
        object_points: (K,3) the matched object points, object coordinates.
        initial: initial ``ref_from_object`` pose.
        iterations: maximum Gauss-Newton iterations.

    Returns:
        (pose, rms ray-point distance, ok); ok is False for fewer than 3 points or a singular
        system (the pose is then the initial one and rms NaN).
    """
    fn = "refine_generalized_pose"
    C = as_float_array(fn, "origins", origins, (None, 3))
    D = as_float_array(fn, "directions", directions, (None, 3))
    P = as_float_array(fn, "object_points", object_points, (None, 3))
    if not (C.shape == D.shape == P.shape):
        raise ValueError(f"{fn}: origins, directions and object_points must have the same shape")
    if C.shape[0] < 3:
        return initial, float("nan"), False
    Pi = np.eye(3) - D[:, :, None] * D[:, None, :]

    def residual(R, t):
        return np.einsum("kij,kj->ki", Pi, P @ R.T + t - C)

    R, t = initial.R.copy(), initial.t.copy()
    e = residual(R, t)
    F = float(np.sum(e * e))
    for _ in range(iterations):
        J = np.concatenate([-Pi @ hat(P @ R.T), Pi], axis=2).reshape(-1, 6)
        H = J.T @ J
        if np.linalg.cond(H) > 1e14:
            return initial, float("nan"), False
        delta = -np.linalg.solve(H, J.T @ e.ravel())
        step, accepted = 1.0, False
        while step > 1e-6:
            Rn, tn = so3_exp(step * delta[:3]) @ R, t + step * delta[3:]
            en = residual(Rn, tn)
            Fn = float(np.sum(en * en))
            if Fn <= F:
                accepted = True
                break
            step *= 0.5
        if not accepted:
            break
        done = F - Fn <= 1e-14 * F
        R, t, e, F = Rn, tn, en, Fn
        if done:
            break
    return Pose(R, t, check=False), float(np.sqrt(F / P.shape[0])), True


def estimate_generalized_pose(
    origins: ArrayLike,
    directions: ArrayLike,
    object_points: ArrayLike,
    *,
    max_angle_rad: float = 0.01,
    iterations: int = 20,
) -> tuple[Pose | None, float, NDArray[np.bool_]]:
    """Pose of an object seen by calibrated rays, without a starting value.

    LO-RANSAC over gP3P (:func:`raycam.pose.estimate_absolute_pose`, angular inlier threshold
    ``max_angle_rad``), then :func:`refine_generalized_pose` on the inliers. The rays must be
    half-rays with the points in front (``origins`` inside the camera).

    Args:
        origins, directions: (K,3) rays in the reference frame.
        object_points: (K,3) matched object points, object coordinates.
        max_angle_rad: RANSAC inlier threshold.
        iterations: Gauss-Newton iterations of the refinement.

    Returns:
        (``ref_from_object`` pose or None when no pose is found, RMS ray-point distance of the
        inliers (NaN if none), inliers (K,) bool).
    """
    from ..pose import AbsolutePoseOptions, estimate_absolute_pose

    k = np.asarray(origins).shape[0]
    if k < 3:
        return None, float("nan"), np.zeros(k, bool)
    res = estimate_absolute_pose(origins, directions, object_points, AbsolutePoseOptions(max_angle_rad=max_angle_rad))
    if not res.success:
        return None, float("nan"), res.inliers
    inl = res.inliers
    o, d, P = (np.asarray(a, dtype=np.float64)[inl] for a in (origins, directions, object_points))
    pose, rms, ok = refine_generalized_pose(o, d, P, res.cam_from_world, iterations=iterations)
    if not ok:
        return None, float("nan"), inl
    return pose, rms, inl


def fit_rays(
    n_rays: int,
    ray_index: ArrayLike,
    points: ArrayLike,
    *,
    centre: ArrayLike | None = None,
    toward: ArrayLike | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Least-squares rays of posed points (math note 5.3), all rays at once.

    Non-central (``centre`` None): the orthogonal-regression line of each ray's >= 2 points
    (centroid and principal direction). Central: the line through ``centre`` minimising the
    summed squared distances to >= 1 point (principal direction of the points about O).
    Directions point from the camera to the points: towards the points' centroid from
    ``toward`` (a point inside the camera; default the point closest to all the fitted lines,
    which does not depend on their orientation) or from the centre.

    Args:
        n_rays: R.
        ray_index: (M,) ray of each point, in [0, R).
        points: (M,3) the posed points, reference frame.
        centre: (3,) the optical centre for the central model.
        toward: (3,) a point inside the camera (non-central orientation; ill-defined for
            parallel rays, give it then).

    Returns:
        origins (R,3) (the foot of the perpendicular from ``toward``; the centre if central),
        unit directions (R,3), valid (R,); NaN rows where a ray has too few points or its
        points coincide.
    """
    fn = "fit_rays"
    X = as_float_array(fn, "points", points, (None, 3))
    ri = np.asarray(ray_index, dtype=np.int64)
    count = np.bincount(ri, minlength=n_rays).astype(float)
    central = centre is not None
    need = 1 if central else 2
    ok = count >= need
    if central:
        O = as_float_array(fn, "centre", centre, (3,))
        Y = X - O
        mean = np.zeros((n_rays, 3))
    else:
        sums = np.stack([np.bincount(ri, weights=X[:, k], minlength=n_rays) for k in range(3)], 1)
        mean = sums / np.maximum(count, 1)[:, None]
        Y = X - mean[ri]
    S = np.zeros((n_rays, 3, 3))
    for a in range(3):
        for b in range(a, 3):
            S[:, a, b] = S[:, b, a] = np.bincount(ri, weights=Y[:, a] * Y[:, b], minlength=n_rays)
    w, V = np.linalg.eigh(S[ok])
    d = V[:, :, 2]
    # a unique principal direction: the largest eigenvalue clearly above the second
    ok_idx = np.flatnonzero(ok)
    good = w[:, 2] > 1e-12 * np.maximum(1.0, np.trace(S[ok], axis1=1, axis2=2)) + 1e3 * np.abs(w[:, 1])
    good &= w[:, 2] > 0
    ok[ok_idx[~good]] = False
    d, ok_idx = d[good], ok_idx[good]
    if central:
        centroid = np.stack([np.bincount(ri, weights=Y[:, k], minlength=n_rays) for k in range(3)], 1)[ok_idx]
        sign = np.sign(np.einsum("ij,ij->i", d, centroid))
        origin = np.broadcast_to(O, d.shape)
    else:
        ref = lines_midpoint(mean[ok_idx], d) if toward is None else as_float_array(fn, "toward", toward, (3,))
        sign = np.sign(np.einsum("ij,ij->i", d, mean[ok_idx] - ref))
        origin = mean[ok_idx] + np.einsum("ij,ij->i", ref - mean[ok_idx], d)[:, None] * d
    d = d * np.where(sign < 0, -1.0, 1.0)[:, None]
    out_o = np.full((n_rays, 3), np.nan)
    out_d = np.full((n_rays, 3), np.nan)
    out_o[ok_idx] = origin
    out_d[ok_idx] = d
    return out_o, out_d, ok


# --------------------------------------------------------------------------------------------


def choose_initial_images(n_poses: int, ray_index: ArrayLike, pose_index: ArrayLike, *, size: int = 3) -> tuple[int, ...]:
    """The ``size`` images (2 or 3) sharing the most pixels (math note 5.1), most covered first.

    Args:
        n_poses: number of images.
        ray_index, pose_index: (M,) the observations.
        size: 2 (central 3D object) or 3 (non-central, planar grids).

    Returns:
        Image indices; the first is the one seeing the most pixels of the set (the reference).
    """
    ri = np.asarray(ray_index, dtype=np.int64)
    pj = np.asarray(pose_index, dtype=np.int64)
    n_rays = int(ri.max()) + 1 if ri.size else 0
    A = np.zeros((n_poses, n_rays), dtype=np.float64)
    A[pj, ri] = 1.0
    pair = A @ A.T
    if size == 2:
        np.fill_diagonal(pair, -1)
        a, b = np.unravel_index(int(np.argmax(pair)), pair.shape)
        best = (int(a), int(b))
    elif size == 3:
        best, top = (0, 1, 2), -1.0
        for a in range(n_poses):
            for b in range(a + 1, n_poses):
                if pair[a, b] <= top:
                    continue
                triple = (A[a] * A[b]) @ A.T
                triple[[a, b]] = -1
                c = int(np.argmax(triple))
                if triple[c] > top:
                    best, top = (a, b, c), float(triple[c])
    else:
        raise ValueError(f"choose_initial_images: size must be 2 or 3, got {size!r}")
    return tuple(sorted(best, key=lambda j: -A[j].sum()))


@dataclass(frozen=True)
class IncrementalOptions:
    """Options of :func:`calibrate_incremental`.

    Attributes:
        model: ``"non-central"`` or ``"central"``.
        min_rays: an image is posed only if it sees at least this many calibrated pixels (K_min).
        min_inlier_ratio: reject a new image whose RANSAC inliers are fewer than this fraction
            of its calibrated pixels (wrong correspondences, a wrong pose).
        max_pose_rms: also reject a new image whose RMS ray-point distance (object units) over
            its inliers exceeds this (None: no such test; the rays of a young calibration,
            fitted to 2 points, predict much worse than the adjustment's RMS suggests).
            A rejected image is tried again once another image has been added.
        bundle_every: bundle-adjust after every ``bundle_every``-th new image (0: only at the end).
        bundle: options of the adjustments (``model`` is overridden by ``model``).
        max_angle_rad: the RANSAC inlier threshold of the pose (angle between a ray and its point).
        progress: print one line per step to stderr (True), call ``progress(step)`` with the
            :class:`IncrementalStep` (a callable), or stay quiet (False).
    """

    model: str = "non-central"
    min_rays: int = 20
    min_inlier_ratio: float = 0.5
    max_pose_rms: float | None = None
    bundle_every: int = 1
    bundle: RayPointOptions = field(default_factory=RayPointOptions)
    max_angle_rad: float = 0.01
    progress: bool | Callable[["IncrementalStep"], None] = False

    def __post_init__(self) -> None:
        fn = "IncrementalOptions"
        check_options(self)
        if self.model not in MIN_OBSERVATIONS:
            raise ValueError(f"{fn}: model must be one of 'non-central', 'central', got {self.model!r}")
        for name in ("min_rays", "bundle_every"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (3 if name == "min_rays" else 0):
                raise ValueError(f"{fn}: {name} must be an integer >= {3 if name == 'min_rays' else 0}, got {v!r}")
        if not (0.0 <= self.min_inlier_ratio <= 1.0):
            raise ValueError(f"{fn}: min_inlier_ratio must be in [0, 1], got {self.min_inlier_ratio!r}")
        if self.max_pose_rms is not None:
            check_positive(fn, "max_pose_rms", self.max_pose_rms)
        if not isinstance(self.bundle, RayPointOptions):
            raise TypeError(f"{fn}: bundle must be a RayPointOptions, got {type(self.bundle).__name__}")
        check_positive(fn, "max_angle_rad", self.max_angle_rad)


@dataclass(frozen=True)
class IncrementalStep:
    """One step of the schedule: the image added, its support, its ``ref_from_object`` pose
    right after the step (after the adjustment when one ran) and the residuals."""

    image: int
    pose: Pose
    calibrated_pixels: int
    inliers: int
    pose_rms: float
    bundle_rms: float
    posed_images: int
    calibrated_rays: int


@dataclass(frozen=True)
class IncrementalResult:
    """Outcome of :func:`calibrate_incremental`; frame: the first initial image.

    Attributes:
        rays: (R,) final rays (NaN where not ``valid``).
        valid: (R,) the ray is calibrated.
        poses: batch of n ``ref_from_object`` poses (NaN for images not posed).
        posed: (n,) bool, the image was used.
        order: images in the order they were posed (the initial ones first).
        centre: (3,) the centre (central model), else None.
        bundle: the final :class:`~raycam.calib.bundle.RayPointResult` (its poses are those of
            ``order``, in that order).
        steps: the :class:`IncrementalStep` of every added image.
        rejected: images tried and rejected at the end (too few inliers or a large residual).
        status: ``"ok"``, or ``"initial_calibration_failed"`` (then nothing is posed but the
            initial images' poses are NaN, and ``diagnosis`` says why).
        diagnosis: a sentence on the initial calibration.
    """

    rays: Rays
    valid: NDArray[np.bool_]
    poses: Pose
    posed: NDArray[np.bool_]
    order: tuple[int, ...]
    centre: NDArray[np.float64] | None
    bundle: RayPointResult | None
    steps: tuple[IncrementalStep, ...]
    rejected: tuple[int, ...]
    status: str = "ok"
    diagnosis: str = ""


def calibrate_incremental(
    n_rays: int,
    ray_index: ArrayLike,
    pose_index: ArrayLike,
    object_points: ArrayLike,
    *,
    initial_images: Sequence[int] | None = None,
    initial_poses: Pose | None = None,
    initial_centre: ArrayLike | None = None,
    options: IncrementalOptions | None = None,
) -> IncrementalResult:
    """Calibrate all images by the incremental schedule of the math note (section 5.4).

    Args:
        n_rays: number of pixels R (rays are indexed 0..R-1).
        ray_index, pose_index, object_points: (M,), (M,), (M,3) observations: pixel, image and
            the matched object point (object coordinates).
        initial_images: the initially calibrated images, the first one being the reference;
            default :func:`choose_initial_images` (2 images for a central model with a 3D
            object, else 3).
        initial_poses: their ``ref_from_object`` poses; default: from the linear method of
            :mod:`raycam.calib.linear` that fits the model and the object (planar when every
            object point has z = 0) on the initial images.
        initial_centre: (3,) the centre for the central model (with ``initial_poses``; else
            from the linear method).
        options: :class:`IncrementalOptions`.

    Returns:
        :class:`IncrementalResult`. Images that cannot be posed are reported in ``posed`` and
        ``rejected``, not raised.

    Raises:
        ValueError: bad observations (as :func:`~raycam.calib.bundle.refine_ray_point`), initial
            images out of range or repeated, a pose count that does not match, a missing centre.
    """
    fn = "calibrate_incremental"
    opt = IncrementalOptions() if options is None else options
    if not isinstance(opt, IncrementalOptions):
        raise TypeError(f"{fn}: options must be an IncrementalOptions, got {type(opt).__name__}")
    pj_all = np.asarray(pose_index)
    n_poses = int(pj_all.max()) + 1 if pj_all.size else 0
    obs = _check_observations(fn, int(n_rays), max(n_poses, 1), ray_index, pose_index, object_points)
    central = opt.model == "central"
    planar = bool(np.all(obs.points[:, 2] == 0.0))
    if initial_images is None:
        initial_images = choose_initial_images(n_poses, obs.ray_index, obs.pose_index,
                                               size=2 if central and not planar else 3)
    init = [int(j) for j in initial_images]
    if len(set(init)) != len(init) or not init or min(init) < 0 or max(init) >= n_poses:
        raise ValueError(f"{fn}: initial_images must be distinct image indices in [0, {n_poses}), got {list(initial_images)}")
    diagnosis = "initial poses given"
    if initial_poses is None:
        lin = _linear_initialisation(int(n_rays), obs, init, central, planar)
        diagnosis = f"{lin.method}: {lin.status}: {lin.diagnosis}"
        if not lin.ok:
            return _failed(int(n_rays), n_poses, diagnosis)
        initial_poses, initial_centre = lin.ref_from_object, lin.center
    if not isinstance(initial_poses, Pose) or not initial_poses.is_batch or len(initial_poses) != len(init):
        raise ValueError(f"{fn}: initial_poses must be a batch of {len(init)} poses (one per initial image)")
    if central and initial_centre is None:
        raise ValueError(f"{fn}: the central model needs initial_centre (3,) with initial_poses")
    O = as_float_array(fn, "initial_centre", initial_centre, (3,)).copy() if central else None
    bundle_opt = replace(opt.bundle, model=opt.model)
    ri, pj, P = obs.ray_index, obs.pose_index, obs.points

    R = np.full((n_poses, 3, 3), np.nan)
    t = np.full((n_poses, 3), np.nan)
    R[init], t[init] = initial_poses.R, initial_poses.t
    order = list(init)
    posed = np.zeros(n_poses, bool)
    posed[init] = True
    steps: list[IncrementalStep] = []
    tried: list[int] = []  # rejected since the last image was added

    def refit():
        """Every ray's least-squares fit to its posed points: for given poses (and O) this is
        the exact minimiser of the ray-point cost over the rays."""
        use = posed[pj]
        X = np.einsum("mij,mj->mi", R[pj[use]], P[use]) + t[pj[use]]
        return fit_rays(n_rays, ri[use], X, centre=O)

    def adjust():
        """Bundle-adjust the posed images (reference first); update R, t, O and the rays."""
        nonlocal O
        use = posed[pj] & valid[ri]
        rays_in = np.flatnonzero(valid)
        renum_r = np.full(n_rays, -1, dtype=np.int64)
        renum_r[rays_in] = np.arange(rays_in.size)
        renum_p = np.full(n_poses, -1, dtype=np.int64)
        renum_p[order] = np.arange(len(order))
        res = refine_ray_point(Rays(rays_o[rays_in], rays_d[rays_in]), Pose(R[order], t[order], check=False),
                               renum_r[ri[use]], renum_p[pj[use]], P[use], centre=O, options=bundle_opt)
        R[order], t[order] = res.poses.R, res.poses.t
        if central:
            O = res.centre
        return res

    rays_o, rays_d, valid = refit()
    res = adjust()
    rays_o, rays_d, valid = refit()
    bundle_rms = res.rms
    added = 0
    while True:
        cand = ~posed[pj] & valid[ri]
        k = np.bincount(pj[cand], minlength=n_poses)
        k[posed] = -1
        k[tried] = -1
        j = int(np.argmax(k)) if n_poses else 0
        if n_poses == 0 or k[j] < opt.min_rays:
            break
        sel = np.flatnonzero(cand & (pj == j))
        pose, rms, inl = estimate_generalized_pose(rays_o[ri[sel]], rays_d[ri[sel]], P[sel],
                                                   max_angle_rad=opt.max_angle_rad)
        n_inl = int(np.count_nonzero(inl))
        if (pose is None or n_inl < max(opt.min_rays, opt.min_inlier_ratio * sel.size)
                or (opt.max_pose_rms is not None and rms > opt.max_pose_rms)):
            tried.append(j)
            continue
        tried.clear()  # more calibrated rays now: rejected images get another chance
        R[j], t[j] = pose.R, pose.t
        posed[j] = True
        order.append(j)
        added += 1
        rays_o, rays_d, valid = refit()
        if opt.bundle_every and added % opt.bundle_every == 0:
            res = adjust()
            bundle_rms = res.rms
            rays_o, rays_d, valid = refit()
        step = IncrementalStep(image=j, pose=Pose(R[j].copy(), t[j].copy(), check=False), calibrated_pixels=int(k[j]), inliers=n_inl, pose_rms=rms,
                               bundle_rms=bundle_rms, posed_images=len(order), calibrated_rays=int(valid.sum()))
        steps.append(step)
        if callable(opt.progress):
            opt.progress(step)
        elif opt.progress:
            print(f"[incremental] image {j}: {step.inliers}/{step.calibrated_pixels} inliers, pose RMS {rms:.3g}, "
                  f"BA RMS {bundle_rms:.3g}, {len(order)} images, {step.calibrated_rays} rays", file=sys.stderr)
    # final adjustment, then the rays of all pixels from the final poses
    res = adjust()
    rays_o, rays_d, valid = refit()
    out = Rays.__new__(Rays)  # NaN rows for the rays that are not valid
    out.origins, out.directions = rays_o, rays_d
    poses = Pose.__new__(Pose)  # NaN for the images that are not posed
    poses.R, poses.t = R, t
    return IncrementalResult(
        rays=out, valid=valid, poses=poses, posed=posed, order=tuple(order),
        centre=O, bundle=res, steps=tuple(steps), rejected=tuple(tried), diagnosis=diagnosis,
    )


def _linear_initialisation(n_rays: int, obs, images: list[int], central: bool, planar: bool):
    """The linear calibration (raycam.calib.linear) of the initial images."""
    from .linear import (
        calibrate_central_3d,
        calibrate_central_planar,
        calibrate_noncentral_3d,
        calibrate_noncentral_planar,
    )

    P = np.zeros((len(images), n_rays, 3))
    V = np.zeros((len(images), n_rays), bool)
    for k, j in enumerate(images):
        s = obs.pose_index == j
        P[k, obs.ray_index[s]] = obs.points[s]
        V[k, obs.ray_index[s]] = True
    method = {(False, True): calibrate_noncentral_planar, (False, False): calibrate_noncentral_3d,
              (True, True): calibrate_central_planar, (True, False): calibrate_central_3d}[(central, planar)]
    return method(list(P), V)


def _failed(n_rays: int, n_poses: int, diagnosis: str) -> IncrementalResult:
    rays = Rays.__new__(Rays)
    rays.origins, rays.directions = np.full((n_rays, 3), np.nan), np.full((n_rays, 3), np.nan)
    poses = Pose.__new__(Pose)
    poses.R, poses.t = np.full((n_poses, 3, 3), np.nan), np.full((n_poses, 3), np.nan)
    return IncrementalResult(rays=rays, valid=np.zeros(n_rays, bool), poses=poses, posed=np.zeros(n_poses, bool),
                             order=(), centre=None, bundle=None, steps=(), rejected=(),
                             status="initial_calibration_failed", diagnosis=diagnosis)
