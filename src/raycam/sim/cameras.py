"""Ray-traced simulated devices: every pixel's ray follows from the physical construction.

Each device is built from optics (a pinhole, a lens with a moving entrance pupil, a mirror
surface hit and reflected, two slits, a moving line sensor), not from a parametric projection
formula, so its rays are exact ground truth for calibration and classification.

Common interface (:class:`Device`):

* ``rays(pixels)``: pixels (N,2) (u, v), (0, 0) the centre of the top-left pixel ->
  (:class:`~raycam.geometry.Rays` (N), valid (N,) bool). Rays are in the device frame
  (x right, y down, z forward); a ray starts at its last physical surface (pinhole, sensor
  point, mirror point) and points into the scene. Invalid rows are NaN.
* ``project(points)``: points (N,3) in the device frame -> (pixels (N,2), valid (N,)).
  Exact where a closed form exists, numerical otherwise; every result is verified by
  re-tracing its pixel (the point must lie in front on the ray, to 1e-8 relative), so a wrong
  branch is reported invalid, never returned.
* ``mask()``: (height, width) bool, the pixels that see anything.
* ``true_class`` (seed Table 1 names) and ``entities``: the true points and lines
  (Plücker ``[d, m]``) that meet all rays, in the device frame.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_positive
from ..geometry import Pose, Rays, plucker_from_rays
from ..models.camera import in_image

__all__ = [
    "Device",
    "Pinhole",
    "Row",
    "Fisheye",
    "NoncentralFisheye",
    "Catadioptric",
    "Rig",
    "XSlit",
    "Pushbroom",
    "Omnivergent",
]

_F = NDArray[np.float64]
_B = NDArray[np.bool_]

#: relative distance of a point from the re-traced ray above which ``project`` rejects it
_VERIFY_TOL = 1e-8


def _unit(v: _F) -> _F:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


class Device:
    """A simulated camera: ``width`` x ``height`` pixels, one ray per pixel position.

    Subclasses implement ``_trace(uv) -> (origins, directions, valid)`` for pixels inside the
    image rectangle and ``_project(points) -> (uv, valid)`` (a candidate; verified here).
    """

    name: str = "device"
    width: int
    height: int
    true_class: str = "noncentral"

    def __init__(self, width: int, height: int):
        for nm, v in (("width", width), ("height", height)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
                raise ValueError(f"{type(self).__name__}: {nm} must be a positive integer, got {v!r}")
        self.width, self.height = int(width), int(height)
        self._mask: _B | None = None

    # subclass hooks ------------------------------------------------------------------------
    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        raise NotImplementedError

    def _project(self, X: _F) -> tuple[_F, _B]:
        raise NotImplementedError

    def _describe(self) -> str:
        return ""

    @property
    def entities(self) -> dict[str, _F]:
        """True incidence entities: ``points`` (k,3) and ``lines`` (k,6) ``[d, m]`` meeting all rays."""
        return {"points": np.zeros((0, 3)), "lines": np.zeros((0, 6))}

    # public interface ------------------------------------------------------------------------
    def rays(self, pixels: ArrayLike) -> tuple[Rays, _B]:
        """Rays of pixel positions.

        Args:
            pixels: (N,2) or (2,) pixel positions (u, v), sub-pixel allowed.

        Returns:
            Rays (N) in the device frame (invalid rows NaN) and valid (N,) bool: inside the
            image and seeing something (inside the mirror rim, image circle, sub-image).
            Select ``rays[valid]`` before transforming (``Pose.apply`` rejects NaN).
        """
        uv = np.atleast_2d(as_float_array(f"{self.name}.rays", "pixels", pixels, [(None, 2), (2,)]))
        o, d, valid = self._trace_checked(uv)
        return Rays.masked(o, d, valid), valid

    def _trace_checked(self, uv: _F) -> tuple[_F, _F, _B]:
        inside = in_image(uv, self.width, self.height)
        o = np.full((len(uv), 3), np.nan)
        d = np.full((len(uv), 3), np.nan)
        valid = np.zeros(len(uv), dtype=bool)
        if inside.any():
            with np.errstate(invalid="ignore", divide="ignore"):
                oi, di, vi = self._trace(uv[inside])
            vi = vi & np.isfinite(oi).all(1) & np.isfinite(di).all(1)
            o[inside], d[inside], valid[inside] = oi, di, vi
        return o, d, valid

    def project(self, points: ArrayLike) -> tuple[_F, _B]:
        """Pixels whose rays pass through the points.

        Args:
            points: (N,3) or (3,) points in the device frame.

        Returns:
            pixels (N,2) (NaN where invalid) and valid (N,): the point is seen (in front of
            the ray's origin, inside the image and the mask; for rigs, by some sub-camera).
        """
        X = np.atleast_2d(as_float_array(f"{self.name}.project", "points", points, [(None, 3), (3,)]))
        return self._project_verified(X)

    def project_all(self, points: ArrayLike) -> list[tuple[_F, _B]]:
        """Every image of each point: one (pixels, valid) per sub-camera (rigs), else one."""
        return [self.project(points)]

    def _project_verified(self, X: _F) -> tuple[_F, _B]:
        if len(X) == 0:
            return np.zeros((0, 2)), np.zeros(0, dtype=bool)
        with np.errstate(invalid="ignore", divide="ignore"):
            uv, valid = self._project(X)
        uv = np.where(valid[:, None], uv, np.nan)
        valid = valid & np.isfinite(uv).all(1)
        valid &= self._verify(uv, X, valid)
        return np.where(valid[:, None], uv, np.nan), valid

    def _verify(self, uv: _F, X: _F, valid: _B) -> _B:
        """Re-trace candidate pixels: the point must lie on the ray, in front of its origin."""
        ok = np.zeros(len(X), dtype=bool)
        if not valid.any():
            return ok
        o, d, v = self._trace_checked(uv[valid])
        w = X[valid] - o
        dist = np.linalg.norm(np.cross(w, d), axis=1)
        along = np.einsum("ij,ij->i", w, d)
        ok[valid] = v & (along > 0) & (dist <= _VERIFY_TOL * np.linalg.norm(w, axis=1))
        return ok

    def mask(self) -> _B:
        """(height, width) bool: integer pixels that see anything."""
        if self._mask is None:
            vv, uu = np.mgrid[0 : self.height, 0 : self.width]
            uv = np.stack([uu.ravel(), vv.ravel()], 1).astype(np.float64)
            self._mask = self._trace_checked(uv)[2].reshape(self.height, self.width)
        return self._mask.copy()

    def pixels(self, step: int = 1) -> _F:
        """(N,2) integer pixel centres (as float64) inside the mask on a grid of ``step``, row-major."""
        if isinstance(step, bool) or not isinstance(step, (int, np.integer)) or step < 1:
            raise ValueError(f"{self.name}.pixels: step must be a positive integer, got {step!r}")
        m = self.mask()[::step, ::step]
        vv, uu = np.nonzero(m)
        return np.stack([uu * step, vv * step], 1).astype(np.float64)

    @property
    def is_1d(self) -> bool:
        """A single row of pixels (a line sensor)."""
        return self.height == 1

    def __repr__(self) -> str:
        extra = self._describe()
        return (f"{type(self).__name__}('{self.name}', {self.width}x{self.height} px, "
                f"true_class='{self.true_class}'{', ' + extra if extra else ''})")


# ----------------------------------------------------------------------------------------
# numerical projection helpers shared by devices without a closed-form inverse
# ----------------------------------------------------------------------------------------
def radial_project(trace: Callable[[_F], tuple[_F, _F, _B]], X: _F, cx: float, cy: float,
                   r_max: float, n_samples: int = 40, n_bisect: int = 36) -> tuple[_F, _B]:
    """Project through a device symmetric about the z axis, whose image is centred at (cx, cy).

    The pixel at radius r and azimuth phi has a ray in the meridian plane of azimuth phi, so
    a point X fixes phi = atan2(X_y, X_x) and only r is unknown: the root of
    h(r) = signed angle from the ray direction to (X - origin) in that plane. h is sampled
    on [0, r_max] (denser near r_max, where mirrors graze), the first sign change with
    |h| < 2.5 rad on both sides is kept (a wrap of +-pi marks the backward half-line, not a
    root), bisected 36 times (a bracket of ~1e-10 px) and finished by one regula-falsi step.
    """
    N = len(X)
    rho = np.hypot(X[:, 0], X[:, 1])
    has = rho > 0
    c = np.where(has, X[:, 0] / np.where(has, rho, 1.0), 1.0)
    s = np.where(has, X[:, 1] / np.where(has, rho, 1.0), 0.0)

    def h(r: _F) -> tuple[_F, _B]:
        shape = r.shape
        cc = np.broadcast_to(c.reshape((N,) + (1,) * (r.ndim - 1)), shape).ravel()
        ss = np.broadcast_to(s.reshape((N,) + (1,) * (r.ndim - 1)), shape).ravel()
        rr = r.ravel()
        uv = np.stack([cx + rr * cc, cy + rr * ss], 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            o, d, ok = trace(uv)
        XX = np.repeat(X, rr.size // N, axis=0)
        w = XX - o
        d_r, d_z = d[:, 0] * cc + d[:, 1] * ss, d[:, 2]
        w_r, w_z = w[:, 0] * cc + w[:, 1] * ss, w[:, 2]
        ang = np.arctan2(d_r * w_z - d_z * w_r, d_r * w_r + d_z * w_z)
        return ang.reshape(shape), (ok & np.isfinite(ang)).reshape(shape)

    t = np.linspace(0.0, 1.0, n_samples)
    r_grid = r_max * (1.0 - 1e-12) * (1.0 - (1.0 - t) ** 2)  # the rim itself may round outside
    H, ok = h(np.broadcast_to(r_grid, (N, n_samples)).copy())
    good = ok[:, :-1] & ok[:, 1:] & (np.abs(H[:, :-1]) < 2.5) & (np.abs(H[:, 1:]) < 2.5)
    good &= np.sign(H[:, :-1]) * np.sign(H[:, 1:]) <= 0
    found = good.any(1)
    k = np.argmax(good, axis=1)
    lo, hi = r_grid[k], r_grid[k + 1]
    h_lo = H[np.arange(N), k]
    h_hi = H[np.arange(N), k + 1]
    for _ in range(n_bisect):
        mid = 0.5 * (lo + hi)
        h_mid, _ = h(mid)
        same = np.sign(h_mid) * np.sign(h_lo) > 0
        lo, h_lo = np.where(same, mid, lo), np.where(same, h_mid, h_lo)
        hi, h_hi = np.where(same, hi, mid), np.where(same, h_hi, h_mid)
    # one regula-falsi step in the tiny bracket (h is linear there); the midpoint if flat
    den = h_hi - h_lo
    sec = lo - h_lo * (hi - lo) / np.where(den != 0, den, 1.0)
    r = np.where((den != 0) & (sec >= lo) & (sec <= hi), sec, 0.5 * (lo + hi))
    uv = np.stack([cx + r * c, cy + r * s], 1)
    return uv, found


def newton_project(trace: Callable[[_F], tuple[_F, _F, _B]], X: _F, uv0: _F, valid0: _B,
                   iters: int = 12, h_px: float = 1e-4) -> tuple[_F, _B]:
    """Refine initial pixels so the rays pass through X (Gauss-Newton on the 2 pixel coordinates).

    Residual e(uv) = d(uv) x (X - o(uv)) / |X - o(uv)| (3-vector, the sine of the angle
    between the ray and the direction to the point); its Jacobian by central differences of
    ``h_px`` pixels. Converges when the initial guess is close (a nearby exact model).
    """
    uv = uv0.copy()
    act = valid0.copy()

    def resid(p: _F, idx: NDArray[np.intp]) -> tuple[_F, _B]:
        o, d, ok = trace(p)
        w = X[idx] - o
        return np.cross(d, w) / np.linalg.norm(w, axis=1, keepdims=True), ok

    for _ in range(iters):
        idx = np.nonzero(act)[0]
        if idx.size == 0:
            break
        p = uv[idx]
        e, ok = resid(p, idx)
        J = np.empty((idx.size, 3, 2))
        for j in range(2):
            dp = np.zeros(2)
            dp[j] = h_px
            ep, okp = resid(p + dp, idx)
            em, okm = resid(p - dp, idx)
            J[:, :, j] = (ep - em) / (2 * h_px)
            ok &= okp & okm
        JtJ = np.einsum("nki,nkj->nij", J, J)
        Jte = np.einsum("nki,nk->ni", J, e)
        det = JtJ[:, 0, 0] * JtJ[:, 1, 1] - JtJ[:, 0, 1] ** 2
        ok &= np.abs(det) > 0
        dets = np.where(ok, det, 1.0)
        step = -np.stack([JtJ[:, 1, 1] * Jte[:, 0] - JtJ[:, 0, 1] * Jte[:, 1],
                          JtJ[:, 0, 0] * Jte[:, 1] - JtJ[:, 0, 1] * Jte[:, 0]], 1) / dets[:, None]
        uv[idx] = np.where(ok[:, None], p + step, p)
        act[idx[~ok]] = False
    return uv, act


# ----------------------------------------------------------------------------------------
# central lens cameras
# ----------------------------------------------------------------------------------------
class Pinhole(Device):
    """A perspective camera: centre at the origin, ``d ~ K^-1 [u, v, 1]``, sees points with z > 0.

    Args:
        K: (3,3) upper-triangular intrinsics (skew allowed).
        width, height: image size in pixels.
    """

    name = "pinhole"

    def __init__(self, K: ArrayLike, width: int, height: int):
        super().__init__(width, height)
        K = as_float_array("Pinhole", "K", K, (3, 3))
        if K[2, 2] != 1 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[0, 0] <= 0 or K[1, 1] <= 0:
            raise ValueError("Pinhole: K must be upper triangular with K[2,2] = 1 and positive focal lengths")
        self.K = K
        self._Kinv = np.linalg.inv(K)

    true_class = "central"

    @property
    def entities(self) -> dict[str, _F]:
        return {"points": np.zeros((1, 3)), "lines": np.zeros((0, 6))}

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        d = _unit(np.c_[uv, np.ones(len(uv))] @ self._Kinv.T)
        return np.zeros_like(d), d, np.ones(len(uv), dtype=bool)

    def _project(self, X: _F) -> tuple[_F, _B]:
        z = X[:, 2]
        uv = (X @ self.K.T)[:, :2] / np.where(z > 0, z, 1.0)[:, None]
        return uv, z > 0

    def _describe(self) -> str:
        K = self.K
        return f"fx={K[0, 0]:g}, fy={K[1, 1]:g}, cx={K[0, 2]:g}, cy={K[1, 2]:g}"


class Row(Device):
    """One row of another device: a line sensor of ``base.width`` pixels.

    The sensor has no second coordinate: the ray of (u, v) is the base device's ray of
    (u, ``row``) for |v| <= 0.5. Points the row does not see (off its ray surface) are
    invalid in ``project``. One row of a pinhole is central 1D (rays through one point, in
    one plane); the row through the centre of a spherical-mirror image is non-central 1D
    (rays in the meridian plane, not concurrent).
    """

    def __init__(self, name: str, base: Device, row: float, true_class: str, entities: dict[str, _F],
                 description: str):
        super().__init__(base.width, 1)
        if not -0.5 <= row <= base.height - 0.5:
            raise ValueError(f"Row: row must be inside the base image, got {row!r}")
        self.name, self.base, self.row = name, base, float(row)
        self.true_class = true_class
        self._entities = entities
        self._description = description

    @property
    def entities(self) -> dict[str, _F]:
        return {k: v.copy() for k, v in self._entities.items()}

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        return self.base._trace_checked(np.c_[uv[:, 0], np.full(len(uv), self.row)])

    def _project(self, X: _F) -> tuple[_F, _B]:
        uv, ok = self.base._project_verified(X)
        ok &= np.abs(uv[:, 1] - self.row) <= 1e-6
        return np.c_[uv[:, 0], np.zeros(len(uv))], ok

    def _describe(self) -> str:
        return self._description


class Fisheye(Device):
    """An equidistant fisheye lens (r = f theta), central at the origin, with an image circle.

    theta is the angle of the ray from the optical axis (+z), r the pixel distance from the
    centre (cx, cy); pixels with r > f * max_theta are outside the image circle.
    """

    name = "fisheye"
    true_class = "central"

    def __init__(self, f: float, cx: float, cy: float, width: int, height: int, max_theta: float):
        super().__init__(width, height)
        self.f = check_positive(type(self).__name__, "f", f)
        self.max_theta = check_positive(type(self).__name__, "max_theta", max_theta)
        if self.max_theta >= np.pi:
            raise ValueError(f"{type(self).__name__}: max_theta must be < pi, got {max_theta!r}")
        self.cx, self.cy = float(cx), float(cy)

    @property
    def image_radius(self) -> float:
        """Radius (px) of the image circle around (cx, cy)."""
        return self.f * self.max_theta

    @property
    def entities(self) -> dict[str, _F]:
        return {"points": np.zeros((1, 3)), "lines": np.zeros((0, 6))}

    def _directions(self, uv: _F) -> tuple[_F, _F, _B]:
        du, dv = uv[:, 0] - self.cx, uv[:, 1] - self.cy
        r = np.hypot(du, dv)
        theta = r / self.f
        s = np.sinc(theta / np.pi) / self.f  # sin(theta) / r
        d = np.stack([s * du, s * dv, np.cos(theta)], 1)
        return d, theta, r <= self.image_radius

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        d, _, ok = self._directions(uv)
        return np.zeros_like(d), d, ok

    def _project(self, X: _F) -> tuple[_F, _B]:
        rho = np.hypot(X[:, 0], X[:, 1])
        theta = np.arctan2(rho, X[:, 2])
        # theta / rho, with its limit 1/z on the axis
        k = np.where(rho > 1e-12 * np.abs(X[:, 2]), theta / np.where(rho > 0, rho, 1.0), 1.0 / X[:, 2])
        uv = np.stack([self.cx + self.f * k * X[:, 0], self.cy + self.f * k * X[:, 1]], 1)
        return uv, (theta <= self.max_theta) & (np.linalg.norm(X, axis=1) > 0)

    def _describe(self) -> str:
        return (f"equidistant r = f*theta, f={self.f:g} px, centre=({self.cx:g},{self.cy:g}), "
                f"field of view {2 * np.degrees(self.max_theta):.0f} deg, image circle {self.image_radius:.1f} px")


class NoncentralFisheye(Fisheye):
    """An equidistant fisheye whose entrance pupil moves along the axis with the field angle.

    The ray of field angle theta starts at the pupil position (0, 0, z(theta)) with
    z(theta) = pupil_shift * (theta / max_theta)^2 (scene units), as in real wide-angle
    lenses. All rays meet the optical axis (each lies in a meridian plane), so the device is
    axial, not central. ``project`` is a 1-D root find per point (:func:`radial_project`).
    """

    name = "fisheye-noncentral"
    true_class = "axial"

    def __init__(self, f: float, cx: float, cy: float, width: int, height: int, max_theta: float,
                 pupil_shift: float):
        super().__init__(f, cx, cy, width, height, max_theta)
        self.pupil_shift = float(pupil_shift)
        if not np.isfinite(self.pupil_shift):
            raise ValueError(f"NoncentralFisheye: pupil_shift must be finite, got {pupil_shift!r}")

    @property
    def entities(self) -> dict[str, _F]:
        return {"points": np.zeros((0, 3)), "lines": np.array([[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]])}

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        d, theta, ok = self._directions(uv)
        o = np.zeros_like(d)
        o[:, 2] = self.pupil_shift * (theta / self.max_theta) ** 2
        return o, d, ok

    def _project(self, X: _F) -> tuple[_F, _B]:
        return radial_project(self._trace, X, self.cx, self.cy, self.image_radius)

    def _describe(self) -> str:
        return super()._describe() + f", entrance pupil z(theta) = {self.pupil_shift:g} (theta/max_theta)^2"


# ----------------------------------------------------------------------------------------
# catadioptric: a pinhole or orthographic camera looking at a quadric mirror
# ----------------------------------------------------------------------------------------
def quadric_first_hit(o: _F, d: _F, Q: _F, ok: Callable[[_F], _B]) -> _F:
    """Smallest t > 0 with ``[o + t d, 1]^T Q [o + t d, 1] = 0`` and ``ok(o + t d)``; NaN if none.

    ``ok`` selects the physical part of the quadric (one sheet, inside the rim): the rest is
    not there and neither reflects nor blocks. Roots by the cancellation-free formula
    t = q / A, C / q with q = -(B + sign(B) sqrt(B^2 - A C)); A = 0 (a ray parallel to a
    paraboloid's axis) gives the single root C / q.
    """
    oh = np.c_[o, np.ones(len(o))]
    dh = np.c_[d, np.zeros(len(d))]
    Qo = oh @ Q  # Q is symmetric
    A = np.einsum("ni,ni->n", dh @ Q, dh)
    B = np.einsum("ni,ni->n", Qo, dh)
    C = np.einsum("ni,ni->n", Qo, oh)
    disc = B * B - A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        q = -(B + np.where(B >= 0, 1.0, -1.0) * np.sqrt(disc))
        t1, t2 = q / A, C / q
    t1 = np.where(np.isfinite(t1), t1, np.nan)
    t2 = np.where(np.isfinite(t2), t2, np.nan)
    lo, hi = np.fmin(t1, t2), np.fmax(t1, t2)
    out = np.full(len(o), np.nan)
    for t in (hi, lo):  # lo last, so it wins where both qualify
        good = (t > 0) & ok(o + np.nan_to_num(t)[:, None] * d) & (disc >= 0)
        out = np.where(good, t, out)
    return out


def reflect(d: _F, n: _F) -> _F:
    """Mirror reflection of directions d about unit normals n: d - 2 (d . n) n."""
    return d - 2.0 * np.einsum("ij,ij->i", d, n)[:, None] * n


class Catadioptric(Device):
    """A camera looking at a quadric mirror ``X^T Q X = 0`` (X homogeneous), rays reflected.

    The mirror is the part of the quadric where ``sheet(P)`` (e.g. one sheet of a
    hyperboloid) and ``rim(P)`` (inside the mirror's rim) hold; elsewhere the quadric is not
    there and neither reflects nor blocks. The camera is a pinhole (intrinsics ``K``, centre
    ``camera_center``, looking along +z) or orthographic (``ortho_scale`` scene units per
    pixel, rays along +z from the plane z = 0 through (ortho_scale (u - cx),
    ortho_scale (v - cy))). A pixel's ray hits the mirror at P, the surface normal is the gradient of the quadric, and the ray leaves P in the reflected direction.
    Pixels that miss the mirror see nothing.

    Projection: exact through ``focus`` for central mirrors (the mirror point is where the
    line from the focus to the scene point meets the mirror); otherwise by the radial root
    find (``radial=True``, rotationally symmetric) or by Newton from ``guide`` (a nearby
    device, e.g. the aligned mirror). ``image_radius`` (px) is the radius of the mirror's
    image about the principal point for devices symmetric about the optical axis.
    """

    def __init__(self, name: str, description: str, width: int, height: int, Q: ArrayLike,
                 sheet: Callable[[_F], _B], rim: Callable[[_F], _B], true_class: str,
                 entities: dict[str, _F], *,
                 K: ArrayLike | None = None, camera_center: ArrayLike = (0.0, 0.0, 0.0),
                 ortho_scale: float | None = None, ortho_center: tuple[float, float] = (0.0, 0.0),
                 focus: ArrayLike | None = None, radial: bool = False, image_radius: float | None = None,
                 guide: "Device | None" = None):
        super().__init__(width, height)
        self.name, self._description = name, description
        self.Q = as_float_array(name, "Q", Q, (4, 4))
        self._sheet, self._rim = sheet, rim
        self.true_class = true_class
        self._entities = entities
        if (K is None) == (ortho_scale is None):
            raise ValueError(f"{name}: give exactly one of K (pinhole) or ortho_scale (orthographic)")
        self.K = None if K is None else as_float_array(name, "K", K, (3, 3))
        self._Kinv = None if K is None else np.linalg.inv(self.K)
        self.camera_center = as_float_array(name, "camera_center", camera_center, (3,))
        self.ortho_scale = ortho_scale
        self.ortho_center = ortho_center
        self.focus = None if focus is None else as_float_array(name, "focus", focus, (3,))
        self.radial = radial
        self.image_radius = image_radius
        self._guide = guide

    @property
    def entities(self) -> dict[str, _F]:
        return {k: v.copy() for k, v in self._entities.items()}

    def _camera_rays(self, uv: _F) -> tuple[_F, _F]:
        if self.K is not None:
            q = _unit(np.c_[uv, np.ones(len(uv))] @ self._Kinv.T)
            return np.broadcast_to(self.camera_center, q.shape).copy(), q
        s, (cx, cy) = self.ortho_scale, self.ortho_center
        o = np.stack([s * (uv[:, 0] - cx), s * (uv[:, 1] - cy), np.zeros(len(uv))], 1) + self.camera_center
        return o, np.broadcast_to([0.0, 0.0, 1.0], o.shape).copy()

    def _camera_project(self, P: _F) -> _F:
        if self.K is not None:
            p = (P - self.camera_center) @ self.K.T
            return p[:, :2] / p[:, 2:]
        s, (cx, cy) = self.ortho_scale, self.ortho_center
        Pc = P - self.camera_center
        return np.stack([Pc[:, 0] / s + cx, Pc[:, 1] / s + cy], 1)

    def _surface(self, extended: bool) -> Callable[[_F], _B]:
        if extended:
            return self._sheet
        return lambda P: self._sheet(P) & self._rim(P)

    def mirror_hit(self, uv: _F, extended: bool = False) -> tuple[_F, _F, _B]:
        """Mirror points P (N,3), unit normals (N,3) and hit mask of the camera rays of pixels.

        ``extended`` ignores the rim (the sheet continued beyond it), for numerical projection.
        """
        o, q = self._camera_rays(uv)
        t = quadric_first_hit(o, q, self.Q, self._surface(extended))
        P = o + t[:, None] * q
        n = _unit((np.c_[P, np.ones(len(P))] @ self.Q.T)[:, :3])
        return P, n, np.isfinite(t)

    def _trace(self, uv: _F, extended: bool = False) -> tuple[_F, _F, _B]:
        _, q = self._camera_rays(uv)
        P, n, hit = self.mirror_hit(uv, extended)
        return P, reflect(q, n), hit

    def _central_candidate(self, X: _F, extended: bool) -> tuple[_F, _B]:
        w = X - self.focus
        dist = np.linalg.norm(w, axis=1)
        w = w / np.where(dist > 0, dist, 1.0)[:, None]
        t = quadric_first_hit(np.broadcast_to(self.focus, X.shape).copy(), w, self.Q, self._surface(extended))
        P = self.focus + t[:, None] * w
        return self._camera_project(P), np.isfinite(t) & (dist > t)

    def _project(self, X: _F) -> tuple[_F, _B]:
        if self.focus is not None:
            return self._central_candidate(X, extended=False)
        if self.radial:
            cx, cy = (self.K[0, 2], self.K[1, 2]) if self.K is not None else self.ortho_center
            return radial_project(self._trace, X, cx, cy, self.image_radius)
        # Newton on the mirror continued beyond its rim (smooth there), from the guide's exact
        # projection; the verification in Device.project then applies the rim.
        uv0, ok0 = self._guide._central_candidate(X, extended=True)
        return newton_project(lambda uv: self._trace(uv, extended=True), X, uv0, ok0)

    def _describe(self) -> str:
        return self._description


# ----------------------------------------------------------------------------------------
# multi-camera rigs: several pinholes side by side in one image
# ----------------------------------------------------------------------------------------
class Rig(Device):
    """Pinhole cameras whose images sit side by side (left to right) in one image.

    Camera k occupies columns ``[x0_k, x0_k + w_k)``, with ``gap`` unused (masked) columns
    between sub-images; its rays are mapped to the rig frame by ``rig_from_cams[k]``.

    Args:
        cams: pinhole cameras of equal height.
        rig_from_cams: their poses, x_rig = R x_cam + t.
        gap: unused columns between sub-images.
    """

    name = "rig"

    def __init__(self, name: str, cams: list[Pinhole], rig_from_cams: list[Pose], gap: int,
                 true_class: str, entities: dict[str, _F]):
        if len(cams) != len(rig_from_cams) or not cams:
            raise ValueError("Rig: cams and rig_from_cams must be non-empty and of the same length")
        if len({c.height for c in cams}) != 1:
            raise ValueError("Rig: all cameras must have the same height")
        if isinstance(gap, bool) or not isinstance(gap, (int, np.integer)) or gap < 0:
            raise ValueError(f"Rig: gap must be a non-negative integer, got {gap!r}")
        self.x0 = np.cumsum([0] + [c.width + gap for c in cams])[:-1]
        super().__init__(int(self.x0[-1] + cams[-1].width), cams[0].height)
        self.name, self.cams, self.rig_from_cams, self.gap = name, list(cams), list(rig_from_cams), int(gap)
        self.true_class = true_class
        self._entities = entities

    @property
    def entities(self) -> dict[str, _F]:
        return {k: v.copy() for k, v in self._entities.items()}

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        o = np.full((len(uv), 3), np.nan)
        d = np.full((len(uv), 3), np.nan)
        valid = np.zeros(len(uv), dtype=bool)
        for cam, x0, pose in zip(self.cams, self.x0, self.rig_from_cams):
            local = uv - [x0, 0.0]
            sel = (local[:, 0] >= -0.5) & (local[:, 0] <= cam.width - 0.5)
            if sel.any():
                oc, dc, vc = cam._trace(local[sel])
                o[sel], d[sel], valid[sel] = pose.apply(oc), pose.apply_rotation(dc), vc
        return o, d, valid

    def _project_cam(self, X: _F, k: int) -> tuple[_F, _B]:
        cam, x0, pose = self.cams[k], self.x0[k], self.rig_from_cams[k]
        uv, ok = cam._project_verified(pose.inverse().apply(X))
        return uv + [x0, 0.0], ok

    def _project(self, X: _F) -> tuple[_F, _B]:
        uv = np.full((len(X), 2), np.nan)
        valid = np.zeros(len(X), dtype=bool)
        for k in reversed(range(len(self.cams))):  # the lowest-index camera wins
            uvk, okk = self._project_cam(X, k)
            uv[okk], valid = uvk[okk], valid | okk
        return uv, valid

    def project_all(self, points: ArrayLike) -> list[tuple[_F, _B]]:
        """One (pixels (N,2), valid (N,)) per sub-camera: all images of each point."""
        X = np.atleast_2d(as_float_array(f"{self.name}.project_all", "points", points, [(None, 3), (3,)]))
        out = []
        for k in range(len(self.cams)):
            uv, ok = self._project_cam(X, k)
            ok &= self._verify(uv, X, ok)
            out.append((np.where(ok[:, None], uv, np.nan), ok))
        return out

    def sub_image_bounds(self) -> list[tuple[float, float]]:
        """Per camera, the u range [first - 0.5, last + 0.5] of its sub-image."""
        return [(x0 - 0.5, x0 + c.width - 0.5) for c, x0 in zip(self.cams, self.x0)]

    def camera_of(self, pixels: ArrayLike) -> NDArray[np.int64]:
        """(N,) the sub-camera of each pixel (N,2), -1 in the gaps between sub-images: the
        ``rig_cameras`` of :func:`raycam.calib.pipeline.calibrate`."""
        uv = np.atleast_2d(as_float_array(f"{self.name}.camera_of", "pixels", pixels, [(None, 2), (2,)]))
        cams = np.full(len(uv), -1, dtype=np.int64)
        for k, (lo, hi) in enumerate(self.sub_image_bounds()):
            cams[(uv[:, 0] >= lo) & (uv[:, 0] <= hi)] = k
        return cams

    def _describe(self) -> str:
        centres = "; ".join(np.array2string(p.t, precision=3) for p in self.rig_from_cams)
        return f"{len(self.cams)} pinholes of {self.cams[0].width}x{self.height} px, gap {self.gap} px, centres {centres}"


# ----------------------------------------------------------------------------------------
# slit cameras
# ----------------------------------------------------------------------------------------
class XSlit(Device):
    """A crossed-slits camera: a sensor plane z = 0 behind two skew slits.

    Slit 1 is the line y = 0, z = z1 (along x); slit 2 the line x = 0, z = z2 (along y).
    The sensor point p = (pitch (u - cx), pitch (v - cy), 0) sees along the unique line
    through p meeting both slits, X(z) = (p_x (1 - z/z2), p_y (1 - z/z1), z), so its
    direction is (-p_x / z2, -p_y / z1, 1) (the image is inverted, as behind a pinhole).
    The ray starts where it leaves the camera, at the farther slit (z = max(z1, z2)), so
    the points in front of it are those beyond both slits; projection is exact.
    """

    name = "x-slit"
    true_class = "x-slit"

    def __init__(self, z1: float, z2: float, pitch: float, width: int, height: int):
        super().__init__(width, height)
        self.z1 = check_positive("XSlit", "z1", z1)
        self.z2 = check_positive("XSlit", "z2", z2)
        self.pitch = check_positive("XSlit", "pitch", pitch)
        if self.z1 == self.z2:
            raise ValueError("XSlit: z1 and z2 must differ (equal depths make the slits meet: a pinhole)")
        self.cx, self.cy = (width - 1) / 2.0, (height - 1) / 2.0

    @property
    def entities(self) -> dict[str, _F]:
        lines = plucker_from_rays(np.array([[0.0, 0.0, self.z1], [0.0, 0.0, self.z2]]), np.eye(3)[:2])
        return {"points": np.zeros((0, 3)), "lines": lines}

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        px, py = self.pitch * (uv[:, 0] - self.cx), self.pitch * (uv[:, 1] - self.cy)
        z = max(self.z1, self.z2)
        o = np.stack([px * (1 - z / self.z2), py * (1 - z / self.z1), np.full(len(uv), z)], 1)
        d = _unit(np.stack([-px / self.z2, -py / self.z1, np.ones(len(uv))], 1))
        return o, d, np.ones(len(uv), dtype=bool)

    def _project(self, X: _F) -> tuple[_F, _B]:
        x, y, z = X.T
        ok = z > max(self.z1, self.z2)
        px = x * self.z2 / (self.z2 - z)
        py = y * self.z1 / (self.z1 - z)
        return np.stack([px / self.pitch + self.cx, py / self.pitch + self.cy], 1), ok

    def _describe(self) -> str:
        return f"sensor z=0 (pitch {self.pitch:g}), slit 1 along x at z={self.z1:g}, slit 2 along y at z={self.z2:g}"


class Pushbroom(Device):
    """A linear pushbroom: a 1-D perspective sensor (view plane y = const) translated along y.

    Column u is the perspective coordinate of the line sensor (focal length f, centre cx);
    row v is time: the sensor's centre is at (0, speed (v - cy), 0). The ray of (u, v)
    starts there with direction (u - cx, 0, f). All rays meet the motion path (the y axis)
    and all are parallel to the plane y = 0, i.e. meet its line at infinity (Plücker
    ``[0, 0, 0, 0, 1, 0]``): an x-slit with one slit at infinity. Projection is exact.
    """

    name = "pushbroom"
    true_class = "x-slit"

    def __init__(self, f: float, speed: float, width: int, height: int):
        super().__init__(width, height)
        self.f = check_positive("Pushbroom", "f", f)
        self.speed = check_positive("Pushbroom", "speed", speed)
        self.cx, self.cy = (width - 1) / 2.0, (height - 1) / 2.0

    @property
    def entities(self) -> dict[str, _F]:
        return {"points": np.zeros((0, 3)),
                "lines": np.array([[0.0, 1.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]])}

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        n = len(uv)
        o = np.stack([np.zeros(n), self.speed * (uv[:, 1] - self.cy), np.zeros(n)], 1)
        d = _unit(np.stack([uv[:, 0] - self.cx, np.zeros(n), np.full(n, self.f)], 1))
        return o, d, np.ones(n, dtype=bool)

    def _project(self, X: _F) -> tuple[_F, _B]:
        x, y, z = X.T
        ok = z > 0
        return np.stack([self.cx + self.f * x / np.where(ok, z, 1.0), y / self.speed + self.cy], 1), ok

    def _describe(self) -> str:
        return (f"line sensor f={self.f:g} px moving along y at {self.speed:g} per row "
                f"(path length {self.speed * (self.height - 1):g})")


class Omnivergent(Device):
    """An omnivergent (concentric-mosaic) panorama: every ray is tangent to a circle (seed Fig. 1d).

    A camera turning on an arm of radius ``radius`` about the vertical axis (y, down) keeps one
    off-centre column per arm angle, as in Peleg's omnistereo and Shum's concentric mosaics.
    Column u is the arm angle phi = 2 pi (u + 0.5) / width, measured from +z towards +x; the
    ray of (u, v) starts on the circle at c = radius (sin phi, 0, cos phi) with the horizontal
    direction of the circle's tangent t = (cos phi, 0, -sin phi) and the vertical slope
    (v - cy) / f. No point or line meets all rays: non-central. Projection is exact: a point
    at horizontal distance rho > radius is seen from the tangent point phi = alpha - acos(r/rho)
    where alpha is its azimuth, at the distance lambda = sqrt(rho^2 - r^2) along t.
    """

    name = "omnivergent"
    true_class = "noncentral"

    def __init__(self, radius: float, f: float, width: int, height: int):
        super().__init__(width, height)
        self.radius = check_positive("Omnivergent", "radius", radius)
        self.f = check_positive("Omnivergent", "f", f)
        self.cy = (height - 1) / 2.0

    def _trace(self, uv: _F) -> tuple[_F, _F, _B]:
        phi = 2 * np.pi * (uv[:, 0] + 0.5) / self.width
        s, c = np.sin(phi), np.cos(phi)
        o = self.radius * np.stack([s, np.zeros_like(s), c], 1)
        d = _unit(np.stack([c, (uv[:, 1] - self.cy) / self.f, -s], 1))
        return o, d, np.ones(len(uv), dtype=bool)

    def _project(self, X: _F) -> tuple[_F, _B]:
        rho = np.hypot(X[:, 0], X[:, 2])
        ok = rho > self.radius * (1 + 1e-12)
        alpha = np.arctan2(X[:, 0], X[:, 2])
        phi = np.mod(alpha - np.arccos(np.clip(self.radius / np.where(ok, rho, 1.0), -1, 1)), 2 * np.pi)
        lam = np.sqrt(np.maximum(rho * rho - self.radius ** 2, 0.0))
        u = phi * self.width / (2 * np.pi) - 0.5
        u = np.where(u < -0.5, u + self.width, u)
        v = self.cy + self.f * X[:, 1] / np.where(ok, lam, 1.0)
        return np.stack([u, v], 1), ok

    def _describe(self) -> str:
        return (f"rays tangent to a circle of radius {self.radius:g} in the plane y=0 (360 deg over "
                f"{self.width} columns), vertical focal length {self.f:g} px")
