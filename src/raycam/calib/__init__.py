"""Generic calibration: linear calibration tensors (seed section 3.1), sparse targets."""

from ._common import STATUSES, LinearCalibration, LinearOptions
from .axial import calibrate_axial_3d, calibrate_axial_planar, fit_axis
from .sparse import correspondences_from_corners, interpolate_corners
from .linear import (
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_linear,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
)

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
]
