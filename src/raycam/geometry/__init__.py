"""Geometry: poses, Plücker lines, rays, absolute orientation."""

from .lines import (
    closest_points,
    is_on_klein_quadric,
    klein_residual,
    line_distance,
    line_motion_matrix,
    lines_intersect,
    normalize_lines,
    plucker_from_homogeneous_seed,
    plucker_from_points,
    plucker_from_rays,
    plucker_from_seed,
    plucker_matrix,
    plucker_to_seed,
    point_line_distance,
    point_on_line,
    reciprocal_product,
    transform_lines,
)
from .poses import (
    Pose,
    hat,
    matrix_to_quat_wxyz,
    project_to_so3,
    quat_wxyz_to_matrix,
    rotation_angle,
    rotation_defect,
    so3_exp,
    so3_log,
)
from .procrustes import absolute_orientation
from .rays import Rays

__all__ = [name for name in dir() if not name.startswith("_")]
