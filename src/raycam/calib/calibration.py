"""The result of :func:`raycam.calibrate` and its options: :class:`Calibration` (self-contained:
rays, poses ``ref_from_object`` per image, status, warnings, statistics; ``cal.camera``),
:class:`CalibrationOptions` and the per-camera start of a rig, :class:`RigStart`.

The bottom of the calibration modules: :mod:`raycam.calib.starts`, :mod:`raycam.calib.engine`
and :mod:`raycam.calib.pipeline` build these; this module imports none of them.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .._validate import check_choice, check_options, check_positive, resolve_threads
from ..geometry import Pose, Rays
from ._common import LinearCalibration, LinearOptions
from .bundle import RayPointResult
from .report import BundleStatistics

__all__ = ["CalibrationOptions", "Calibration", "RigStart", "failed_calibration"]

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
            planes, :data:`raycam.calib.engine.MIN_CENTRE_PLANE_DISTANCE`; rays and poses are kept for inspection).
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

    def to_camera(self, corr, width: int, height: int):
        """The calibration as a :class:`raycam.models.GenericCamera` (rays in the reference frame),
        with the pixel positions of ``corr`` and a ``width`` x ``height`` image (``cal.camera``
        needs neither when the calibration holds them).

        Pixels must lie on a regular grid (``corr.pixel_positions``); the camera's kind is the
        calibration's model.
        """
        if corr.pixel_positions is None:
            raise ValueError("Calibration.to_camera: corr has no pixel_positions")
        return _camera(self, corr.pixel_positions, width, height)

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


def failed_calibration(model: str, n_img: int, n_pix: int, status: str, diagnosis: str) -> Calibration:
    """An unsuccessful calibration: NaN rays and poses, nothing valid."""
    nan_rays = Rays.__new__(Rays)
    nan_rays.origins = np.full((n_pix, 3), np.nan)
    nan_rays.directions = np.full((n_pix, 3), np.nan)
    nan_pose = Pose(np.full((n_img, 3, 3), np.nan), np.full((n_img, 3), np.nan), check=False)
    return Calibration(model, False, status, diagnosis, -1, nan_rays, np.zeros(n_pix, bool), np.zeros(n_pix, np.int64),
                       None, nan_pose, np.zeros(n_img, bool), (), None, None, None, ())


def log(opts: CalibrationOptions, msg: str) -> None:
    """One progress line on stderr when ``opts.progress``."""
    if opts.progress:
        print(f"[raycam calibrate] {msg}", file=sys.stderr, flush=True)
