"""Continuous generic non-central camera: a cubic B-spline field of lines over the image.

:class:`SplineNoncentral` gives every pixel ``p = (u, v)`` a line through the point ``x(p)``
with direction ``h(p) / |h(p)|``, where ``[h, x] = S(p)`` is a tensor-product uniform cubic
B-spline with six outputs over the pixel coordinates (the :class:`~raycam.models.spline.SplineGrid`
is in pixels here, not in the stereographic plane). ``params`` = ``control.ravel()`` with
``control (ny, nx, 6)``: parameter ``6 (b nx + a) + k`` is output k (h_x, h_y, h_z, x_x, x_y,
x_z) of control (a, b).

Gauge: the scale of ``h`` and the position of ``x`` along its line do not change the line;
:meth:`rays` returns unit directions and, as origin, the foot of the perpendicular from the
frame origin, and :meth:`regularisation` (second differences of ``control - reference``)
ties the free directions to the fitted reference. Lines are half-rays: a point projects only
in front of ``x`` along the direction.

Base mode (:meth:`SplineNoncentral.from_central`): the field lives on a central spline's grid
over its stereographic plane ``q`` (the :class:`~raycam.models.SplineCentral` ``base``, fixed),
each line's direction is the base's plus the spline, ``h(q) = F^T s^-1(q) + S_h(q)`` (``F`` the
base's ``frame_rotation``, ``s^-1`` the inverse stereographic map), and a pixel is the base's
warp of ``q``. Zero controls are then the base camera exactly (every line through the origin
along the base's ray), so a non-central fit started there begins at the central cost; ray
lookup inverts the base's warp first, and projection solves for ``q`` (from the ``q`` of the
``start`` pixels, else the base's ``q`` of the point).

``project`` solves for the pixel whose line passes through the point by Gauss-Newton on the
point's offset from the line, started from the nearest line of a table; its Jacobians follow
from the implicit function theorem at the solution (exact where the point is on the line).
Ray lookup, projection and the corner bundle adjustment's pass (:meth:`native_corner_blocks`)
run in C++ (``cpp/include/raycam/spline_noncentral.h``); ``_rays_numpy`` and
``_project_numpy`` are their NumPy references, kept for the tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_positive
from ..geometry.rays import Rays
from ._checks import positive_int
from .camera import native_corner_pass
from .spline import (_DEFAULT_SMOOTHNESS, _FIT_SMOOTHNESS, _MIN_SUPPORT, SplineGrid, _nan_where, _SplineModel,
                     check_header_keys, grid_from_header, grid_support, image_grid, spline_arrays)

__all__ = ["SplineAxial", "SplineNoncentral"]

_GN_ITERS = 40
_TABLE_STEP = 4  # table lines per knot interval and axis, to start the projection


def least_squares_controls(grid: SplineGrid, coords: NDArray, targets: NDArray,
                           fit_smoothness: float = _FIT_SMOOTHNESS) -> NDArray:
    """(ny, nx, K) the controls of the B-spline over ``grid`` nearest ``targets`` (N,K) at the
    grid coordinates ``coords`` (N,2) (inside its domain), plus ``fit_smoothness`` times the
    second differences (so the controls the coordinates barely touch follow their neighbours):
    one sparse solve for every output."""
    from scipy import sparse as sp
    from scipy.sparse.linalg import spsolve

    idx, w, _, _ = grid.weights(coords)
    W = sp.csr_matrix((w.ravel(), (np.repeat(np.arange(len(coords)), 16), idx.ravel())),
                      shape=(len(coords), grid.n_controls))
    D = grid.second_differences()
    N = (W.T @ W + fit_smoothness * fit_smoothness * (D.T @ D)).tocsc()
    return np.stack([spsolve(N, W.T @ t) for t in np.asarray(targets).T], axis=1).reshape(grid.ny, grid.nx, -1)


def _perp(d: NDArray) -> NDArray:
    """(N,3,3) projectors I - d d^T."""
    return np.eye(3)[None] - d[:, :, None] * d[:, None, :]


@dataclass(frozen=True, eq=False)
class SplineNoncentral(_SplineModel):
    """Non-central camera: a B-spline field of lines over the image (see the module docstring).

    Args:
        width, height: image size in pixels.
        grid: :class:`SplineGrid` over pixel coordinates (u, v).
        control: (ny, nx, 6) control values ``[h, x]`` (direction, point).
        smoothness: weight of :meth:`regularisation`.
        support, min_support: data support per control point and the threshold of
            :meth:`in_domain` (as :class:`~raycam.models.SplineCentral`).
        reference: (ny, nx, 6) or None: the controls the smoothness is measured from.

    Construct with :meth:`fit` or :meth:`from_camera`.
    """

    MODEL: ClassVar[str] = "spline-noncentral"
    central: ClassVar[bool] = False
    axial: ClassVar[bool] = False

    N_OUT: ClassVar[int] = 6

    base: Any = field(default=None, kw_only=True)
    _table: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.base is not None:
            from .spline import SplineCentral

            if not isinstance(self.base, SplineCentral):
                raise TypeError(f"{type(self).__name__}: base must be a SplineCentral or None, "
                                f"got {type(self.base).__name__}")
            if self.base.grid != self.grid or (self.base.width, self.base.height) != (self.width, self.height):
                raise ValueError(f"{type(self).__name__}: base must have the model's grid and image size")

    # ------------------------------------------------------------ parameters

    @property
    def param_names(self) -> tuple[str, ...]:
        keys = ("hx", "hy", "hz", "x", "y", "z")
        return tuple(f"{k}[{b},{a}]" for b in range(self.grid.ny) for a in range(self.grid.nx) for k in keys)

    def with_support(self, pixels: ArrayLike | None) -> "SplineNoncentral":
        """Record the support of each control point from observed pixels (None forgets it)."""
        if pixels is None:
            return self._replace(support=None)
        p = as_float_array("SplineNoncentral.with_support", "pixels", pixels, (None, 2))
        g, ok = self.grid_coords(p)
        g = g[ok]
        return self._replace(support=grid_support(self.grid, g[self.grid.weights(g)[3]]))

    def grid_coords(self, pixels: NDArray) -> tuple[NDArray, NDArray]:
        """(N,2) the grid coordinates of pixels (N,2) and where they exist: the pixels themselves,
        or in base mode the base's ``q`` (its warp inverted; NaN where it does not invert)."""
        if self.base is None:
            return pixels, np.ones(len(pixels), bool)
        q, ok = self.base._pixels_to_q(pixels, f"{type(self).__name__}.grid_coords")
        q[~ok] = np.nan
        return q, ok

    def _base_directions(self, q: NDArray, jac: bool):
        """Base mode: the base's unit directions F^T s^-1(q) (N,3) in the camera frame, and
        their derivatives (N,3,2) or None."""
        from .spline import stereographic_inverse

        d, J = stereographic_inverse(q, jac)
        F = self.base.frame_rotation
        if F is None:
            return d, J
        return d @ F, (np.einsum("kr,nkc->nrc", F, J) if jac else None)

    def control_directions(self, control: NDArray | None = None) -> NDArray:
        """(n_controls, 3) each control's direction: its h, plus in base mode the base's
        direction at the control's grid position (``control`` default the model's)."""
        c = (self.control if control is None else np.asarray(control, float)).reshape(-1, self.N_OUT)[:, :3]
        if self.base is None:
            return c.copy()
        g = self.grid
        a, b = np.meshgrid(np.arange(g.nx), np.arange(g.ny))
        q = np.c_[g.x0 + (a.ravel() - 1) * g.hx, g.y0 + (b.ravel() - 1) * g.hy]
        return c + self._base_directions(q, False)[0]

    # ------------------------------------------------------------ lines

    def _x_basis(self) -> tuple[NDArray, NDArray]:
        """x = x0 + outputs[3:] @ B: here x0 = 0 and B = I (the point is free)."""
        return np.zeros(3), np.eye(3)

    def _origins(self, x: NDArray, d: NDArray) -> NDArray:
        """The origins :meth:`rays` returns: the feet of the perpendiculars from the frame origin."""
        return x - np.sum(x * d, axis=1, keepdims=True) * d

    @staticmethod
    def _fit_targets(d: NDArray, o: NDArray) -> NDArray:
        """(N, N_OUT) what the controls are fitted to: unit directions and feet ``o``."""
        return np.c_[d, o]

    def _lines(self, p: NDArray, jac: bool):
        """h (N,3), x (N,3), dh_dp, dx_dp (N,3,2) or None, inside (N,), indices, weights."""
        idx, w, dw, inside = self.grid.weights(p, jac)
        C = self.control.reshape(-1, self.N_OUT)[idx]  # (N,16,N_OUT)
        vals = np.einsum("nj,njk->nk", w, C)
        x0, B = self._x_basis()
        x = x0 + vals[:, 3:] @ B
        h = vals[:, :3]
        if self.base is not None:
            d0, J0 = self._base_directions(p, jac)
            h = h + d0
        if not jac:
            return h, x, None, None, inside, idx, w
        J = np.einsum("njk,njl->nkl", C, dw)
        dh = J[:, :3] if self.base is None else J[:, :3] + J0
        return h, x, dh, np.einsum("kc,nkl->ncl", B, J[:, 3:]), inside, idx, w

    def _native(self) -> tuple:
        """The arguments describing this spline to raycam._core (``spline_noncentral.h``)."""
        g = self.grid
        return (g.x0, g.y0, g.hx, g.hy, g.nx, g.ny, np.ascontiguousarray(self.control, dtype=float).ravel(),
                self._native_axis(), self._native_base())

    def _native_base(self) -> NDArray:
        """Empty, or in base mode [fx, fy, cx, cy, frame (9), base control (2 nx ny)]."""
        b = self.base
        if b is None:
            return np.zeros(0)
        F = np.eye(3) if b.frame_rotation is None else b.frame_rotation
        return np.ascontiguousarray(np.r_[b.fx, b.fy, b.cx, b.cy, F.ravel(), b.control.ravel()], dtype=float)

    def _native_axis(self) -> NDArray:
        """Empty (non-central) or [axis_point, axis_direction] (axial)."""
        return np.zeros(0)

    def rays(self, pixels: ArrayLike) -> tuple[Rays, NDArray[np.bool_]]:
        """Rays of pixels: unit directions, origins the foot of the perpendicular from the frame
        origin (:class:`SplineAxial`: the line's point on the axis); NaN rows where not
        ``valid`` (outside the grid's domain or a zero direction). In C++
        (``spline_noncentral.h``; :meth:`_rays_numpy` is the tests' reference)."""
        from .. import _core

        q = as_float_array("SplineNoncentral.rays", "pixels", pixels, [(None, 2), (2,)])
        Q, ok = self.grid_coords(np.atleast_2d(q))
        o, d, valid = np.empty((len(Q), 3)), np.empty((len(Q), 3)), np.empty(len(Q), bool)
        _core.spline_noncentral_rays(*self._native(), np.ascontiguousarray(Q), o, d, valid)
        r = Rays.__new__(Rays)
        r.origins, r.directions = o, d
        return r, (valid[0] if q.ndim == 1 else valid)

    def _rays_numpy(self, pixels: NDArray) -> tuple[Rays, NDArray[np.bool_]]:
        """The NumPy reference of :meth:`rays` (pixels (N,2) or (2,))."""
        q = np.asarray(pixels, dtype=float)
        g, ok = self.grid_coords(np.atleast_2d(q))
        h, x, _, _, valid, _, _ = self._lines(np.where(ok[:, None], g, [self.grid.x0, self.grid.y0]), False)
        valid &= ok
        n = np.linalg.norm(h, axis=1)
        valid &= n > 0
        d = h / np.where(valid, n, 1.0)[:, None]
        o = self._origins(x, d)
        _nan_where(valid, d, o)
        r = Rays.__new__(Rays)
        r.origins, r.directions = o, d
        return r, (valid[0] if q.ndim == 1 else valid)

    def in_domain(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """Inside the grid's domain and the 4 inner controls of the cell supported."""
        q = np.atleast_2d(as_float_array("SplineNoncentral.in_domain", "pixels", pixels, [(None, 2), (2,)]))
        q, valid = self.grid_coords(q)
        valid[valid] = self.grid.weights(q[valid])[3]
        if self.support is not None and valid.any():
            s = self.support.ravel()[self.grid.cell_controls(q[valid])]
            valid[np.flatnonzero(valid)] = (s >= self.min_support).all(axis=1)
        return valid[0] if np.ndim(pixels) == 1 else valid

    # ------------------------------------------------------------ uncertainty

    def line_jacobian(self, pixels: ArrayLike, depth: float):
        """Each pixel's line and its derivatives by :attr:`params` (the pixel fixed).

        The line of a pixel is linear in the 16 controls of its cell: ``h = sum_j w_j h_j``
        (plus the base direction in base mode, which does not move), ``x = x0 + sum_j w_j x_j B``.
        With ``d = h / |h|``, ``o`` the foot of the perpendicular from the frame origin and the
        reference point ``X = o + depth d``: ``dd = (I - d d^T) dh / |h|`` and the line's
        displacement at X, perpendicular to it, ``(I - d d^T) (dx + s dd)`` with
        ``s = (X - x) . d`` (:mod:`raycam.calib.ray_uncertainty`).

        Args:
            pixels: (N,2) pixels.
            depth: distance along each line, from its foot, of the reference point (the
                model's length unit).

        Returns:
            directions: (N,3) unit; points: (N,3) the reference points X; jacobian: (N,6,P),
            rows 0-2 ``dd/dparams`` and 3-5 the displacement at X; NaN where not ``valid``;
            valid: (N,) as :meth:`rays`.
        """
        func = f"{type(self).__name__}.line_jacobian"
        q = as_float_array(func, "pixels", pixels, (None, 2))
        depth = check_positive(func, "depth", depth)
        g, ok = self.grid_coords(q)
        h, x, _, _, valid, idx, w = self._lines(np.where(ok[:, None], g, [self.grid.x0, self.grid.y0]), False)
        n = np.linalg.norm(h, axis=1)
        valid &= ok & (n > 0)
        d = h / np.where(valid, n, 1.0)[:, None]
        X = x + (depth - np.sum(x * d, axis=1))[:, None] * d  # the foot (axial too), then depth along d
        s = np.sum((X - x) * d, axis=1)
        Pd = _perp(d)
        B = self._x_basis()[1]
        k = self.N_OUT
        per = np.zeros((len(q), 6, k))  # the line's change per unit of one control's outputs (weight 1)
        per[:, :3, :3] = Pd / np.where(valid, n, 1.0)[:, None, None]
        per[:, 3:, :3] = s[:, None, None] * per[:, :3, :3]
        per[:, 3:, 3:] = Pd @ B.T
        J = np.zeros((len(q), 6, k * self.grid.n_controls))
        rows = np.flatnonzero(valid)
        for j in range(16):
            cols = k * idx[rows, j][:, None] + np.arange(k)
            J[rows[:, None, None], np.arange(6)[None, :, None], cols[:, None, :]] += w[rows, j][:, None, None] * per[rows]
        _nan_where(valid, d, X, J)
        return d, X, J, valid

    def ray_uncertainty(self, pixels: ArrayLike, param_covariance: ArrayLike, *, depth: float, align=None):
        """First-order standard deviation of each pixel's line (:mod:`raycam.calib.ray_uncertainty`):
        the angle of its direction and its displacement at ``depth`` along it.

        Args:
            pixels: (N,2) or (2,) pixels.
            param_covariance: (P,P) covariance of :attr:`params`.
            depth: the reference distance (the model's length unit), e.g. the corners' median
                distance (:func:`raycam.calib.ray_uncertainty.intrinsics_covariance` ``depth``).
            align: (N,) bool or None: the pixels over which the best-fitting rigid motion of the
                camera frame is removed (None: in the camera's own frame).

        Returns:
            sigma_direction_rad: (N,); sigma_position: (N,) in the model's length unit; NaN
            where not ``valid``; valid: (N,) bool, as :meth:`rays`.
        """
        from ..calib.ray_uncertainty import line_sigma

        func = f"{type(self).__name__}.ray_uncertainty"
        P = self.N_OUT * self.grid.n_controls
        cov = as_float_array(func, "param_covariance", param_covariance, (P, P))
        q = as_float_array(func, "pixels", pixels, [(None, 2), (2,)])
        out = line_sigma(self, np.atleast_2d(q), cov, depth, align=align)
        return tuple(o[0] for o in out) if q.ndim == 1 else out

    # ------------------------------------------------------------ projection

    def _residual(self, X: NDArray, p: NDArray, jac: bool):
        """Offset r (N,3) of X from the line of p, and what its derivatives need."""
        h, x, dh, dx, inside, idx, w = self._lines(p, jac)
        n = np.maximum(np.linalg.norm(h, axis=1), 1e-300)
        d = h / n[:, None]
        v = X - x
        a = np.sum(v * d, axis=1)
        r = v - a[:, None] * d
        if not jac:
            return r, a, inside
        Pd = _perp(d)
        # dr = (I - d d^T) dv - (d v^T + a I) dd,  dd = (I - d d^T) dh / |h|,  dv = -dx
        M = -(d[:, :, None] * v[:, None, :] + a[:, None, None] * np.eye(3)) @ Pd / n[:, None, None]
        Jp = -Pd @ dx + M @ dh  # dr/dp (N,3,2)
        return r, a, inside, Jp, Pd, M, idx, w

    def _start_table(self) -> tuple[NDArray, NDArray, NDArray]:
        """The table of lines projections start from: pixels (M,2), origins and unit directions
        (M,3) of the supported table pixels (cached)."""
        if self._table is None:
            tp = self.grid.table(_TABLE_STEP)
            rays, ok = self.rays(tp)
            if self.support is not None:  # start only on lines all 16 of whose controls the data supported
                strict = ok & (self.support.ravel()[self.grid.weights(tp)[0]] >= self.min_support).all(axis=1)
                ok = strict if strict.any() else ok & self.in_domain(tp)  # (or else on in_domain's)
            object.__setattr__(self, "_table", (tp[ok], rays.origins[ok], rays.directions[ok]))
        return self._table

    def _start(self, X: NDArray) -> NDArray:
        """(N,2) the supported table pixel whose line passes nearest each point (in front of it);
        base mode: the base's q of each point."""
        if self.base is not None:
            from .spline import stereographic

            F = self.base.frame_rotation
            return stereographic(X if F is None else X @ F.T, False)[0]
        tp, to, td = self._start_table()
        best = np.zeros(len(X), dtype=np.int64)
        for s in range(0, len(X), 256):
            v = X[s:s + 256, None, :] - to[None]
            a = np.sum(v * td[None], axis=2)
            dist = np.linalg.norm(v - a[:, :, None] * td[None], axis=2) + np.where(a > 0, 0.0, np.inf)
            best[s:s + 256] = np.argmin(dist, axis=1)
        return tp[best].copy()

    def _solve(self, X: NDArray, start: NDArray | None = None):
        """Gauss-Newton with backtracking on |r(p)| from ``start`` (default :meth:`_start`).
        Returns p (N,2), converged (N,)."""
        p = self._start(X) if start is None else start.copy()
        tol = 1e-13 * (1.0 + np.linalg.norm(X, axis=1))
        done = np.zeros(len(X), dtype=bool)
        active = np.arange(len(X))
        for _ in range(_GN_ITERS):
            if not active.size:
                break
            r, _, _, Jp, *_ = self._residual(X[active], p[active], True)
            err = np.linalg.norm(r, axis=1)
            fin = err <= tol[active]
            done[active[fin]] = True
            keep = ~fin
            active, r, Jp, err = active[keep], r[keep], Jp[keep], err[keep]
            JtJ = np.swapaxes(Jp, 1, 2) @ Jp
            ok = np.abs(np.linalg.det(JtJ)) > 1e-300
            step = np.zeros((len(active), 2))
            step[ok] = np.linalg.solve(JtJ[ok], (np.swapaxes(Jp, 1, 2) @ r[:, :, None])[ok])[:, :, 0]
            alpha = np.ones(len(active))
            for _ in range(30):
                pn = p[active] - alpha[:, None] * step
                grew = np.linalg.norm(self._residual(X[active], pn, False)[0], axis=1) > err
                if not grew.any():
                    break
                alpha[grew] *= 0.5
            p[active] = pn
            active = active[ok & (np.linalg.norm(alpha[:, None] * step, axis=1) > 0)]
        left = np.flatnonzero(~done)
        if left.size:
            done[left] = np.linalg.norm(self._residual(X[left], p[left], False)[0], axis=1) <= tol[left]
        return p, done

    def project(self, points_cam: ArrayLike, *, return_jacobian: bool = False, start: ArrayLike | None = None):
        """Pixels whose lines pass through the points.

        ``start``: (N,2) pixels to start the search from (e.g. the observed ones, for the
        solution nearest them); default the supported table line passing nearest each point.
        In C++ (``spline_noncentral.h``; :meth:`_project_numpy` is the tests' reference).

        Returns:
            pixels: (N,2), NaN where not ``valid``.
            valid: (N,) bool: converged onto a line (offset below 1e-13 relative), the point in
                front of the line's point, the pixel :meth:`in_domain`, the solution regular.
            dpixel_dpoint: (N,2,3), dpixel_dparams: (N,2,P): only with ``return_jacobian``.
        """
        P = as_float_array("SplineNoncentral.project", "points_cam", points_cam, [(None, 3), (3,)])
        X = np.atleast_2d(P)
        if start is not None:
            start = np.atleast_2d(as_float_array("SplineNoncentral.project", "start", start, [(len(X), 2), (2,)]))
        pix, valid, dp, _, dk = self._project_native(X, start, bool(return_jacobian), dense=True)
        out = [pix, valid] + ([dp, dk] if return_jacobian else [])
        _nan_where(valid, *out[:1], *out[2:])
        return tuple(o[0] for o in out) if P.ndim == 1 else tuple(out)

    def project_compact(self, points_cam: ArrayLike, *, start: ArrayLike | None = None):
        """Projection with the parameter Jacobian in compact form (for sparse normal equations).

        Args:
            points_cam: (N,3) points; start: (N,2) or None, as :meth:`project`.

        Returns:
            pixels: (N,2), NaN where not ``valid``; valid: (N,) bool, as :meth:`project`.
            dpixel_dpoint: (N,2,3).
            indices: (N,16) flat control indices ``b * nx + a`` of the pixel's cell (-1 where
                not valid).
            weights: (N,16) their B-spline weights.
            dpixel_doutputs: (N,2,N_OUT): ``d pixel / d params[N_OUT * indices[n, j] + k] =
                weights[n, j] * dpixel_doutputs[n, :, k]``; every other derivative is zero.
        """
        X = as_float_array("SplineNoncentral.project_compact", "points_cam", points_cam, (None, 3))
        if start is not None:
            start = as_float_array("SplineNoncentral.project_compact", "start", start, (len(X), 2))
        pix, valid, dp, (idx, w, A), _ = self._project_native(X, start, True, dense=False)
        _nan_where(valid, pix, dp, w, A)
        return pix, valid, dp, np.where(valid[:, None], idx, -1), w, A

    def _native_projection(self, start: NDArray | None) -> tuple:
        """The arguments of _core's projection after :meth:`_native`: support, min_support, the
        start table (only without ``start``) and ``start`` ((0,2) for none)."""
        empty = np.zeros((0, 3))
        if self.base is not None and start is not None:  # base mode: the start in q (NaN: the base's q of the point)
            start = self.grid_coords(np.where(np.isfinite(start), start, np.nan))[0]
        tp, to, td = self._start_table() if start is None and self.base is None else (np.zeros((0, 2)), empty, empty)
        support = np.zeros(0) if self.support is None else np.ascontiguousarray(self.support, dtype=float).ravel()
        start = np.zeros((0, 2)) if start is None else np.ascontiguousarray(start, dtype=float)
        return (support, self.min_support, np.ascontiguousarray(tp), np.ascontiguousarray(to),
                np.ascontiguousarray(td), start)

    def _project_native(self, X: NDArray, start: NDArray | None, jac: bool, dense: bool):
        """pixels, valid, dp_dX (or None), (indices, weights, A), dense dk (or None): _core."""
        from .. import _core

        n, k = len(X), self.N_OUT
        pix, valid = np.empty((n, 2)), np.empty(n, bool)
        idx, w = np.empty((n, 16), np.int64), np.empty((n, 16))
        dp = np.empty((n, 2, 3)) if jac else np.zeros(0)
        A = np.empty((n, 2, k)) if jac else np.zeros(0)
        dk = np.zeros((n, 2, k * self.grid.n_controls)) if jac and dense else np.zeros(0)
        native = self._native_projection(start)
        _core.spline_noncentral_project(*self._native(), *native[:5], X, native[5], pix, valid, dp.reshape(-1),
                                        A.reshape(-1), dk.reshape(-1), idx, w)
        return pix, valid, dp if jac else None, (idx, w, A), dk if jac and dense else None

    def native_corner_blocks(self, points: NDArray, pixels: NDArray, view: NDArray, R: NDArray, t: NDArray,
                             loss: int, loss_scale: float, jacobian: bool, intrinsics: bool, *,
                             start: NDArray | None = None):
        """The corner bundle adjustment's pass over the corners in C++, as
        :meth:`raycam.models.SplineCentral.native_corner_blocks` (same arguments and returns;
        P = N_OUT nx ny), each corner's projection started from ``start`` ((M,2) pixels, e.g.
        the observed ones, as :meth:`project`; None: the table's nearest line). The NumPy
        route of :mod:`raycam.calib.corner_bundle` through :meth:`project` is the oracle."""
        from .. import _core

        if start is not None:
            start = as_float_array(f"{type(self).__name__}.native_corner_blocks", "start", start, (len(points), 2))
        return native_corner_pass(_core.spline_noncentral_corner_blocks,
                                  (*self._native(), *self._native_projection(start)),
                                  self.N_OUT * self.grid.n_controls, points, pixels, view, R, t, loss, loss_scale,
                                  jacobian, intrinsics)

    def _project_numpy(self, points_cam: NDArray, *, return_jacobian: bool = False, start: NDArray | None = None):
        """The NumPy reference of :meth:`project` (points (N,3) or (3,), start (N,2) or None)."""
        P = np.asarray(points_cam, dtype=float)
        X = np.atleast_2d(P)
        if start is not None:
            start = np.atleast_2d(np.asarray(start, dtype=float))
            if self.base is not None:  # in q; where the warp does not invert, the base's q of the point
                start = self.grid_coords(start)[0]
            start = np.where(np.isfinite(start), start, self._start(X))
        p, valid = self._solve(X, start)
        r, a, inside, Jp, Pd, M, idx, w = self._residual(X, p, True)
        JtJ = np.swapaxes(Jp, 1, 2) @ Jp
        det = np.linalg.det(JtJ)
        valid &= inside & (a > 0) & (det > 1e-12 * np.einsum("nii->n", JtJ) ** 2)
        if self.support is not None and valid.any():  # a line the data did not support
            s = self.support.ravel()[self.grid.cell_controls(p[valid])]
            valid[np.flatnonzero(valid)] = (s >= self.min_support).all(axis=1)
        Wq = np.broadcast_to(np.eye(2), (len(X), 2, 2))
        if self.base is not None:  # the pixel is the base's warp of q
            p, in_base, Wq = self.base._warp(p, True)[:3]
            valid &= in_base & (self.base._det(Wq) > 0)
        out = [p, valid]
        if return_jacobian:
            G = np.zeros((len(X), 2, 3))  # -(J^T J)^-1 J^T, through the warp (base mode)
            G[valid] = -Wq[valid] @ np.linalg.solve(JtJ[valid], np.swapaxes(Jp[valid], 1, 2))
            dp = G @ Pd  # dr/dX = I - d d^T
            B = self._x_basis()[1]
            A = np.concatenate([G @ M, -(G @ Pd) @ B.T], axis=2)  # (N,2,N_OUT): per unit weight
            k = self.N_OUT
            dk = np.zeros((len(X), 2, k * self.grid.n_controls))
            rows = np.flatnonzero(valid)
            for j in range(16):
                cols = k * idx[rows, j][:, None] + np.arange(k)
                dk[rows[:, None, None], np.arange(2)[None, :, None], cols[:, None, :]] += \
                    w[rows, j][:, None, None] * A[rows]
            out += [dp, dk]
        _nan_where(valid, *out[:1], *out[2:])
        return tuple(o[0] for o in out) if P.ndim == 1 else tuple(out)

    # ------------------------------------------------------------ fitting

    @classmethod
    def fit(cls, pixels: ArrayLike, rays: Rays, width: int, height: int, *structure,
            grid: SplineGrid | int | None = None,
            fit_smoothness: float = _FIT_SMOOTHNESS, smoothness: float = _DEFAULT_SMOOTHNESS,
            min_support: float = _MIN_SUPPORT) -> "SplineNoncentral":
        """Linear least-squares B-spline through pixel / ray pairs.

        The targets are the unit directions and the feet of the perpendiculars from the frame
        origin (fixing the gauge; :class:`SplineAxial`: directions and positions on its axis,
        given as ``structure``); one sparse solve as :meth:`SplineCentral.fit`. ``grid``: a
        :class:`SplineGrid` over pixels, or a knot count along the longer image side (default
        8) for a grid covering the image with half a spacing of margin.
        """
        func = f"{cls.__name__}.fit"
        q = as_float_array(func, "pixels", pixels, (None, 2), min_rows=3)
        if not isinstance(rays, Rays) or len(rays) != len(q):
            raise ValueError(f"{func}: rays must be Rays with one ray per pixel ({len(q)})")
        fs = check_positive(func, "fit_smoothness", fit_smoothness)
        if not isinstance(grid, SplineGrid):
            count = 8 if grid is None else positive_int(func, "grid", grid)
            h = (max(width, height) - 1.0) / count
            n_int = np.ceil(np.array([width - 1.0, height - 1.0]) / h + 1.0 - 1e-9).astype(int)
            start = 0.5 * np.array([width - 1.0, height - 1.0]) - 0.5 * n_int * h
            grid = SplineGrid(float(start[0]), float(start[1]), h, h, int(n_int[0]) + 3, int(n_int[1]) + 3)
        d = rays.directions
        o = rays.origins - np.sum(rays.origins * d, axis=1, keepdims=True) * d
        if not grid.weights(q)[3].all():
            raise ValueError(f"{func}: grid must cover the pixels, got {int((~grid.weights(q)[3]).sum())} outside "
                             f"its domain")
        control = least_squares_controls(grid, q, cls._fit_targets(d, o, *structure), fs)
        return cls(width, height, grid, control, *structure, smoothness=smoothness, support=grid_support(grid, q),
                   min_support=min_support, reference=control)

    @classmethod
    def from_central(cls, central, *structure, smoothness: float = _DEFAULT_SMOOTHNESS,
                     min_support: float = _MIN_SUPPORT) -> "SplineNoncentral":
        """The non-central (or axial) spline in base mode on a central spline (module docstring):
        its grid, zero direction controls and every line through the frame origin, so its rays
        are the central camera's exactly (origins at 0). ``structure``: :class:`SplineAxial`'s
        axis (it must pass through the origin, the central camera's centre)."""
        from .spline import SplineCentral

        func = f"{cls.__name__}.from_central"
        if not isinstance(central, SplineCentral):
            raise TypeError(f"{func}: central must be a SplineCentral, got {type(central).__name__}")
        g = central.grid
        control = np.zeros((g.ny, g.nx, cls.N_OUT))
        control[..., 3:] = cls._origin_outputs(func, *structure)
        return cls(central.width, central.height, g, control, *structure, smoothness=smoothness,
                   min_support=min_support, reference=control, base=central)

    @staticmethod
    def _origin_outputs(func: str) -> NDArray:
        """The point outputs of a line through the frame origin."""
        return np.zeros(3)

    @classmethod
    def from_camera(cls, camera, *structure, grid: SplineGrid | int | None = None, step: float = 4.0,
                    **fit_options) -> "SplineNoncentral":
        """Fit to any camera's ``rays(pixels)`` sampled every ``step`` pixels (valid ones);
        ``structure``: as :meth:`fit`."""
        func = f"{cls.__name__}.from_camera"
        Wd, Ht, q = image_grid(func, camera, "rays", step)
        rays, ok = camera.rays(q)
        if ok.sum() < 16:
            raise ValueError(f"{func}: camera gives only {int(ok.sum())} valid rays of the sampled pixels, need 16")
        return cls.fit(q[ok], rays[np.flatnonzero(ok)], Wd, Ht, *structure, grid=grid, **fit_options)

    # ------------------------------------------------------------ persistence

    def save(self, path) -> None:
        """Camera file with model ``"spline-noncentral"``; exact round trip through :meth:`load`."""
        from ..io.camera_file import write_camera_file

        arrays = spline_arrays(self)
        if self.base is not None:
            arrays["base_control"] = np.asarray(self.base.control)
        write_camera_file(path, {"model": self.MODEL, "width": self.width, "height": self.height,
                                 "grid": self.grid.to_dict(),
                                 "params": self._header_params()}, arrays)

    def _header_params(self) -> dict:
        out = {"smoothness": self.smoothness, "min_support": self.min_support}
        if self.base is not None:
            b = self.base
            out["base"] = {"fx": b.fx, "fy": b.fy, "cx": b.cx, "cy": b.cy,
                           "frame_rotation": None if b.frame_rotation is None else b.frame_rotation.tolist()}
        return out

    @classmethod
    def load(cls, path) -> "SplineNoncentral":
        from ..io.camera_file import read_camera_file

        func = f"{cls.__name__}.load"
        header, arrays = read_camera_file(path)
        if header["model"] != cls.MODEL:
            raise ValueError(f"{func}: model must be {cls.MODEL!r}, got {header['model']!r}")
        grid = grid_from_header(func, header)
        extra = ("axis_point", "axis_direction") if cls.axial else ()
        params = header.get("params")
        has_base = isinstance(params, dict) and "base" in params
        arrays = dict(arrays)
        base_control = arrays.pop("base_control", None)
        if has_base != (base_control is not None):
            raise ValueError(f"{func}: params 'base' and the array 'base_control' go together")
        check_header_keys(func, header, arrays, {"smoothness", "min_support", *extra, *(("base",) if has_base else ())})
        structure = [params[k] for k in extra]
        base = None
        if has_base:
            from .spline import SplineCentral

            b = params["base"]
            if not isinstance(b, dict) or set(b) != {"fx", "fy", "cx", "cy", "frame_rotation"}:
                raise ValueError(f"{func}: params 'base' must have the keys cx, cy, frame_rotation, fx, fy")
            base = SplineCentral(header["width"], header["height"], grid, base_control, b["fx"], b["fy"], b["cx"],
                                 b["cy"], frame_rotation=b["frame_rotation"])
        return cls(header["width"], header["height"], grid, arrays["control"], *structure,
                   smoothness=params["smoothness"],
                   support=arrays.get("support"), min_support=params["min_support"],
                   reference=arrays.get("reference"), base=base)

    def __repr__(self) -> str:
        g = self.grid
        on = "px" if self.base is None else "in the base's q"
        return f"{type(self).__name__}({self.width}x{self.height}, grid {g.nx}x{g.ny} spacing {g.hx:.4g} {on})"


@dataclass(frozen=True, eq=False, repr=False)
class SplineAxial(SplineNoncentral):
    """Axial camera: every pixel's line meets a fixed axis ``axis_point + s axis_direction``.

    The spline has four outputs per control, ``[h, s]``: the direction and the position of the
    line's point on the axis, so the axial constraint holds by construction. :meth:`rays`
    returns the points on the axis as origins. ``params`` = ``control.ravel()`` with
    ``control (ny, nx, 4)``; parameter ``4 (b nx + a) + k``, k over ``hx, hy, hz, s``.

    Args:
        width, height, grid, control: as :class:`SplineNoncentral` (control (ny, nx, 4)).
        axis_point: (3,) a point of the axis.
        axis_direction: (3,) its direction (normalised on construction).

    Construct with ``SplineAxial.fit(pixels, rays, width, height, axis_point, axis_direction)``
    or ``SplineAxial.from_camera(camera, axis_point, axis_direction)``.
    """

    MODEL: ClassVar[str] = "spline-axial"
    axial: ClassVar[bool] = True
    N_OUT: ClassVar[int] = 4

    axis_point: Any
    axis_direction: Any

    def __post_init__(self) -> None:
        super().__post_init__()
        a0 = as_float_array("SplineAxial", "axis_point", self.axis_point, (3,))
        a = as_float_array("SplineAxial", "axis_direction", self.axis_direction, (3,))
        if not np.linalg.norm(a) > 0:
            raise ValueError("SplineAxial: axis_direction must be non-zero")
        object.__setattr__(self, "axis_point", a0)
        object.__setattr__(self, "axis_direction", a / np.linalg.norm(a))

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(f"{k}[{b},{a}]" for b in range(self.grid.ny) for a in range(self.grid.nx)
                     for k in ("hx", "hy", "hz", "s"))

    def _x_basis(self) -> tuple[NDArray, NDArray]:
        return self.axis_point, self.axis_direction[None, :]

    def _origins(self, x: NDArray, d: NDArray) -> NDArray:
        return x

    @staticmethod
    def _fit_targets(d: NDArray, o: NDArray, axis_point, axis_direction) -> NDArray:
        """Directions and the axis position s of each line's closest approach to the axis."""
        a0 = as_float_array("SplineAxial.fit", "axis_point", axis_point, (3,))
        a = as_float_array("SplineAxial.fit", "axis_direction", axis_direction, (3,))
        a = a / np.linalg.norm(a)
        w0 = o - a0
        b = d @ a
        denom = 1.0 - b * b
        if np.any(denom < 1e-12):
            raise ValueError("SplineAxial.fit: a ray is parallel to the axis")
        return np.c_[d, (w0 @ a - b * np.sum(d * w0, axis=1)) / denom]

    def _native_axis(self) -> NDArray:
        return np.r_[self.axis_point, self.axis_direction]

    @staticmethod
    def _origin_outputs(func: str, axis_point=None, axis_direction=None) -> NDArray:
        """The axis position of the frame origin, which must be on the axis."""
        a0 = as_float_array(func, "axis_point", axis_point, (3,))
        a = as_float_array(func, "axis_direction", axis_direction, (3,))
        a = a / np.linalg.norm(a)
        s = -float(a0 @ a)
        if np.linalg.norm(a0 + s * a) > 1e-12 * (1.0 + np.linalg.norm(a0)):
            raise ValueError(f"{func}: the axis must pass through the frame origin (the central camera's centre)")
        return np.array([s])

    def _header_params(self) -> dict:
        return {**super()._header_params(), "axis_point": self.axis_point.tolist(),
                "axis_direction": self.axis_direction.tolist()}
