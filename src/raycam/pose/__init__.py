"""Absolute and relative orientation of generic (ray-based) cameras."""

from .absolute import (
    AbsolutePoseOptions,
    AbsolutePoseResult,
    estimate_absolute_pose,
    gp3p,
    gp3p_batch,
    refine_absolute_pose,
)
from .relative import (
    DEGENERACIES,
    RelativePoseOptions,
    RelativePoseResult,
    estimate_relative_pose,
    gec_residuals,
    gen_relpose_17pt,
    gen_relpose_17pt_batch,
    gen_relpose_minimal,
    relpose_5pt,
)
from .relative_noise import ray_covariances, ray_covariances_from_jacobians

__all__ = [
    "DEGENERACIES",
    "RelativePoseOptions",
    "RelativePoseResult",
    "estimate_relative_pose",
    "gec_residuals",
    "gen_relpose_17pt",
    "gen_relpose_17pt_batch",
    "gen_relpose_minimal",
    "relpose_5pt",
    "ray_covariances",
    "ray_covariances_from_jacobians",
    "AbsolutePoseOptions",
    "AbsolutePoseResult",
    "estimate_absolute_pose",
    "gp3p",
    "gp3p_batch",
    "refine_absolute_pose",
]
