"""Capture: correspondences between pixels and calibration-object points."""

from .correspondences import (
    FORMAT_NAME,
    FORMAT_VERSION,
    Correspondences,
    ImageCorrespondences,
    load_correspondences,
    save_correspondences,
)

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "Correspondences",
    "ImageCorrespondences",
    "load_correspondences",
    "save_correspondences",
]
