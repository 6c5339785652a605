"""mrcal's LENSMODEL_SPLINED_STEREOGRAPHIC lens model: its projection, a fit to a raycam
camera's rays, and its ``.cameramodel`` text.

The model, as mrcal documents it (lensmodels.html, "splined stereographic lens model"), with
configuration ``order=3_Nx=NX_Ny=NY_fov_x_deg=FOV`` and intrinsics ``fx, fy, cx, cy`` followed by
``2 Nx Ny`` control values:

- a camera-frame point p is first projected stereographically: ``u = 2 p_xy / (|p| + p_z)``
  (the image of a pure stereographic lens of focal length 1);
- a correction ``deltau(u)`` is read from two uniform cubic B-spline surfaces (one for x, one
  for y) whose knots lie on a square grid in u, centred on u = 0: the continuous knot index is
  ``i = u * s + (N - 1) / 2`` per axis with ``s = (Nx - 3) / (2 * 2 tan(FOV / 4))`` segments
  per unit of u, so that ``Nx - 3`` intervals span the horizontal field of view FOV (degrees)
  and the last knot on either side is margin;
- the pixel is ``q = (u + deltau(u)) * f + c``.

The control value pair of knot ``(ix, iy)`` is intrinsics ``4 + 2 (iy Nx + ix) + {0, 1}``. A
point is evaluated on the segment ``i0 = floor(i)`` clamped to ``[1, N - 3]``, from the 4 x 4
control points ``i0 - 1 .. i0 + 2`` with the uniform cubic B-spline weights of ``i - i0``;
outside the knots the segment's polynomial extends (mrcal's behaviour), and :meth:`project`
marks such points not valid. Only order 3 (cubic) is implemented.

mrcal itself cannot be installed here (it is not on this machine's PyPI mirror for Python 3.11),
so the written file is checked against a second, independent implementation of this
description in the tests, not against ``mrcal.project``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["MrcalSplined", "fit_mrcal_splined", "parse_lensmodel"]

_PREFIX = "LENSMODEL_SPLINED_STEREOGRAPHIC_"


def _bspline3(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,4) uniform cubic B-spline weights of the control points i0-1 .. i0+2 at x = i - i0."""
    x2, x3 = x * x, x * x * x
    return np.stack([(1 - x) ** 3 / 6, (3 * x3 - 6 * x2 + 4) / 6, (-3 * x3 + 3 * x2 + 3 * x + 1) / 6, x3 / 6], axis=1)


def parse_lensmodel(name: str) -> tuple[int, int, int, int]:
    """(order, Nx, Ny, fov_x_deg) from ``LENSMODEL_SPLINED_STEREOGRAPHIC_order=3_Nx=.._Ny=.._fov_x_deg=..``.

    Raises:
        ValueError: another string, or a configuration this module does not implement.
    """
    import re

    m = re.fullmatch(re.escape(_PREFIX) + r"order=(\d+)_Nx=(\d+)_Ny=(\d+)_fov_x_deg=(\d+)", str(name))
    if m is None:
        raise ValueError(f"parse_lensmodel: expected {_PREFIX}order=3_Nx=N_Ny=N_fov_x_deg=N, got {name!r}")
    order, nx, ny, fov = (int(g) for g in m.groups())
    if order != 3 or nx < 4 or ny < 4 or not 0 < fov < 360:
        raise ValueError(f"parse_lensmodel: {name!r}: only order=3 with Nx, Ny >= 4 and 0 < fov_x_deg < 360 "
                         "is implemented")
    return order, nx, ny, fov


@dataclass(frozen=True, eq=False)
class MrcalSplined:
    """A LENSMODEL_SPLINED_STEREOGRAPHIC camera (order 3; module docstring).

    Attributes:
        width, height: image size.
        fx, fy, cx, cy: the core (focal length of the stereographic base, principal point).
        fov_x_deg: the horizontal field of view the knots span (integer degrees, as mrcal's
            configuration).
        control: (Ny, Nx, 2) the spline's control values (units of u).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    fov_x_deg: int
    control: NDArray[np.float64]

    @property
    def nx(self) -> int:
        return self.control.shape[1]

    @property
    def ny(self) -> int:
        return self.control.shape[0]

    @property
    def segments_per_u(self) -> float:
        return (self.nx - 3) / (2 * 2 * np.tan(np.radians(self.fov_x_deg) / 4))

    @property
    def lensmodel(self) -> str:
        return f"{_PREFIX}order=3_Nx={self.nx}_Ny={self.ny}_fov_x_deg={self.fov_x_deg}"

    @property
    def intrinsics(self) -> NDArray[np.float64]:
        return np.r_[self.fx, self.fy, self.cx, self.cy, self.control.ravel()]

    @property
    def params(self) -> NDArray[np.float64]:
        return self.intrinsics

    @classmethod
    def from_intrinsics(cls, lensmodel: str, intrinsics: ArrayLike, width: int, height: int) -> "MrcalSplined":
        """The camera of an mrcal ``lensmodel`` string and its ``intrinsics`` list.

        Raises:
            ValueError: a configuration that is not implemented, or the wrong number of intrinsics.
        """
        _, nx, ny, fov = parse_lensmodel(lensmodel)
        p = np.asarray(intrinsics, float)
        if p.shape != (4 + 2 * nx * ny,) or not np.isfinite(p).all():
            raise ValueError(f"MrcalSplined.from_intrinsics: {lensmodel} needs {4 + 2 * nx * ny} finite intrinsics, "
                             f"got {p.size}")
        return cls(int(width), int(height), *p[:4], fov, p[4:].reshape(ny, nx, 2))

    def _segment(self, u: NDArray[np.float64]):
        s = self.segments_per_u
        i = u * s + (np.array([self.nx, self.ny]) - 1) / 2.0
        i0 = np.clip(np.floor(i), 1, np.array([self.nx, self.ny]) - 3).astype(int)
        inside = np.all((i >= 1) & (i <= np.array([self.nx, self.ny]) - 2), axis=1)
        return i, i0, inside

    def design(self, u: NDArray[np.float64]):
        """(N,16) control indices (into the (Ny*Nx) grid) and (N,16) weights of ``deltau`` at ``u``, and
        whether u is inside the knots."""
        i, i0, inside = self._segment(u)
        wx, wy = _bspline3(i[:, 0] - i0[:, 0]), _bspline3(i[:, 1] - i0[:, 1])
        a = i0[:, :1] - 1 + np.arange(4)  # (N,4) x indices
        b = i0[:, 1:] - 1 + np.arange(4)
        idx = (b[:, :, None] * self.nx + a[:, None, :]).reshape(-1, 16)
        w = (wy[:, :, None] * wx[:, None, :]).reshape(-1, 16)
        return idx, w, inside

    def project(self, points_cam: ArrayLike):
        """Pixels (N,2) of camera-frame points (N,3) and ``valid`` (N,): in front of the
        stereographic pole (not straight backwards) and inside the knots."""
        p = np.atleast_2d(np.asarray(points_cam, float))
        den = np.linalg.norm(p, axis=1) + p[:, 2]
        ok = den > 1e-12 * np.maximum(np.linalg.norm(p, axis=1), 1e-300)
        u = 2.0 * p[:, :2] / np.where(ok, den, 1.0)[:, None]
        idx, w, inside = self.design(u)
        c = self.control.reshape(-1, 2)
        du = np.einsum("nk,nkj->nj", w, c[idx])
        q = (u + du) * [self.fx, self.fy] + [self.cx, self.cy]
        ok = ok & inside
        q[~ok] = np.nan
        return q, ok


def fit_mrcal_splined(pixels: ArrayLike, directions: ArrayLike, width: int, height: int, *, nx: int = 16,
                      smoothness: float = 1e-3) -> MrcalSplined:
    """Fit a LENSMODEL_SPLINED_STEREOGRAPHIC model to pixels (N,2) and their ray directions (N,3).

    The core is the least-squares stereographic fit ``q = f u + c`` (per axis); the control
    values then take up the rest, ``deltau = (q - c) / f - u`` at every sample, by linear least
    squares with a small second-difference penalty (``smoothness``, in units of u) that decides
    control points no sample constrains. The knots span the samples' u with a 2 % margin: the
    smallest integer ``fov_x_deg`` whose knots reach the largest |u_x| and |u_y|, then as many
    ``Ny`` as the y extent needs.

    Raises:
        ValueError: fewer than 8 samples, directions at or behind the stereographic pole, or a
            field of view of 360 degrees or more.
    """
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    func = "fit_mrcal_splined"
    q = np.asarray(pixels, float)
    d = np.asarray(directions, float)
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    if len(q) < 8 or d.shape != (len(q), 3):
        raise ValueError(f"{func}: need at least 8 pixels (N,2) with directions (N,3), got {q.shape} and {d.shape}")
    if np.any(1 + d[:, 2] < 1e-6):
        raise ValueError(f"{func}: a direction points straight backwards, where the stereographic projection is undefined")
    u = 2 * d[:, :2] / (1 + d[:, 2:3])
    core = [np.linalg.lstsq(np.c_[u[:, k], np.ones(len(u))], q[:, k], rcond=None)[0] for k in (0, 1)]
    (fx, cx), (fy, cy) = core
    if fx <= 0 or fy <= 0:
        raise ValueError(f"{func}: the stereographic core has a focal length that is not positive ({fx:.4g}, {fy:.4g}); "
                         "is the image mirrored?")
    target = (q - [cx, cy]) / [fx, fy] - u
    reach = 1.02 * np.abs(u).max(axis=0)
    nx = int(nx)
    if nx < 4:
        raise ValueError(f"{func}: nx must be >= 4, got {nx}")
    # knots: (nx - 3)/2 intervals from 0 to u_edge in x, the same spacing in y
    fov = int(np.ceil(np.degrees(4 * np.arctan(max(reach[0], 1e-9) / 2))))
    if fov >= 360:
        raise ValueError(f"{func}: the samples span {fov} degrees horizontally; the model needs less than 360")
    spacing = 2 * 2 * np.tan(np.radians(fov) / 4) / (nx - 3)
    ny = max(4, int(np.ceil(2 * reach[1] / spacing - 1e-9)) + 3)
    cam = MrcalSplined(int(width), int(height), float(fx), float(fy), float(cx), float(cy), fov, np.zeros((ny, nx, 2)))
    idx, w, inside = cam.design(u)
    if not inside.all():  # pragma: no cover - the knots are chosen to reach every sample
        raise ValueError(f"{func}: {int((~inside).sum())} samples outside the knots")
    n = len(u)
    A = sparse.csr_matrix((w.ravel(), (np.repeat(np.arange(n), 16), idx.ravel())), shape=(n, nx * ny))
    rows, cols, vals = [], [], []
    r = 0
    grid = np.arange(nx * ny).reshape(ny, nx)
    for trip in (np.stack([grid[:, :-2], grid[:, 1:-1], grid[:, 2:]], -1).reshape(-1, 3),
                 np.stack([grid[:-2], grid[1:-1], grid[2:]], -1).reshape(-1, 3)):
        for t in trip:
            rows += [r] * 3
            cols += list(t)
            vals += [smoothness, -2 * smoothness, smoothness]
            r += 1
    D = sparse.csr_matrix((vals, (rows, cols)), shape=(r, nx * ny))
    N = (A.T @ A + D.T @ D).tocsc()
    control = np.atleast_2d(spsolve(N, A.T @ target)).reshape(nx * ny, 2)
    return MrcalSplined(cam.width, cam.height, cam.fx, cam.fy, cam.cx, cam.cy, fov, control.reshape(ny, nx, 2))
