"""Generic calibration: linear calibration tensors (seed section 3.1), the general incremental
approach (section 3.2), ray-point bundle adjustment (3.3), Table 3 statistics, model selection."""

from ._common import STATUSES, LinearCalibration, LinearOptions
from .axial import calibrate_axial_3d, calibrate_axial_planar, fit_axis
from .bundle import PoseUncertainty, RayPointOptions, RayPointResult, pose_uncertainty, refine_ray_point
from .linear import (
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_linear,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
)
from .pipeline import Calibration, CalibrationOptions, RigStart, calibrate, calibrate_rig
from .report import BundleStatistics, bundle_statistics, format_table3, scene_size
from .selection import (
    ModelSelectionResult,
    SelectionOptions,
    format_model_selection,
    select_camera_model,
    select_camera_model_from,
)
from ..capture.corner_interpolation import correspondences_from_corners, interpolate_corners

__all__ = [
    "STATUSES",
    "LinearCalibration",
    "LinearOptions",
    "calibrate_axial_3d",
    "calibrate_axial_planar",
    "fit_axis",
    "calibrate_central_3d",
    "calibrate_central_planar",
    "calibrate_linear",
    "calibrate_noncentral_3d",
    "calibrate_noncentral_planar",
    "correspondences_from_corners",
    "interpolate_corners",
    "calibrate",
    "calibrate_rig",
    "CalibrationOptions",
    "Calibration",
    "refine_ray_point",
    "RayPointOptions",
    "RayPointResult",
    "pose_uncertainty",
    "PoseUncertainty",
    "RigStart",
    "bundle_statistics",
    "BundleStatistics",
    "format_table3",
    "scene_size",
    "select_camera_model",
    "select_camera_model_from",
    "SelectionOptions",
    "ModelSelectionResult",
    "format_model_selection",
]
