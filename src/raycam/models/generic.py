"""The generic camera: one calibrated projection ray per sample pixel, interpolated between.

A :class:`GenericCamera` is the seed paper's generic imaging model. It stores rays for a set of
sample pixels, either a regular grid (every pixel, or every ``step``-th) or scattered pixels,
with a mask of the samples that are calibrated. Its ``kind`` fixes the representation, so the
kind's constraint holds by construction:

- ``central``: one centre ``c`` (3,) and a unit direction per sample;
- ``axial``: an axis (point ``a0``, unit direction ``a``) and per sample the position ``s`` of
  the ray's intersection ``a0 + s a`` with the axis plus its unit direction;
- ``noncentral``: per sample a free line, stored as the foot of the perpendicular from the
  frame origin (``q . d = 0``) and a unit direction.

Interpolation (``rays`` at sub-pixel positions). Directions enter as the homogeneous vectors
``h_i = d_i / max(d_i . r, 0.1)`` with the reference direction ``r`` (default +z, the optical
axis): for ``d . r >= 0.1`` this is the point where the ray crosses the plane at unit distance
along ``r``, which a pinhole maps affinely from pixels, so bilinear interpolation of ``h`` is
exact for a pinhole whose axis is ``r``; beyond 84 degrees from ``r`` the scale is frozen, which
keeps the scheme continuous for fields of view past 180 degrees. The interpolated direction
is ``h / |h|``. Axial cameras interpolate ``s`` (so the ray meets the axis exactly) and ``h``;
non-central cameras interpolate ``h`` and the point ``x_i = q_i - (q_i . r) h_i`` where the line
crosses the plane through the origin normal to ``r`` (again affine in pixels for a pinhole, so
exact). On a grid the interpolation is bilinear and needs the corners of its cell that carry
weight calibrated (four inside a cell, two on an edge, one on a node); scattered samples use a thin-plate-spline RBF with a linear term (exact for fields
that are affine in pixels) inside the convex hull of the calibrated samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import as_float_array, check_choice, check_positive, fmt_shape
from ..geometry.rays import Rays
from ._checks import finite_number, positive_int

__all__ = ["GenericCamera", "PixelGrid", "KINDS"]

KINDS = ("central", "axial", "noncentral")
_MIN_COS = 0.1  # below this d . r the homogeneous scale is frozen (see the module docstring)
_ON_GRID_TOL = 1e-9  # in grid steps: how close a pixel must be to a node of a 1-sample axis
_GN_ITERS = 50
_MAX_CANDIDATES = 1024  # rays tried (a strided subset) to start the non-central projection
_N_STARTS = 4  # project restarts from the next-best start where refinement fails
_RBF_GLOBAL_MAX = 1000  # up to this many scattered samples the RBF is global, else local
_RBF_NEIGHBORS = 64
_FD_STEP_PX = 1e-3  # central differences for the derivatives of the scattered interpolant
_TABLE_MAX_BINS = 256  # bins per cube face of the native projection's start table
_TABLE_DILATE = 4  # passes that fill empty bins from their neighbours
_FAR = 1e100  # points farther (max |coordinate|) are projected by the native path only


@dataclass(frozen=True)
class PixelGrid:
    """Regular sample grid: sample (i, j) sits at pixel ``(u0 + i step, v0 + j step)``.

    Args:
        u0, v0: pixel of sample (0, 0).
        step: spacing in pixels, > 0.
        nu, nv: number of samples along u (columns) and v (rows), >= 1.
    """

    u0: float
    v0: float
    step: float
    nu: int
    nv: int

    def __post_init__(self) -> None:
        for nm in ("u0", "v0"):
            object.__setattr__(self, nm, finite_number("PixelGrid", nm, getattr(self, nm)))
        object.__setattr__(self, "step", check_positive("PixelGrid", "step", self.step))
        for nm in ("nu", "nv"):
            object.__setattr__(self, nm, positive_int("PixelGrid", nm, getattr(self, nm)))

    @property
    def shape(self) -> tuple[int, int]:
        """(nv, nu), the shape of per-sample image arrays."""
        return (self.nv, self.nu)

    def pixels(self) -> NDArray[np.float64]:
        """(nv, nu, 2) pixel (u, v) of every sample."""
        u = self.u0 + self.step * np.arange(self.nu)
        v = self.v0 + self.step * np.arange(self.nv)
        uu, vv = np.meshgrid(u, v)
        return np.stack([uu, vv], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "dense", "u0": self.u0, "v0": self.v0, "step": self.step, "nu": self.nu, "nv": self.nv}


def _unit(func: str, name: str, v: ArrayLike) -> NDArray[np.float64]:
    a = as_float_array(func, name, v, (3,))
    n = np.linalg.norm(a)
    if n == 0:
        raise ValueError(f"{func}: {name} must be non-zero")
    return a / n


def _nan_rays(origins: NDArray, directions: NDArray) -> Rays:
    """Rays that may hold NaN rows (invalid samples), bypassing the finite check."""
    r = Rays.__new__(Rays)
    r.origins, r.directions = origins, directions
    return r


class GenericCamera:
    """Calibrated projection rays of a camera, with interpolation and projection.

    Build one with :meth:`central`, :meth:`axial`, :meth:`noncentral` or :meth:`from_rays`
    (and read one with :meth:`load`); the attributes are read-only by convention.

    Attributes:
        kind: ``"central"``, ``"axial"`` or ``"noncentral"``.
        width, height: image size in pixels.
        grid: the :class:`PixelGrid`, or None for scattered samples.
        sample_pixels: (M,2) pixels of scattered samples, or None on a grid.
        mask: (nv,nu) on a grid, (M,) scattered: True where the sample is calibrated.
        directions: (nv,nu,3) or (M,3) unit directions, NaN where not calibrated.
        center: (3,) for central cameras, else None.
        axis_point, axis_direction: (3,) for axial cameras (unit direction), else None.
        axis_position: (nv,nu) or (M,) for axial cameras: the ray meets the axis at
            ``axis_point + axis_position * axis_direction``.
        points: (nv,nu,3) or (M,3) for non-central cameras: the foot of the perpendicular
            from the frame origin on each line.
        ref_direction: (3,) unit reference direction of the interpolation (module docstring).
        metadata: free JSON-serialisable dict, saved with the camera.
    """

    def __init__(self, kind: str, *, width: int, height: int, directions: ArrayLike,
                 grid: PixelGrid | None = None, pixels: ArrayLike | None = None,
                 mask: ArrayLike | None = None, center: ArrayLike | None = None,
                 axis_point: ArrayLike | None = None, axis_direction: ArrayLike | None = None,
                 axis_position: ArrayLike | None = None, points: ArrayLike | None = None,
                 ref_direction: ArrayLike = (0.0, 0.0, 1.0), metadata: dict | None = None):
        func = f"GenericCamera.{kind}" if kind in KINDS else "GenericCamera"
        self.kind = check_choice("GenericCamera", "kind", kind, KINDS)
        self.width, self.height = positive_int(func, "width", width), positive_int(func, "height", height)
        if grid is not None and pixels is not None:
            raise ValueError(f"{func}: give either grid or pixels (scattered samples), not both")
        if grid is not None and not isinstance(grid, PixelGrid):
            raise TypeError(f"{func}: grid must be a PixelGrid, got {type(grid).__name__}")
        D = as_float_array(func, "directions", directions, finite=False)
        if pixels is not None:
            self.sample_pixels = as_float_array(func, "pixels", pixels, (None, 2))
            shape: tuple[int, ...] = (len(self.sample_pixels),)
            self.grid = None
        else:
            if D.ndim != 3 or D.shape[-1] != 3:
                raise ValueError(f"{func}: directions must have shape (nv,nu,3) on a grid, got {fmt_shape(D.shape)}")
            self.grid = grid if grid is not None else PixelGrid(0.0, 0.0, 1.0, D.shape[1], D.shape[0])
            self.sample_pixels = None
            shape = self.grid.shape
        if D.shape != shape + (3,):
            raise ValueError(f"{func}: directions must have shape {fmt_shape(shape + (3,))}, got {fmt_shape(D.shape)}")
        if mask is None:
            m = np.isfinite(D).all(axis=-1)
        else:
            m = np.asarray(mask)
            if m.dtype != bool:
                raise TypeError(f"{func}: mask must be a bool array, got dtype {m.dtype}")
            if m.shape != shape:
                raise ValueError(f"{func}: mask must have shape {fmt_shape(shape)}, got {fmt_shape(m.shape)}")
            m = m.copy()
        self.mask = m
        if not m.any():
            raise ValueError(f"{func}: no sample is calibrated (mask is all False)")
        self.ref_direction = _unit(func, "ref_direction", ref_direction)
        self.metadata = dict(metadata) if metadata is not None else {}

        def per_sample(name: str, value: ArrayLike, tail: tuple[int, ...]) -> NDArray[np.float64]:
            a = np.array(as_float_array(func, name, value, shape + tail, finite=False))
            bad = ~np.isfinite(a[m]).reshape(int(m.sum()), -1).all(axis=1)
            if bad.any():
                idx = np.argwhere(m)[np.argmax(bad)]
                raise ValueError(f"{func}: {name} must be finite where mask is True, got NaN or inf at sample {tuple(int(i) for i in idx)}")
            a[~m] = np.nan
            return a

        D = per_sample("directions", D, (3,))
        n = np.linalg.norm(D, axis=-1)
        if np.any(n[m] == 0):
            raise ValueError(f"{func}: directions must be non-zero where mask is True")
        self.directions = D / n[..., None]
        self.center = self.axis_point = self.axis_direction = self.axis_position = self.points = None
        if self.kind == "central":
            if center is None:
                raise ValueError(f"{func}: center is required")
            self.center = as_float_array(func, "center", center, (3,)).copy()
        elif self.kind == "axial":
            if axis_point is None or axis_direction is None or axis_position is None:
                raise ValueError(f"{func}: axis_point, axis_direction and axis_position are required")
            self.axis_point = as_float_array(func, "axis_point", axis_point, (3,)).copy()
            self.axis_direction = _unit(func, "axis_direction", axis_direction)
            self.axis_position = per_sample("axis_position", axis_position, ())
        else:
            if points is None:
                raise ValueError(f"{func}: points is required")
            q = per_sample("points", points, (3,))
            self.points = q - np.sum(q * self.directions, axis=-1, keepdims=True) * self.directions
        self._build_interpolant()

    # ------------------------------------------------------------ constructors

    @classmethod
    def central(cls, center: ArrayLike, directions: ArrayLike, *, width: int, height: int,
                grid: PixelGrid | None = None, pixels: ArrayLike | None = None,
                mask: ArrayLike | None = None, ref_direction: ArrayLike = (0.0, 0.0, 1.0),
                metadata: dict | None = None) -> "GenericCamera":
        """A central camera: all rays start at ``center``.

        Args:
            center: (3,) the projection centre, camera frame.
            directions: (nv,nu,3) on a grid or (M,3) with ``pixels``; normalised on input;
                entries where ``mask`` is False are ignored (stored as NaN).
            width, height: image size in pixels.
            grid: the sample grid; default every pixel from (0,0) with nu, nv from the shape.
            pixels: (M,2) scattered sample pixels instead of a grid.
            mask: (nv,nu) or (M,) bool, True where calibrated; default where directions are
                finite.
            ref_direction: (3,) reference of the interpolation, default the optical axis +z.
            metadata: free JSON-serialisable dict.
        """
        return cls("central", width=width, height=height, directions=directions, grid=grid,
                   pixels=pixels, mask=mask, center=center, ref_direction=ref_direction, metadata=metadata)

    @classmethod
    def axial(cls, axis_point: ArrayLike, axis_direction: ArrayLike, axis_position: ArrayLike,
              directions: ArrayLike, *, width: int, height: int, grid: PixelGrid | None = None,
              pixels: ArrayLike | None = None, mask: ArrayLike | None = None,
              ref_direction: ArrayLike = (0.0, 0.0, 1.0), metadata: dict | None = None) -> "GenericCamera":
        """An axial camera: every ray meets the axis ``axis_point + s axis_direction``.

        Args:
            axis_point, axis_direction: (3,) the axis (direction normalised on input).
            axis_position: (nv,nu) or (M,) the parameter s where each ray meets the axis.
            directions: (nv,nu,3) or (M,3) ray directions.
            Other arguments as :meth:`central`.
        """
        return cls("axial", width=width, height=height, directions=directions, grid=grid, pixels=pixels,
                   mask=mask, axis_point=axis_point, axis_direction=axis_direction,
                   axis_position=axis_position, ref_direction=ref_direction, metadata=metadata)

    @classmethod
    def noncentral(cls, points: ArrayLike, directions: ArrayLike, *, width: int, height: int,
                   grid: PixelGrid | None = None, pixels: ArrayLike | None = None,
                   mask: ArrayLike | None = None, ref_direction: ArrayLike = (0.0, 0.0, 1.0),
                   metadata: dict | None = None) -> "GenericCamera":
        """A non-central camera: a free line per sample.

        Args:
            points: (nv,nu,3) or (M,3) any point on each line (stored as the foot of the
                perpendicular from the origin).
            directions: (nv,nu,3) or (M,3) line directions.
            Other arguments as :meth:`central`.
        """
        return cls("noncentral", width=width, height=height, directions=directions, grid=grid,
                   pixels=pixels, mask=mask, points=points, ref_direction=ref_direction, metadata=metadata)

    @classmethod
    def from_rays(cls, pixels: ArrayLike, rays: Rays, *, kind: str, width: int, height: int,
                  grid: PixelGrid | None = None, center: ArrayLike | None = None,
                  axis: tuple[ArrayLike, ArrayLike] | None = None, max_offset: float = 1e-6,
                  ref_direction: ArrayLike = (0.0, 0.0, 1.0), metadata: dict | None = None) -> "GenericCamera":
        """Build a camera of the given kind from pixel -> ray samples.

        The rays are put into the kind's representation; a ray farther than ``max_offset``
        from the kind's constraint (the centre, the axis) is a ValueError, not silently moved.

        Args:
            pixels: (N,2) sample pixels. With ``grid`` they must be grid nodes (each at most
                once); samples absent are uncalibrated. Without ``grid`` they are scattered.
            rays: N rays in the camera frame; rows holding NaN (invalid rays, as devices
                return them) are left uncalibrated.
            kind: ``"central"``, ``"axial"`` or ``"noncentral"``.
            width, height: image size in pixels.
            grid: the sample grid, or None for scattered samples.
            center: (3,) for ``central``; default the least-squares point closest to all rays.
            axis: (point (3,), direction (3,)) for ``axial``, required (fitting an axis is
                :mod:`raycam.classify`'s job).
            max_offset: largest allowed distance of a ray from the centre or axis, scene units.
            ref_direction, metadata: as :meth:`central`.
        """
        func = "GenericCamera.from_rays"
        kind = check_choice(func, "kind", kind, KINDS)
        if not isinstance(rays, Rays):
            raise TypeError(f"{func}: rays must be Rays, got {type(rays).__name__}")
        q = as_float_array(func, "pixels", pixels, (None, 2))
        if len(q) != len(rays):
            raise ValueError(f"{func}: pixels and rays must have the same length, got {len(q)} and {len(rays)}")
        max_offset = check_positive(func, "max_offset", max_offset, allow_zero=True)
        o, d = rays.origins, rays.directions
        ok = np.isfinite(o).all(axis=1) & np.isfinite(d).all(axis=1)
        if not ok.any():
            raise ValueError(f"{func}: rays holds no finite ray")
        o, d, q = o[ok], d[ok], q[ok]
        extra: dict[str, Any] = {}
        if kind == "central":
            c = _closest_point(o, d) if center is None else as_float_array(func, "center", center, (3,))
            off = np.linalg.norm(np.cross(c - o, d), axis=1)
            _check_offset(func, "the centre", off, max_offset, np.flatnonzero(ok))
            extra["center"] = c
        elif kind == "axial":
            if axis is None:
                raise ValueError(f"{func}: axis=(point, direction) is required for kind 'axial'")
            a0 = as_float_array(func, "axis[0]", axis[0], (3,))
            a = _unit(func, "axis[1]", axis[1])
            b = d @ a
            par = 1 - b * b < 1e-12
            if par.any():
                raise ValueError(f"{func}: ray at row {int(np.flatnonzero(ok)[np.argmax(par)])} is parallel to the axis")
            w = a0 - o
            wd, wa = np.sum(w * d, axis=1), w @ a
            s = (b * wd - wa) / (1 - b * b)
            t = (wd - b * wa) / (1 - b * b)
            off = np.linalg.norm(a0 + s[:, None] * a - (o + t[:, None] * d), axis=1)
            _check_offset(func, "the axis", off, max_offset, np.flatnonzero(ok))
            extra.update(axis_point=a0, axis_direction=a)
        per = {"directions": d}
        if kind == "axial":
            per["axis_position"] = s
        if kind == "noncentral":
            per["points"] = o
        if grid is None:
            return cls(kind, width=width, height=height, pixels=q, ref_direction=ref_direction,
                       metadata=metadata, **per, **extra)
        if not isinstance(grid, PixelGrid):
            raise TypeError(f"{func}: grid must be a PixelGrid, got {type(grid).__name__}")
        fi, fj = (q[:, 0] - grid.u0) / grid.step, (q[:, 1] - grid.v0) / grid.step
        i, j = np.rint(fi).astype(np.int64), np.rint(fj).astype(np.int64)
        off_grid = (np.abs(fi - i) > _ON_GRID_TOL) | (np.abs(fj - j) > _ON_GRID_TOL)
        off_grid |= (i < 0) | (i >= grid.nu) | (j < 0) | (j >= grid.nv)
        if off_grid.any():
            r = int(np.flatnonzero(ok)[np.argmax(off_grid)])
            raise ValueError(f"{func}: pixels row {r} is not a node of the grid")
        flat = j * grid.nu + i
        if len(np.unique(flat)) != len(flat):
            raise ValueError(f"{func}: pixels holds a grid node more than once")
        mask = np.zeros(grid.shape, dtype=bool)
        mask.flat[flat] = True
        dense = {}
        for nm, v in per.items():
            a = np.full(grid.shape + v.shape[1:], np.nan)
            a.reshape((-1,) + v.shape[1:])[flat] = v
            dense[nm] = a
        return cls(kind, width=width, height=height, grid=grid, mask=mask, ref_direction=ref_direction,
                   metadata=metadata, **dense, **extra)

    # ------------------------------------------------------------ interpolation

    def _flat(self, a: NDArray) -> NDArray:
        return a.reshape((-1,) + a.shape[self.mask.ndim:])

    def _build_interpolant(self) -> None:
        """Per-sample fields F (M,k) that are interpolated: h (3) then the kind's point part."""
        d = self._flat(self.directions)
        r = self.ref_direction
        h = d / np.maximum(d @ r, _MIN_COS)[:, None]
        parts = [h]
        if self.kind == "axial":
            parts.append(self._flat(self.axis_position)[:, None])
        elif self.kind == "noncentral":
            q = self._flat(self.points)
            parts.append(q - (q @ r)[:, None] * h)
        self._m = self.mask.reshape(-1)
        self._F = np.concatenate(parts, axis=1)
        self._F[~self._m] = 0.0  # uncalibrated corners only ever enter with weight 0
        self._kdtree = None
        self._rbf = None
        self._table = None
        if self.grid is None:
            from scipy.interpolate import RBFInterpolator
            from scipy.spatial import Delaunay

            pts = self.sample_pixels[self._m]
            if len(pts) < 3:
                raise ValueError("GenericCamera: scattered samples need at least 3 calibrated pixels")
            try:
                self._hull = Delaunay(pts)
            except Exception as exc:  # collinear samples (QhullError)
                raise ValueError(f"GenericCamera: scattered sample pixels must span an area ({exc.__class__.__name__}); "
                                 "use a grid for one-dimensional cameras") from None
            nb = None if len(pts) <= _RBF_GLOBAL_MAX else _RBF_NEIGHBORS
            self._rbf = RBFInterpolator(pts, self._F[self._m], kernel="thin_plate_spline", degree=1, neighbors=nb)

    def _interp(self, p: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """Fields F (N,k) at pixels p (N,2), their derivatives dF/du, dF/dv (N,k), valid (N,)."""
        if self.grid is None:
            valid = self._hull.find_simplex(p) >= 0
            F = np.full((len(p), self._F.shape[1]), np.nan)
            dFu, dFv = F.copy(), F.copy()
            if valid.any():
                pv = p[valid]
                h = _FD_STEP_PX
                e = np.array([[0, 0], [h, 0], [-h, 0], [0, h], [0, -h]])
                vals = self._rbf((pv[None] + e[:, None]).reshape(-1, 2)).reshape(5, len(pv), -1)
                F[valid] = vals[0]
                dFu[valid] = (vals[1] - vals[2]) / (2 * h)
                dFv[valid] = (vals[3] - vals[4]) / (2 * h)
            return F, dFu, dFv, valid
        g = self.grid
        fi, fj = (p[:, 0] - g.u0) / g.step, (p[:, 1] - g.v0) / g.step
        valid = np.ones(len(p), dtype=bool)
        corner, frac = [], []
        for f, n in ((fi, g.nu), (fj, g.nv)):
            if n == 1:
                valid &= np.abs(f) <= _ON_GRID_TOL
                i0 = np.zeros(len(p), dtype=np.int64)
                i1, a = i0, np.zeros(len(p))
            else:
                valid &= (f >= 0) & (f <= n - 1)
                i0 = np.clip(np.floor(np.nan_to_num(f)), 0, n - 2).astype(np.int64)
                i1, a = i0 + 1, f - i0
            corner.append((i0, i1))
            frac.append(a)
        (i0, i1), (j0, j1) = corner
        a, b = frac

        def corners(i0, i1, j0, j1):
            return np.stack([j0 * g.nu + i0, j0 * g.nu + i1, j1 * g.nu + i0, j1 * g.nu + i1], axis=1)

        idx = corners(i0, i1, j0, j1)
        # on a node or an edge, take the neighbouring cell if it is fully calibrated and this
        # one is not, so derivatives (used by project) come from a calibrated cell
        for su, sv in ((1, 0), (0, 1), (1, 1)):
            move = ~self._m[idx].all(axis=1) & (i0 >= su) & (j0 >= sv)
            move &= ((a == 0) | (su == 0)) & ((b == 0) | (sv == 0))
            if g.nu == 1 and su or g.nv == 1 and sv or not move.any():
                continue
            ni0, nj0 = i0 - su, j0 - sv
            nidx = corners(ni0, ni0 + 1 if g.nu > 1 else ni0, nj0, nj0 + 1 if g.nv > 1 else nj0)
            move &= self._m[nidx].all(axis=1)
            i0, j0 = np.where(move, ni0, i0), np.where(move, nj0, j0)
            i1, j1 = np.minimum(i0 + 1, g.nu - 1), np.minimum(j0 + 1, g.nv - 1)
            a, b = np.where(move & (su == 1), 1.0, a), np.where(move & (sv == 1), 1.0, b)
            idx = corners(i0, i1, j0, j1)
        w = np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], axis=1)
        valid &= (self._m[idx] | (w == 0)).all(axis=1)  # closed region: edges of a cell count
        wu = np.stack([-(1 - b), 1 - b, -b, b], axis=1) / g.step
        wv = np.stack([-(1 - a), -a, 1 - a, a], axis=1) / g.step
        Fc = self._F[idx]  # (N,4,k)
        F = np.einsum("nc,nck->nk", w, Fc)
        dFu = np.einsum("nc,nck->nk", wu, Fc)
        dFv = np.einsum("nc,nck->nk", wv, Fc)
        for arr in (F, dFu, dFv):
            arr[~valid] = np.nan
        return F, dFu, dFv, valid

    def _lines(self, p: NDArray):
        """Interpolated lines at pixels p: point x, unit direction d, their pixel derivatives
        (N,3,2) each, and valid (N,)."""
        F, dFu, dFv, valid = self._interp(p)
        dF = np.stack([dFu, dFv], axis=-1)  # (N,k,2)
        h = F[:, :3]
        nh = np.linalg.norm(h, axis=1)
        d = h / nh[:, None]
        P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        dd = P @ dF[:, :3] / nh[:, None, None]
        if self.kind == "central":
            x = np.broadcast_to(self.center, (len(p), 3)).copy()
            dx = np.zeros((len(p), 3, 2))
        elif self.kind == "axial":
            x = self.axis_point + F[:, 3:4] * self.axis_direction
            dx = self.axis_direction[None, :, None] * dF[:, 3:4, :]
        else:
            x, dx = F[:, 3:6], dF[:, 3:6]
        x[~valid] = np.nan
        return x, d, dx, dd, valid

    def rays(self, pixels: ArrayLike) -> tuple[Rays, NDArray[np.bool_]]:
        """Interpolated rays at sub-pixel positions.

        Args:
            pixels: (N,2) or (2,) pixels (u, v), (0,0) the centre of the top-left pixel.

        Returns:
            rays: N rays in the camera frame, unit directions. Origins: the centre (central),
                the point on the axis (axial), the foot of the perpendicular from the frame
                origin (non-central). NaN rows where not ``valid``.
            valid: (N,) bool (a scalar for a (2,) input): inside the calibrated region (on a
                grid, the corners of the cell that carry weight are calibrated: inside a
                cell all four, on an edge its two ends, on a node the node; scattered,
                inside the convex hull of the calibrated samples).
        """
        q = as_float_array("GenericCamera.rays", "pixels", pixels, [(None, 2), (2,)])
        p = np.ascontiguousarray(np.atleast_2d(q))
        if self.grid is None:
            x, d, valid = self._rays_numpy(p)
        else:
            x, d = np.empty((len(p), 3)), np.empty((len(p), 3))
            valid = np.empty(len(p), dtype=bool)
            _core.generic_grid_rays(*self._native_grid(), p, x, d, valid)
        return _nan_rays(x, d), (valid[0] if q.ndim == 1 else valid)

    def _rays_numpy(self, p: NDArray):
        """NumPy reference of the ray lookup (and the path of scattered samples)."""
        x, d, _, _, valid = self._lines(p)
        if self.kind == "noncentral":
            x = x - np.sum(x * d, axis=1, keepdims=True) * d
        return x, d, valid

    # ------------------------------------------------------------ native (grid) path

    def _native_grid(self) -> tuple:
        """The arguments describing the grid camera to raycam._core (generic_camera.h)."""
        g = self.grid
        kind = KINDS.index(self.kind)
        if self.kind == "central":
            point, axis = self.center, np.array([0.0, 0.0, 1.0])
        elif self.kind == "axial":
            point, axis = self.axis_point, self.axis_direction
        else:
            point, axis = np.zeros(3), np.array([0.0, 0.0, 1.0])
        return (np.ascontiguousarray(self._F), np.ascontiguousarray(self._m), float(g.u0), float(g.v0),
                float(g.step), int(g.nu), int(g.nv), kind, np.ascontiguousarray(point, dtype=np.float64),
                np.ascontiguousarray(axis, dtype=np.float64))

    def _start_table(self) -> tuple[NDArray[np.int64], int, NDArray[np.float64]]:
        """Cube map of calibrated sample directions (6, n, n) -> sample index (or -1), its n and
        the point the directions are taken from (the centre, else the point closest to all
        calibrated lines): the native projection's start."""
        if self._table is not None:
            return self._table
        cal = np.flatnonzero(self._m)
        d = self._flat(self.directions)[cal]
        if self.kind == "central":
            c = self.center
        else:
            o = (self.axis_point + self._flat(self.axis_position)[cal, None] * self.axis_direction
                 if self.kind == "axial" else self._flat(self.points)[cal])
            P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
            A, b = P.sum(axis=0), np.einsum("nij,nj->i", P, o)
            c = np.linalg.solve(A, b) if np.linalg.cond(A) < 1e12 else o.mean(axis=0)
        n = int(np.clip(np.sqrt(len(cal)) / 2, 4, _TABLE_MAX_BINS))
        a = np.abs(d)
        ax = np.argmax(a, axis=1)  # ties as the C++ lookup: x before y before z
        ma = a[np.arange(len(d)), ax]
        face = 2 * ax + (d[np.arange(len(d)), ax] < 0)
        p = d[np.arange(len(d)), (ax + 1) % 3] / ma
        q = d[np.arange(len(d)), (ax + 2) % 3] / ma
        bp = np.clip(np.floor((p + 1) * 0.5 * n), 0, n - 1).astype(np.int64)
        bq = np.clip(np.floor((q + 1) * 0.5 * n), 0, n - 1).astype(np.int64)
        table = np.full((6, n, n), -1, dtype=np.int64)
        table[face, bp, bq] = cal
        for _ in range(_TABLE_DILATE):  # empty bins take a neighbour's sample (same face)
            empty = table < 0
            if not empty.any():
                break
            grown = table.copy()
            for axis, sh in ((1, 1), (1, -1), (2, 1), (2, -1)):
                nb = np.roll(table, sh, axis=axis)
                edge = [slice(None)] * 3
                edge[axis] = 0 if sh == 1 else -1
                nb[tuple(edge)] = -1  # no wrap-around
                grown = np.where((grown < 0) & (nb >= 0), nb, grown)
            table = grown
        self._table = (table.reshape(-1), n, np.asarray(c, dtype=np.float64).copy())
        return self._table

    # ------------------------------------------------------------ projection

    def _start_pixels(self, X: NDArray, k: int) -> NDArray:
        """(N,k,2) calibrated sample pixels to start the projection from, best first."""
        sp = self.sample_pixels if self.grid is None else self.grid.pixels().reshape(-1, 2)
        cal = np.flatnonzero(self._m)
        k = min(k, len(cal))
        d = self._flat(self.directions)
        if self.kind == "central":
            if self._kdtree is None:
                from scipy.spatial import cKDTree

                self._kdtree = cKDTree(d[cal])
            t = X - self.center
            t /= np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-300)
            _, best = self._kdtree.query(t, k=k)
            return sp[cal[best.reshape(len(X), k)]]
        # axial / non-central: the samples whose rays pass closest, from a strided subset
        cand = cal[:: max(1, -(-len(cal) // _MAX_CANDIDATES))]
        k = min(k, len(cand))
        if self.kind == "axial":
            o = self.axis_point + self._flat(self.axis_position)[cand, None] * self.axis_direction
        else:
            o = self._flat(self.points)[cand]
        dc = d[cand]
        od, oo = np.sum(o * dc, axis=1), np.sum(o * o, axis=1)
        best = np.empty((len(X), k), dtype=np.int64)
        chunk = max(1, 4_000_000 // len(cand))
        for s in range(0, len(X), chunk):
            Xc = X[s : s + chunk]
            # |X - o|^2 and lambda = (X - o).d for every (point, candidate) pair, by matmul
            w2 = np.sum(Xc * Xc, axis=1)[:, None] - 2.0 * (Xc @ o.T) + oo
            lam = Xc @ dc.T - od
            dist2 = w2 - lam * lam
            if self.kind == "axial":  # half-rays: behind the axis point counts its distance
                dist2 = np.where(lam >= 0, dist2, w2)
            top = np.argpartition(dist2, k - 1, axis=1)[:, :k] if k < len(cand) else \
                np.broadcast_to(np.arange(k), (len(Xc), k))
            order = np.argsort(np.take_along_axis(dist2, top, axis=1), axis=1)
            best[s : s + chunk] = np.take_along_axis(top, order, axis=1)
        return sp[cand[best]]

    def _residual(self, X: NDArray, p: NDArray):
        """r = (I - d d^T)(X - x) (N,3), its pixel Jacobian (N,3,2), lambda (N,), valid."""
        x, d, dx, dd, valid = self._lines(p)
        w = X - x
        lam = np.sum(w * d, axis=1)
        r = w - lam[:, None] * d
        # dr = -dx + d (d.dx) - d (w.dd) - lam dd
        J = (-dx + d[:, :, None] * np.einsum("ni,nij->nj", d, dx)[:, None, :]
             - d[:, :, None] * np.einsum("ni,nij->nj", w, dd)[:, None, :] - lam[:, None, None] * dd)
        return r, J, lam, valid

    def _pixel_jacobian(self, X: NDArray, p: NDArray) -> NDArray[np.float64]:
        """d pixel / d point (N,2,3) at projections p of X (NumPy reference of the native
        ``grid_pixel_jacobian``): the implicit function theorem on the Gauss-Newton optimality
        J^T r = 0 to first order in r (exact for a point on its ray): -(J^T J)^-1 J^T (I - d d^T)."""
        _, J, _, _ = self._residual(X, p)
        d = self._lines(p)[1]
        P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        JtJ = np.einsum("nki,nkj->nij", J, J)
        with np.errstate(invalid="ignore", divide="ignore"):
            return -np.linalg.solve(JtJ, np.einsum("nki,nkj->nij", J, P))

    def _refine(self, X: NDArray, p: NDArray, max_distance: float | None):
        """Damped Gauss-Newton from pixels p (N,2): pixels, distance (N,), valid (N,)."""
        r, J, lam, ok = self._residual(X, p)
        cost = np.sum(r * r, axis=1)
        active = np.flatnonzero(ok & (cost > 0))
        for _ in range(_GN_ITERS):
            if active.size == 0:
                break
            Ja, ra = J[active], r[active]
            H = np.einsum("nki,nkj->nij", Ja, Ja)
            H += (1e-12 * np.trace(H, axis1=1, axis2=2) + 1e-300)[:, None, None] * np.eye(2)
            step = -np.linalg.solve(H, np.einsum("nki,nk->ni", Ja, ra)[:, :, None])[:, :, 0]
            alpha = np.ones(len(active))
            pending = np.ones(len(active), dtype=bool)
            for _ in range(30):  # backtrack until inside the calibrated region and no worse
                idx = np.flatnonzero(pending)
                pn = p[active[idx]] + alpha[idx, None] * step[idx]
                rn, Jn, lamn, okn = self._residual(X[active[idx]], pn)
                cn = np.sum(rn * rn, axis=1)
                acc = okn & (cn <= cost[active[idx]])
                sel = active[idx[acc]]
                p[sel], r[sel], J[sel], lam[sel], cost[sel] = pn[acc], rn[acc], Jn[acc], lamn[acc], cn[acc]
                pending[idx[acc]] = False
                alpha[idx[~acc]] *= 0.5
                if not pending.any():
                    break
            moved = ~pending & (np.linalg.norm(alpha[:, None] * step, axis=1) > 1e-12)
            active = active[moved & (cost[active] > 0)]
        dist = np.sqrt(cost)
        if max_distance is None:  # 1e-6 x the distance from the ray's origin (as rays() gives it)
            along = np.abs(lam)
            if self.kind == "noncentral":
                along = np.abs(np.sum(X * self._lines(p)[1], axis=1))
            tol = 1e-6 * along + 1e-12 * (1.0 + np.linalg.norm(X, axis=1))
        else:
            tol = max_distance
        valid = ok & (dist <= tol)
        if self.kind != "noncentral":
            valid &= lam > 0
        return p, dist, valid

    def project(self, points: ArrayLike, *, max_distance: float | None = None, return_jacobian: bool = False,
                return_distance: bool = False, retry: bool = True):
        """The pixel whose interpolated ray passes through each point.

        On a grid, the native path (``cpp/include/raycam/generic_camera.h``) starts from the
        calibrated sample whose direction (from the centre, or from the point closest to all
        lines) falls in the point's bin of a cube-map table and refines the sub-pixel
        position by damped Gauss-Newton on the ray-point distance, scaled so that points up
        to the largest double stay finite. Where it fails, and always for scattered samples,
        the NumPy path starts from the calibrated sample with the closest direction (central,
        a KD-tree) or the closest ray (axial, non-central), with the same refinement, and
        restarts from the next best samples (4 starts in all). A point seen by several pixels
        (a rig) gets the one reached from the first start that succeeds.

        Args:
            points: (N,3) or (3,) points in the camera frame.
            max_distance: largest remaining ray-point distance (scene units) accepted as a
                projection; default ``1e-6`` times the distance of the point from the ray's
                origin as :meth:`rays` returns it (a 1 microradian miss, plus 1e-12 (1 + |X|)).
                ``np.inf`` returns the closest pixel whatever the miss.
            return_jacobian: also return d pixel / d point (native on a grid, in the same pass).
            return_distance: also return the remaining ray-point distance.
            retry: on a grid, retry the points the native path fails on with the NumPy
                multi-start path (default). False: those points are invalid (the native path
                alone; a caller that projects many points outside the calibrated region many
                times, as a pose adjustment, measured the retry at 92 % of its time).

        Returns:
            pixels: (N,2) (u, v), NaN where not ``valid``.
            valid: (N,) bool: the pixel lies in the calibrated region, the point is in front
                of the ray (central and axial) and the miss is within ``max_distance``.
            dpixel_dpoint: (N,2,3), only with ``return_jacobian``: the derivative of the
                projection, ``-(J^T J)^-1 J^T (I - d d^T)`` with J = d residual / d pixel and d
                the ray's direction (exact for a point on its ray; to first order in the miss
                otherwise); NaN where not ``valid``. Bilinear interpolation makes it
                discontinuous across the sample grid's cell edges.
            ray_point_distance: (N,), only with ``return_distance``: the remaining distance,
                NaN where not ``valid``.

        ``(pixels, valid)`` first, as every camera's ``project`` (the Camera protocol,
        :mod:`raycam.models.camera`).
        """
        func = "GenericCamera.project"
        X0 = as_float_array(func, "points", points, [(None, 3), (3,)])
        if max_distance is not None:
            max_distance = check_positive(func, "max_distance", max_distance, allow_zero=True) \
                if max_distance != np.inf else np.inf
        for name, flag in (("return_jacobian", return_jacobian), ("return_distance", return_distance),
                           ("retry", retry)):
            if not isinstance(flag, (bool, np.bool_)):
                raise TypeError(f"{func}: {name} must be a bool, got {type(flag).__name__}")
        X = np.ascontiguousarray(np.atleast_2d(X0))
        jac = np.full((len(X) if return_jacobian else 0, 2, 3), np.nan)
        if self.grid is None:
            p, valid, dist = self._project_numpy(X, max_distance)
            retry = np.flatnonzero(valid) if return_jacobian else np.zeros(0, np.int64)
        else:
            p, dist = np.empty((len(X), 2)), np.empty(len(X))
            valid = np.empty(len(X), dtype=bool)
            table, n, c = self._start_table()
            _core.generic_grid_project(*self._native_grid(), table, n, c, X,
                                       -1.0 if max_distance is None else float(max_distance), p, dist, valid, jac)
            # no start in the table, or its refinement failed: the multi-start NumPy path, which
            # squares distances, so not for points beyond 1e100 (the native path scales them)
            retry = np.flatnonzero(~valid & (np.abs(X).max(axis=1) < _FAR)) if retry else np.zeros(0, np.int64)
            if retry.size:
                p[retry], valid[retry], dist[retry] = self._project_numpy(X[retry], max_distance)
            retry = retry[valid[retry]]
        out = (p, valid)
        if return_jacobian:
            if retry.size:  # the NumPy path's projections get the NumPy Jacobian
                jac[retry] = self._pixel_jacobian(X[retry], p[retry])
            out += (jac,)
        if return_distance:
            out += (dist,)
        if X0.ndim == 1:
            return tuple(a[0] for a in out)
        return out

    def _project_numpy(self, X: NDArray, max_distance: float | None):
        """NumPy reference of the projection (multi-start; the path of scattered samples and
        the retry of the native one)."""
        starts = self._start_pixels(X, _N_STARTS)
        p = np.full((len(X), 2), np.nan)
        dist = np.full(len(X), np.nan)
        valid = np.zeros(len(X), dtype=bool)
        todo = np.arange(len(X))
        for k in range(starts.shape[1]):  # restart from the next-best sample where it failed
            pk, dk, ok = self._refine(X[todo], starts[todo, k].astype(np.float64), max_distance)
            p[todo], dist[todo], valid[todo] = pk, dk, ok
            todo = todo[~ok]
            if todo.size == 0:
                break
        p[~valid] = np.nan
        dist = np.where(valid, dist, np.nan)
        return p, valid, dist

    # ------------------------------------------------------------ persistence

    def arrays(self) -> dict[str, NDArray]:
        """The per-sample arrays by name (the content of the NPZ sidecar)."""
        out = {"mask": self.mask, "directions": self.directions}
        if self.grid is None:
            out["sample_pixels"] = self.sample_pixels
        if self.kind == "axial":
            out["axis_position"] = self.axis_position
        if self.kind == "noncentral":
            out["points"] = self.points
        return out

    def _params(self) -> dict[str, Any]:
        p: dict[str, Any] = {"ref_direction": self.ref_direction.tolist()}
        if self.kind == "central":
            p["center"] = self.center.tolist()
        if self.kind == "axial":
            p["axis_point"] = self.axis_point.tolist()
            p["axis_direction"] = self.axis_direction.tolist()
        return p

    def save(self, path: str) -> None:
        """Write the camera as ``path`` (JSON header) plus its NPZ sidecar, atomically.

        See :mod:`raycam.io.camera_file` for the format. The round trip through
        :meth:`load` is exact (bitwise equal arrays). Non-finite numbers in ``metadata``
        (e.g. an RMS that could not be computed) are stored as JSON ``null``.
        """
        from ..io.camera_file import write_camera_file

        header = {
            "model": f"generic-{self.kind}",
            "width": self.width,
            "height": self.height,
            "grid": self.grid.to_dict() if self.grid is not None else {"type": "scattered", "n": len(self.sample_pixels)},
            "params": self._params(),
            "metadata": _json_null_for_nonfinite(self.metadata),
        }
        write_camera_file(path, header, self.arrays())

    @classmethod
    def load(cls, path: str) -> "GenericCamera":
        """Read a camera written by :meth:`save`.

        Everything in the file is checked before use: header keys and types, an image size of
        at most ``2**24`` pixels a side, array shapes and dtypes, and stored directions that
        are unit vectors (as :meth:`save` writes them). A damaged or hostile file raises
        ValueError or TypeError, never another exception.

        Raises:
            FileNotFoundError: the header or its sidecar does not exist.
            ValueError: unknown or missing keys, a newer ``format_version``, a model that is
                not a generic camera, a sidecar that is missing or does not match, or values
                out of range.
            TypeError: an array of the wrong dtype.
        """
        from ..io.camera_file import read_camera_file

        header, arrays = read_camera_file(path)
        func = "GenericCamera.load"
        try:
            return cls._from_file(func, header, arrays)
        except (ValueError, TypeError):
            raise
        except Exception as exc:  # e.g. the interpolant's geometry code on degenerate samples
            raise ValueError(f"{func}: {path} holds an inconsistent camera ({type(exc).__name__}: {exc})") from None

    @classmethod
    def _from_file(cls, func: str, header: dict, arrays: dict) -> "GenericCamera":
        kinds = {f"generic-{k}": k for k in KINDS}
        model = header["model"]
        kind = kinds.get(model) if isinstance(model, str) else None
        if kind is None:
            raise ValueError(f"{func}: model must be one of {', '.join(map(repr, kinds))}, got {model!r}")
        for key in ("width", "height"):
            v = header[key]
            if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= _MAX_SIZE_PX:
                raise ValueError(f"{func}: {key} must be an integer in [1, {_MAX_SIZE_PX}], got {v!r}")
        for key in ("grid", "params"):
            if key not in header:
                raise ValueError(f"{func}: missing header key(s) [{key!r}]")
            if not isinstance(header[key], dict):
                raise ValueError(f"{func}: {key} must be a JSON object, got {type(header[key]).__name__}")
        if not isinstance(header.get("metadata", {}), dict):
            raise ValueError(f"{func}: metadata must be a JSON object, got {type(header['metadata']).__name__}")
        g = dict(header["grid"])
        gtype = g.pop("type", None)
        if gtype == "dense":
            _check_keys(func, "grid", g, {"u0", "v0", "step", "nu", "nv"})
            for key in ("nu", "nv"):
                if isinstance(g[key], bool) or not isinstance(g[key], int) or not 1 <= g[key] <= _MAX_SIZE_PX:
                    raise ValueError(f"{func}: grid {key} must be an integer in [1, {_MAX_SIZE_PX}], got {g[key]!r}")
            grid, pixels = PixelGrid(**g), None
        elif gtype == "scattered":
            _check_keys(func, "grid", g, {"n"})
            if "sample_pixels" not in arrays:
                raise ValueError(f"{func}: missing arrays key(s) ['sample_pixels']")
            grid, pixels = None, arrays.pop("sample_pixels")
            if pixels.ndim != 2 or isinstance(g["n"], bool) or len(pixels) != g["n"]:
                raise ValueError(f"{func}: grid n is {g['n']!r} but the sidecar holds {len(pixels) if pixels.ndim else 0} sample pixels")
        else:
            raise ValueError(f"{func}: grid type must be 'dense' or 'scattered', got {gtype!r}")
        params = dict(header["params"])
        need = {"central": {"ref_direction", "center"}, "axial": {"ref_direction", "axis_point", "axis_direction"},
                "noncentral": {"ref_direction"}}[kind]
        _check_keys(func, "params", params, need)
        want = {"mask", "directions"} | ({"axis_position"} if kind == "axial" else set()) | \
            ({"points"} if kind == "noncentral" else set())
        _check_keys(func, "arrays", arrays, want)
        for key in ("ref_direction", "axis_direction"):
            if key in params:
                _stored_unit(func, f"params {key}", as_float_array(func, key, params[key], (3,)), np.ones((), bool))
        mask = arrays["mask"]
        if mask.dtype != bool:
            raise TypeError(f"{func}: mask must be a bool array, got dtype {mask.dtype}")
        D = as_float_array(func, "directions", arrays["directions"], finite=False)
        if D.shape != mask.shape + (3,):
            raise ValueError(f"{func}: directions must have shape {fmt_shape(mask.shape + (3,))}, got {fmt_shape(D.shape)}")
        _stored_unit(func, "directions", D, mask)
        cam = cls(kind, width=header["width"], height=header["height"], grid=grid, pixels=pixels,
                  metadata=header.get("metadata"), **params, **arrays)
        # the constructor renormalises; keep the stored bits so the round trip is exact
        cam.directions = D
        cam.ref_direction = np.array(params["ref_direction"], dtype=np.float64)
        if kind == "axial":
            cam.axis_direction = np.array(params["axis_direction"], dtype=np.float64)
        if kind == "noncentral":
            cam.points = arrays["points"]
        cam._build_interpolant()
        return cam

    def __repr__(self) -> str:
        where = (f"grid {self.grid.nu}x{self.grid.nv} step {self.grid.step:g}" if self.grid is not None
                 else f"{len(self.sample_pixels)} scattered samples")
        return (f"GenericCamera({self.kind}, {self.width}x{self.height}, {where}, "
                f"{int(self.mask.sum())} calibrated)")


def _json_null_for_nonfinite(x: Any) -> Any:
    """A copy of JSON-like ``x`` with non-finite floats replaced by None (JSON null)."""
    if isinstance(x, float):
        return x if np.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _json_null_for_nonfinite(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_null_for_nonfinite(v) for v in x]
    return x


_MAX_SIZE_PX = 2**24  # GenericCamera.load: the largest image side a file may declare
_UNIT_TOL = 1e-9  # stored directions are unit vectors to this (relative) tolerance


def _stored_unit(func: str, name: str, v: NDArray, mask: NDArray) -> None:
    """Vectors (..., 3) that a file stores as unit length, where ``mask``: finite and |v| = 1."""
    sel = v[mask] if v.ndim > 1 else v[None]
    if not np.isfinite(sel).all():
        raise ValueError(f"{func}: {name} must be finite where calibrated")
    scale = np.max(np.abs(sel), axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = scale * np.linalg.norm(sel / scale[..., None], axis=-1)  # no overflow for |v| ~ 1e300
    n = np.where(scale == 0, 0.0, n)
    bad = ~(np.abs(n - 1.0) <= _UNIT_TOL)
    if bad.any():
        raise ValueError(f"{func}: {name} must be stored as unit vectors, got length {float(n[np.argmax(bad)]):.6g}")


def _check_keys(func: str, what: str, d: dict, want: set[str]) -> None:
    extra, missing = set(d) - want, want - set(d)
    if extra:
        raise ValueError(f"{func}: unknown {what} key(s) {sorted(extra)}; expected {sorted(want)}")
    if missing:
        raise ValueError(f"{func}: missing {what} key(s) {sorted(missing)}")


def _check_offset(func: str, what: str, off: NDArray, max_offset: float, rows: NDArray) -> None:
    if off.size and off.max() > max_offset:
        i = int(np.argmax(off))
        raise ValueError(f"{func}: the ray at row {int(rows[i])} misses {what} by {off[i]:.3g} > max_offset={max_offset:g}")


def _closest_point(o: NDArray, d: NDArray) -> NDArray[np.float64]:
    """Least-squares point closest to the lines (o_i, d_i) with unit d_i."""
    P = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
    A = P.sum(axis=0)
    b = np.einsum("nij,nj->i", P, o)
    if np.linalg.cond(A) > 1e12:
        raise ValueError("GenericCamera.from_rays: the rays are (near) parallel, no closest point; pass center=")
    return np.linalg.solve(A, b)
