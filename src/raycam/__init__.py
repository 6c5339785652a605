"""raycam: cameras as sets of projection rays.

Every camera (pinhole, fisheye, catadioptric, multi-camera rig, x-slit, pushbroom) is a set of
projection rays, one per pixel. raycam calibrates such cameras generically, tells which class
of the camera hierarchy they belong to, and does pose, motion, triangulation and multi-view
geometry with them. See README.md and docs/.

Conventions (docs/conventions.md): poses ``b_from_a`` with ``x_b = R x_a + t``; Plücker lines
``[d, m]`` with ``m = o x d``; pixels (u, v) with (0, 0) the centre of the top-left pixel.

Subpackages (layers, bottom up): ``geometry``, ``triangulate``; ``models``, ``sim``;
``capture``; ``tensors``, ``classify``; ``calib``, ``pose``, ``sfm``; ``experiments``, ``cli``.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .geometry import Pose, Rays, absolute_orientation, plucker_from_rays  # noqa: E402
from .triangulate import refine_points_angular, triangulate_midpoint  # noqa: E402

# The rest is imported on first use (PEP 562): the classifier and the calibration pull in
# scipy.stats / scipy.optimize, which cost seconds of start-up on a small machine.
_LAZY = {
    "Camera": "models", "GenericCamera": "models", "KannalaBrandt": "models", "KannalaBrandtAxial": "models", "PinholeBrown": "models", "PixelGrid": "models",
    "UnifiedOmni": "models", "load_camera": "models", "SplineCentral": "models", "SplineNoncentral": "models",
    "SplineAxial": "models",
    "Correspondences": "capture", "ImageCorrespondences": "capture", "load_correspondences": "capture",
    "save_correspondences": "capture", "CornerSet": "capture", "CornerView": "capture",
    "load_corners": "io", "save_corners": "io", "load_calibration": "io", "save_calibration": "io",
    "CameraCalibration": "io", "fit_parametric": "models.fit",
    "AbsolutePoseOptions": "pose", "AbsolutePoseResult": "pose", "estimate_absolute_pose": "pose",
    "gp3p": "pose", "gp3p_batch": "pose", "refine_absolute_pose": "pose",
    "RelativePoseOptions": "pose", "RelativePoseResult": "pose", "estimate_relative_pose": "pose",
    "gen_relpose_17pt": "pose", "gen_relpose_minimal": "pose",
    "Calibration": "calib.pipeline", "CalibrationOptions": "calib.pipeline", "calibrate": "calib.pipeline",
    "CornerCalibration": "calib.corners", "CornerOptions": "calib.corners", "calibrate_corners": "calib.corners",
    "NoncentralOptions": "calib.corners_noncentral", "calibrate_rig_corners": "calib.corners_rig",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'raycam' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "__version__",
    "AbsolutePoseOptions",
    "AbsolutePoseResult",
    "Calibration",
    "CalibrationOptions",
    "Camera",
    "CameraCalibration",
    "CornerSet",
    "CornerView",
    "CornerCalibration",
    "CornerOptions",
    "Correspondences",
    "GenericCamera",
    "ImageCorrespondences",
    "KannalaBrandt",
    "KannalaBrandtAxial",
    "PinholeBrown",
    "PixelGrid",
    "Pose",
    "Rays",
    "SplineAxial",
    "SplineCentral",
    "SplineNoncentral",
    "UnifiedOmni",
    "absolute_orientation",
    "calibrate",
    "calibrate_corners",
    "calibrate_rig_corners",
    "NoncentralOptions",
    "estimate_absolute_pose",
    "fit_parametric",
    "gp3p",
    "gp3p_batch",
    "load_calibration",
    "load_camera",
    "load_corners",
    "load_correspondences",
    "plucker_from_rays",
    "refine_absolute_pose",
    "RelativePoseOptions",
    "RelativePoseResult",
    "estimate_relative_pose",
    "gen_relpose_17pt",
    "gen_relpose_minimal",
    "refine_points_angular",
    "save_calibration",
    "save_corners",
    "save_correspondences",
    "triangulate_midpoint",
]
