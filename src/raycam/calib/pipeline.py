"""The general calibration approach (seed section 3.2, note section 5), end to end.

1. Initial calibration with a basic linear method (:mod:`raycam.calib.linear`) on the images
   that share the largest covered region (a triple for non-central cameras, a pair for
   central cameras and 3D objects, a reference grid and its best partners for central
   cameras and planar grids), then a ray-point bundle adjustment of that subset.
2. Alternate, until no image is left: (a) the pose of the image with the most already
   calibrated pixels, by LO-RANSAC over the generalized 3-point pose
   (:func:`raycam.pose.estimate_absolute_pose`; a pose with too few inliers, or optionally a
   large RMS, is rejected and the image tried again after the next added image); (b) rays for
   the pixels that are now seen in enough posed images (non-central: a line fit to >= 2
   points, oriented as a half-ray from the camera; central: a line through the optical centre
   from >= 1 point), re-fitting the rays that gained observations;
   (c) a bundle adjustment over everything posed so far (without it the note measured a
   15 degree drift on a 9-image non-central chain).
3. A final bundle adjustment (optionally robust) and the seed's Table 3 statistics.

All geometry is expressed in the frame of the initial set's reference image (the gauge).
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import check_choice, check_options, check_positive, resolve_threads
from ..geometry import Pose, Rays
from ._common import LinearCalibration, LinearOptions, fit_central, fit_lines
from .bundle import RayPointOptions, RayPointResult, anchor_origins, pose_uncertainty, refine_ray_point
from .checks import refinement_kept
from .linear import calibrate_linear
from .ray_sums import RaySums
from .report import BundleStatistics, bundle_statistics

__all__ = ["CalibrationOptions", "Calibration", "RigStart", "calibrate", "centre_plane_distances",
           "choose_initial_images", "unit_scale"]

Model = Literal["auto", "central", "noncentral"]
MODELS = ("central", "noncentral")
#: ``calibrate``'s model choices: either model, or ``"auto"`` (both, the better one by held-out error)
MODEL_CHOICES = ("auto",) + MODELS
#: observations a pixel needs before it gets a ray, per model (note section 5.3)
MIN_RAY_OBSERVATIONS = {"central": 1, "noncentral": 2}
#: an image takes part in a bundle adjustment only if it sees this many points of rays that
#: are determined by the other images too
MIN_BUNDLE_POINTS = 6
#: a posed image is dropped when the final adjustment leaves its pose far more uncertain than
#: the others': first-order standard deviation (rotation or translation) above this many times
#: the median over the images, and above an absolute floor (rad; fraction of the scene size).
#: Measured at 0.2 px on the nearly central devices: the non-central model fits images whose
#: pixels are seen by only one other image exactly at almost any pose; those had rotation sigma
#: 26-400x the median (5.7-101 deg; their errors 11-139 deg), all other images at most 9.5x
POSE_SIGMA_OUTLIER = 15.0
#: warn ``LOW_OVERLAP`` when fewer calibrated pixels than this share are seen in >= 3 posed
#: images: measured (docs/reproduction.md, "The non-central model needs overlap") with 7-11 %
#: in sessions whose non-central calibrations ended 16-122 deg off (one central one too, the
#: spherical mirror's), against 40-56 % in sessions that calibrated well
MIN_SEEN3_SHARE = 0.2
#: a central calibration of planar grids fails (``CENTRE_ON_BOARD_PLANE``) when the optical
#: centre lies within this fraction of the scene size of the grid planes of at least half the
#: posed images: the collapse of issue 10 (a ray-point bundle adjustment can lower its cost by
#: moving the centre onto the common plane of the boards, where every ray meets its points)
MIN_CENTRE_PLANE_DISTANCE = 0.02
MIN_OUTLIER_SIGMA_RAD = np.deg2rad(1.0)
MIN_OUTLIER_SIGMA_SCENE = 0.01
#: non-central refinement of a central start: a ray seen in only 2 images keeps its free line
#: only within this angle of the central model's ray (a 2-point line fits any pose error exactly)
MAX_TWO_POINT_DEVIATION_RAD = 0.05


@dataclass(frozen=True)
class CalibrationOptions:
    """Options of :func:`calibrate`.

    Attributes:
        min_pose_pixels: an image is posed only when at least this many of its pixels already
            have rays (note: K_min = 20).
        max_pose_angle_rad: inlier threshold of the pose RANSAC (angle between a calibrated
            ray and the direction to the posed object point).
        min_pose_inlier_ratio: reject a pose whose inliers are fewer than this fraction of the
            image's calibrated pixels.
        max_pose_rms: also reject a pose whose RMS ray-point distance over its inliers (object
            units) exceeds this; None: no such test. A rejected image is tried again after the
            next image has been added (its pose then rests on more rays).
        bundle_each_image: run a bundle adjustment after every added image (recommended for
            non-central models, see the module docstring).
        bundle_iterations: iteration cap of each intermediate adjustment (the final one gets 4x).
        loss, loss_scale: robust loss of the final adjustment (``"squared"``, ``"huber"``,
            ``"cauchy"``; scale in object units).
        min_ray_extent: non-central rays need their object points to span at least this
            fraction of the calibration object's size along the ray.
        initial_candidates: how many initial image sets to try when the linear method reports
            a degeneracy.
        max_planar_partners: central planar grids: partners of the reference grid in the
            initial linear calibration.
        linear: thresholds of the linear methods' degeneracy tests.
        progress: print one line per step to stderr.
        board_side: planar targets: the side of the boards the camera is on, ``"-z"`` (raycam's
            convention), ``"+z"`` (the boards are turned by 180 deg about x before and the
            result turned back: the same as boards with mirrored coordinates (x, -y)), or
            ``"auto"``: the correspondences' ``metadata["board_side"]`` if stated, else read
            from the image orientation (:func:`raycam.calib.checks.image_orientations`): a
            direct image is ``"-z"``; a mirrored one fails with ``BOARD_SIDE_AMBIGUOUS``,
            since a lens camera on the +z side and a catadioptric camera on the -z side give
            mirror-image calibrations with the same residual.
        threads: threads of the bundle adjustments, the pose uncertainty and the ray fits
            (None: all cores; the result does not depend on it).
    """

    min_pose_pixels: int = 20
    max_pose_angle_rad: float = 0.01
    min_pose_inlier_ratio: float = 0.5
    max_pose_rms: float | None = None
    bundle_each_image: bool = True
    bundle_iterations: int = 30
    loss: Literal["squared", "huber", "cauchy"] = "squared"
    loss_scale: float = 1.0
    min_ray_extent: float = 0.1
    initial_candidates: int = 5
    max_planar_partners: int = 6
    linear: LinearOptions = field(default_factory=LinearOptions)
    progress: bool = False
    board_side: Literal["auto", "-z", "+z"] = "auto"
    threads: int | None = None

    def __post_init__(self) -> None:
        fn = "CalibrationOptions"
        check_options(self)
        resolve_threads(fn, "threads", self.threads)
        for name in ("min_pose_pixels", "bundle_iterations", "initial_candidates", "max_planar_partners"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{fn}: {name} must be a positive integer, got {v!r}")
        check_positive(fn, "max_pose_angle_rad", self.max_pose_angle_rad)
        check_positive(fn, "loss_scale", self.loss_scale)
        if self.max_pose_rms is not None:
            check_positive(fn, "max_pose_rms", self.max_pose_rms)
        check_positive(fn, "min_ray_extent", self.min_ray_extent, allow_zero=True)
        if not 0 <= self.min_pose_inlier_ratio <= 1:
            raise ValueError(f"{fn}: min_pose_inlier_ratio must be in [0, 1], got {self.min_pose_inlier_ratio!r}")
        check_choice(fn, "loss", self.loss, ("squared", "huber", "cauchy"))
        check_choice(fn, "board_side", self.board_side, ("auto", "-z", "+z"))
        if not isinstance(self.linear, LinearOptions):
            raise TypeError(f"{fn}: linear must be a LinearOptions, got {type(self.linear).__name__}")


@dataclass(frozen=True, eq=False)
class Calibration:
    """A generic calibration: one ray per calibrated pixel, and the object poses.

    Attributes:
        model: ``"central"`` or ``"noncentral"``.
        success: a usable calibration was obtained (the linear initialisation worked and the
            result is not degenerate).
        status: ``"OK"``, the linear method's failure status, or ``"CENTRE_ON_BOARD_PLANE"``
            (a central calibration of planar grids whose optical centre ended on the grids'
            planes, :data:`MIN_CENTRE_PLANE_DISTANCE`; rays and poses are kept for inspection).
        diagnosis: a sentence on what happened.
        reference_image: the image whose object frame is the gauge (reference frame).
        rays: (n_pixels,) rays in the reference frame, NaN rows where not ``valid``.
        valid: (n_pixels,) bool, pixels with a ray.
        n_observations: (n_pixels,) int, posed images that observe each pixel (a non-central
            model started from the central one keeps central rays where this is 1).
        centre: (3,) optical centre (central model), else None.
        ref_from_object: (n_images,) batch of poses; NaN for images that were not posed.
        posed: (n_images,) bool.
        order: images in the order they were added (``order[0]`` is the reference).
        linear: the initial linear calibration.
        bundle: the final bundle adjustment (None on failure).
        statistics: the seed's Table 3 row (None on failure).
        warnings: codes of doubts about a successful result (``CENTRAL_START_POOR``: a
            non-central calibration started from a central model that fits far worse;
            ``IMAGES_DROPPED``: images whose pose the rays do not determine were left out, see
            the diagnosis and the history; ``LOW_OVERLAP``: too few pixels are seen in >= 3
            posed images for the poses to be trusted).
        pose_sigma_deg: (n_images,) first-order standard deviation of each pose's rotation
            (degrees, largest axis; :func:`raycam.calib.bundle.pose_uncertainty`), 0 for the
            reference, NaN for images not in the final adjustment. None on failure.
        translation_sigma: (n_images,) the same for the translation (object units).
        rig: the per-camera start when calibrated with ``rig_cameras``, else None.
        board_side: ``"-z"`` or ``"+z"``: the side of the boards the camera was calibrated on
            (planar targets; how it was decided is in the diagnosis), ``"3d"`` for a 3D object,
            ``""`` when not decided (``BOARD_SIDE_AMBIGUOUS``).
        history: one dict per step: image, pose inliers, calibrated pixels, RMS after it; an
            added image also has its ``ref_from_object`` pose right after the step
            (``rotation`` (3,3), ``translation`` (3,), after the adjustment when one ran).
        model_selection: ``model="auto"`` only: the
            :class:`~raycam.calib.selection.ModelChoice` (both models' held-out scores, both
            calibrations, the chosen model and why); None for an explicit model.
        pixel_positions: (n_pixels,2) image position (u, v) of each pixel id (the input's), or
            None when the input had none.
        image_size: (width, height) in pixels: :func:`calibrate`'s ``image_size``, else the
            input's ``metadata["image_size"]``; None when neither states it.

    ``cal.camera`` is the calibrated :class:`raycam.models.GenericCamera` (rays in the
    reference frame), built from the calibration alone.
    """

    model: str
    success: bool
    status: str
    diagnosis: str
    reference_image: int
    rays: Rays
    valid: NDArray[np.bool_]
    n_observations: NDArray[np.int64]
    centre: NDArray[np.float64] | None
    ref_from_object: Pose
    posed: NDArray[np.bool_]
    order: tuple[int, ...]
    linear: LinearCalibration | None
    bundle: RayPointResult | None
    statistics: BundleStatistics | None
    history: tuple[dict, ...]
    warnings: tuple[str, ...] = ()
    pose_sigma_deg: NDArray[np.float64] | None = None
    translation_sigma: NDArray[np.float64] | None = None
    rig: "RigStart | None" = None
    board_side: str = ""
    model_selection: "ModelChoice | None" = None
    pixel_positions: NDArray[np.float64] | None = None
    image_size: tuple[int, int] | None = None

    @property
    def camera(self):
        """The calibration as a :class:`raycam.models.GenericCamera` (see :meth:`to_camera`).

        Raises:
            ValueError: the calibration failed, or the input had no pixel positions, or the
                image size is unknown (pass ``image_size=`` to :func:`calibrate`).
        """
        if not self.success:
            raise ValueError(f"Calibration.camera: the calibration failed ({self.status}): there is no camera")
        if self.pixel_positions is None:
            raise ValueError("Calibration.camera: the correspondences had no pixel_positions, so the rays have no "
                             "image positions")
        if self.image_size is None:
            raise ValueError("Calibration.camera: the image size is unknown: pass image_size=(width, height) to "
                             "raycam.calibrate, or metadata['image_size'] in the correspondences")
        return _camera(self, self.pixel_positions, *self.image_size)

    @property
    def n_calibrated(self) -> int:
        return int(self.valid.sum())

    def summary(self) -> str:
        if not self.success:
            return f"{self.model} calibration failed: {self.status}: {self.diagnosis}"
        s = self.statistics
        auto = "" if self.model_selection is None else " (model auto: {})".format(", ".join(
            f"held-out RMS {m} {h:.4g}" for m, h in self.model_selection.holdout_rms.items()))
        return (f"{self.model} calibration{auto}: {self.posed.sum()}/{len(self.posed)} images posed, "
                f"{self.n_calibrated} pixels calibrated, {s.rays} rays and {s.points} points in the "
                f"bundle adjustment, RMS ray-point distance {s.rms:.4g} ({s.rms_percent:.3f} % of the scene)"
                + (f"; warnings: {', '.join(self.warnings)}" if self.warnings else ""))


def _log(opts: CalibrationOptions, msg: str) -> None:
    if opts.progress:
        print(f"[raycam calibrate] {msg}", file=sys.stderr, flush=True)


def choose_initial_images(valid: NDArray[np.bool_], model: str, planar: bool, *, count: int = 5,
                          max_partners: int = 6) -> list[list[int]]:
    """Candidate initial image sets, best first, from the coverage ``valid`` (n_images, n_pixels).

    Non-central: the triples with the most pixels seen in all three. Central, 3D object: the
    pairs with the most common pixels. Central, planar grids: a reference grid and up to
    ``max_partners`` partners ordered by their overlap with it (pixels need only be seen in the
    reference and one partner), references ranked by the smaller of their two best overlaps.
    """
    V = valid.astype(np.float32)
    pair = V @ V.T
    n = len(valid)
    np.fill_diagonal(pair, 0)
    if model == "central" and planar:
        cands = []
        for r in range(n):
            partners = [int(j) for j in np.argsort(-pair[r]) if j != r and pair[r, j] >= 4][:max_partners]
            if len(partners) >= 2:
                cands.append((min(pair[r, partners[0]], pair[r, partners[1]]), [r] + partners))
        cands.sort(key=lambda c: -c[0])
        return [c[1] for c in cands[:count]]
    if model == "central":
        i, j = np.unravel_index(np.argsort(-pair, axis=None), pair.shape)
        out = [[int(a), int(b)] for a, b in zip(i, j) if a < b]
        return out[:count]
    # triples: rank the best pairs, then their best third image
    order = np.argsort(-pair, axis=None)
    scored = {}
    for flat in order[: min(len(order), 4 * n)]:
        a, b = np.unravel_index(flat, pair.shape)
        if a >= b:
            continue
        common = valid[a] & valid[b]
        third = valid[:, common].sum(axis=1)
        third[[a, b]] = -1
        for c in np.argsort(-third)[:3]:
            if third[c] > 0:
                key = tuple(sorted((int(a), int(b), int(c))))
                scored[key] = int(third[c])
    best = sorted(scored.items(), key=lambda kv: -kv[1])
    return [list(k) for k, _ in best[:count]]


def _fit_rays(model: str, Xref: NDArray[np.float64], V: NDArray[np.bool_], centre: NDArray[np.float64] | None,
              min_extent: float = 0.0):
    """Rays for every pixel from its points in the reference frame (n, N, 3).

    Non-central rays whose points span less than ``min_extent`` along the line are left
    uncalibrated: two nearly coincident points do not determine a direction. Non-central rays
    are half-rays like central ones (the generalized pose counts points behind a ray as
    outliers): each direction points from the camera (the point closest to all lines) to the
    pixel's points, and each origin is the foot of the perpendicular from that point.
    """
    if model == "central":
        return fit_central(Xref, V, centre)
    o, d, ok = fit_lines(Xref, V, min_points=MIN_RAY_OBSERVATIONS[model])
    if min_extent > 0:
        lam = np.einsum("jna,na->jn", np.where(V[..., None], Xref, 0.0), np.nan_to_num(d))
        span = np.where(V, lam, -np.inf).max(axis=0) - np.where(V, lam, np.inf).min(axis=0)
        weak = ok & ~(span >= min_extent)
        ok &= ~weak
        o[weak] = np.nan
        d[weak] = np.nan
    o, d = _anchor_lines(o, d, ok, np.where(V[..., None], Xref, 0.0).sum(axis=0), V.sum(axis=0))
    return o, d, ok


def _anchor_lines(o, d, ok, sum_x, count):
    """Free lines as rays that start near the device and point at the scene.

    A fitted line's direction has an arbitrary sign and its origin is any point of it (the
    bundle adjustment and :func:`fit_lines` only fix the line). Each origin is moved to the
    line's point closest to the point nearest all lines (the device's approximate centre), and
    each direction is flipped so that the line's observed points lie ahead (positive lambda),
    as a ray consumer (e.g. the pose solver, which rejects points behind a ray) expects.
    ``sum_x`` (N,3) and ``count`` (N,) are the sum and number of each pixel's points: the sum of
    their lambdas is ``sum_x . d - count (o . d)``.
    """
    if ok.sum() < 2:
        return o, d
    o, d = o.copy(), d.copy()
    o[ok] = anchor_origins(o[ok], d[ok])
    dz = np.nan_to_num(d)
    lam = np.einsum("na,na->n", sum_x, dz) - count * np.einsum("na,na->n", np.nan_to_num(o), dz)
    flip = ok & (lam < 0)
    d[flip] *= -1.0
    return o, d


class _Session:
    """The mutable state of one calibration: poses of the posed images, centre, order."""

    def __init__(self, model: str, P: NDArray[np.float64], V: NDArray[np.bool_], opts: CalibrationOptions):
        self.model, self.P, self.V, self.opts = model, P, V, opts
        n_img = V.shape[0]
        self.R = np.full((n_img, 3, 3), np.nan)
        self.t = np.full((n_img, 3), np.nan)
        self.posed = np.zeros(n_img, bool)
        self.order: list[int] = []
        self.centre: NDArray[np.float64] | None = None
        self.history: list[dict] = []
        self.rejected: set[int] = set()
        #: images dropped at the end: (rotation sigma rad, translation sigma) of their pose
        self.dropped: dict[int, tuple[float, float]] = {}
        # non-central refinement of a central start: pixels whose free line is not determined
        # (one observation, or points too close together) keep the central model's ray
        self.fallback: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]] | None = None
        self._sums: RaySums | None = None
        fin = P[V]
        self.min_extent = opts.min_ray_extent * float(np.linalg.norm(np.ptp(fin, axis=0))) if fin.size else 0.0

    def sums(self) -> RaySums:
        """The moment sums of the posed images' points at the current poses: kept while the
        poses (and centre) of the images already summed are unchanged, so that an added image
        costs O(its observations) and refits only the rays it sees; rebuilt otherwise."""
        s = self._sums
        if s is None or not s.holds(self.order, self.R, self.t, self.centre):
            s = self._sums = RaySums(self.model, self.P, self.V, self.centre, self.min_extent,
                                     MIN_RAY_OBSERVATIONS["noncentral"], threads=self.opts.threads)
        summed = set(s.images)
        for j in self.order:
            if j not in summed:
                s.add(j, self.R[j], self.t[j])
        return s

    def rays(self):
        """Every pixel's ray fitted to its points in the posed images (:func:`_fit_rays`, from
        the running sums)."""
        s = self.sums()
        o, d, ok = s.fit()
        if self.model != "central":
            o, d = _anchor_lines(o, d, ok, s.sum_points(), s.n)
        if self.fallback is not None:
            fo, fd, fok = self.fallback
            cos = np.abs(np.einsum("na,na->n", np.nan_to_num(d), np.nan_to_num(fd)))
            two = (s.n == 2) & ~(cos >= np.cos(MAX_TWO_POINT_DEVIATION_RAD))
            weak = (~ok | two) & fok
            o[weak], d[weak], ok[weak] = fo[weak], fd[weak], True
        return o, d, ok

    def adjust(self, iterations: int, loss: str = "squared") -> tuple[RayPointResult, NDArray, NDArray, NDArray]:
        """Bundle adjustment over the posed images; returns it with the rays' pixel ids and the
        observations (image position in ``order``, pixel id).

        An image (other than the reference) that sees fewer than ``MIN_BUNDLE_POINTS`` points of
        rays that are determined without it cannot have its pose refined: it is held out of the
        adjustment (its pose stays; its observations still fit rays afterwards).
        """
        o, d, ok = self.rays()
        Vp = self.V[self.order]
        need = 3 if self.model == "noncentral" else 2
        use_img = np.ones(len(self.order), bool)
        while True:
            Vu = Vp & use_img[:, None]
            strong = Vu.sum(axis=0) >= need
            per_img = (Vu & strong[None]).sum(axis=1)
            drop = use_img & (per_img < MIN_BUNDLE_POINTS)
            drop[0] = False
            if not drop.any():
                break
            use_img &= ~drop
        Vu = Vp & use_img[:, None] & ok[None]
        obs_img, obs_pix = np.nonzero(Vu)
        rays_idx = np.flatnonzero(Vu.any(axis=0))
        renum = np.full(self.V.shape[1], -1)
        renum[rays_idx] = np.arange(rays_idx.size)
        rays = Rays.__new__(Rays)
        rays.origins, rays.directions = o[rays_idx], d[rays_idx]
        ba_opts = RayPointOptions(model=self.model, loss=loss, loss_scale=self.opts.loss_scale,
                                  max_iterations=iterations, threads=self.opts.threads)
        order = np.array(self.order)
        kept = np.flatnonzero(use_img)  # positions in order; kept[0] == 0 (the reference)
        remap = np.full(len(order), -1)
        remap[kept] = np.arange(kept.size)
        res = refine_ray_point(rays, Pose(self.R[order[kept]], self.t[order[kept]], check=False), renum[obs_pix],
                               remap[obs_img], self.P[order[obs_img], obs_pix],
                               centre=self.centre if self.model == "central" else None, options=ba_opts)
        self.R[order[kept]], self.t[order[kept]] = res.poses.R, res.poses.t
        if self.model == "central":
            self.centre = res.centre.copy()
        return res, rays_idx, remap[obs_img], obs_pix, order[kept]

    def extend(self) -> None:
        """Alternate pose estimation and ray fitting until no image can be added."""
        from ..pose import AbsolutePoseOptions, estimate_absolute_pose

        opts = self.opts
        fitted = None  # the rays of the current state (a rejection does not change it)
        while True:
            remaining = [j for j in range(len(self.posed)) if not self.posed[j] and j not in self.rejected]
            if not remaining:
                return
            o, d, ok = self.rays() if fitted is None else fitted
            fitted = (o, d, ok)
            counts = np.array([np.count_nonzero(self.V[j] & ok) for j in remaining])
            best = int(np.argmax(counts))
            j = remaining[best]
            if counts[best] < opts.min_pose_pixels:
                _log(opts, f"stop: the best remaining image {j} has {counts[best]} calibrated pixels "
                           f"(< {opts.min_pose_pixels})")
                return
            sel = self.V[j] & ok
            pose = estimate_absolute_pose(o[sel], d[sel], self.P[j, sel],
                                          AbsolutePoseOptions(max_angle_rad=opts.max_pose_angle_rad, seed=j))
            pose_rms = float("nan")
            if pose.success:  # RMS ray-point distance of the inliers (object units)
                inl = np.flatnonzero(sel)[pose.inliers]
                X = self.P[j, inl] @ pose.cam_from_world.R.T + pose.cam_from_world.t
                pose_rms = float(np.sqrt(np.mean(np.sum(np.cross(X - o[inl], d[inl]) ** 2, axis=1))))
            if (not pose.success or pose.n_inliers < max(opts.min_pose_pixels, opts.min_pose_inlier_ratio * sel.sum())
                    or (opts.max_pose_rms is not None and not pose_rms <= opts.max_pose_rms)):
                self.rejected.add(j)
                self.history.append(dict(step="rejected", image=j, calibrated_pixels=int(sel.sum()),
                                         inliers=int(pose.n_inliers), pose_rms=pose_rms))
                _log(opts, f"image {j}: pose rejected ({pose.n_inliers} inliers of {int(sel.sum())}, "
                           f"RMS {pose_rms:.4g}); tried again after the next added image")
                continue
            self.rejected.clear()  # more rays once this image is in: rejected images get another chance
            self.R[j], self.t[j] = pose.cam_from_world.R, pose.cam_from_world.t
            self.posed[j] = True
            self.order.append(j)
            rms = float("nan")
            if opts.bundle_each_image:
                rms = self.adjust(opts.bundle_iterations)[0].rms
            fitted = self.rays()
            n_ok = int(fitted[2].sum())
            self.history.append(dict(step="added", image=j, calibrated_pixels=int(sel.sum()),
                                     inliers=int(pose.n_inliers), pose_rms=pose_rms, rays=n_ok, rms=rms,
                                     rotation=self.R[j].copy(), translation=self.t[j].copy()))
            _log(opts, f"image {j}: posed from {int(sel.sum())} calibrated pixels ({pose.n_inliers} inliers, "
                       f"RMS {pose_rms:.4g}); {n_ok} rays; RMS {rms:.4g}")

    def finish(self, lin: LinearCalibration, diagnosis: str) -> "Calibration":
        opts = self.opts
        ba, rays_idx, obs_img, obs_pix, ba_images = self.adjust(4 * opts.bundle_iterations, loss=opts.loss)
        o, d, ok = self.rays()  # every ray, fitted with the final poses
        # the adjusted rays as the adjustment left them
        adj = rays_idx[ba.in_bundle]
        o[adj], d[adj] = ba.rays.origins[ba.in_bundle], ba.rays.directions[ba.in_bundle]
        if self.model == "noncentral":
            s = self.sums()
            o, d = _anchor_lines(o, d, ok, s.sum_points(), s.n)
        out = Rays.__new__(Rays)
        out.origins, out.directions = o, d
        stats = bundle_statistics(ba, self.P[ba_images[obs_img], obs_pix], obs_img)
        unc = pose_uncertainty(ba, np.searchsorted(rays_idx, obs_pix), obs_img, self.P[ba_images[obs_img], obs_pix],
                               threads=opts.threads)
        # an undetermined pose (infinite sigma) always goes; otherwise one far more uncertain than
        # the median of the determined ones
        weak = np.isinf(unc.rotation_sigma_rad) | np.isinf(unc.translation_sigma)
        fin = ~weak[1:]
        if fin.sum() > 1:
            med_r, med_t = np.median(unc.rotation_sigma_rad[1:][fin]), np.median(unc.translation_sigma[1:][fin])
            weak[1:] |= (((unc.rotation_sigma_rad[1:] > POSE_SIGMA_OUTLIER * med_r)
                          & (unc.rotation_sigma_rad[1:] > MIN_OUTLIER_SIGMA_RAD))
                         | ((unc.translation_sigma[1:] > POSE_SIGMA_OUTLIER * med_t)
                            & (unc.translation_sigma[1:] > MIN_OUTLIER_SIGMA_SCENE * stats.scene_size)))
        weak[0] = False  # the reference is the gauge
        if weak.any():
            # the rays do not determine these poses (their pixels are seen too few times): drop
            # the images rather than return poses that may be arbitrarily wrong, and adjust again
            for k in np.flatnonzero(weak):
                j = int(ba_images[k])
                self.dropped[j] = (float(unc.rotation_sigma_rad[k]), float(unc.translation_sigma[k]))
                self.posed[j] = False
                self.R[j], self.t[j] = np.nan, np.nan
                self.order.remove(j)
                self.history.append(dict(step="dropped", image=j, rotation_sigma_deg=float(np.degrees(unc.rotation_sigma_rad[k])),
                                         translation_sigma=float(unc.translation_sigma[k])))
                _log(opts, f"image {j}: dropped, its pose is not determined by the rays (rotation sigma "
                           f"{np.degrees(unc.rotation_sigma_rad[k]):.3g} deg)")
            return self.finish(lin, diagnosis)
        sigma_rot = np.full(len(self.posed), np.nan)
        sigma_t = np.full(len(self.posed), np.nan)
        sigma_rot[ba_images], sigma_t[ba_images] = np.degrees(unc.rotation_sigma_rad), unc.translation_sigma
        held = sorted(set(self.order) - set(ba_images.tolist()))
        if held:
            diagnosis += f"; image(s) {held} held out of the bundle adjustment (too few shared rays)"
        _log(opts, f"final {self.model} bundle adjustment: RMS {ba.rms:.4g} ({stats.rms_percent:.3f} % of the "
                   f"scene), {ba.status}")
        if self.rejected:
            diagnosis += f"; image(s) {sorted(self.rejected)} rejected (pose not found)"
        warnings: tuple[str, ...] = ()
        collapsed = None
        if self.model == "central" and self.centre is not None and np.all(self.P[self.V][:, 2] == 0):
            d = centre_plane_distances(self.centre, self.R[self.order], self.t[self.order])
            if np.mean(d < MIN_CENTRE_PLANE_DISTANCE * stats.scene_size) >= 0.5:
                collapsed = (f"the optical centre lies on the grid planes of {int(np.sum(d < MIN_CENTRE_PLANE_DISTANCE * stats.scene_size))} "
                             f"of {len(d)} posed images (median distance {np.median(d):.3g}, scene size "
                             f"{stats.scene_size:.3g}): the bundle adjustment collapsed onto a degenerate minimum "
                             f"(rays in the boards' plane meet their points), not a calibration")
        if self.dropped:
            warnings = ("IMAGES_DROPPED",)
            diagnosis += "; image(s) {} dropped: their poses are not determined by the rays (rotation sigma {} deg)".format(
                sorted(self.dropped), ", ".join(f"{np.degrees(self.dropped[j][0]):.3g}" for j in sorted(self.dropped)))
        n_obs = self.V[self.order].sum(axis=0).astype(np.int64)
        seen3 = float(np.mean(n_obs[ok] >= 3)) if ok.any() else 0.0
        if seen3 < MIN_SEEN3_SHARE:
            warnings += ("LOW_OVERLAP",)
            diagnosis += (f"; WARNING: only {100 * seen3:.0f} % of the calibrated pixels are seen in >= 3 posed images "
                          f"(sessions with < {100 * MIN_SEEN3_SHARE:.0f} % were measured to end in poses tens of degrees "
                          f"off, which the pose uncertainty does not show); add images that overlap more")
        if collapsed is not None:
            diagnosis = collapsed + "; " + diagnosis
        return Calibration(self.model, collapsed is None, "OK" if collapsed is None else "CENTRE_ON_BOARD_PLANE",
                           diagnosis, int(self.order[0]), out, ok, n_obs, self.centre,
                           Pose(self.R, self.t, check=False), self.posed.copy(), tuple(self.order), lin, ba,
                           stats, tuple(self.history), warnings, sigma_rot, sigma_t)


def centre_plane_distances(centre: NDArray[np.float64], R: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of a point (the optical centre, reference frame) from the z = 0 grid plane of each
    posed image: |n_j . (c - t_j)| with n_j = R_j e_z, for poses ``ref_from_object`` (R (n,3,3), t (n,3))."""
    return np.abs(np.einsum("ja,ja->j", R[:, :, 2], np.asarray(centre, float)[None] - t))


#: a non-central refinement of a central start is flagged when the central model's RMS is
#: this many times the final RMS and above this percentage of the scene size (a central start
#: that is merely imperfect, e.g. on noise-free data of a slightly non-central camera, is fine)
CENTRAL_START_MAX_RMS_RATIO = 5.0
CENTRAL_START_MAX_RMS_PERCENT = 0.5

#: linear statuses meaning "the rays are (nearly) central or axial": the non-central linear
#: methods are degenerate, so initialise with the central model and refine non-centrally
_USE_CENTRAL_START = ("CAMERA_CENTRAL", "CAMERA_AXIAL", "CAMERA_CENTRAL_OR_AXIAL")
#: an axial linear start is replaced by the central start when that fits below this fraction
#: of its RMS, or when it poses fewer than this share of the central start's images (measured:
#: noisy central fisheyes where the axial method "succeeded" with 179 deg poses)
AXIAL_START_RMS_MARGIN = 0.9
AXIAL_START_POSED_SHARE = 0.75


def calibrate(corr, *, model: Model = "noncentral", options: CalibrationOptions | None = None,
              rig_cameras: ArrayLike | None = None) -> Calibration:
    """Calibrate a generic camera from images of a calibration object (seed section 3.2).

    Non-central cameras for which the non-central linear methods are degenerate (note
    section 7) start elsewhere: axial cameras from the axial linear method
    (:mod:`raycam.calib.axial`) where it resolves an image set, nearly central ones from the
    central model; both are then refined non-centrally, and the diagnosis says which. A
    clearly axial camera that the axial method cannot start (e.g. a stereo rig seen by grids
    parallel to its baseline) fails with ``CAMERA_AXIAL`` unless ``rig_cameras`` is given: a
    central start is wrong by the baseline there and leads to a wrong minimum.

    Args:
        corr: a :class:`raycam.capture.Correspondences` (pixel ids -> object points per image).
        model: ``"auto"`` (default): both models, and the one that predicts held-out images
            better under a parsimony rule (central unless non-central is clearly better:
            :func:`raycam.calib.selection.choose_model`; the result's ``model_selection``
            holds both); ``"noncentral"`` (free lines) or ``"central"`` (rays through one
            centre). The non-central model always fits the data better, yet was measured to
            predict worse on every real camera tried (issue 10), hence the rule.
        options: :class:`CalibrationOptions`.
        rig_cameras: (n_pixels,) int, for a rig of central cameras calibrated as ONE
            non-central camera (``model="noncentral"``, or ``"auto"``, whose non-central
            candidate gets it): the camera (0..G-1, G >= 2) of
            each pixel, -1 for pixels to leave out. Each camera is calibrated centrally on its
            own, the rig is read off the poses of the images the cameras share (camera 0's
            reference image is the gauge), and the non-central calibration starts there.
        image_size: (width, height) of the images in pixels, kept in the result so that
            ``cal.camera`` is the calibrated camera with no further argument; default the
            correspondences' ``metadata["image_size"]`` (None if absent).

    Returns:
        A :class:`Calibration`; when the linear initialisation fails on every candidate set the
        result has ``success`` False and the linear method's status and diagnosis.

    Raises:
        TypeError: corr is not a Correspondences. ValueError: unknown model, too few images.
    """
    from ..capture import Correspondences

    fn = "calibrate"
    if not isinstance(corr, Correspondences):
        raise TypeError(f"{fn}: corr must be a Correspondences, got {type(corr).__name__}")
    check_choice(fn, "model", model, MODELS)
    opts = CalibrationOptions() if options is None else options
    if not isinstance(opts, CalibrationOptions):
        raise TypeError(f"{fn}: options must be a CalibrationOptions, got {type(opts).__name__}")
    need = 3 if model == "noncentral" or corr.planar else 2
    if corr.n_images < need:
        raise ValueError(f"{fn}: corr must hold at least {need} images for a {model} calibration, got {corr.n_images}")
    P, V = corr.dense()  # (n, N, 3), (n, N)
    n_img, n_pix = V.shape
    if rig_cameras is not None:
        if model != "noncentral":
            raise ValueError(f"{fn}: rig_cameras needs model='noncentral', got {model!r}")
        cams = np.asarray(rig_cameras)
        if cams.shape != (n_pix,):
            raise ValueError(f"{fn}: rig_cameras must have shape ({n_pix},), got {cams.shape}")
        if not np.issubdtype(cams.dtype, np.integer):
            raise TypeError(f"{fn}: rig_cameras must hold integers, got dtype {cams.dtype}")
        cams = cams.astype(np.int64)
        if cams.min() < -1:
            raise ValueError(f"{fn}: rig_cameras must be >= -1, got {int(cams.min())} at pixel {int(np.argmin(cams))}")
        if np.unique(cams[cams >= 0]).size < 2 or cams.max() + 1 != np.unique(cams[cams >= 0]).size:
            raise ValueError(f"{fn}: rig_cameras must label pixels with cameras 0..G-1, G >= 2, got labels "
                             f"{np.unique(cams).tolist()[:10]}")
        return _calibrate_rig(corr, cams, opts, P, V)

    lin, initial, tried = None, None, []
    for cand in choose_initial_images(V, model, corr.planar, count=opts.initial_candidates,
                                      max_partners=opts.max_planar_partners):
        res = calibrate_linear(corr, model=model, images=cand, options=opts.linear)
        tried.append((cand, res.status))
        _log(opts, f"linear {res.method} on images {cand}: {res.status}, {int(res.valid.sum())} rays, "
                   f"RMS {res.rms_residual:.3g}")
        if res.ok:
            lin, initial = res, cand
            break
    informative = [st for _, st in tried if st != "TOO_FEW_POINTS"]
    # axial rays (a stereo rig, a spherical mirror) when most informative candidates say so: a
    # single CAMERA_AXIAL among noisy candidates was measured on central fisheyes (0.5-1 px)
    axial_majority = model == "noncentral" and 2 * informative.count("CAMERA_AXIAL") > len(informative)
    if lin is None and axial_majority:
        # the axial linear method (our own derivation, raycam.calib.axial) calibrates them from
        # scratch where it finds a set whose grid poses it can resolve
        for cand, _ in tried:
            res = calibrate_linear(corr, model="axial", images=cand, options=opts.linear)
            _log(opts, f"linear {res.method} on images {cand}: {res.status}, {int(res.valid.sum())} rays")
            if res.ok:
                lin, initial = res, cand
                break
    if lin is None:
        # one candidate that sees a central or axial camera is enough: with noise the others
        # may come out RANK_DEFICIENT, and sets with too few shared pixels say nothing
        seen = [st for _, st in tried if st in _USE_CENTRAL_START]
        if not seen and tried and all(st in ("RANK_DEFICIENT", "TOO_FEW_POINTS") for _, st in tried):
            # every informative candidate rank deficient: measured for noisy nearly central
            # devices (0.2 px, sparse pixel grids), where no candidate shows the clean nullity
            seen = [st for _, st in tried if st == "RANK_DEFICIENT"]
        if axial_majority:
            # the axial nullity rises above the noise only for a camera clearly not central (a
            # nearly central one reports CAMERA_CENTRAL or RANK_DEFICIENT): a central start was
            # measured to end in wrong minima there (stereo rig: 132 deg poses; a 5 cm
            # non-central camera at 0.1 mm noise: 175 deg), reported as success
            diag = "; ".join(f"images {c}: {st}" for c, st in tried)
            return _failed(model, n_img, n_pix, "CAMERA_AXIAL", (
                f"the non-central linear method sees the null space of axial rays ({diag}): an axial camera, "
                f"or a non-central one whose non-centrality is near the noise; the axial linear method resolved no "
                f"initial image set (grids parallel to the camera axis are degenerate for it), and a central "
                f"start would be off by the non-centrality. For a rig of central cameras pass rig_cameras; "
                f"otherwise use more varied grid orientations, more overlap, or a 3D object"))
        if model == "noncentral" and seen:
            return _noncentral_from_central(corr, P, V, opts, seen[0])
        last = tried[-1][1] if tried else "TOO_FEW_POINTS"
        diag = "; ".join(f"images {c}: {st}" for c, st in tried) or "no image set shares enough pixels"
        return _failed(model, n_img, n_pix, last, f"no initial image set calibrated linearly ({diag})")

    sess = _Session(model, P, V, opts)
    for k, j in enumerate(initial):
        sess.R[j], sess.t[j] = lin.ref_from_object.R[k], lin.ref_from_object.t[k]
    sess.order = list(initial)
    sess.posed[initial] = True
    sess.centre = None if lin.center is None else np.asarray(lin.center, dtype=np.float64).copy()
    sess.history.append(dict(step="linear", images=list(initial), rays=int(lin.valid.sum()),
                             rms=float(lin.rms_residual)))
    ba = sess.adjust(opts.bundle_iterations)[0]
    _log(opts, f"bundle adjustment of the initial set: RMS {ba.rms:.4g}, {ba.status}")
    sess.extend()
    result = sess.finish(lin, f"initial images {initial} ({lin.method})")
    if lin.method.startswith("axial"):
        # the axial linear method is noise-sensitive (docs/calibration_linear.md): keep its start
        # only if the central start does not fit clearly better or pose clearly more images
        exact = result.statistics.rms_percent < 1e-8  # noise-free: nothing to compare
        alt = None if exact else _noncentral_from_central(corr, P, V, opts, "CAMERA_AXIAL")
        if alt is not None and alt.success and (alt.statistics.rms < AXIAL_START_RMS_MARGIN * result.statistics.rms
                                                or result.posed.sum() < AXIAL_START_POSED_SHARE * alt.posed.sum()):
            _log(opts, f"the central start fits better (RMS {alt.statistics.rms:.4g} vs {result.statistics.rms:.4g}, "
                       f"{alt.posed.sum()} vs {result.posed.sum()} images posed): keeping it")
            return replace(alt, diagnosis=alt.diagnosis + f"; the axial linear start ({lin.method} on images {initial}) "
                                                          f"fitted worse (RMS {result.statistics.rms:.3g}, "
                                                          f"{result.posed.sum()} images posed)")
    return result


def _noncentral_from_central(corr, P, V, opts: CalibrationOptions, status: str) -> Calibration:
    """The non-central calibration started from the central one (the non-central linear
    methods are degenerate for (nearly) central cameras): central rays and poses, then the
    non-central session; pixels whose free line is not determined keep their central ray."""
    n_img = V.shape[0]
    _log(opts, f"the non-central linear method reports {status}: starting from the central model")
    central = calibrate(corr, model="central", options=opts)
    if not central.success:
        return replace(central, model="noncentral", diagnosis=f"the central start failed: {central.diagnosis}")
    sess = _Session("noncentral", P, V, opts)
    sess.order = list(central.order)
    sess.posed = central.posed.copy()
    sess.R, sess.t = central.ref_from_object.R.copy(), central.ref_from_object.t.copy()
    sess.history = list(central.history) + [dict(step="noncentral refinement from the central model")]
    sess.fallback = (central.rays.origins, central.rays.directions, central.valid)
    sess.rejected = set(j for j in range(n_img) if not sess.posed[j])
    why = ("the nullity of a central or axial camera" if status in _USE_CENTRAL_START
           else "every initial set rank deficient, as noisy nearly central cameras give")
    result = sess.finish(central.linear, f"non-central linear method: {status} ({why}); initialised "
                                         f"with the central model ({central.diagnosis}) and refined "
                                         f"non-centrally; pixels whose free line is not determined keep "
                                         f"their central ray")
    ratio = central.statistics.rms / max(result.statistics.rms, 1e-300)
    if ratio > CENTRAL_START_MAX_RMS_RATIO and central.statistics.rms_percent > CENTRAL_START_MAX_RMS_PERCENT:
        # the central model explains the data far worse than the final one: the camera
        # is far from central, and a refinement started there may end in a wrong minimum
        result = replace(result, warnings=result.warnings + ("CENTRAL_START_POOR",), diagnosis=(
            result.diagnosis + f"; WARNING: the central start fits {ratio:.0f}x worse (RMS "
            f"{central.statistics.rms:.3g}) than the result ({result.statistics.rms:.3g}): the camera is far "
            f"from central and the poses may be a wrong local minimum; prefer a 3D calibration object, "
            f"or per-camera starts for a rig (raycam.capture.real.calibrate_rig)"))
    return refinement_kept(central, result)


def _failed(model: str, n_img: int, n_pix: int, status: str, diagnosis: str) -> Calibration:
    """An unsuccessful calibration: NaN rays and poses, nothing valid."""
    nan_rays = Rays.__new__(Rays)
    nan_rays.origins = np.full((n_pix, 3), np.nan)
    nan_rays.directions = np.full((n_pix, 3), np.nan)
    nan_pose = Pose(np.full((n_img, 3, 3), np.nan), np.full((n_img, 3), np.nan), check=False)
    return Calibration(model, False, status, diagnosis, -1, nan_rays, np.zeros(n_pix, bool), np.zeros(n_pix, np.int64),
                       None, nan_pose, np.zeros(n_img, bool), (), None, None, None, ())


@dataclass(frozen=True, eq=False)
class RigStart:
    """The per-camera start of a rig calibration (``calibrate(..., rig_cameras=...)``).

    Attributes:
        cameras: (G,) the central :class:`Calibration` of each camera on its own pixels.
        ref_from_camera: (G,) batch of poses, camera k's calibration frame -> the reference
            frame (camera 0's reference image; identity for k = 0), averaged over the images
            that camera k and the cameras registered before it posed (a camera need not share
            an image with camera 0, only with some camera chained to it).
        centres: (G,3) the cameras' centres in the reference frame, before the joint
            non-central adjustment.
    """

    cameras: tuple[Calibration, ...]
    ref_from_camera: Pose
    centres: NDArray[np.float64]


def _calibrate_rig(corr, cams: NDArray[np.int64], opts: CalibrationOptions, P, V) -> Calibration:
    """The rig start of :func:`calibrate` (see its ``rig_cameras``), then the non-central session."""
    from ..geometry import project_to_so3

    n_img, n_pix = V.shape
    V = V & (cams >= 0)[None]  # pixels labelled -1 are left out of the joint calibration too
    G = int(cams.max()) + 1
    cals = []
    for k in range(G):
        c = calibrate(corr.restrict_pixels(cams == k), model="central", options=opts)
        if not c.success:
            return replace(c, model="noncentral", diagnosis=f"rig camera {k}: {c.diagnosis}")
        _log(opts, f"rig camera {k}: {c.summary()}")
        cals.append(c)
    R0, t0 = cals[0].ref_from_object.R, cals[0].ref_from_object.t
    R, t, posed = R0.copy(), t0.copy(), cals[0].posed.copy()
    o, d, ok = np.full((n_pix, 3), np.nan), np.full((n_pix, 3), np.nan), np.zeros(n_pix, bool)
    rig_R, rig_t, centres = np.zeros((G, 3, 3)), np.zeros((G, 3)), np.zeros((G, 3))
    todo = list(range(G))
    while todo:  # register each camera through images posed by cameras registered before it
        k = next((k for k in todo if (posed & cals[k].posed).any()), None)
        if k is None:
            return _failed("noncentral", n_img, n_pix, "TOO_FEW_POINTS",
                           f"rig camera(s) {todo} share no posed image with the others: the rig is not observable")
        todo.remove(k)
        c = cals[k]
        common = np.flatnonzero(posed & c.posed)
        # ref_from_camk = ref_from_object_j (camk_from_object_j)^-1, averaged over the shared images
        Rk = R[common] @ np.transpose(c.ref_from_object.R[common], (0, 2, 1))
        tk = t[common] - np.einsum("jab,jb->ja", Rk, c.ref_from_object.t[common])
        Rm, tm = project_to_so3(Rk.sum(axis=0)), tk.mean(axis=0)
        rig_R[k], rig_t[k], centres[k] = Rm, tm, Rm @ c.centre + tm
        mine = c.valid & (cams == k)
        o[mine], d[mine], ok[mine] = c.rays.origins[mine] @ Rm.T + tm, c.rays.directions[mine] @ Rm.T, True
        extra = c.posed & ~posed  # images posed by this camera only
        R[extra] = Rm @ c.ref_from_object.R[extra]
        t[extra] = c.ref_from_object.t[extra] @ Rm.T + tm
        posed |= extra
    sess = _Session("noncentral", P, V, opts)
    ref = cals[0].reference_image
    sess.order = [ref] + [int(j) for j in np.flatnonzero(posed) if j != ref]
    sess.posed, sess.R, sess.t = posed, R, t
    sess.history = [dict(step="rig camera", camera=k, images_posed=int(c.posed.sum()), rays=int(c.valid.sum()))
                    for k, c in enumerate(cals)] + [dict(step="noncentral refinement from the rig start")]
    sess.fallback = (o, d, ok)
    sess.rejected = set(j for j in range(n_img) if not posed[j])
    start = RigStart(tuple(cals), Pose(rig_R, rig_t, check=False), centres)
    baseline = ", ".join(f"{np.linalg.norm(c - centres[0]):.4g}" for c in centres[1:])
    result = sess.finish(cals[0].linear, f"rig of {G} cameras, each calibrated centrally (distance of the centres "
                                         f"from camera 0: {baseline}), then refined as one non-central camera")
    return replace(result, rig=start)


def _to_camera(self: Calibration, corr, width: int, height: int):
    """The calibration as a :class:`raycam.models.GenericCamera` (rays in the reference frame),
    with the pixel positions of ``corr`` and a ``width`` x ``height`` image (``cal.camera``
    needs neither when the calibration holds them).

    Pixels must lie on a regular grid (``corr.pixel_positions``); the camera's kind is the
    calibration's model.
    """
    if corr.pixel_positions is None:
        raise ValueError("Calibration.to_camera: corr has no pixel_positions")
    return _camera(self, corr.pixel_positions, width, height)


def _camera(self: Calibration, uv: NDArray[np.float64], width: int, height: int):
    from ..models import GenericCamera, PixelGrid

    us, vs = np.unique(uv[:, 0]), np.unique(uv[:, 1])
    step = float(min(np.min(np.diff(us)) if len(us) > 1 else 1.0, np.min(np.diff(vs)) if len(vs) > 1 else 1.0))
    grid = PixelGrid(float(us[0]), float(vs[0]), step, int(round((us[-1] - us[0]) / step)) + 1,
                     int(round((vs[-1] - vs[0]) / step)) + 1)
    ok = self.valid
    rays = self.rays[ok]
    meta = {"frame": f"object frame of calibration image {self.reference_image}", "model": self.model,
            "rms_ray_point_distance": float(self.statistics.rms) if self.statistics else None}
    kind = "central" if self.model == "central" else "noncentral"
    return GenericCamera.from_rays(uv[ok], rays, kind=kind, width=width, height=height, grid=grid,
                                   center=self.centre if kind == "central" else None, metadata=meta)


Calibration.to_camera = _to_camera


def _usable_only(fn):
    """``success`` means usable (:mod:`raycam.calib.checks`): every calibration :func:`calibrate`
    returns, including those it makes for itself (central starts, rig cameras), is checked."""
    from functools import wraps

    from .checks import usable

    @wraps(fn)
    def checked(corr, **kwargs):
        cal = fn(corr, **kwargs)
        return usable(cal, *corr.dense(), corr.planar) if cal.success else cal

    return checked


calibrate = _usable_only(calibrate)


# units: the calibration runs on object coordinates scaled to a unit-sized scene -----------

#: history entries in object units (scaled back with the result)
_HISTORY_LENGTHS = ("pose_rms", "rms", "translation_sigma")


def unit_scale(corr) -> float:
    """The power of two nearest to the scene size (the diagonal of the bounding box of every
    observed object point); 1 for an empty or degenerate scene. Dividing by a power of two is
    exact, so a scene already near unit size is calibrated bit for bit as it is."""
    pts = [im.object_points[im.valid] for im in corr.images]
    pts = np.concatenate(pts) if pts else np.zeros((0, 3))
    size = float(np.linalg.norm(np.ptp(pts, axis=0))) if len(pts) else 0.0
    return float(2.0 ** np.round(np.log2(size))) if np.isfinite(size) and size > 0 else 1.0


def _scaled_corr(corr, k: float):
    ims = tuple(replace(im, object_points=im.object_points * k) for im in corr.images)
    return replace(corr, images=ims)


def _scaled_options(opts: CalibrationOptions, k: float) -> CalibrationOptions:
    """The options in units scaled by ``k`` (their lengths are object units)."""
    lin = opts.linear
    if lin.max_rms_residual is not None:
        lin = replace(lin, max_rms_residual=lin.max_rms_residual * k)
    return replace(opts, loss_scale=opts.loss_scale * k, linear=lin,
                   max_pose_rms=None if opts.max_pose_rms is None else opts.max_pose_rms * k)


class _Frame:
    """A change of the reference and object frames ``x -> k F x`` (F a rotation, k > 0) applied
    to a calibration: the unit (``k``, F = I) or the board's side (``F`` = a turn about x)."""

    def __init__(self, k: float = 1.0, F: NDArray[np.float64] | None = None):
        self.k, self.F = k, np.eye(3) if F is None else F

    def pose(self, p: Pose | None) -> Pose | None:  # ref_from_object: both frames change
        return None if p is None else Pose(self.F @ p.R @ self.F.T, self.k * p.t @ self.F.T, check=False)

    def cam_pose(self, p: Pose) -> Pose:  # ref_from_camera: the camera frame stays
        return Pose(self.F @ p.R, self.k * p.t @ self.F.T, check=False)

    def point(self, x):
        return None if x is None else self.k * np.asarray(x) @ self.F.T

    def rays(self, r: Rays | None) -> Rays | None:
        if r is None:
            return None
        out = Rays.__new__(Rays)
        out.origins, out.directions = self.point(r.origins), r.directions @ self.F.T
        return out

    def step(self, h: dict) -> dict:
        out = {key: (self.k * np.asarray(v) if key in _HISTORY_LENGTHS and v is not None else v) for key, v in h.items()}
        if h.get("rotation") is not None:
            out["rotation"] = self.F @ h["rotation"] @ self.F.T
        if h.get("translation") is not None:
            out["translation"] = self.point(h["translation"])
        return out

    def linear(self, lin: LinearCalibration | None) -> LinearCalibration | None:
        if lin is None:
            return None
        axis = None if lin.axis is None else np.concatenate([lin.axis[:3] @ self.F.T, self.point(lin.axis[3:])])
        return replace(lin, ref_from_object=self.pose(lin.ref_from_object), rays=self.rays(lin.rays),
                       center=self.point(lin.center), axis=axis,
                       residuals=None if lin.residuals is None else lin.residuals * self.k,
                       rms_residual=lin.rms_residual * self.k, mirror_ref_from_object=self.pose(lin.mirror_ref_from_object))

    def calibration(self, cal: Calibration) -> Calibration:
        """``cal`` in the new frames: rays, centre, poses, residuals, costs, statistics, history
        and the rig start; angles, counts and statuses are unchanged."""
        k, ba, st, rig = self.k, cal.bundle, cal.statistics, cal.rig
        if ba is not None:
            ba = replace(ba, rays=self.rays(ba.rays), poses=self.pose(ba.poses), centre=self.point(ba.centre),
                         initial_cost=ba.initial_cost * k * k, final_cost=ba.final_cost * k * k,
                         distances=ba.distances * k, rms_per_image=ba.rms_per_image * k,
                         rms_per_ray=ba.rms_per_ray * k, depth_spread=ba.depth_spread * k, rms=ba.rms * k)
        if st is not None:
            st = replace(st, rms=st.rms * k, scene_size=st.scene_size * k, rms_per_image=st.rms_per_image * k,
                         rms_per_ray=st.rms_per_ray * k)
        if rig is not None:
            rig = RigStart(tuple(self.calibration(c) for c in rig.cameras), self.cam_pose(rig.ref_from_camera),
                           self.point(rig.centres))
        return replace(cal, rays=self.rays(cal.rays), centre=self.point(cal.centre), ref_from_object=self.pose(cal.ref_from_object),
                       linear=self.linear(cal.linear), bundle=ba, statistics=st,
                       history=tuple(self.step(h) for h in cal.history),
                       translation_sigma=None if cal.translation_sigma is None else cal.translation_sigma * k, rig=rig)


def _unit_free(fn):
    """Results that do not depend on the unit of the object coordinates (issue 12): the
    calibration runs on the object scaled by :func:`unit_scale` (options in object units
    scaled with it) and its lengths are scaled back. Without it, a scene in units of 1e5 or
    1e6 dropped 9 of 10 images and reported success with a NaN RMS."""
    from functools import wraps

    @wraps(fn)
    def unit_free(corr, **kwargs):
        from ..capture import Correspondences

        if not isinstance(corr, Correspondences):
            return fn(corr, **kwargs)  # the inner function raises the TypeError
        k = unit_scale(corr)
        if k == 1.0:
            return fn(corr, **kwargs)
        opts = kwargs.get("options")
        if isinstance(opts, CalibrationOptions):
            kwargs["options"] = _scaled_options(opts, 1.0 / k)
        return _Frame(k).calibration(fn(_scaled_corr(corr, 1.0 / k), **kwargs))

    return unit_free


#: the turn of a board by 180 degrees about x, (x, y, z) -> (x, -y, -z): puts a camera on the
#: +z side of a board on its -z side (a rotation: the camera is not mirrored)
BOARD_TURN = np.diag([1.0, -1.0, -1.0])


def _board_side(fn):
    """The side of planar boards the camera is on: decided (CalibrationOptions.board_side),
    applied (a +z side is turned to -z and the result turned back) and stated in the result
    (issue 12: a board seen from +z, or with mirrored coordinates, calibrated with status OK to
    the mirror image of the camera)."""
    from functools import wraps

    from .checks import image_orientations

    @wraps(fn)
    def sided(corr, **kwargs):
        from ..capture import Correspondences

        opts = kwargs.get("options")
        opts = CalibrationOptions() if opts is None else opts
        if not isinstance(corr, Correspondences) or not isinstance(opts, CalibrationOptions):
            return fn(corr, **kwargs)  # the inner function raises the TypeError
        if not corr.planar:
            return replace(fn(corr, **kwargs), board_side="3d")
        orient = image_orientations(corr)
        direct, mirrored = np.flatnonzero(orient > 0).tolist(), np.flatnonzero(orient < 0).tolist()
        side, how = opts.board_side, "as given"
        if side == "auto":
            stated = corr.metadata.get("board_side") if hasattr(corr.metadata, "get") else None
            if stated in ("-z", "+z"):
                side, how = stated, "as the correspondences state"
            elif len(mirrored) > len(direct):
                model = kwargs.get("model", "noncentral")
                return _failed(model, corr.n_images, corr.n_pixels, "BOARD_SIDE_AMBIGUOUS", (
                    f"the boards appear mirrored in {len(mirrored)} of {len(orient)} images: a lens camera on the "
                    f"boards' +z side (or boards with mirrored coordinates (x, -y)), or a catadioptric camera (one "
                    f"mirror) on their -z side; the two calibrate to mirror images of each other with the same "
                    f"residual: pass CalibrationOptions(board_side='+z') for the first, '-z' for the second"))
            else:
                side = "-z"
                how = ("read from the image orientation (a direct image)" if direct else
                       "by convention: the image orientation is not readable (no pixel positions)")
        kwargs["options"] = replace(opts, board_side="-z")  # inner calls: already on the -z side
        if side == "+z":
            turned = replace(corr, images=tuple(replace(im, object_points=im.object_points @ BOARD_TURN)
                                                for im in corr.images))
            cal = _Frame(1.0, BOARD_TURN).calibration(fn(turned, **kwargs))
        else:
            cal = fn(corr, **kwargs)
        # a camera on one side sees all boards with one orientation; both: some boards are
        # mirrored (coordinates (x, -y)) or seen from behind
        minority = mirrored if len(direct) >= len(mirrored) else direct
        warnings, diag = cal.warnings, cal.diagnosis + f"; camera on the {side} side of the boards ({how})"
        if minority and cal.success:
            warnings += ("BOARD_SIDES_MIXED",)
            diag += (f"; WARNING: image(s) {minority} show the board with the other orientation than the rest (a "
                     f"board with mirrored coordinates, or seen from behind): check them")
        return replace(cal, board_side=side, warnings=warnings, diagnosis=diag)

    return sided


_calibrate_model = _unit_free(_board_side(calibrate))


def calibrate(corr, *, model: Model = "auto", options: CalibrationOptions | None = None,
              rig_cameras: ArrayLike | None = None, image_size: tuple[int, int] | None = None) -> Calibration:
    size = _image_size(corr, image_size)
    cal = _calibrate_auto(corr, model=model, options=options, rig_cameras=rig_cameras)
    return replace(cal, pixel_positions=corr.pixel_positions, image_size=size)


def _image_size(corr, image_size) -> tuple[int, int] | None:
    """``image_size`` checked, else the correspondences' ``metadata["image_size"]`` (None when
    absent or not two positive integers: then ``cal.camera`` says so)."""
    from ..capture import Correspondences

    if image_size is None:
        stated = corr.metadata.get("image_size") if isinstance(corr, Correspondences) else None
        try:
            w, h = (int(v) for v in stated)
        except (TypeError, ValueError):
            return None
        return (w, h) if w > 0 and h > 0 and tuple(stated) == (w, h) else None
    try:
        w, h = image_size
        ok = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > 0 for v in (w, h))
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise ValueError(f"calibrate: image_size must be (width, height), two positive integers, got {image_size!r}")
    return int(w), int(h)


def _calibrate_auto(corr, *, model: Model = "auto", options: CalibrationOptions | None = None,
                    rig_cameras: ArrayLike | None = None) -> Calibration:
    check_choice("calibrate", "model", model, MODEL_CHOICES)
    if model != "auto":
        return _calibrate_model(corr, model=model, options=options, rig_cameras=rig_cameras)
    from ..capture import Correspondences
    from .selection import ModelChoice, choose_model

    if isinstance(corr, Correspondences) and corr.n_images < 3 and rig_cameras is None:
        central = _calibrate_model(corr, model="central", options=options)
        nan = float("nan")
        why = f"central: a non-central calibration needs at least 3 images, got {corr.n_images}"
        return replace(central, diagnosis=f"{central.diagnosis}; model auto: {why}", model_selection=ModelChoice(
            "central", why, {"central": nan, "noncentral": nan}, nan, None, {"central": central}))
    # the non-central model first: its argument checks (rig_cameras) come before any work
    noncentral = _calibrate_model(corr, model="noncentral", options=options, rig_cameras=rig_cameras)
    central = _calibrate_model(corr, model="central", options=options)
    choice = choose_model(central, noncentral, corr)
    cal = choice.candidates[choice.chosen]
    _log(CalibrationOptions() if options is None else options, f"model auto: {choice.reason}")
    return replace(cal, diagnosis=f"{cal.diagnosis}; model auto: {choice.reason}", model_selection=choice)


calibrate.__doc__ = _calibrate_model.__doc__
