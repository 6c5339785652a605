"""raycam: cameras as sets of projection rays.

Every camera (pinhole, fisheye, catadioptric, multi-camera rig, x-slit, pushbroom) is a set of
projection rays, one per pixel. raycam calibrates such cameras generically, tells which class
of the camera hierarchy they belong to, and does pose, motion, triangulation and multi-view
geometry with them. See README.md and docs/.

Conventions (DESIGN.md): poses ``b_from_a`` with ``x_b = R x_a + t``; Plücker lines ``[d, m]``
with ``m = o x d``; pixels (u, v) with (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

__version__ = "0.1.0"

from .geometry import Pose, Rays, absolute_orientation, plucker_from_rays  # noqa: E402
from .triangulate import refine_points_angular, triangulate_midpoint  # noqa: E402

__all__ = [
    "__version__",
    "Pose",
    "Rays",
    "absolute_orientation",
    "plucker_from_rays",
    "refine_points_angular",
    "triangulate_midpoint",
]
