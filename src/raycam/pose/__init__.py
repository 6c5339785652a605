"""Absolute and relative orientation of generic (ray-based) cameras."""

from .absolute import gp3p, gp3p_batch

__all__ = [
    "gp3p",
    "gp3p_batch",
]
