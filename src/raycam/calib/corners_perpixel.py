"""The per-pixel model as a candidate of the corner route (``calibrate_corners(model="auto")``).

Where every held-out corner is covered by training views of its fold
(:func:`raycam.calib.selection.heldout_uncovered`), the per-pixel central model is calibrated
per fold and scored with the protocol of the other candidates:

1. the fold's training corners are interpolated to the object point seen by every pixel of a
   sample grid (:data:`GRID_STEP_DIVISOR`; :func:`raycam.capture.corner_interpolation.interpolate_corners`,
   the route of docs/real_data.md);
2. the per-pixel calibration (:func:`raycam.calibrate`, ``model="central"``) starts from the
   fold's central fit and its poses (the parametric start, :func:`raycam.calib.starts.parametric`);
3. each held-out view is posed on pixel error with the rays fixed (the pose seeds and
   iterations of the other candidates), its corners' errors kept; a corner outside the
   calibrated region is unprojectable (inf).

The camera is expressed in the frame of the fold's central model (centre at the origin, that
model's axes): :func:`camera_in_model_frame`. :class:`FixedRays` lets the corner bundle
adjustment (:func:`raycam.calib.corner_bundle.adjust`, intrinsics fixed) pose views with it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Rays

__all__ = ["FixedRays", "GRID_STEP_DIVISOR", "MIN_GRID_STEP_PX", "grid_step", "calibrate_fold", "camera_in_model_frame", "fold_correspondences"]

#: the sample grid's step is the larger image side over this (640 px -> 8 px, as the real-data
#: route's step of docs/real_data.md), at least :data:`MIN_GRID_STEP_PX`
GRID_STEP_DIVISOR = 80
#: the smallest step: a 160 x 120 image at step 2 took 48 s per fold (18 views, load 15)
MIN_GRID_STEP_PX = 4


class FixedRays:
    """A calibrated camera with no free parameters, as :func:`raycam.calib.corner_bundle.adjust`
    (``free_intrinsics=False``) and the pose seeds of the corner route need it: ``params`` (empty),
    ``project(points, return_jacobian=True)`` -> (pixels, valid, dpixel_dpoint, (N,2,0)), and
    ``unproject(pixels)`` -> (directions, valid)."""

    params = np.zeros(0)

    def __init__(self, camera):
        self.camera = camera
        self.width, self.height = camera.width, camera.height

    def project(self, points, *, return_jacobian: bool = False):
        # the native grid path only: corners outside the calibrated region are tried at every
        # iteration, and the NumPy retry on them was 92 % of a held-out pose's time
        if not return_jacobian:
            return self.camera.project(points, retry=False)
        p, ok, J = self.camera.project(points, return_jacobian=True, retry=False)
        return p, ok, J, np.zeros((len(p), 2, 0))

    def unproject(self, pixels):
        rays, ok = self.camera.rays(pixels)
        return rays.directions, ok


def grid_step(width: int, height: int) -> int:
    """The sample grid's step (pixels) for a ``width`` x ``height`` image."""
    return max(MIN_GRID_STEP_PX, int(round(max(width, height) / GRID_STEP_DIVISOR)))


def fold_correspondences(pixels: list[NDArray[np.float64]], points: list[NDArray[np.float64]], width: int,
                         height: int, side: str):
    """The per-pixel correspondences of views (their corners ``pixels`` (N_j,2), target
    ``points`` (N_j,3)): the object point seen by every pixel of the sample grid inside a
    lattice cell of the view's corners (a 3D target split into its boards). ``side``: the side
    of planar boards the camera is on (``"+z"``, ``"-z"``), stated in the metadata.

    Raises:
        ValueError: corners that do not form a square lattice on each board.
    """
    from ..capture import Correspondences
    from ..capture.correspondences import ImageCorrespondences
    from ..capture.datasets import TargetView
    from ..capture.real import _interpolate_view, sample_grid

    grid = sample_grid(width, height, grid_step(width, height))
    planar = all(np.abs(X[:, 2]).max(initial=0.0) <= 1e-9 for X in points)
    images = []
    for q, X in zip(pixels, points):
        P, ok = _interpolate_view(TargetView("", q, X, np.arange(len(q))), grid, "poly", planar)
        ids = np.flatnonzero(ok)
        images.append(ImageCorrespondences(ids, P[ids]))
    meta = {"image_size": [int(width), int(height)]}
    if planar:
        meta["board_side"] = side
    return Correspondences(tuple(images), len(grid), planar=planar, pixel_positions=grid, metadata=meta)


def camera_in_model_frame(cal, R_model_from_ref: NDArray[np.float64]):
    """The central per-pixel calibration ``cal`` as a :class:`raycam.models.GenericCamera` in a
    camera frame: centre at the origin, axes ``R_model_from_ref`` from its reference frame."""
    rays = Rays.__new__(Rays)
    rays.directions = cal.rays.directions @ R_model_from_ref.T
    rays.origins = np.where(cal.valid[:, None], 0.0, np.nan)
    return replace(cal, rays=rays, centre=np.zeros(3)).camera


def calibrate_fold(model, R: NDArray[np.float64], t: NDArray[np.float64], pixels, points, width: int, height: int):
    """The per-pixel calibration of training views from their central fit (``model`` and poses
    ``cam_from_target`` R (V,3,3), t (V,3), NaN where not posed), through the parametric start.

    Returns:
        (the calibration, its camera in ``model``'s frame (None on failure), the number of
        calibrated rays).
    """
    from types import SimpleNamespace

    from .calibration import CalibrationOptions
    from .pipeline import calibrate

    centres = np.einsum("jba,jb->ja", R, -t)  # camera centres in the target frames
    side = "+z" if np.nansum(np.sign(centres[:, 2])) > 0 else "-z"
    corr = fold_correspondences(pixels, points, width, height, side)
    start = SimpleNamespace(camera=model, cam_from_target=Pose(R, t, check=False), success=True)
    cal = calibrate(corr, model="central", start=start, options=CalibrationOptions(board_side=side))
    if not cal.success:
        return cal, None, 0
    ref = cal.reference_image
    return cal, camera_in_model_frame(cal, R[ref]), int(cal.valid.sum())
