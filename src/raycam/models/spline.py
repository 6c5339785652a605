"""Continuous generic central camera: a stereographic plane warped by a cubic B-spline.

:class:`SplineCentral` maps a point ``P`` of the camera frame (x right, y down, z forward) to a
pixel in two steps::

    q     = (X, Y) / (|P| + Z)                 stereographic coordinates of the direction
    pixel = f * q + c + S(q)                   f = (fx, fy), c = (cx, cy): fixed structure

``q`` is defined for every direction except straight backwards (a field of view up to 360
degrees), and ``S`` is a tensor-product uniform cubic B-spline with two outputs (u, v) whose
control values, in pixels, are the model's ``params``. The spline alone is generic (any smooth
central camera is approximated to an error that falls with the knot spacing); ``f q + c`` is
the linear part a fit chooses once, so ``S`` holds only the deviation from a stereographic lens
and its smoothness penalty (second differences of the control values) is small for real lenses.

Grid (:class:`SplineGrid`): control point ``(a, b)`` (column a of ``nx``, row b of ``ny``) sits
at ``q = (x0 + (a - 1) hx, y0 + (b - 1) hy)``; the spline is defined on the domain
``[x0, x0 + (nx - 3) hx] x [y0, y0 + (ny - 3) hy]``, and each q is influenced by the 4 x 4
control points of its cell. ``params`` is ``control.ravel()`` with ``control`` of shape
``(ny, nx, 2)``, so parameter ``2 * (b * nx + a) + k`` is output k (0 = u, 1 = v) of control
``(a, b)``.

Frame: :class:`SplineCentral` may carry a fixed ``frame_rotation`` R (``spline_from_camera``):
the stereographic map is then applied to ``R @ P``, so the spline's own frame (where its grid
lives) and the camera frame the model is used in differ by that rotation. A calibrated spline
is re-expressed in the axes of its best-fitting parametric model (z that model's optical axis,
x towards +u) with :meth:`SplineCentral.rotated`, which only changes R: rays and pixels stay
exactly the same. (Rotating the control values instead cannot be exact: a rotation of the
direction is a Moebius map of q, which a B-spline over a fixed grid does not represent.)

Validity: ``project`` is valid for points off the origin, not straight behind the camera, whose
q lies inside the spline domain and where the map q -> pixel is locally one-to-one (positive
Jacobian determinant). Internally the spline continues linearly (C1) beyond its domain, so the
safeguarded Newton iteration of ``unproject`` never meets undefined values; the public outputs
are NaN with ``valid`` False there. ``in_domain`` is stricter: it also needs the control points
of the pixel's cell to be supported by the data the model was fitted on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_positive
from ..geometry.rays import Rays
from ._checks import finite_number, positive_int
from ._newton import newton_2d
from .camera import focal_on_axis, native_corner_pass

__all__ = ["SplineCentral", "SplineGrid", "stereographic", "stereographic_inverse"]

_NEWTON_ITERS = 60
_DEFAULT_COUNT = 12  # knot intervals along the longer axis of the data's q extent
_DEFAULT_SMOOTHNESS = 0.05
_FIT_SMOOTHNESS = 1e-6  # weight of the second differences in a noise-free least-squares fit
_MIN_SUPPORT = 0.5
_BACK_EPS = 1e-9  # |P| + Z below this fraction of |P|: straight backwards, undefined
_STARTS_PER_AXIS = 4  # per knot interval: the table of restarts for unproject


# ---------------------------------------------------------------- stereographic plane

def stereographic(points: NDArray, with_jacobian: bool = True):
    """q = (X, Y) / (|P| + Z) for (N,3) points. Returns q (N,2), ok (N,), dq_dP (N,2,3) or None.

    ``ok`` is False at the origin and within ``_BACK_EPS`` of straight backwards.
    """
    n = np.linalg.norm(points, axis=1)
    s = n + points[:, 2]
    ok = (n > 0) & (s > _BACK_EPS * n)
    ss = np.where(ok, s, 1.0)
    q = points[:, :2] / ss[:, None]
    if not with_jacobian:
        return q, ok, None
    ns = np.where(ok, n, 1.0)
    ds = points / ns[:, None]
    ds[:, 2] += 1.0
    J = np.zeros((len(points), 2, 3))
    J[:, 0, 0] = J[:, 1, 1] = 1.0 / ss
    J -= q[:, :, None] * ds[:, None, :] / ss[:, None, None]
    return q, ok, J


def stereographic_inverse(q: NDArray, with_jacobian: bool = False):
    """Unit directions (N,3) of stereographic coordinates q (N,2), and dd_dq (N,3,2) or None."""
    r2 = np.sum(q * q, axis=1)
    D = 1.0 + r2
    d = np.stack([2 * q[:, 0], 2 * q[:, 1], 1.0 - r2], axis=1) / D[:, None]
    if not with_jacobian:
        return d, None
    J = np.empty((len(q), 3, 2))
    D2 = D * D
    J[:, 0, 0] = 2 / D - 4 * q[:, 0] ** 2 / D2
    J[:, 1, 1] = 2 / D - 4 * q[:, 1] ** 2 / D2
    J[:, 0, 1] = J[:, 1, 0] = -4 * q[:, 0] * q[:, 1] / D2
    J[:, 2, 0] = -4 * q[:, 0] / D2
    J[:, 2, 1] = -4 * q[:, 1] / D2
    return d, J


# ---------------------------------------------------------------- uniform cubic B-spline

def _basis(s: NDArray) -> tuple[NDArray, NDArray]:
    """Uniform cubic B-spline weights (N,4) and their derivatives d/ds at s in [0, 1]."""
    s2, s3, m = s * s, s * s * s, 1.0 - s
    w = np.stack([m * m * m, 3 * s3 - 6 * s2 + 4, -3 * s3 + 3 * s2 + 3 * s + 1, s3], axis=1) / 6.0
    dw = np.stack([-m * m, 3 * s2 - 4 * s, -3 * s2 + 2 * s + 1, s2], axis=1) / 2.0
    return w, dw


def _axis(t: NDArray, n: int) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """First control index (N,), weights (N,4) and d weights / dt (N,4) along one axis.

    ``t`` is in knot intervals from the domain start; the domain is [0, n - 3]. Beyond it the
    weights continue linearly from the edge (so the spline is C1 everywhere). Also returns
    whether t is inside the domain.
    """
    tc = np.clip(t, 0.0, n - 3.0)
    i = np.minimum(np.floor(tc).astype(np.int64), n - 4)
    w, dw = _basis(tc - i)
    w = w + dw * (t - tc)[:, None]
    inside = (t >= 0.0) & (t <= n - 3.0)
    return i, w, dw, inside


@dataclass(frozen=True)
class SplineGrid:
    """The control grid of a uniform cubic B-spline over the stereographic plane.

    Args:
        x0, y0: start of the spline domain in q.
        hx, hy: knot spacing in q, > 0.
        nx, ny: control points per axis, >= 4 (the domain has ``n - 3`` intervals).
    """

    x0: float
    y0: float
    hx: float
    hy: float
    nx: int
    ny: int

    def __post_init__(self) -> None:
        for nm in ("x0", "y0"):
            object.__setattr__(self, nm, finite_number("SplineGrid", nm, getattr(self, nm)))
        for nm in ("hx", "hy"):
            object.__setattr__(self, nm, check_positive("SplineGrid", nm, getattr(self, nm)))
        for nm in ("nx", "ny"):
            v = positive_int("SplineGrid", nm, getattr(self, nm))
            if v < 4:
                raise ValueError(f"SplineGrid: {nm} must be >= 4 (a cubic needs 4 control points), got {v}")
            object.__setattr__(self, nm, v)

    @property
    def n_controls(self) -> int:
        return self.nx * self.ny

    @property
    def domain(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the q region the spline is defined on."""
        return (self.x0, self.x0 + (self.nx - 3) * self.hx, self.y0, self.y0 + (self.ny - 3) * self.hy)

    @classmethod
    def covering(cls, directions: ArrayLike, *, count: int | None = None,
                 spacing: float | None = None) -> "SplineGrid":
        """A grid whose domain covers the stereographic image of ``directions`` with margin.

        Args:
            directions: (N,3) directions (any length) the domain must cover.
            count: knot intervals along the longer side of the data's q extent (default 12).
            spacing: knot spacing in q instead of ``count`` (square cells either way).

        The domain is the data's bounding box grown by half a spacing on every side, rounded
        up to whole intervals and centred on the box.
        """
        func = "SplineGrid.covering"
        d = as_float_array(func, "directions", directions, (None, 3), min_rows=1)
        if count is not None and spacing is not None:
            raise ValueError(f"{func}: give count or spacing, not both")
        q, ok, _ = stereographic(d, False)
        if not ok.any():
            raise ValueError(f"{func}: directions hold no usable direction (zero or straight backwards)")
        q = q[ok]
        lo, hi = q.min(axis=0), q.max(axis=0)
        ext = hi - lo
        if spacing is None:
            count = _DEFAULT_COUNT if count is None else positive_int(func, "count", count)
            h = max(float(ext.max()), 1e-6) / count
        else:
            h = check_positive(func, "spacing", spacing)
        n_int = np.ceil(ext / h + 1.0 - 1e-9).astype(int)  # + one interval: half a spacing each side
        start = 0.5 * (lo + hi) - 0.5 * n_int * h
        return cls(float(start[0]), float(start[1]), h, h, int(n_int[0]) + 3, int(n_int[1]) + 3)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "spline", "x0": self.x0, "y0": self.y0, "hx": self.hx, "hy": self.hy,
                "nx": self.nx, "ny": self.ny}

    def weights(self, q: NDArray, with_derivatives: bool = False):
        """Compact tensor-product weights of q (N,2).

        Returns:
            indices: (N,16) flat control indices ``b * nx + a``.
            weights: (N,16).
            dweights_dq: (N,16,2) or None.
            inside: (N,) q inside the domain.
        """
        ix, wx, dwx, inx = _axis((q[:, 0] - self.x0) / self.hx, self.nx)
        iy, wy, dwy, iny = _axis((q[:, 1] - self.y0) / self.hy, self.ny)
        offsets = (np.arange(4)[:, None] * self.nx + np.arange(4)).ravel()
        idx = (iy * self.nx + ix)[:, None] + offsets
        w = (wy[:, :, None] * wx[:, None, :]).reshape(-1, 16)
        dw = None
        if with_derivatives:
            dw = np.empty((len(q), 16, 2))
            dw[:, :, 0] = (wy[:, :, None] * (dwx / self.hx)[:, None, :]).reshape(-1, 16)
            dw[:, :, 1] = ((dwy / self.hy)[:, :, None] * wx[:, None, :]).reshape(-1, 16)
        return idx, w, dw, inx & iny

    def table(self, per_interval: int) -> NDArray:
        """(M,2) a regular table of grid coordinates over the domain, ``per_interval`` steps
        per knot interval along each axis (edges included)."""
        x_min, x_max, y_min, y_max = self.domain
        xs = np.linspace(x_min, x_max, (self.nx - 3) * per_interval + 1)
        ys = np.linspace(y_min, y_max, (self.ny - 3) * per_interval + 1)
        return np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)

    def cell_controls(self, q: NDArray) -> NDArray:
        """(N,4) flat indices of the 4 inner control points of each q's cell (the heaviest)."""
        idx = self.weights(q)[0].reshape(-1, 4, 4)
        return idx[:, 1:3, 1:3].reshape(-1, 4)

    def second_differences(self):
        """Sparse (R, nx*ny) operator of the second differences of a scalar control field.

        Rows: along x for every row b (``nx - 2`` each), then along y for every column a.
        """
        from scipy import sparse

        nx, ny = self.nx, self.ny
        grid = np.arange(nx * ny).reshape(ny, nx)
        triples = [np.stack([grid[:, :-2], grid[:, 1:-1], grid[:, 2:]], -1).reshape(-1, 3),
                   np.stack([grid[:-2, :], grid[1:-1, :], grid[2:, :]], -1).reshape(-1, 3)]
        t = np.concatenate(triples)
        rows = np.repeat(np.arange(len(t)), 3)
        vals = np.tile([1.0, -2.0, 1.0], len(t))
        return sparse.csr_matrix((vals, (rows, t.ravel())), shape=(len(t), nx * ny))


def grid_support(grid: SplineGrid, coords: NDArray) -> NDArray:
    """(ny, nx) sum of each control point's B-spline weights over the grid coordinates (N,2)."""
    idx, w, _, _ = grid.weights(coords)
    s = np.zeros(grid.n_controls)
    np.add.at(s, idx.ravel(), w.ravel())
    return s.reshape(grid.ny, grid.nx)


@lru_cache(maxsize=16)
def _second_differences(grid: SplineGrid, n_out: int):
    """The second differences of the control values (n_out per control point), CSR and dense
    (R,P), per grid (an adjustment evaluates the regularisation of one grid hundreds of times)."""
    from scipy import sparse as sp

    J = sp.kron(grid.second_differences(), sp.identity(n_out), format="csr")
    Jd = J.toarray()
    J.data.flags.writeable = False
    Jd.flags.writeable = False
    return J, Jd


def smoothness_residuals(grid: SplineGrid, params: NDArray, reference: NDArray | None, weight: float,
                         n_out: int, sparse: bool):
    """``weight * (D kron I_n_out) (params - reference)`` and its Jacobian (dense or CSR)."""
    J, Jd = _second_differences(grid, n_out)
    dev = params if reference is None else params - reference.ravel()
    return weight * (J @ dev), (J * weight if sparse else Jd * weight)


def grid_from_header(func: str, header: dict) -> SplineGrid:
    """The :class:`SplineGrid` of a camera file's ``grid`` entry (``SplineGrid.to_dict``)."""
    g = dict(header.get("grid") or {})
    if g.pop("type", None) != "spline" or set(g) != {"x0", "y0", "hx", "hy", "nx", "ny"}:
        raise ValueError(f"{func}: grid must have type 'spline' and the keys x0, y0, hx, hy, nx, ny, "
                         f"got {sorted(header.get('grid') or {})}")
    return SplineGrid(**g)


def check_header_keys(func: str, header: dict, arrays: dict, want_params: set[str]) -> None:
    """``params`` has exactly ``want_params``; the arrays are control (+ support, reference)."""
    params = header["params"]
    if not isinstance(params, dict) or set(params) != want_params:
        raise ValueError(f"{func}: params must have the keys {sorted(want_params)}, got "
                         f"{sorted(params) if isinstance(params, dict) else type(params).__name__}")
    if set(arrays) - {"support", "reference"} != {"control"}:
        raise ValueError(f"{func}: arrays must be 'control' and optionally 'support', 'reference', "
                         f"got {sorted(arrays)}")


def check_spline_fields(obj, n_out: int) -> None:
    """Validate and coerce the fields a spline model shares (frozen dataclass ``obj``):
    width, height, grid, control (ny, nx, n_out), support, reference, smoothness, min_support."""
    name = type(obj).__name__
    for nm in ("width", "height"):
        object.__setattr__(obj, nm, positive_int(name, nm, getattr(obj, nm)))
    if not isinstance(obj.grid, SplineGrid):
        raise TypeError(f"{name}: grid must be a SplineGrid, got {type(obj.grid).__name__}")
    g = obj.grid
    for nm, shape in (("control", (g.ny, g.nx, n_out)), ("support", (g.ny, g.nx)), ("reference", (g.ny, g.nx, n_out))):
        if nm == "control" or getattr(obj, nm) is not None:
            a = as_float_array(name, nm, getattr(obj, nm), shape)
            a.setflags(write=False)
            object.__setattr__(obj, nm, a)
    for nm in ("smoothness", "min_support"):
        object.__setattr__(obj, nm, check_positive(name, nm, getattr(obj, nm), allow_zero=True))


def image_grid(func: str, camera, method: str, step: float) -> tuple[int, int, NDArray]:
    """width, height and the (M,2) pixels every ``step`` pixels (last row and column
    included) of a camera that must have ``width``, ``height`` and ``method``."""
    for nm in ("width", "height", method):
        if not hasattr(camera, nm):
            raise TypeError(f"{func}: camera must have width, height and {method}, got {type(camera).__name__}")
    step = check_positive(func, "step", step)
    W, H = int(camera.width), int(camera.height)
    us = np.unique(np.r_[np.arange(0.0, W - 1, step), W - 1.0])
    vs = np.unique(np.r_[np.arange(0.0, H - 1, step), H - 1.0])
    return W, H, np.stack(np.meshgrid(us, vs), -1).reshape(-1, 2)


def spline_arrays(model) -> dict[str, NDArray]:
    """control and, when set, support and reference: the sidecar of a spline camera file."""
    return {nm: np.asarray(getattr(model, nm)) for nm in ("control", "support", "reference")
            if getattr(model, nm) is not None}


# ---------------------------------------------------------------- the model

def _rotation(func: str, name: str, R: ArrayLike) -> NDArray:
    """A (3,3) float array that must be a rotation matrix (orthonormal to 1e-9, det +1)."""
    R = as_float_array(func, name, R, (3, 3))
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-9 or np.linalg.det(R) <= 0:
        raise ValueError(f"{func}: {name} must be a rotation matrix (orthonormal, det +1)")
    return R


def _nan_where(valid: NDArray, *arrays: NDArray | None) -> None:
    for a in arrays:
        if a is not None:
            a[~valid] = np.nan


@dataclass(frozen=True, eq=False)
class _SplineModel:
    """The fields and methods the spline models share: a grid, control values with
    ``N_OUT`` outputs, their data support, the smoothness penalty and its reference."""

    N_OUT: ClassVar[int]

    width: int
    height: int
    grid: SplineGrid
    control: Any
    smoothness: float = field(default=_DEFAULT_SMOOTHNESS, kw_only=True)
    support: Any = field(default=None, kw_only=True)
    min_support: float = field(default=_MIN_SUPPORT, kw_only=True)
    reference: Any = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        check_spline_fields(self, self.N_OUT)

    @property
    def params(self) -> NDArray[np.float64]:
        """(P,) = control.ravel(), P = N_OUT nx ny (see the module docstring for the order)."""
        return self.control.ravel().copy()

    def with_params(self, params: ArrayLike):
        """A model with the same structure (grid, fixed parts, support, reference) and new
        control values."""
        p = as_float_array(f"{type(self).__name__}.with_params", "params", params,
                           (self.N_OUT * self.grid.n_controls,))
        return self._replace(control=p.reshape(self.grid.ny, self.grid.nx, self.N_OUT))

    def _replace(self, **changes):
        import dataclasses

        return dataclasses.replace(self, **changes)

    def regularisation(self, *, sparse: bool = False):
        """Smoothness penalty: weighted second differences of the control values.

        ``residuals = smoothness * D2 @ (params - reference)``: for every second difference
        of ``D`` (along x on every grid row, then along y on every grid column,
        :meth:`SplineGrid.second_differences`) its ``N_OUT`` components in turn. The
        residuals are in the unit of the control values (pixels for :class:`SplineCentral`)
        and zero when ``control - reference`` is affine in the grid coordinates; appended to
        pixel residuals (each weighted 1) they act as a Gaussian prior of standard deviation
        ``sigma_px / smoothness`` on every second difference of the deviation from the
        reference (the start of ``fit``), so the penalty does not pull a strongly curved lens
        (a fisheye) towards a stereographic one.

        Returns:
            residuals: (R,) with R = N_OUT (ny (nx - 2) + nx (ny - 2)).
            d_residuals_dparams: (R,P), dense (or scipy CSR with ``sparse=True``).
        """
        return smoothness_residuals(self.grid, self.params, self.reference, self.smoothness, self.N_OUT, sparse)


@dataclass(frozen=True, eq=False)
class SplineCentral(_SplineModel):
    """Central camera: stereographic direction coordinates warped by a cubic B-spline.

    ``pixel = f * q + c + S(q)`` with ``q = (X, Y) / (|P| + Z)`` (see the module docstring).

    Args:
        width, height: image size in pixels.
        grid: the :class:`SplineGrid` of the control points.
        control: (ny, nx, 2) control values in pixels (u, v outputs); the ``params``.
        fx, fy, cx, cy: the fixed linear part, in pixels.
        smoothness: weight of :meth:`regularisation` (dimensionless, >= 0).
        support: optional (ny, nx) data support per control point (sum of the B-spline
            weights of the observations the model was fitted on); None: everything counts as
            supported.
        min_support: a pixel is :meth:`in_domain` when the 4 inner control points of its
            cell each have at least this support.
        reference: optional (ny, nx, 2) control values the smoothness penalty is measured
            from (:meth:`regularisation` penalises the second differences of
            ``control - reference``); None: zero. :meth:`fit` sets it to its result, so a
            spline started from a parametric model keeps that model's shape as its prior.
        frame_rotation: optional (3,3) rotation ``spline_from_camera``: a point P of the
            camera frame is mapped to q through ``frame_rotation @ P`` (see the module
            docstring, "Frame"); None: the identity (the camera frame is the spline's).
            A corner calibration sets it so that the camera frame has the axes of the
            best-fitting parametric model (:meth:`rotated`).

    Construct with :meth:`from_camera` or :meth:`fit`; :meth:`with_params` keeps the structure.
    """

    MODEL: ClassVar[str] = "spline-central"
    central: ClassVar[bool] = True
    axial: ClassVar[bool] = False

    N_OUT: ClassVar[int] = 2

    fx: float
    fy: float
    cx: float
    cy: float
    frame_rotation: Any = field(default=None, kw_only=True)
    _starts: Any = field(init=False, repr=False, default=None)
    _uv: Any = field(init=False, repr=False, default=None)

    def __post_init__(self) -> None:
        name = "SplineCentral"
        super().__post_init__()
        for nm in ("fx", "fy"):
            object.__setattr__(self, nm, check_positive(name, nm, getattr(self, nm)))
        for nm in ("cx", "cy"):
            object.__setattr__(self, nm, finite_number(name, nm, getattr(self, nm)))
        if self.frame_rotation is not None:
            R = _rotation(name, "frame_rotation", self.frame_rotation)
            R.setflags(write=False)
            object.__setattr__(self, "frame_rotation", R)

    def rotated(self, new_from_old: ArrayLike) -> "SplineCentral":
        """The same camera in a rotated camera frame: ``x_new = new_from_old @ x_old``.

        Only :attr:`frame_rotation` changes (to ``frame_rotation @ new_from_old.T``), so
        ``rotated(R).project(R @ P)`` equals ``project(P)`` and the rays of every pixel are
        rotated by R, to rounding. Poses ``cam_from_target`` of the old frame become
        ``new_from_old @ cam_from_target``.
        """
        R = _rotation("SplineCentral.rotated", "new_from_old", new_from_old)
        old = np.eye(3) if self.frame_rotation is None else self.frame_rotation
        return self._replace(frame_rotation=old @ R.T)

    def _to_camera(self, d: NDArray) -> NDArray:
        """Directions (N,3) of the spline's frame in the camera frame."""
        return d if self.frame_rotation is None else d @ self.frame_rotation

    # ------------------------------------------------------------ parameters

    @property
    def param_names(self) -> tuple[str, ...]:
        """``"u[b,a]"`` / ``"v[b,a]"``: output u or v of control point column a, row b."""
        return tuple(f"{k}[{b},{a}]" for b in range(self.grid.ny) for a in range(self.grid.nx) for k in "uv")

    def with_support(self, pixels: ArrayLike | None, *, min_support: float | None = None) -> "SplineCentral":
        """Record the data support of each control point from observed pixels.

        The support of a control point is the sum of its B-spline weights over the pixels
        (unprojected by this model); pixels that do not unproject count nowhere. ``None``
        forgets the support (every pixel that unprojects is then :meth:`in_domain`).
        """
        if pixels is None:
            return self._replace(support=None)
        q, ok = self._pixels_to_q(pixels, "SplineCentral.with_support")
        return self._replace(support=self._support_of(q[ok]),
                             min_support=self.min_support if min_support is None else min_support)

    def _support_of(self, q: NDArray) -> NDArray:
        return grid_support(self.grid, q)

    # ------------------------------------------------------------ the map q -> pixel

    @property
    def _control_uv(self) -> tuple[NDArray, NDArray]:
        """The u and v control values as two contiguous flat arrays (cached)."""
        if self._uv is None:
            c = self.control.reshape(-1, 2)
            object.__setattr__(self, "_uv", (np.ascontiguousarray(c[:, 0]), np.ascontiguousarray(c[:, 1])))
        return self._uv

    def _warp(self, q: NDArray, with_jacobian: bool):
        """pixel (N,2), inside (N,), dpixel_dq (N,2,2) or None, indices (N,16), weights (N,16)."""
        idx, w, dw, inside = self.grid.weights(q, with_jacobian)
        Cu, Cv = self._control_uv[0][idx], self._control_uv[1][idx]  # (N,16) each
        pix = np.empty((len(q), 2))
        pix[:, 0] = self.fx * q[:, 0] + self.cx + np.sum(w * Cu, axis=1)
        pix[:, 1] = self.fy * q[:, 1] + self.cy + np.sum(w * Cv, axis=1)
        J = None
        if with_jacobian:
            J = np.empty((len(q), 2, 2))
            J[:, 0, 0] = self.fx + np.sum(Cu * dw[:, :, 0], axis=1)
            J[:, 0, 1] = np.sum(Cu * dw[:, :, 1], axis=1)
            J[:, 1, 0] = np.sum(Cv * dw[:, :, 0], axis=1)
            J[:, 1, 1] = self.fy + np.sum(Cv * dw[:, :, 1], axis=1)
        return pix, inside, J, idx, w

    @staticmethod
    def _det(J: NDArray) -> NDArray:
        return J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]

    def _native(self) -> tuple:
        """The arguments describing this spline to raycam._core (``spline_central.h``)."""
        g, R = self.grid, self.frame_rotation
        frame = np.zeros(0) if R is None else np.ascontiguousarray(R, dtype=float).ravel()
        return (g.x0, g.y0, g.hx, g.hy, g.nx, g.ny, self.fx, self.fy, self.cx, self.cy, frame,
                np.ascontiguousarray(self.control, dtype=float).ravel())

    def native_corner_blocks(self, points: NDArray, pixels: NDArray, view: NDArray, R: NDArray, t: NDArray,
                             loss: int, loss_scale: float, jacobian: bool, intrinsics: bool):
        """The corner bundle adjustment's pass over the corners, in C++
        (:mod:`raycam.calib.corner_bundle`, whose NumPy route is the oracle).

        Args:
            points, pixels: (M,3) target points, (M,2) observed pixels.
            view: (M,) int64 view of each corner; R, t: (V,3,3), (V,3) poses cam_from_target.
            loss: 0 squared, 1 Huber, 2 Cauchy (scale ``loss_scale`` px).
            jacobian: also the Gauss-Newton blocks; intrinsics: with those of the parameters.

        Returns:
            cost (without the regularisation), errors (M,) (inf where not projectable), and with
            ``jacobian`` U (P,P), gk (P,), W (V,P,6), Vb (V,6,6), gp (V,6) (U, gk, W zero unless
            ``intrinsics``).
        """
        from .. import _core

        return native_corner_pass(_core.spline_central_corner_blocks, self._native(), 2 * self.grid.n_controls,
                                  points, pixels, view, R, t, loss, loss_scale, jacobian, intrinsics)

    # ------------------------------------------------------------ projection

    def _project(self, P: NDArray, jac: bool):
        """pixels (N,2), valid (N,), dpixel_dpoint (N,2,3) or None, indices and weights (N,16),
        in C++ (``spline_central.h``; the tests hold the NumPy oracle)."""
        from .. import _core

        n = len(P)
        pix, valid = np.empty((n, 2)), np.empty(n, bool)
        dp = np.empty((n, 2, 3)) if jac else np.zeros(0)
        idx, w = np.empty((n, 16), np.int64), np.empty((n, 16))
        _core.spline_central_project(*self._native(), np.ascontiguousarray(P, dtype=float), pix, valid,
                                     dp.reshape(-1), idx, w)
        return pix, valid, dp if jac else None, idx, w

    def project(self, points_cam: ArrayLike, *, return_jacobian: bool = False):
        """Project points in the camera frame to pixels.

        Args:
            points_cam: (N,3) or (3,) points (x right, y down, z forward).
            return_jacobian: also return the Jacobians (dense in the parameters).

        Returns:
            pixels: (N,2) (u, v), NaN where not ``valid``.
            valid: (N,) bool: off the origin, not straight backwards, q inside the spline
                domain, locally one-to-one.
            dpixel_dpoint: (N,2,3), only with ``return_jacobian``.
            dpixel_dparams: (N,2,P), only with ``return_jacobian``; at most 32 non-zero
                entries per point (:meth:`project_compact` gives them without the zeros).
        """
        P = as_float_array("SplineCentral.project", "points_cam", points_cam, [(None, 3), (3,)])
        single = P.ndim == 1
        pix, valid, dp, idx, w = self._project(np.atleast_2d(P), bool(return_jacobian))
        if not return_jacobian:
            _nan_where(valid, pix)
            out = (pix, valid)
        else:
            dk = self.dense_param_jacobian(idx, w)
            _nan_where(valid, pix, dp, dk)
            out = (pix, valid, dp, dk)
        return tuple(o[0] for o in out) if single else out

    def project_compact(self, points_cam: ArrayLike):
        """Projection with the parameter Jacobian in compact form (for sparse normal equations).

        Returns:
            pixels: (N,2), NaN where not ``valid``.
            valid: (N,) bool, as :meth:`project`.
            dpixel_dpoint: (N,2,3).
            indices: (N,16) flat control indices ``b * nx + a`` (the 16 control points of the
                point's cell; -1 where not valid).
            weights: (N,16): ``d pixel[k] / d params[2 * indices[n, j] + k] = weights[n, j]``
                for k = 0 (u), 1 (v); the derivative with respect to every other parameter
                is zero.
        """
        P = as_float_array("SplineCentral.project_compact", "points_cam", points_cam, (None, 3))
        pix, valid, dp, idx, w = self._project(P, True)
        _nan_where(valid, pix, dp, w)
        idx = np.where(valid[:, None], idx, -1)
        return pix, valid, dp, idx, w

    def dense_param_jacobian(self, indices: NDArray, weights: NDArray) -> NDArray:
        """Expand the compact form (indices (N,16), weights (N,16)) into (N,2,P)."""
        n = len(indices)
        out = np.zeros((n, 2, 2 * self.grid.n_controls))
        rows = np.repeat(np.arange(n), 16)
        ok = indices.ravel() >= 0
        for k in (0, 1):
            out[rows[ok], k, 2 * indices.ravel()[ok] + k] = weights.ravel()[ok]
        return out

    # ------------------------------------------------------------ unprojection

    def _start_table(self):
        """Pixels of a table of q inside the domain, for restarting Newton."""
        if self._starts is None:
            q = self.grid.table(_STARTS_PER_AXIS)
            pix, _, J, _, _ = self._warp(q, True)
            keep = self._det(J) > 0
            object.__setattr__(self, "_starts", (q[keep], pix[keep]))
        return self._starts

    def _newton(self, target: NDArray, q: NDArray):
        """Damped Newton on f q + c + S(q) = target. Returns q (N,2), converged (N,)."""
        def fun(z, jac):
            pix, _, J, _, _ = self._warp(z, jac)
            return pix, J

        tol = 2e-13 * (1.0 + np.abs(target).max(axis=1))
        return newton_2d(fun, target, q, tol, iters=_NEWTON_ITERS, backtracks=30)

    def _pixels_to_q(self, pixels: ArrayLike, func: str):
        """q (N,2) and valid (N,) of pixels: converged, inside the domain, one-to-one. In C++
        (``spline_central.h``, ``pixel_to_q``; :meth:`_pixels_to_q_numpy` is the tests' reference)."""
        from .. import _core

        p = np.atleast_2d(as_float_array(func, "pixels", pixels, [(None, 2), (2,)]))
        q, valid = np.empty((len(p), 2)), np.empty(len(p), bool)
        none = np.zeros((0, 2))
        _core.spline_central_pixels_to_q(*self._native(), none, none, p, q, valid)
        if not valid.all():  # again with the table of restarts (built once, only when needed)
            bad = np.flatnonzero(~valid)
            tq, tp = self._start_table()
            qb, vb = np.empty((len(bad), 2)), np.empty(len(bad), bool)
            _core.spline_central_pixels_to_q(*self._native(), np.ascontiguousarray(tq), np.ascontiguousarray(tp),
                                             np.ascontiguousarray(p[bad]), qb, vb)
            q[bad], valid[bad] = qb, vb
        return q, valid

    def _pixels_to_q_numpy(self, pixels: ArrayLike, func: str = "SplineCentral._pixels_to_q_numpy"):
        """The NumPy reference of :meth:`_pixels_to_q` (damped Newton, table restarts)."""
        p = np.atleast_2d(as_float_array(func, "pixels", pixels, [(None, 2), (2,)]))
        f, c = np.array([self.fx, self.fy]), np.array([self.cx, self.cy])
        q, ok = self._newton(p, (p - c) / f)
        if not ok.all():  # restart from the nearest pixel of the start table
            bad = np.flatnonzero(~ok)
            tq, tp = self._start_table()
            if len(tq):
                from scipy.spatial import cKDTree

                near = cKDTree(tp).query(p[bad])[1]
                q2, ok2 = self._newton(p[bad], tq[near])
                q[bad[ok2]], ok[bad[ok2]] = q2[ok2], True
        _, inside, J, _, _ = self._warp(q, True)
        return q, ok & inside & (self._det(J) > 0)

    def unproject(self, pixels: ArrayLike):
        """Unit ray directions of pixels.

        Args:
            pixels: (N,2) or (2,) pixels (u, v), (0,0) the centre of the top-left pixel.

        Returns:
            directions: (N,3) unit vectors in the camera frame, NaN where not ``valid``.
            valid: (N,) bool: the safeguarded Newton iteration converged (residual below
                2e-13 relative to the pixel's size) to a q inside the spline domain where the map is one-to-one.
        """
        single = np.ndim(pixels) == 1
        q, valid = self._pixels_to_q(pixels, "SplineCentral.unproject")
        d = self._to_camera(stereographic_inverse(q)[0])
        _nan_where(valid, d)
        return (d[0], valid[0]) if single else (d, valid)

    def rays(self, pixels: ArrayLike) -> tuple[Rays, NDArray[np.bool_]]:
        """Rays of pixels: origins (0,0,0), unit directions; NaN rows where not ``valid``."""
        single = np.ndim(pixels) == 1
        q, valid = self._pixels_to_q(pixels, "SplineCentral.rays")
        d = self._to_camera(stereographic_inverse(q)[0])
        _nan_where(valid, d)
        o = np.zeros_like(d)
        o[~valid] = np.nan
        r = Rays.__new__(Rays)
        r.origins, r.directions = o, d
        return r, (valid[0] if single else valid)

    def in_domain(self, pixels: ArrayLike) -> NDArray[np.bool_]:
        """(N,) bool: the pixel unprojects and the 4 inner control points of its cell each
        have data support >= ``min_support`` (always, without recorded support)."""
        q, valid = self._pixels_to_q(pixels, "SplineCentral.in_domain")
        if self.support is not None and valid.any():
            s = self.support.ravel()[self.grid.cell_controls(q[valid])]
            valid[np.flatnonzero(valid)] = (s >= self.min_support).all(axis=1)
        return valid[0] if np.ndim(pixels) == 1 else valid

    # ------------------------------------------------------------ uncertainty

    def ray_uncertainty(self, pixels: ArrayLike, param_covariance: ArrayLike, *, chunk: int = 2048):
        """First-order angular standard deviation of each pixel's ray.

        At a fixed pixel p, q solves F(q, params) = p, so dq/dparams = -(dF/dq)^-1 dF/dparams
        and d direction / dparams = dd/dq dq/dparams (32 non-zero columns). The returned
        sigma is sqrt(trace(J Sigma J^T)), the RMS angle (radians) between the perturbed and
        the nominal ray when params ~ N(params, param_covariance).

        Args:
            pixels: (N,2) or (2,) pixels.
            param_covariance: (P,P) covariance of :attr:`params`.

        Returns:
            sigma_rad: (N,) NaN where not ``valid``.
            valid: (N,) bool, as :meth:`unproject`.
        """
        func = "SplineCentral.ray_uncertainty"
        P = 2 * self.grid.n_controls
        cov = as_float_array(func, "param_covariance", param_covariance, (P, P))
        single = np.ndim(pixels) == 1
        q, valid = self._pixels_to_q(pixels, func)
        sigma = np.full(len(q), np.nan)
        rows = np.flatnonzero(valid)
        for s in range(0, len(rows), chunk):
            r = rows[s:s + chunk]
            _, _, J, idx, w = self._warp(q[r], True)
            _, dd_dq = stereographic_inverse(q[r], True)
            Jinv = np.linalg.inv(J)
            # d q / d params[2 idx_j + k] = -Jinv[:, :, k] w_j; columns ordered (j, k)
            dq = -(Jinv[:, :, None, :] * w[:, None, :, None]).reshape(len(r), 2, 32)
            dd = dd_dq @ dq  # (n,3,32)
            cols = (2 * idx[:, :, None] + np.arange(2)).reshape(len(r), 32)
            sub = cov[cols[:, :, None], cols[:, None, :]]
            sigma[r] = np.sqrt(np.maximum(np.einsum("nij,njk,nik->n", dd, sub, dd), 0.0))
        return (sigma[0], valid[0]) if single else (sigma, valid)

    # ------------------------------------------------------------ fitting

    @classmethod
    def fit(cls, pixels: ArrayLike, directions: ArrayLike, width: int, height: int, *,
            grid: SplineGrid | int | None = None, spacing: float | None = None,
            fit_smoothness: float = _FIT_SMOOTHNESS, smoothness: float = _DEFAULT_SMOOTHNESS,
            min_support: float = _MIN_SUPPORT) -> "SplineCentral":
        """Least-squares spline through pixel/direction pairs of a central camera.

        The linear part ``f q + c`` is the least-squares affine (diagonal) fit of the pixels
        against q; the control values then solve the linear problem
        ``min sum |f q + c + S(q) - pixel|^2 + fit_smoothness^2 sum |second differences|^2``
        exactly (a sparse normal-equation solve). The support of each control point is
        recorded from the q of the pairs, and the result is its own smoothness ``reference``.

        Args:
            pixels: (N,2) pixels.
            directions: (N,3) their ray directions (any length, central camera at the origin).
            width, height: image size.
            grid: a :class:`SplineGrid`, or a knot count for :meth:`SplineGrid.covering`
                (default 12 intervals along the longer side of the data's q extent).
            spacing: knot spacing in q instead of a count.
            fit_smoothness: weight of the second differences in this fit (small: they only
                decide control values the data leaves free).
            smoothness: the model's :meth:`regularisation` weight.
            min_support: see :class:`SplineCentral`.
        """
        from scipy import sparse as sp
        from scipy.sparse.linalg import spsolve

        func = "SplineCentral.fit"
        p = as_float_array(func, "pixels", pixels, (None, 2), min_rows=3)
        d = as_float_array(func, "directions", directions, (len(p), 3))
        fs = check_positive(func, "fit_smoothness", fit_smoothness)
        q, ok, _ = stereographic(d, False)
        if not ok.all():
            raise ValueError(f"{func}: directions must be non-zero and not straight backwards, "
                             f"got a bad row {int(np.flatnonzero(~ok)[0])}")
        if not isinstance(grid, SplineGrid):
            grid = SplineGrid.covering(d, count=grid, spacing=spacing)
        elif spacing is not None:
            raise ValueError(f"{func}: give a SplineGrid or a spacing, not both")
        lin = []
        for k in (0, 1):  # pixel_k ~ f_k q_k + c_k
            A = np.c_[q[:, k], np.ones(len(q))]
            lin.append(np.linalg.lstsq(A, p[:, k], rcond=None)[0])
        (fx, cx), (fy, cy) = lin
        if fx <= 0 or fy <= 0:
            raise ValueError(f"{func}: pixels must increase with q (x right, y down), got f = ({fx:.3g}, {fy:.3g})")
        idx, w, _, inside = grid.weights(q)
        if not inside.all():
            raise ValueError(f"{func}: grid must cover the data, got {int((~inside).sum())} direction(s) outside its domain")
        nc = grid.n_controls
        W = sp.csr_matrix((w.ravel(), (np.repeat(np.arange(len(q)), 16), idx.ravel())), shape=(len(q), nc))
        D = grid.second_differences()
        N = (W.T @ W + fs * fs * (D.T @ D)).tocsc()
        b = p - np.array([fx, fy]) * q - np.array([cx, cy])
        control = np.stack([spsolve(N, W.T @ b[:, k]) for k in (0, 1)], axis=1)
        cam = cls(width, height, grid, control.reshape(grid.ny, grid.nx, 2), fx, fy, cx, cy,
                  smoothness=smoothness, min_support=min_support)
        return cam._replace(support=cam._support_of(q), reference=cam.control)

    @classmethod
    def from_camera(cls, camera, grid: SplineGrid | int | None = None, *, spacing: float | None = None,
                    step: float = 4.0, mask: ArrayLike | None = None, max_angle_rad: float | None = None,
                    **fit_options) -> "SplineCentral":
        """Least-squares spline through a central camera's projection (e.g. a parametric model).

        Samples the image every ``step`` pixels (the last row and column included), keeps the
        pixels the camera unprojects (and ``mask`` and ``max_angle_rad`` allow), and calls
        :meth:`fit` with their directions. Options of :meth:`fit` pass through.

        Args:
            camera: any central camera with ``width``, ``height`` and
                ``unproject(pixels) -> (directions, valid)``.
            grid, spacing: as :meth:`fit`.
            step: sample spacing in pixels.
            mask: optional (height, width) bool image of the pixels to fit.
            max_angle_rad: optional; pixels whose ray is further than this from +z are left
                out (a fisheye's parametric model may unproject the image corners far beyond
                the lens's field of view, which would stretch the grid over them).
        """
        func = "SplineCentral.from_camera"
        W, H, q = image_grid(func, camera, "unproject", step)
        if not getattr(camera, "central", True):
            raise ValueError(f"{func}: camera must be central")
        if mask is not None:
            m = np.asarray(mask)
            if m.shape != (H, W):
                raise ValueError(f"{func}: mask must have shape ({H},{W}), got {m.shape}")
            if m.dtype != bool:
                raise TypeError(f"{func}: mask must be a bool array, got dtype {m.dtype}")
            q = q[m[q[:, 1].astype(int), q[:, 0].astype(int)]]
        d, ok = camera.unproject(q)
        if max_angle_rad is not None:
            c = math.cos(check_positive(func, "max_angle_rad", max_angle_rad))
            ok &= np.where(ok, d[:, 2], -2.0) >= c * np.linalg.norm(np.where(ok[:, None], d, 1.0), axis=1)
        if ok.sum() < 16:
            raise ValueError(f"{func}: camera unprojects only {int(ok.sum())} of the sampled pixels, need 16")
        return cls.fit(q[ok], d[ok], W, H, grid=grid, spacing=spacing, **fit_options)

    # ------------------------------------------------------------ persistence

    def save(self, path) -> None:
        """Write the model as a camera file (``model`` ``"spline-central"``): the grid and
        linear part in the JSON header, ``control`` (and ``support``, ``reference``) in the NPZ
        sidecar.
        The round trip through :meth:`load` is exact."""
        from ..io.camera_file import write_camera_file

        params = {"fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                  "smoothness": self.smoothness, "min_support": self.min_support}
        if self.frame_rotation is not None:  # files store rotation vectors
            from ..geometry.poses import so3_log

            params["frame_rotvec"] = so3_log(self.frame_rotation).tolist()
        write_camera_file(path, {"model": self.MODEL, "width": self.width, "height": self.height,
                                 "grid": self.grid.to_dict(), "params": params}, spline_arrays(self))

    @classmethod
    def load(cls, path) -> "SplineCentral":
        """Read a model written by :meth:`save`.

        Raises:
            ValueError: another model, or missing / unknown keys in grid, params or arrays.
        """
        from ..io.camera_file import read_camera_file

        func = "SplineCentral.load"
        header, arrays = read_camera_file(path)
        if header["model"] != cls.MODEL:
            raise ValueError(f"{func}: model must be {cls.MODEL!r}, got {header['model']!r}")
        grid = grid_from_header(func, header)
        params = header["params"]
        optional = {"frame_rotvec"} & set(params) if isinstance(params, dict) else set()
        check_header_keys(func, header, arrays, {"fx", "fy", "cx", "cy", "smoothness", "min_support"} | optional)
        rotation = None
        if optional:
            from ..geometry.poses import so3_exp

            rotation = so3_exp(as_float_array(func, "params.frame_rotvec", params["frame_rotvec"], (3,)))
        return cls(header["width"], header["height"], grid, arrays["control"],
                   params["fx"], params["fy"], params["cx"], params["cy"], smoothness=params["smoothness"],
                   support=arrays.get("support"), min_support=params["min_support"],
                   reference=arrays.get("reference"), frame_rotation=rotation)

    def __repr__(self) -> str:
        g = self.grid
        # the linear part's scale is not the focal length (q ~ theta / 2 near the axis, and the
        # spline's deviation adds to it): state the pixels per radian the model has on its axis
        f = focal_on_axis(self)
        focal = "" if f is None else f", focal length on the axis ({f[0]:.6g}, {f[1]:.6g}) px"
        return (f"SplineCentral({self.width}x{self.height}, grid {g.nx}x{g.ny} spacing {g.hx:.4g}, "
                f"stereographic scale ({self.fx:.6g}, {self.fy:.6g}), c=({self.cx:.6g}, {self.cy:.6g}){focal})")
