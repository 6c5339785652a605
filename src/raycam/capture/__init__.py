"""Capture: correspondences between pixels and calibration-object points."""

from .correspondences import (
    FORMAT_NAME,
    FORMAT_VERSION,
    Correspondences,
    ImageCorrespondences,
    load_correspondences,
    save_correspondences,
)
from .observations import CornerSet, CornerView
from .simulated import correspondences_from_observations

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "CornerSet",
    "CornerView",
    "Correspondences",
    "ImageCorrespondences",
    "correspondences_from_observations",
    "load_correspondences",
    "save_correspondences",
]
