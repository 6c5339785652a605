"""Fit a parametric central model to a calibrated central ray set.

The one home of "which OpenCV / Kannala-Brandt / unified camera best matches these rays":
exports (OpenCV, COLMAP, mrcal files) and calibration starts both use it. The fit minimises
the pixel error of projecting the directions through the model, by Levenberg-Marquardt on
the models' analytic Jacobians, optionally with a rotation of the ray frame (a camera
calibrated in some other frame is brought into the model's frame: z the optical axis, x
towards +u).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_choice, check_same_length
from ..geometry.poses import hat, so3_exp
from ._checks import positive_int
from .parametric import KannalaBrandt, PinholeBrown, UnifiedOmni

__all__ = ["FIT_MODELS", "ParametricFit", "fit_parametric"]

#: the model names :func:`fit_parametric` accepts, with what they are
FIT_MODELS = {
    "opencv5": "pinhole + Brown-Conrady (k1, k2, p1, p2, k3): OpenCV's default",
    "opencv8": "pinhole + rational Brown-Conrady (8 coefficients): OpenCV CALIB_RATIONAL_MODEL",
    "kannala-brandt": "Kannala-Brandt fisheye (k1..k4): cv2.fisheye",
    "unified": "unified omnidirectional (xi, k1, k2, p1, p2): Mei, cv2.omnidir",
}
_MAX_ITER = 100


@dataclass(frozen=True)
class ParametricFit:
    """The result of :func:`fit_parametric`.

    Attributes:
        camera: the fitted model (PinholeBrown, KannalaBrandt or UnifiedOmni).
        rotation: (3,3) ``model_from_input``: a direction d of the input frame is ``rotation @ d``
            in the model's camera frame (the identity unless ``fit_rotation``).
        rms_px, max_px: pixel error of projecting the input directions, over the projectable ones.
        n: number of rays that the model projects (``valid.sum()``).
        valid: (N,) the rays the model projects; the others are outside its domain.
    """

    camera: PinholeBrown | KannalaBrandt | UnifiedOmni
    rotation: NDArray[np.float64]
    rms_px: float
    max_px: float
    n: int
    valid: NDArray[np.bool_]

    @property
    def success(self) -> bool:
        """Every ray projectable and the fit finite."""
        return bool(self.valid.all()) and np.isfinite(self.rms_px)


def _polar(d: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    rho = np.hypot(d[:, 0], d[:, 1])
    theta = np.arctan2(rho, d[:, 2])
    rs = np.where(rho > 0, rho, 1.0)
    return theta, np.where(rho > 0, d[:, 0] / rs, 0.0), np.where(rho > 0, d[:, 1] / rs, 0.0)


def _linear_fc(x: NDArray, y: NDArray, q: NDArray) -> tuple[float, float, float, float]:
    """Least squares u = f x + cx, v = f y + cy; returns f, cx, cy, rms."""
    n = len(x)
    A = np.zeros((2 * n, 3))
    A[:n, 0], A[:n, 1] = x, 1.0
    A[n:, 0], A[n:, 2] = y, 1.0
    b = np.concatenate([q[:, 0], q[:, 1]])
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    return float(sol[0]), float(sol[1]), float(sol[2]), float(np.sqrt(np.mean((A @ sol - b) ** 2)))


def _initial_rotation(q: NDArray, d: NDArray) -> NDArray:
    """A rotation taking the rays near the image's ray centre to +z and +u to +x.

    Pairs of nearby pixels give the focal length (pixel distance over angle); an equidistant
    camera with it then gives target directions, aligned to the input by Kabsch.
    """
    c = np.median(q, axis=0)
    r = np.linalg.norm(q - c, axis=1)
    near = np.argsort(r)[: max(10, len(q) // 5)]
    rng = np.random.default_rng(0)
    i, j = rng.integers(0, len(near), (2, 400))
    i, j = near[i], near[j]
    ang = np.arccos(np.clip(np.einsum("ij,ij->i", d[i], d[j]), -1, 1))
    ok = ang > 1e-9
    if not ok.any():
        return np.eye(3)
    f = float(np.median(np.linalg.norm(q[i] - q[j], axis=1)[ok] / ang[ok]))
    off = q - c
    theta = np.linalg.norm(off, axis=1) / f
    rs = np.where(r > 0, r, 1.0)
    target = np.stack([np.sin(theta) * off[:, 0] / rs, np.sin(theta) * off[:, 1] / rs, np.cos(theta)], axis=1)
    use = theta < 1.0 if np.count_nonzero(theta < 1.0) >= 10 else np.ones(len(q), bool)
    H = d[use].T @ target[use]
    U, _, Vt = np.linalg.svd(H)
    S = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    return Vt.T @ S @ U.T  # target ~ R d


def _initial_camera(model: str, q: NDArray, d: NDArray, width: int, height: int):
    theta, cphi, sphi = _polar(d)
    if model in ("opencv5", "opencv8"):
        front = d[:, 2] > np.cos(np.radians(60.0))
        if np.count_nonzero(front) < 4:
            front = d[:, 2] > 1e-3
        if np.count_nonzero(front) < 4:
            raise ValueError(f"fit_parametric: a pinhole model needs rays in front of the camera; {np.count_nonzero(front)} of {len(d)} are")
        x, y = d[front, 0] / d[front, 2], d[front, 1] / d[front, 2]
        f, cx, cy, _ = _linear_fc(x, y, q[front])
        return PinholeBrown(width, height, abs(f), abs(f), cx, cy, dist=(0.0,) * (5 if model == "opencv5" else 8))
    if model == "kannala-brandt":
        f, cx, cy, _ = _linear_fc(theta * cphi, theta * sphi, q)
        return KannalaBrandt(width, height, abs(f), abs(f), cx, cy)
    best = None
    for xi in (0.5, 1.0, 1.5, 2.5):
        den = d[:, 2] + xi
        ok = den > 1e-6
        f, cx, cy, rms = _linear_fc(d[ok, 0] / den[ok], d[ok, 1] / den[ok], q[ok])
        cand = (rms, xi, f, cx, cy)
        if ok.all() and (best is None or cand < best):
            best = cand
    if best is None:
        best = (0.0, 2.5, *_linear_fc(d[:, 0] / (d[:, 2] + 2.5), d[:, 1] / (d[:, 2] + 2.5), q)[:3])
    _, xi, f, cx, cy = best
    return UnifiedOmni(width, height, xi, abs(f), abs(f), cx, cy, dist=(0.0,) * 4)


def _residuals(camera, R: NDArray, q: NDArray, d: NDArray, jac: bool):
    dr = d @ R.T
    if not jac:
        pix, valid = camera.project(dr)
        return pix - q, valid, None
    pix, valid, dp, dk = camera.project(dr, return_jacobian=True)
    # d(R exp(w) d)/dw at w = 0 is -R [d]x ... written in the rotated frame: -[R d]x
    dw = -(dp @ hat(dr))
    return pix - q, valid, np.concatenate([dk, dw], axis=2)


def fit_parametric(pixels: ArrayLike, directions: ArrayLike, model: str, width: int, height: int, *,
                   fit_rotation: bool = False, max_iterations: int = _MAX_ITER) -> ParametricFit:
    """Fit a parametric central camera to rays: ``model.project(R d_i) ~ pixels_i``.

    Args:
        pixels: (N,2) pixels (u, v) of calibrated rays, (0,0) the centre of the top-left pixel.
        directions: (N,3) their ray directions (any non-zero length), in the input frame.
        model: one of :data:`FIT_MODELS`.
        width, height: the image size of the model.
        fit_rotation: also fit the rotation ``model_from_input`` (for rays calibrated in another
            frame, e.g. a calibration board's); otherwise the input frame is the model's.
        max_iterations: Levenberg-Marquardt iterations.

    Returns:
        :class:`ParametricFit`; its ``valid`` flags rays outside the model's domain (e.g.
        beyond 90 degrees for a pinhole), which are left out of the error.

    Raises:
        ValueError: bad shapes, fewer than 8 rays, zero directions, an unknown model.
    """
    func = "fit_parametric"
    check_choice(func, "model", model, FIT_MODELS)
    q = as_float_array(func, "pixels", pixels, (None, 2))
    d = as_float_array(func, "directions", directions, (None, 3))
    check_same_length(func, pixels=q, directions=d)
    width, height = positive_int(func, "width", width), positive_int(func, "height", height)
    max_iterations = positive_int(func, "max_iterations", max_iterations)
    if len(q) < 8:
        raise ValueError(f"{func}: needs at least 8 rays, got {len(q)}")
    scale = np.max(np.abs(d), axis=1, keepdims=True)
    if not (scale > 0).all():
        raise ValueError(f"{func}: directions row {int(np.flatnonzero(scale[:, 0] == 0)[0])} is zero")
    d = d / scale
    d = d / np.linalg.norm(d, axis=1, keepdims=True)

    R = _initial_rotation(q, d) if fit_rotation else np.eye(3)
    camera = _initial_camera(model, q, d @ R.T, width, height)
    n_intr = len(camera.params)

    def cost_of(cam, Rm):
        try:
            r, valid, _ = _residuals(cam, Rm, q, d, False)
        except ValueError:  # parameters outside the model's domain (e.g. focal length <= 0)
            return np.inf, np.zeros(len(q), bool)
        return float(np.sum(r[valid] ** 2)), valid

    cost, valid = cost_of(camera, R)
    lam = 1e-3
    for _ in range(max_iterations):
        r, valid, J = _residuals(camera, R, q, d, True)
        if not fit_rotation:
            J = J[:, :, :n_intr]
        Jv, rv = J[valid].reshape(-1, J.shape[2]), r[valid].reshape(-1)
        H, g = Jv.T @ Jv, Jv.T @ rv
        diag = np.maximum(np.diag(H), 1e-12 * max(np.max(np.diag(H)), 1e-300))
        improved = False
        while lam < 1e12:
            try:
                step = np.linalg.solve(H + lam * np.diag(diag), -g)
            except np.linalg.LinAlgError:
                lam *= 10
                continue
            p_new = camera.params + step[:n_intr]
            R_new = so3_exp(step[n_intr:]) @ R if fit_rotation else R
            try:
                cam_new = camera.with_params(p_new)
            except ValueError:
                lam *= 10
                continue
            c_new, v_new = cost_of(cam_new, R_new)
            if c_new < cost and v_new.sum() >= valid.sum():
                rel = (cost - c_new) / max(cost, 1e-300)
                camera, R, cost, valid = cam_new, R_new, c_new, v_new
                lam = max(lam / 10, 1e-12)
                improved = True
                break
            lam *= 10
        if not improved or rel < 1e-12:
            break
    r, valid, _ = _residuals(camera, R, q, d, False)
    err = np.linalg.norm(r[valid], axis=1)
    rms = float(np.sqrt(np.mean(err**2))) if err.size else float("nan")
    mx = float(err.max()) if err.size else float("nan")
    return ParametricFit(camera, R, rms, mx, int(valid.sum()), valid)
