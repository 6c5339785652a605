"""Calibration targets: planar grids, 3D objects made of planes, and flat screens.

A target is a set of planar rectangular patches (the physical surfaces) plus, for sparse
observations, a set of feature points (grid corners) on them, all in the target frame.
Every patch is one-sided: its front faces the viewer along ``-(e1 x e2)``. By convention the
target's viewing axis is its +z axis: a camera looking along the target's +z sees the front
of every patch (as for an OpenCV checkerboard, whose points have z = 0).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from .._validate import check_positive

__all__ = ["Target", "PlanarGrid", "Object3D", "Screen"]

_F = NDArray[np.float64]


def _count(func: str, name: str, v: int, minimum: int = 2) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise ValueError(f"{func}: {name} must be an integer >= {minimum}, got {v!r}")
    return int(v)


class Target:
    """Planar patches and feature points in the target frame.

    Attributes:
        origins, e1, e2: (P,3) patch corner and orthonormal in-plane axes; the patch is
            ``origin + a e1 + b e2`` for 0 <= a <= sizes[:,0], 0 <= b <= sizes[:,1].
        sizes: (P,2) patch extents.
        points: (M,3) feature points (grid corners), ``point_patch`` (M,) their patch.
    """

    def __init__(self, name: str, origins: _F, e1: _F, e2: _F, sizes: _F, points: _F, point_patch: NDArray[np.int64]):
        self.name = name
        self.origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        self.e1 = np.asarray(e1, dtype=np.float64).reshape(-1, 3)
        self.e2 = np.asarray(e2, dtype=np.float64).reshape(-1, 3)
        self.sizes = np.asarray(sizes, dtype=np.float64).reshape(-1, 2)
        self.points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        self.point_patch = np.asarray(point_patch, dtype=np.int64)

    @property
    def normals(self) -> _F:
        """(P,3) unit front normals, pointing to the side the patch is seen from."""
        n = -np.cross(self.e1, self.e2)
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def patch_corners(self) -> _F:
        """(P,4,3) corners of every patch, in order (0,0), (a,0), (a,b), (0,b)."""
        o, a, b = self.origins, self.e1 * self.sizes[:, :1], self.e2 * self.sizes[:, 1:]
        return np.stack([o, o + a, o + a + b, o + b], 1)

    @property
    def center(self) -> _F:
        """(3,) centre of the patches' bounding box."""
        c = self.patch_corners().reshape(-1, 3)
        return 0.5 * (c.min(0) + c.max(0))

    @property
    def radius(self) -> float:
        """Radius of the sphere about ``center`` enclosing all patches."""
        return float(np.linalg.norm(self.patch_corners().reshape(-1, 3) - self.center, axis=1).max())

    def in_plane_axes(self, patch_ids: NDArray[np.int64]) -> tuple[_F, _F]:
        """The e1, e2 axes (N,3) of the given patches."""
        return self.e1[patch_ids], self.e2[patch_ids]

    def __repr__(self) -> str:
        return (f"{type(self).__name__}('{self.name}', {len(self.origins)} plane(s), {len(self.points)} points, "
                f"radius {self.radius:.3g})")


def _grid(nx: int, ny: int, spacing: float, origin: _F, e1: _F, e2: _F, margin: float) -> _F:
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    a = margin + spacing * i.ravel()
    b = margin + spacing * j.ravel()
    return origin + a[:, None] * e1 + b[:, None] * e2


class PlanarGrid(Target):
    """An nx x ny grid of corners at z = 0 (row-major: index j*nx + i at (i, j) * spacing),
    on a board extending one ``spacing`` beyond the corners."""

    def __init__(self, nx: int = 10, ny: int = 8, spacing: float = 0.03):
        nx = _count("PlanarGrid", "nx", nx)
        ny = _count("PlanarGrid", "ny", ny)
        s = check_positive("PlanarGrid", "spacing", spacing)
        self.nx, self.ny, self.spacing = nx, ny, s
        ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        o = np.array([-s, -s, 0.0])
        pts = _grid(nx, ny, s, o, ex, ey, s)
        super().__init__(f"grid {nx}x{ny} @ {s:g}", o, ex, ey, [(nx + 1) * s, (ny + 1) * s], pts,
                         np.zeros(len(pts), dtype=np.int64))


class Screen(Target):
    """A flat screen of width_m x height_m at z = 0, corner at the origin (dense targets: every
    point (x, y, 0) is addressable). Its feature points are an nx x ny grid spanning it."""

    def __init__(self, width_m: float = 0.4, height_m: float = 0.3, nx: int = 2, ny: int = 2):
        w = check_positive("Screen", "width_m", width_m)
        h = check_positive("Screen", "height_m", height_m)
        nx = _count("Screen", "nx", nx)
        ny = _count("Screen", "ny", ny)
        self.width_m, self.height_m = w, h
        i, j = np.meshgrid(np.linspace(0, w, nx), np.linspace(0, h, ny))
        pts = np.stack([i.ravel(), j.ravel(), np.zeros(i.size)], 1)
        super().__init__(f"screen {w:g}x{h:g}", np.zeros(3), [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [w, h], pts,
                         np.zeros(len(pts), dtype=np.int64))


def _rotation_to_z(v: _F) -> _F:
    """A rotation taking unit v to +z (Rodrigues about v x z)."""
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(v, z)
    s, c = np.linalg.norm(axis), float(v @ z)
    if s < 1e-15:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    k = axis / s
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * K + (1 - c) * K @ K


class Object3D(Target):
    """A 3D calibration object: two or three mutually orthogonal grids (an inside corner).

    The planes are the coordinate planes x = 0, y = 0 (and z = 0) of a box corner, each with
    an nx x ny grid starting half a ``spacing`` from the shared edges; the object is rotated
    so that the corner's diagonal (the viewing direction into the corner) is the target +z.
    """

    @classmethod
    def two_planes(cls, nx: int = 8, ny: int = 6, spacing: float = 0.03) -> "Object3D":
        return cls(2, nx, ny, spacing)

    @classmethod
    def three_planes(cls, nx: int = 6, ny: int = 6, spacing: float = 0.03) -> "Object3D":
        return cls(3, nx, ny, spacing)

    def __init__(self, n_planes: int, nx: int, ny: int, spacing: float):
        if n_planes not in (2, 3):
            raise ValueError(f"Object3D: n_planes must be 2 or 3, got {n_planes!r}")
        nx = _count("Object3D", "nx", nx)
        ny = _count("Object3D", "ny", ny)
        s = check_positive("Object3D", "spacing", spacing)
        X, Y, Z = np.eye(3)
        # (e1, e2) with front normal -(e1 x e2) pointing into the positive octant
        axes = [(Z, Y), (X, Z), (Y, X)][:n_planes]
        view = -np.ones(3) if n_planes == 3 else -np.array([1.0, 1.0, 0.0])
        R = _rotation_to_z(view / np.linalg.norm(view))
        size = np.array([(nx - 1) * s + s, (ny - 1) * s + s])
        origins, e1s, e2s, pts, ids = [], [], [], [], []
        for k, (e1, e2) in enumerate(axes):
            e1r, e2r = R @ e1, R @ e2
            g = _grid(nx, ny, s, np.zeros(3), e1r, e2r, s / 2)
            origins.append(np.zeros(3))
            e1s.append(e1r)
            e2s.append(e2r)
            pts.append(g)
            ids.append(np.full(len(g), k))
        super().__init__(f"{n_planes} planes {nx}x{ny} @ {s:g}", np.array(origins), np.array(e1s), np.array(e2s),
                         np.tile(size, (n_planes, 1)), np.concatenate(pts), np.concatenate(ids))
