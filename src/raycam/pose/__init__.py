"""Absolute and relative orientation of generic (ray-based) cameras."""

from .absolute import (
    AbsolutePoseOptions,
    AbsolutePoseResult,
    estimate_absolute_pose,
    gp3p,
    gp3p_batch,
    refine_absolute_pose,
)

__all__ = [
    "AbsolutePoseOptions",
    "AbsolutePoseResult",
    "estimate_absolute_pose",
    "gp3p",
    "gp3p_batch",
    "refine_absolute_pose",
]
