"""Parametric central camera models: pinhole + Brown-Conrady, Kannala-Brandt, unified (Mei).

All three map a point in the camera frame (x right, y down, z forward) to a pixel (u, v) with
(0, 0) the centre of the top-left pixel, the OpenCV convention, so their pixels equal
``cv2.projectPoints`` / ``cv2.fisheye.projectPoints`` for the same parameters.

Every model offers

- ``project(points_cam, return_jacobian=False)`` -> ``(pixels (N,2), valid (N,))`` and, with
  the Jacobian, also ``dpixel_dpoint (N,2,3)`` and ``dpixel_dparams (N,2,P)`` (parameter order
  of ``params``);
- ``unproject(pixels)`` -> ``(unit directions (N,3), valid (N,))``, inverting the distortion
  by a vectorised safeguarded Newton iteration;
- ``to_generic(step=1, mask=None)`` -> a central :class:`~raycam.models.GenericCamera`;
- ``native_corner_blocks(...)``: the corner bundle adjustment's pass in C++
  (``cpp/include/raycam/parametric.h``: the same projection, validity rules and Jacobians, the
  NumPy ``_project`` its oracle in tests/models/test_parametric_native.py).

``valid`` is False (and the outputs NaN) where the model is not one-to-one: points behind a
pinhole, beyond the radius where the radial distortion folds back, or outside the unified
model's injective region.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_positive
from ..geometry import Rays
from ._checks import finite_number, positive_int
from ._newton import newton_2d
from .camera import native_corner_pass

__all__ = ["PinholeBrown", "KannalaBrandt", "KannalaBrandtAxial", "UnifiedOmni", "PARAMETRIC_MODELS"]

_NEWTON_ITERS = 50
_SCAN = 20000  # samples used to find where a radial distortion stops being monotonic
_SCAN_CHUNK = 2500  # samples evaluated at a time


# ---------------------------------------------------------------- shared helpers

def _points(func: str, points: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    P = as_float_array(func, "points_cam", points, [(None, 3), (3,)])
    return np.atleast_2d(P), P.ndim == 1


def _pixels(func: str, pixels: ArrayLike) -> tuple[NDArray[np.float64], bool]:
    q = as_float_array(func, "pixels", pixels, [(None, 2), (2,)])
    return np.atleast_2d(q), q.ndim == 1


def _nan_where(valid: NDArray[np.bool_], *arrays: NDArray[np.float64]) -> None:
    for a in arrays:
        a[~valid] = np.nan


def _squeeze(single: bool, out: tuple) -> tuple:
    return tuple(o[0] for o in out) if single else out


def _check_coeffs(func: str, name: str, value: ArrayLike, sizes: tuple[int, ...]) -> tuple[float, ...]:
    c = as_float_array(func, name, value, [(n,) for n in sizes])
    return tuple(float(x) for x in c)


def _first_fold(g_prime, hi: float, g_prime_scalar=None) -> float:
    """First t in (0, hi] where g'(t) stops being positive (g'(0) > 0 assumed), else hi.

    Sampled on a uniform grid, then refined by bisection between the last positive and the
    first non-positive sample. ``g_prime_scalar``: the same function on one Python float
    (the same arithmetic in the same order, so the same result, without NumPy's per-call cost).
    """
    t = np.linspace(0.0, hi, _SCAN + 1)
    first = None
    for s in range(1, _SCAN + 1, _SCAN_CHUNK):  # in chunks: a fold near the centre ends the scan early
        bad = np.flatnonzero(~(g_prime(t[s:s + _SCAN_CHUNK]) > 0))
        if bad.size:
            first = s + int(bad[0])
            break
    if first is None:
        return hi
    g1 = g_prime if g_prime_scalar is None else g_prime_scalar
    lo, up = float(t[first - 1]), float(t[first])
    for _ in range(60):
        mid = 0.5 * (lo + up)
        if not lo < mid < up:  # the interval is one float wide: further halvings change nothing
            break
        lo, up = (mid, up) if g1(mid) > 0 else (lo, mid)
    return lo


# ---------------------------------------------------------------- Brown-Conrady (normalised)

def _brown_distort(x: NDArray, y: NDArray, k: NDArray, with_dk: bool = True):
    """Brown-Conrady on normalised coordinates, OpenCV's rational form.

    ``k`` = (k1, k2, p1, p2, k3, k4, k5, k6). Returns xd, yd (N,), d(xd,yd)/d(x,y) (N,2,2) and
    d(xd,yd)/dk (N,2,8) (None unless ``with_dk``).
    """
    k1, k2, p1, p2, k3, k4, k5, k6 = k
    r2 = x * x + y * y
    A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    rad = A / B
    dA = k1 + r2 * (2 * k2 + 3 * k3 * r2)
    dB = k4 + r2 * (2 * k5 + 3 * k6 * r2)
    drad = (dA * B - A * dB) / (B * B)  # d rad / d r2
    xy = x * y
    xd = x * rad + 2 * p1 * xy + p2 * (r2 + 2 * x * x)
    yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * xy
    J = np.empty(x.shape + (2, 2))
    J[:, 0, 0] = rad + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x
    J[:, 0, 1] = 2 * xy * drad + 2 * p1 * x + 2 * p2 * y
    J[:, 1, 0] = 2 * xy * drad + 2 * p1 * x + 2 * p2 * y
    J[:, 1, 1] = rad + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x
    if not with_dk:
        return xd, yd, J, None
    r4, r6 = r2 * r2, r2 * r2 * r2
    Dk = np.zeros(x.shape + (2, 8))
    for col, rp in ((0, r2), (1, r4), (4, r6)):
        Dk[:, 0, col] = x * rp / B
        Dk[:, 1, col] = y * rp / B
    for col, rp in ((5, r2), (6, r4), (7, r6)):
        Dk[:, 0, col] = -x * A * rp / (B * B)
        Dk[:, 1, col] = -y * A * rp / (B * B)
    Dk[:, 0, 2], Dk[:, 1, 2] = 2 * xy, r2 + 2 * y * y
    Dk[:, 0, 3], Dk[:, 1, 3] = r2 + 2 * x * x, 2 * xy
    return xd, yd, J, Dk


def _brown_max_r2(k: NDArray, native: bool = True) -> float:
    """Largest r^2 (up to 400, i.e. 87 degrees off axis) on which r * rad(r^2) increases.

    ``native``: the scan in C++ (``parametric.h``, the same samples and arithmetic, so the same
    float: every ``with_params`` of an adjustment's step runs it, and the NumPy scan took longer
    than the step's corner pass); False: this NumPy scan, the tests' oracle."""
    if native:
        from .. import _core

        return _core.parametric_fold(0, np.ascontiguousarray(k, dtype=float))
    k1, k2, _, _, k3, k4, k5, k6 = k

    def g_prime(r2):
        A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dA = k1 + r2 * (2 * k2 + 3 * k3 * r2)
        dB = k4 + r2 * (2 * k5 + 3 * k6 * r2)
        # d(r rad)/dr = rad + 2 r^2 rad', and B must stay positive
        Bs = np.where(B > 0, B, 1.0)
        return np.where(B > 0, A / Bs + 2 * r2 * (dA * Bs - A * dB) / (Bs * Bs), -1.0)

    k1, k2, k3, k4, k5, k6 = (float(c) for c in (k1, k2, k3, k4, k5, k6))

    def g_prime_scalar(r2: float) -> float:
        A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
        dA = k1 + r2 * (2 * k2 + 3 * k3 * r2)
        dB = k4 + r2 * (2 * k5 + 3 * k6 * r2)
        return A / B + 2 * r2 * (dA * B - A * dB) / (B * B) if B > 0 else -1.0

    return _first_fold(g_prime, 400.0, g_prime_scalar)


def _brown_inside(x, y, J, k, max_r2):
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    return (x * x + y * y < max_r2) & (det > 0)


def _brown_undistort(xd: NDArray, yd: NDArray, k: NDArray, max_r2: float):
    """Invert :func:`_brown_distort` by damped Newton. Returns x, y (N,), ok (N,)."""
    def fun(z, jac):
        fx, fy, J, _ = _brown_distort(z[:, 0], z[:, 1], k, False)
        return np.stack([fx, fy], axis=1), J

    target = np.stack([xd, yd], axis=1)
    size = 1.0 + np.linalg.norm(target, axis=1)
    z, ok = newton_2d(fun, target, target, 1e-14 * size, iters=_NEWTON_ITERS, final_tol=1e-12 * size)
    x, y = z[:, 0], z[:, 1]
    _, _, J, _ = _brown_distort(x, y, k, False)
    ok &= _brown_inside(x, y, J, k, max_r2)
    return x, y, ok


# ---------------------------------------------------------------- base class

class _Parametric:
    """Shared behaviour: input checks, Jacobian plumbing, conversion to a GenericCamera."""

    width: int
    height: int

    MODEL: str  # the camera file's model string
    _NAME_SETS: tuple  # the parameter names, one tuple per allowed size of ``params``
    central: ClassVar[bool] = True  # every ray through the origin (KannalaBrandtAxial: False)
    axial: ClassVar[bool] = False  # every ray meets the z axis (and the rays are not all central)
    _KIND: ClassVar[int]  # the model's kind in cpp/include/raycam/parametric.h

    @property
    def param_names(self) -> tuple[str, ...]:
        """Names of the entries of :attr:`params`, the columns of ``dpixel_dparams``."""
        n = len(self.params)
        return next(names for names in self._NAME_SETS if len(names) == n)

    def with_params(self, params: ArrayLike):
        """A model of the same kind and image size with other :attr:`params` (same length)."""
        return type(self).from_params(params, self.width, self.height)

    def _native(self) -> tuple:
        """(kind, params, fold limit): this model to :mod:`raycam._core` (``parametric.h``)."""
        return self._KIND, np.ascontiguousarray(self.params, dtype=float), float(self._fold_limit)

    def native_corner_blocks(self, points: NDArray, pixels: NDArray, view: NDArray, R: NDArray, t: NDArray,
                             loss: int, loss_scale: float, jacobian: bool, intrinsics: bool):
        """The corner bundle adjustment's pass over the corners, in C++ (``parametric.h``;
        :mod:`raycam.calib.corner_bundle`, whose NumPy route through :meth:`project` is the
        oracle): as :meth:`raycam.models.SplineCentral.native_corner_blocks`.

        Args:
            points, pixels: (M,3) target points, (M,2) observed pixels.
            view: (M,) int64 view of each corner; R, t: (V,3,3), (V,3) poses cam_from_target.
            loss: 0 squared, 1 Huber, 2 Cauchy (scale ``loss_scale`` px).
            jacobian: also the Gauss-Newton blocks; intrinsics: with those of the parameters.

        Returns:
            cost, errors (M,) (inf where not projectable), and with ``jacobian`` U (P,P), gk (P,),
            W (V,P,6), Vb (V,6,6), gp (V,6) (U, gk, W zero unless ``intrinsics``).
        """
        from .. import _core

        return native_corner_pass(_core.parametric_corner_blocks, self._native(), len(self.params), points, pixels,
                                  view, R, t, loss, loss_scale, jacobian, intrinsics)

    def save(self, path, *, metadata: dict | None = None) -> None:
        """Write the model as a camera file (JSON header only: ``params`` by name).

        See :mod:`raycam.io.camera_file`; the round trip through :meth:`load` is exact.
        ``metadata`` (JSON-serialisable) is stored in the header's free ``metadata`` entry.
        """
        from ..io.camera_file import write_camera_file

        header = {"model": self.MODEL, "width": self.width, "height": self.height,
                  "params": dict(zip(self.param_names, self.params.tolist()))}
        if metadata is not None:
            header["metadata"] = metadata
        write_camera_file(path, header)

    @classmethod
    def load(cls, path):
        """Read a model written by :meth:`save`.

        Raises:
            ValueError: another model, unknown or missing parameter names, a grid or arrays.
        """
        from ..io.camera_file import read_camera_file

        func = f"{cls.__name__}.load"
        header, _ = read_camera_file(path)
        if header["model"] != cls.MODEL:
            raise ValueError(f"{func}: model must be {cls.MODEL!r}, got {header['model']!r}")
        extra = {"grid", "arrays"} & set(header)
        if extra:
            raise ValueError(f"{func}: a {cls.MODEL} file has no {sorted(extra)}")
        params = header["params"]
        for names in cls._NAME_SETS:
            if isinstance(params, dict) and set(params) == set(names):
                return cls.from_params([params[n] for n in names], header["width"], header["height"])
        want = " or ".join(str(list(n)) for n in cls._NAME_SETS)
        got = sorted(params) if isinstance(params, dict) else type(params).__name__
        raise ValueError(f"{func}: params must have the keys {want}, got {got}")

    def _check_intrinsics(self) -> None:
        """width, height positive integers; fx, fy positive; cx, cy finite (set as float)."""
        name = type(self).__name__
        for nm in ("width", "height"):
            object.__setattr__(self, nm, positive_int(name, nm, getattr(self, nm)))
        for nm in ("fx", "fy"):
            object.__setattr__(self, nm, check_positive(name, nm, getattr(self, nm)))
        for nm in ("cx", "cy"):
            object.__setattr__(self, nm, finite_number(name, nm, getattr(self, nm)))

    def project(self, points_cam: ArrayLike, *, return_jacobian: bool = False):
        """Project points in the camera frame to pixels.

        Args:
            points_cam: (N,3) or (3,) points in the camera frame (x right, y down, z forward).
            return_jacobian: also return the Jacobians.

        Returns:
            pixels: (N,2) (u, v), NaN where not ``valid``.
            valid: (N,) bool, False where the model is not defined or not one-to-one.
            dpixel_dpoint: (N,2,3), only with ``return_jacobian``; NaN where not valid.
            dpixel_dparams: (N,2,P) in the order of :attr:`param_names`; only with
                ``return_jacobian``.
        """
        P, single = _points(f"{type(self).__name__}.project", points_cam)
        pix, valid, dp, dk = self._project(P, bool(return_jacobian))
        if not return_jacobian:
            _nan_where(valid, pix)
            return _squeeze(single, (pix, valid))
        _nan_where(valid, pix, dp, dk)
        out = (pix, valid, dp, dk)
        return _squeeze(single, out)

    def unproject(self, pixels: ArrayLike):
        """Unit ray directions of pixels.

        Args:
            pixels: (N,2) or (2,) pixel positions (u, v), (0,0) the centre of the top-left pixel.

        Returns:
            directions: (N,3) unit vectors in the camera frame, NaN where not ``valid``.
            valid: (N,) bool, False where no point projects to the pixel or the inverse of
                the distortion did not converge.
        """
        q, single = _pixels(f"{type(self).__name__}.unproject", pixels)
        d, valid = self._unproject(q)
        _nan_where(valid, d)
        return _squeeze(single, (d, valid))

    def rays(self, pixels: ArrayLike) -> tuple[Rays, NDArray[np.bool_]]:
        """Rays of pixels (the Camera protocol's lookup, :mod:`raycam.models.camera`): origins
        (0,0,0), the unit directions of :meth:`unproject`; NaN rows where not ``valid``.

        Args:
            pixels: (N,2) or (2,) pixel positions (u, v).

        Returns:
            rays: (N) :class:`raycam.geometry.Rays` in the camera frame.
            valid: (N,) bool (a bool for one pixel), as :meth:`unproject`.
        """
        q, single = _pixels(f"{type(self).__name__}.rays", pixels)
        d, valid = self._unproject(q)
        r = Rays.masked(np.zeros_like(d), d, valid)
        return r, (bool(valid[0]) if single else valid)

    def to_generic(self, step: int = 1, mask: ArrayLike | None = None):
        """Sample this model as a central :class:`~raycam.models.GenericCamera` on a grid.

        Samples sit at u = 0, step, 2 step, ... until the last column ``width - 1`` is covered
        (the last sample may lie up to ``step - 1`` pixels beyond it), likewise for v, so
        every pixel of the image can be interpolated.

        Args:
            step: grid spacing in pixels, a positive integer.
            mask: optional (height, width) bool image; pixels where it is False are left
                uncalibrated (samples beyond the image take the mask of the nearest pixel).

        Returns:
            GenericCamera of kind ``central`` with centre (0,0,0) and reference direction
            +z (the optical axis), so bilinear interpolation is exact for a pinhole.
        """
        from .generic import GenericCamera, PixelGrid

        func = f"{type(self).__name__}.to_generic"
        step = positive_int(func, "step", step)
        nu = -(-(self.width - 1) // step) + 1
        nv = -(-(self.height - 1) // step) + 1
        grid = PixelGrid(u0=0.0, v0=0.0, step=float(step), nu=nu, nv=nv)
        q = grid.pixels().reshape(-1, 2)
        d, valid = self.unproject(q)
        if mask is not None:
            m = np.asarray(mask)
            if m.shape != (self.height, self.width):
                raise ValueError(f"{func}: mask must have shape ({self.height},{self.width}), got {m.shape}")
            if m.dtype != bool:
                raise TypeError(f"{func}: mask must be a bool array, got dtype {m.dtype}")
            iu = np.minimum(q[:, 0].astype(int), self.width - 1)
            iv = np.minimum(q[:, 1].astype(int), self.height - 1)
            valid &= m[iv, iu]
        d[~valid] = np.nan
        return GenericCamera.central(
            np.zeros(3), d.reshape(nv, nu, 3), width=self.width, height=self.height, grid=grid,
            mask=valid.reshape(nv, nu), ref_direction=(0.0, 0.0, 1.0),
            metadata={"source_model": repr(self)},
        )


# ---------------------------------------------------------------- pinhole + Brown-Conrady

@dataclass(frozen=True)
class PinholeBrown(_Parametric):
    """Pinhole with Brown-Conrady distortion, exactly OpenCV's ``projectPoints`` model.

    With x = X/Z, y = Y/Z, r^2 = x^2 + y^2::

        rad = (1 + k1 r^2 + k2 r^4 + k3 r^6) / (1 + k4 r^2 + k5 r^4 + k6 r^6)
        x'  = x rad + 2 p1 x y + p2 (r^2 + 2 x^2)
        y'  = y rad + p1 (r^2 + 2 y^2) + 2 p2 x y
        u   = fx x' + cx,   v = fy y' + cy

    Args:
        width, height: image size in pixels.
        fx, fy, cx, cy: focal lengths and principal point in pixels.
        dist: OpenCV's 5 coefficients (k1, k2, p1, p2, k3) or 8 (.., k4, k5, k6).

    ``params`` = (fx, fy, cx, cy, *dist), P = 9 or 12. ``valid`` requires Z > 0, r below the
    radius where the radial profile r*rad folds back (searched up to r = 20), and a positive
    Jacobian determinant of the distortion (so tangential terms do not fold the image).
    """

    MODEL: ClassVar[str] = "pinhole-brown"
    _KIND: ClassVar[int] = 0
    _NAME_SETS: ClassVar[tuple] = (("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3"),
                                   ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"))
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    _k: Any = field(init=False, repr=False, compare=False)
    _max_r2: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._check_intrinsics()
        dist = _check_coeffs("PinholeBrown", "dist", self.dist, (5, 8))
        object.__setattr__(self, "dist", dist)
        k = np.zeros(8)
        k[: len(dist)] = dist
        object.__setattr__(self, "_k", k)
        object.__setattr__(self, "_max_r2", _brown_max_r2(k))

    @property
    def params(self) -> NDArray[np.float64]:
        """(P,) = (fx, fy, cx, cy, *dist)."""
        return np.array([self.fx, self.fy, self.cx, self.cy, *self.dist])

    @classmethod
    def from_params(cls, params: ArrayLike, width: int, height: int) -> "PinholeBrown":
        """Inverse of :attr:`params`; P = 9 or 12."""
        p = as_float_array("PinholeBrown.from_params", "params", params, [(9,), (12,)])
        return cls(width, height, *p[:4], dist=tuple(p[4:]))

    @property
    def _fold_limit(self) -> float:  # the fold the C++ projection tests against (parametric.h)
        return self._max_r2

    def camera_matrix(self) -> NDArray[np.float64]:
        """The 3x3 OpenCV camera matrix K."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    def _project(self, P, jac=True):
        Z = P[:, 2]
        front = Z > 0
        Zs = np.where(front, Z, 1.0)
        x, y = P[:, 0] / Zs, P[:, 1] / Zs
        xd, yd, J, Dk = _brown_distort(x, y, self._k, jac)
        valid = front & _brown_inside(x, y, J, self._k, self._max_r2)
        f = np.array([self.fx, self.fy])
        pix = np.stack([self.fx * xd + self.cx, self.fy * yd + self.cy], axis=1)
        if not jac:
            return pix, valid, None, None
        dxy_dP = np.zeros((len(P), 2, 3))
        dxy_dP[:, 0, 0] = dxy_dP[:, 1, 1] = 1 / Zs
        dxy_dP[:, 0, 2], dxy_dP[:, 1, 2] = -x / Zs, -y / Zs
        dp = f[None, :, None] * (J @ dxy_dP)
        dk = np.zeros((len(P), 2, 4 + len(self.dist)))
        dk[:, 0, 0], dk[:, 1, 1] = xd, yd
        dk[:, 0, 2] = dk[:, 1, 3] = 1.0
        dk[:, :, 4:] = f[None, :, None] * Dk[:, :, : len(self.dist)]
        return pix, valid, dp, dk

    def _unproject(self, q):
        xd, yd = (q[:, 0] - self.cx) / self.fx, (q[:, 1] - self.cy) / self.fy
        x, y, ok = _brown_undistort(xd, yd, self._k, self._max_r2)
        d = np.stack([x, y, np.ones_like(x)], axis=1)
        return d / np.linalg.norm(d, axis=1, keepdims=True), ok


# ---------------------------------------------------------------- Kannala-Brandt

@dataclass(frozen=True)
class _KannalaBrandtFields(_Parametric):
    """The fields of :class:`KannalaBrandt` and :class:`KannalaBrandtAxial`."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class KannalaBrandt(_KannalaBrandtFields):
    """Kannala-Brandt fisheye, OpenCV's ``cv2.fisheye`` model (skew alpha = 0).

    With theta the angle between the point and the optical axis (atan2, so points behind the
    camera are allowed for fields of view beyond 180 degrees) and phi its azimuth::

        theta_d = theta (1 + k1 theta^2 + k2 theta^4 + k3 theta^6 + k4 theta^8)
        u = fx theta_d cos(phi) + cx,   v = fy theta_d sin(phi) + cy

    Args:
        width, height: image size in pixels.
        fx, fy, cx, cy: in pixels.
        k: (k1, k2, k3, k4).

    ``params`` = (fx, fy, cx, cy, k1, k2, k3, k4). ``valid`` requires theta below the first
    angle where theta_d stops increasing (at most pi) and a point off the origin.
    """

    MODEL: ClassVar[str] = "kannala-brandt"
    _KIND: ClassVar[int] = 1
    _NAME_SETS: ClassVar[tuple] = (("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4"),)
    _theta_max: float = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._check_intrinsics()
        object.__setattr__(self, "k", _check_coeffs("KannalaBrandt", "k", self.k, (4,)))
        object.__setattr__(self, "_theta_max", self._fold())

    @property
    def params(self) -> NDArray[np.float64]:
        return np.array([self.fx, self.fy, self.cx, self.cy, *self.k])

    @classmethod
    def from_params(cls, params: ArrayLike, width: int, height: int) -> "KannalaBrandt":
        p = as_float_array("KannalaBrandt.from_params", "params", params, (8,))
        return cls(width, height, *p[:4], k=tuple(p[4:]))

    @property
    def _fold_limit(self) -> float:  # the fold the C++ projection tests against (parametric.h)
        return self._theta_max

    def _fold(self, native: bool = True) -> float:
        """The first angle in (0, pi] where theta_d stops increasing: in C++ (``parametric.h``,
        the same float as this NumPy scan, ``native`` False: the tests' oracle)."""
        if native:
            from .. import _core

            return _core.parametric_fold(1, np.array(self.k, dtype=float))
        return _first_fold(self._dtheta_d, math.pi)

    def _theta_d(self, t):
        k1, k2, k3, k4 = self.k
        t2 = t * t
        return t * (1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4))))

    def _dtheta_d(self, t):
        k1, k2, k3, k4 = self.k
        t2 = t * t
        return 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))

    def _project(self, P, jac=True):
        rho, Z = np.hypot(P[:, 0], P[:, 1]), P[:, 2]
        n2 = rho * rho + Z * Z
        n2s = np.where(n2 > 0, n2, 1.0)

        def dtheta(cphi, sphi):  # d theta / dP of theta = atan2(rho, Z), and 1 / (d theta / d rho) on the axis
            return np.stack([Z * cphi, Z * sphi, -rho], axis=1) / n2s[:, None], Z

        return self._at_angle(P, np.arctan2(rho, Z), n2 > 0, dtheta if jac else None)[:4]

    def _at_angle(self, P, theta, valid, dtheta):
        """Pixels of the points ``P`` (N,3) seen at the polar angle ``theta`` (N,) on their
        azimuth, and ``valid`` (N,) (a copy, also False at or beyond the fold ``_theta_max``).
        ``dtheta``: None (no Jacobians), or a function of (cos phi, sin phi) (N,) each returning
        d theta / dP (N,3) and, for the points on the axis, d rho / d theta (N,) (the limit there
        is a pinhole of that depth). Returns pix (N,2), valid, dpixel_dpoint (N,2,3),
        dpixel_dparams (N,2,8) and dpixel_dtheta (N,2) (None for each without ``dtheta``)."""
        X, Y = P[:, 0], P[:, 1]
        rho = np.hypot(X, Y)
        valid = valid & (theta < self._theta_max)
        on_axis = rho == 0
        rs = np.where(on_axis, 1.0, rho)
        cphi, sphi = np.where(on_axis, 0.0, X / rs), np.where(on_axis, 0.0, Y / rs)
        td = self._theta_d(theta)
        f = np.array([self.fx, self.fy])
        c = np.stack([cphi, sphi], axis=1)
        pix = f * td[:, None] * c + np.array([self.cx, self.cy])
        if dtheta is None:
            return pix, valid, None, None, None
        # d theta / dP and d(cos phi, sin phi) / dP
        dth, axis_depth = dtheta(cphi, sphi)
        dc = np.zeros((len(P), 2, 3))
        r3 = rs**3
        dc[:, 0, 0], dc[:, 0, 1] = Y * Y / r3, -X * Y / r3
        dc[:, 1, 0], dc[:, 1, 1] = -X * Y / r3, X * X / r3
        dtd = self._dtheta_d(theta)
        dp = f[None, :, None] * (dtd[:, None, None] * c[:, :, None] * dth[:, None, :] + td[:, None, None] * dc)
        # on the axis the azimuth is undefined but the limit is a pinhole: d(x',y')/d(X,Y) = I / depth
        # (Z for a central camera)
        ax = np.flatnonzero(on_axis & valid)
        dp[ax] = 0.0
        dp[ax, 0, 0], dp[ax, 1, 1] = self.fx / axis_depth[ax], self.fy / axis_depth[ax]
        dk = np.zeros((len(P), 2, 8))
        dk[:, 0, 0], dk[:, 1, 1] = td * cphi, td * sphi
        dk[:, 0, 2] = dk[:, 1, 3] = 1.0
        for i in range(4):
            tp = theta ** (2 * i + 3)
            dk[:, :, 4 + i] = f * tp[:, None] * c
        return pix, valid, dp, dk, f * dtd[:, None] * c

    def _unproject(self, q):
        m = np.stack([(q[:, 0] - self.cx) / self.fx, (q[:, 1] - self.cy) / self.fy], axis=1)
        td = np.linalg.norm(m, axis=1)
        tmax = self._theta_max
        ok = td < self._theta_d(tmax)
        # safeguarded Newton on the increasing function theta_d(theta) over [0, theta_max]
        lo, hi = np.zeros_like(td), np.full_like(td, tmax)
        t = np.clip(td, 0.0, tmax)
        for _ in range(_NEWTON_ITERS * 2):
            g = self._theta_d(t) - td
            lo, hi = np.where(g < 0, t, lo), np.where(g > 0, t, hi)
            tn = t - g / self._dtheta_d(t)
            outside = ~((tn > lo) & (tn < hi))
            tn = np.where(outside, 0.5 * (lo + hi), tn)
            if np.all(np.abs(tn - t) <= 1e-16 * (1 + t)):
                t = tn
                break
            t = tn
        ok &= np.abs(self._theta_d(t) - td) <= 1e-13 * (1 + td)
        tds = np.where(td > 0, td, 1.0)
        s = np.where(td > 0, np.sin(t) / tds, 0.0)
        d = np.stack([m[:, 0] * s, m[:, 1] * s, np.cos(t)], axis=1)
        return d, ok


# ---------------------------------------------------------------- Kannala-Brandt, moving entrance pupil

@dataclass(frozen=True)
class KannalaBrandtAxial(_KannalaBrandtFields):
    """Axial Kannala-Brandt camera: the rays leave from a point that moves along the optical axis
    with the ray's angle (the entrance pupil of a wide-angle lens, Gennery 2006; a mirror of
    revolution on the camera's axis is of the same class).

    A pixel's ray has the polar angle theta and the azimuth phi of :class:`KannalaBrandt` (its
    pixel -> theta, the same parameters) and leaves from the point of the z axis::

        origin = (0, 0, s(theta)),  s(theta) = e1 theta^2 + e2 theta^4
        direction = (sin theta cos phi, sin theta sin phi, cos theta)

    s has no constant term: a constant shift of every origin along z is the frame's gauge (the
    poses take it), so the camera frame has the pupil of the axis ray (theta = 0) at the origin,
    z the optical axis, x towards +u. e1, e2 are lengths (the unit of the points; a corner
    calibration's target unit). e1 = e2 = 0 is exactly :class:`KannalaBrandt`.

    Projection of a point (X, Y, Z): on its azimuth's half-plane (rho = hypot(X, Y), Z), theta
    solves ``F(theta) = rho cos theta - (Z - s(theta)) sin theta = 0`` with the point ahead of
    the origin (``lam = rho sin theta + (Z - s) cos theta > 0``); Newton from the central angle
    atan2(rho, Z), then KB's pixel of theta. ``valid`` is False (outputs NaN) where Newton does
    not converge, the point is not ahead of its ray's origin, ``F`` does not decrease at the
    root (``dF/dtheta = -lam + s'(theta) sin theta < 0``: else neighbouring rays cross there
    and the projection is not locally one-to-one), or theta is at or beyond KB's fold. The
    Jacobians follow from the implicit function theorem on ``F``. Where the pupil moves by as
    much as a point's distance the family's rays cross and a point may lie on several of them
    (the model is not one-to-one there): the root reached from the central angle is returned.

    Args:
        width, height: image size in pixels.
        fx, fy, cx, cy: in pixels.
        k: (k1, k2, k3, k4), as :class:`KannalaBrandt`.
        e: (e1, e2), the pupil's shift along z (length units).

    ``params`` = (fx, fy, cx, cy, k1, k2, k3, k4, e1, e2), P = 10. ``unproject`` gives the unit
    directions only; ``rays`` the lines (origins on the z axis).
    """

    MODEL: ClassVar[str] = "kannala-brandt-axial"
    _KIND: ClassVar[int] = 2
    _NAME_SETS: ClassVar[tuple] = (("fx", "fy", "cx", "cy", "k1", "k2", "k3", "k4", "e1", "e2"),)
    central: ClassVar[bool] = False
    axial: ClassVar[bool] = True
    #: the axis every ray meets (the camera frame's z axis)
    axis_point: ClassVar[tuple] = (0.0, 0.0, 0.0)
    axis_direction: ClassVar[tuple] = (0.0, 0.0, 1.0)
    e: tuple[float, float] = (0.0, 0.0)
    _kb: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        kb = KannalaBrandt(self.width, self.height, self.fx, self.fy, self.cx, self.cy, k=self.k)
        for nm in ("width", "height", "fx", "fy", "cx", "cy", "k"):
            object.__setattr__(self, nm, getattr(kb, nm))
        object.__setattr__(self, "e", _check_coeffs("KannalaBrandtAxial", "e", self.e, (2,)))
        object.__setattr__(self, "_kb", kb)

    @property
    def params(self) -> NDArray[np.float64]:
        return np.array([self.fx, self.fy, self.cx, self.cy, *self.k, *self.e])

    @classmethod
    def from_params(cls, params: ArrayLike, width: int, height: int) -> "KannalaBrandtAxial":
        p = as_float_array("KannalaBrandtAxial.from_params", "params", params, (10,))
        return cls(width, height, *p[:4], k=tuple(p[4:8]), e=tuple(p[8:]))

    @property
    def _fold_limit(self) -> float:  # the fold the C++ projection tests against (parametric.h)
        return self._kb._theta_max

    def scaled_lengths(self, factor: float) -> "KannalaBrandtAxial":
        """The same camera with lengths in a unit ``factor`` times smaller (e times ``factor``):
        its pixels of points times ``factor`` are this camera's pixels of the points."""
        factor = check_positive("KannalaBrandtAxial.scaled_lengths", "factor", factor)
        return replace(self, e=tuple(factor * x for x in self.e))

    def pupil(self, theta: ArrayLike) -> NDArray[np.float64]:
        """s(theta) (N,): the z of the origin of the rays at polar angle ``theta`` (N,) (rad)."""
        t2 = np.asarray(theta, dtype=np.float64) ** 2
        return t2 * (self.e[0] + t2 * self.e[1])

    def _dpupil(self, t):
        t2 = t * t
        return t * (2 * self.e[0] + 4 * self.e[1] * t2)

    def _project(self, P, jac=True):
        rho, Z = np.hypot(P[:, 0], P[:, 1]), P[:, 2]
        theta = np.arctan2(rho, Z)
        valid = rho * rho + Z * Z > 0
        if any(self.e):  # else the central angle is the root
            theta, ok = self._solve(rho, Z, theta)
            valid &= ok
        s = self.pupil(theta)
        sin, cos = np.sin(theta), np.cos(theta)
        dF = -(rho * sin + (Z - s) * cos) + self._dpupil(theta) * sin  # dF / d theta at the root
        valid &= dF < 0
        dFs = np.where(valid, dF, -1.0)

        def dtheta(cphi, sphi):  # the implicit function theorem on F(theta; rho, Z, e) = 0
            drho = -cos / dFs
            return np.stack([drho * cphi, drho * sphi, sin / dFs], axis=1), -dFs

        pix, valid, dp, dk, dpix_dth = self._kb._at_angle(P, theta, valid, dtheta if jac else None)
        if not jac:
            return pix, valid, None, None
        de = -(sin / dFs)[:, None] * np.stack([theta**2, theta**4], axis=1)  # d theta / d(e1, e2)
        dk = np.concatenate([dk, dpix_dth[:, :, None] * de[:, None, :]], axis=2)
        return pix, valid, dp, dk

    def _solve(self, rho, Z, theta):
        """Newton on F(theta) = 0 from ``theta`` (the central angle), kept in [0, pi]. Returns
        theta (N,) and converged (N,) (|F| within 1e-12 of the point's distance from the origin)."""
        t = theta.copy()
        active = np.arange(len(t))
        for _ in range(_NEWTON_ITERS):
            ta, r, z = t[active], rho[active], Z[active]
            s, sin, cos = self.pupil(ta), np.sin(ta), np.cos(ta)
            F = r * cos - (z - s) * sin
            dF = -(r * sin + (z - s) * cos) + self._dpupil(ta) * sin
            step = np.where(dF != 0, F / np.where(dF != 0, dF, 1.0), 0.0)
            tn = np.clip(ta - step, 0.0, math.pi)
            t[active] = tn
            active = active[np.abs(tn - ta) > 1e-15 * (1.0 + ta)]
            if not active.size:
                break
        s = self.pupil(t)
        F = rho * np.cos(t) - (Z - s) * np.sin(t)
        lam = rho * np.sin(t) + (Z - s) * np.cos(t)
        ok = np.isfinite(t) & (np.abs(F) <= 1e-12 * np.hypot(rho, Z - s)) & (lam > 0)
        return t, ok

    def _unproject(self, q):
        return self._kb._unproject(q)

    def rays(self, pixels: ArrayLike) -> tuple[Rays, NDArray[np.bool_]]:
        """Rays of pixels (the Camera protocol's lookup): origins (0, 0, s(theta)) on the z axis,
        the unit directions of :meth:`unproject`; NaN rows where not ``valid``.

        Args:
            pixels: (N,2) or (2,) pixel positions (u, v).

        Returns:
            rays: (N) :class:`raycam.geometry.Rays` in the camera frame.
            valid: (N,) bool (a bool for one pixel), as :meth:`unproject`.
        """
        q, single = _pixels("KannalaBrandtAxial.rays", pixels)
        d, valid = self._unproject(q)
        o = np.zeros_like(d)
        o[:, 2] = self.pupil(np.arctan2(np.hypot(d[:, 0], d[:, 1]), d[:, 2]))
        r = Rays.masked(o, d, valid)
        return r, (bool(valid[0]) if single else valid)

    def line_jacobian(self, pixels: ArrayLike, depth: float):
        """Each pixel's line and its derivatives by :attr:`params` (the pixel fixed), in the
        layout of :meth:`raycam.models.SplineNoncentral.line_jacobian` (the line uncertainty of
        :mod:`raycam.calib.ray_uncertainty`).

        The direction d is Kannala-Brandt's (``dd/dk`` by the implicit function theorem,
        :func:`~raycam.calib.ray_uncertainty.ray_jacobian`; e1, e2 do not move it); the origin
        ``o = (0, 0, s(theta))`` moves along z by ``ds = s'(theta) dtheta`` with
        ``dtheta = -dd_z / sin(theta)`` (``s'(theta) / sin(theta)`` is finite on the axis)
        plus ``(theta^2, theta^4)`` for (e1, e2). With the reference point
        ``X = o + (depth - o . d) d`` (``depth`` along d from the foot of the perpendicular from
        the frame origin), the line's displacement at X perpendicular to it is
        ``(I - d d^T) do + ((X - o) . d) dd``.

        Args:
            pixels: (N,2) pixels.
            depth: the reference distance along each line (the model's length unit).

        Returns:
            directions: (N,3) unit; points: (N,3) the reference points X; jacobian: (N,6,10),
            rows 0-2 ``dd/dparams`` and 3-5 the displacement at X; NaN where not ``valid``;
            valid: (N,) as :meth:`rays`.
        """
        from ..calib.ray_uncertainty import ray_jacobian

        func = "KannalaBrandtAxial.line_jacobian"
        q = as_float_array(func, "pixels", pixels, (None, 2))
        depth = check_positive(func, "depth", depth)
        d, dd, valid = ray_jacobian(self._kb, q)
        d0 = np.where(valid[:, None], d, [0.0, 0.0, 1.0])
        theta = np.arctan2(np.hypot(d0[:, 0], d0[:, 1]), d0[:, 2])
        s = self.pupil(theta)
        e1, e2 = self.e
        # s'(theta) / sin(theta) = (2 e1 + 4 e2 theta^2) theta / sin(theta), np.sinc(x) = sin(pi x) / (pi x)
        ds = np.zeros((len(q), 10))
        ds[:, :8] = -((2 * e1 + 4 * e2 * theta**2) / np.sinc(theta / np.pi))[:, None] * np.where(
            valid[:, None], dd[:, 2, :], 0.0)
        ds[:, 8], ds[:, 9] = theta**2, theta**4
        J = np.zeros((len(q), 6, 10))
        J[:, :3, :8] = np.where(valid[:, None, None], dd, 0.0)
        along = depth - s * d0[:, 2]  # (X - o) . d
        Pd = np.eye(3) - d0[:, :, None] * d0[:, None, :]
        J[:, 3:] = Pd[:, :, 2:3] * ds[:, None, :] + along[:, None, None] * J[:, :3]  # dd is already across d
        X = along[:, None] * d0
        X[:, 2] += s
        _nan_where(valid, d0, X, J)
        return d0, X, J, valid

    def to_generic(self, step: int = 1, mask: ArrayLike | None = None):
        """Sample this model as an axial :class:`~raycam.models.GenericCamera` (axis z through the
        origin) on the grid of :meth:`KannalaBrandt.to_generic` (same ``step`` and ``mask``)."""
        from .generic import GenericCamera

        cen = self._kb.to_generic(step, mask)
        d = cen.directions
        pos = self.pupil(np.arctan2(np.hypot(d[..., 0], d[..., 1]), d[..., 2]))
        return GenericCamera.axial(np.zeros(3), np.array([0.0, 0.0, 1.0]), pos, d, width=self.width,
                                   height=self.height, grid=cen.grid, mask=cen.mask, ref_direction=(0.0, 0.0, 1.0),
                                   metadata={"source_model": repr(self)})


# ---------------------------------------------------------------- unified (Mei)

@dataclass(frozen=True)
class UnifiedOmni(_Parametric):
    """Unified omnidirectional model (Geyer-Daniilidis, Mei-Rives) with optional distortion.

    The point is put on the unit sphere, s = P/|P|, moved by xi along z and projected by a
    pinhole with Brown-Conrady distortion on (k1, k2, p1, p2) (Mei's toolbox and OpenCV's
    ``omnidir``; k3 is not part of this model)::

        m = (s_x, s_y, s_z + xi);  (x, y) = (m_x/m_z, m_y/m_z);  then as PinholeBrown.

    xi = 0 is a pinhole, xi = 1 a parabolic mirror with orthographic camera.

    Args:
        width, height: image size in pixels.
        xi: mirror parameter, >= 0.
        fx, fy, cx, cy: in pixels (generalised focal lengths).
        dist: () for no distortion, or (k1, k2, p1, p2).

    ``params`` = (xi, fx, fy, cx, cy, *dist), P = 5 or 9. ``valid`` requires s_z > -w with
    w = min(xi, 1/xi), the region where the model is one-to-one, and the distortion
    conditions of :class:`PinholeBrown`.
    """

    MODEL: ClassVar[str] = "unified-omni"
    _KIND: ClassVar[int] = 3
    _NAME_SETS: ClassVar[tuple] = (("xi", "fx", "fy", "cx", "cy"), ("xi", "fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"))
    width: int
    height: int
    xi: float
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()
    _pin: Any = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        self._check_intrinsics()
        object.__setattr__(self, "xi", check_positive("UnifiedOmni", "xi", self.xi, allow_zero=True))
        dist = _check_coeffs("UnifiedOmni", "dist", self.dist, (0, 4))
        object.__setattr__(self, "dist", dist)
        brown = (tuple(dist) + (0.0,)) if dist else (0.0,) * 5
        pin = PinholeBrown(self.width, self.height, self.fx, self.fy, self.cx, self.cy, dist=brown)
        object.__setattr__(self, "_pin", pin)

    @property
    def params(self) -> NDArray[np.float64]:
        return np.array([self.xi, self.fx, self.fy, self.cx, self.cy, *self.dist])

    @classmethod
    def from_params(cls, params: ArrayLike, width: int, height: int) -> "UnifiedOmni":
        p = as_float_array("UnifiedOmni.from_params", "params", params, [(5,), (9,)])
        return cls(width, height, *p[:5], dist=tuple(p[5:]))

    @property
    def _fold_limit(self) -> float:  # the fold the C++ projection tests against (parametric.h)
        return self._pin._max_r2

    @property
    def _w(self) -> float:
        return min(self.xi, 1.0 / self.xi) if self.xi > 0 else 0.0

    def _project(self, P, jac=True):
        n = np.linalg.norm(P, axis=1)
        ns = np.where(n > 0, n, 1.0)
        s = P / ns[:, None]
        m = s + np.array([0.0, 0.0, self.xi])
        pix, valid, dp_dm, dk_pin = self._pin._project(m, jac)
        valid &= (n > 0) & (s[:, 2] > -self._w)
        if not jac:
            return pix, valid, None, None
        ds_dP = (np.eye(3)[None] - s[:, :, None] * s[:, None, :]) / ns[:, None, None]
        dp = dp_dm @ ds_dP
        nd = len(self.dist)
        dk = np.empty((len(P), 2, 5 + nd))
        dk[:, :, 0] = dp_dm[:, :, 2]
        dk[:, :, 1:5] = dk_pin[:, :, :4]
        dk[:, :, 5:] = dk_pin[:, :, 4 : 4 + nd]
        return pix, valid, dp, dk

    def _unproject(self, q):
        d_pin, ok = self._pin._unproject(q)
        x, y = d_pin[:, 0] / d_pin[:, 2], d_pin[:, 1] / d_pin[:, 2]
        r2 = x * x + y * y
        xi = self.xi
        disc = 1 + (1 - xi * xi) * r2
        ok &= disc >= 0
        lam = (xi + np.sqrt(np.maximum(disc, 0.0))) / (1 + r2)
        s = np.stack([lam * x, lam * y, lam - xi], axis=1)
        ok &= s[:, 2] > -self._w
        return s / np.linalg.norm(s, axis=1, keepdims=True), ok


PARAMETRIC_MODELS = {cls.MODEL: cls for cls in (PinholeBrown, KannalaBrandt, KannalaBrandtAxial, UnifiedOmni)}
