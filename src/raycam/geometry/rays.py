"""Rays: origins and unit directions, the raw material of every camera in raycam."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, unit_vectors
from .lines import plucker_from_rays
from .poses import Pose

__all__ = ["Rays"]


class Rays:
    """N rays ``origins + lambda * directions`` (lambda >= 0 for half-rays), in one frame.

    Args:
        origins: (N,3) points on the rays.
        directions: (N,3) non-zero directions; normalised to unit length on construction.

    Raises:
        ValueError: shapes differ, a value is NaN/inf (the first bad row is named), or a
            direction is zero.
    """

    __slots__ = ("origins", "directions")

    def __init__(self, origins: ArrayLike, directions: ArrayLike):
        o = as_float_array("Rays", "origins", origins, [(None, 3), (3,)])
        d = as_float_array("Rays", "directions", directions, [(None, 3), (3,)])
        o, d = np.atleast_2d(o), np.atleast_2d(d)
        if o.shape != d.shape:
            if o.shape[0] == 1:
                o = np.broadcast_to(o, d.shape).copy()
            else:
                raise ValueError(f"Rays: origins {o.shape} and directions {d.shape} must have the same shape")
        self.origins = o
        self.directions = unit_vectors("Rays", "directions", d)

    @classmethod
    def masked(cls, origins: NDArray[np.float64], directions: NDArray[np.float64], valid: NDArray[np.bool_]) -> "Rays":
        """Rays with NaN rows where not ``valid`` (a camera's ``rays(pixels)`` result; the
        constructor rejects NaN). The valid directions are normalised; nothing is checked.

        Args:
            origins, directions: (N,3); directions non-zero where ``valid``.
            valid: (N,) bool.
        """
        keep = np.asarray(valid, dtype=bool)[:, None]
        d = np.where(keep, directions, np.nan)
        out = cls.__new__(cls)
        out.origins = np.ascontiguousarray(np.where(keep, origins, np.nan), dtype=np.float64)
        out.directions = np.ascontiguousarray(d / np.where(keep, np.linalg.norm(d, axis=1, keepdims=True), 1.0),
                                              dtype=np.float64)
        return out

    def __len__(self) -> int:
        return self.origins.shape[0]

    def __getitem__(self, idx: Any) -> "Rays":
        out = Rays.__new__(Rays)
        out.origins = np.atleast_2d(self.origins[idx])
        out.directions = np.atleast_2d(self.directions[idx])
        return out

    def plucker(self) -> NDArray[np.float64]:
        """(N,6) lines ``[d, o x d]``."""
        return plucker_from_rays(self.origins, self.directions)

    def points_at(self, lam: ArrayLike) -> NDArray[np.float64]:
        """Points ``o + lam * d`` for lam (N,) or a scalar."""
        lam = np.asarray(lam, dtype=np.float64)
        return self.origins + lam[..., None] * self.directions if lam.ndim else self.origins + lam * self.directions

    def transform(self, b_from_a: Pose) -> "Rays":
        """Express the rays (given in frame a) in frame b."""
        out = Rays.__new__(Rays)
        out.origins = b_from_a.apply(self.origins)
        out.directions = b_from_a.apply_rotation(self.directions)
        return out

    def closest_lambda(self, points: ArrayLike) -> NDArray[np.float64]:
        """Parameter of the foot of each point (N,3) on its ray."""
        X = as_float_array("Rays.closest_lambda", "points", points, (len(self), 3))
        return np.einsum("ij,ij->i", X - self.origins, self.directions)

    def distance_to_points(self, points: ArrayLike) -> NDArray[np.float64]:
        """Distance of each point (N,3) to its (full) line."""
        X = as_float_array("Rays.distance_to_points", "points", points, (len(self), 3))
        v = X - self.origins
        return np.linalg.norm(np.cross(v, self.directions), axis=1)

    @staticmethod
    def concatenate(items: "list[Rays]") -> "Rays":
        out = Rays.__new__(Rays)
        out.origins = np.concatenate([r.origins for r in items])
        out.directions = np.concatenate([r.directions for r in items])
        return out

    def __repr__(self) -> str:
        return f"Rays(n={len(self)})"
