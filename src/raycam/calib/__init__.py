"""Generic calibration: linear calibration tensors (seed section 3.1), sparse targets."""

from ._common import STATUSES, LinearCalibration, LinearOptions
from .linear import (
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
)

__all__ = [
    "STATUSES",
    "LinearCalibration",
    "LinearOptions",
    "calibrate_central_3d",
    "calibrate_central_planar",
    "calibrate_noncentral_3d",
    "calibrate_noncentral_planar",
]
