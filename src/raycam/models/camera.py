"""The Camera protocol: what every camera in raycam offers (DESIGN.md, "Calibration").

Generic (:class:`~raycam.models.GenericCamera`), continuous (:class:`~raycam.models.SplineCentral`,
:class:`~raycam.models.SplineNoncentral`, :class:`~raycam.models.SplineAxial`), parametric
(:class:`~raycam.models.PinholeBrown`, :class:`~raycam.models.KannalaBrandt`,
:class:`~raycam.models.UnifiedOmni`) and simulated (``raycam.sim.device(...)``) cameras all
satisfy it, so code that needs only rays and projections takes any of them:

- ``width``, ``height``: the image size in pixels;
- ``rays(pixels (N,2)) -> (Rays (N), valid (N,))``: the ray of each pixel in the camera frame,
  NaN rows where not ``valid``;
- ``project(points_cam (N,3)) -> (pixels (N,2), valid (N,))``: the pixel whose ray passes
  through each point, NaN rows where not ``valid``. Models add outputs only behind keywords
  (``return_jacobian=True`` appends ``dpixel_dpoint`` (N,2,3) first; a generic camera's
  ``return_distance=True`` appends the remaining ray-point distance).

Pixels are (u, v) with (0, 0) the centre of the top-left pixel.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import Rays

__all__ = ["Camera", "focal_on_axis", "in_image"]


@runtime_checkable
class Camera(Protocol):
    """Structural type of a camera: ``isinstance(obj, Camera)`` checks the members by name."""

    width: int
    height: int

    def rays(self, pixels: ArrayLike) -> tuple[Rays, NDArray[np.bool_]]: ...

    def project(self, points_cam: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.bool_]]: ...


def focal_on_axis(camera) -> tuple[float, float] | None:
    """(fx, fy): the camera's pixels per radian at the pixel of its optical axis (+z), from the
    angle between the rays half a pixel either side in u and in v; None where the camera does
    not see its axis or has no rays there."""
    try:
        pix, ok = camera.project(np.array([[0.0, 0.0, 1.0]]))[:2]
        if not bool(np.asarray(ok).reshape(-1)[0]):
            return None
        p = np.asarray(pix, dtype=np.float64).reshape(2)
        probes = p + np.array([[-0.5, 0.0], [0.5, 0.0], [0.0, -0.5], [0.0, 0.5]])
        rays, valid = camera.rays(probes)
    except (ValueError, TypeError, AttributeError, NotImplementedError):
        return None
    if not np.all(valid):
        return None
    d = rays.directions / np.linalg.norm(rays.directions, axis=1, keepdims=True)
    angles = [math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)) for a, b in ((d[0], d[1]), (d[2], d[3]))]
    if not all(np.isfinite(a) and a > 0 for a in angles):
        return None
    return 1.0 / angles[0], 1.0 / angles[1]


def in_image(pixels: NDArray[np.float64], width: float, height: float) -> NDArray[np.bool_]:
    """(N,) whether each pixel (N,2) lies in an image of ``width`` x ``height``: its edges are
    at -0.5 and ``width - 0.5`` (``height - 0.5``), (0, 0) being the centre of the top-left
    pixel; False for NaN rows. ``height=np.inf`` tests u only."""
    q = np.asarray(pixels, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        return (q[:, 0] >= -0.5) & (q[:, 0] <= width - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= height - 0.5)


def native_corner_pass(kernel, model_args: tuple, n_params: int, points: NDArray, pixels: NDArray, view: NDArray,
                       R: NDArray, t: NDArray, loss: int, loss_scale: float, jacobian: bool, intrinsics: bool):
    """One C++ pass of the corner bundle adjustment (:mod:`raycam.calib.corner_bundle`) for a
    model's ``native_corner_blocks``: ``kernel(*model_args, points, pixels, view, R, t, loss,
    loss_scale, jacobian, intrinsics, errors, U, gk, W, Vb, gp) -> cost`` fills the buffers
    allocated here (``cpp/bindings/corners.h`` checks them).

    Args:
        kernel: the :mod:`raycam._core` binding; model_args: the model's own leading arguments.
        n_params: P, the model's number of parameters.
        points, pixels: (M,3) target points, (M,2) observed pixels.
        view: (M,) int view of each corner; R, t: (V,3,3), (V,3) poses cam_from_target.
        loss: 0 squared, 1 Huber, 2 Cauchy (scale ``loss_scale`` px).
        jacobian: also the Gauss-Newton blocks; intrinsics: with those of the parameters.

    Returns:
        cost (without a regularisation), errors (M,) (inf where not projectable), and with
        ``jacobian`` U (P,P), gk (P,), W (V,P,6), Vb (V,6,6), gp (V,6) (U, gk empty and W zero
        unless ``intrinsics``).
    """
    M, V, P = len(points), len(R), n_params
    errors, z = np.empty(M), np.zeros(0)
    if jacobian:
        U, gk = (np.zeros((P, P)), np.zeros(P)) if intrinsics else (z, z)
        W, Vb, gp = np.zeros((V, P, 6)), np.zeros((V, 6, 6)), np.zeros((V, 6))
    else:
        U = gk = W = Vb = gp = z
    cost = kernel(*model_args, np.ascontiguousarray(points, dtype=float), np.ascontiguousarray(pixels, dtype=float),
                  np.ascontiguousarray(view, dtype=np.int64), np.ascontiguousarray(R, dtype=float),
                  np.ascontiguousarray(t, dtype=float), int(loss), float(loss_scale), bool(jacobian),
                  bool(intrinsics), errors, U.reshape(-1), gk, W.reshape(-1), Vb.reshape(-1), gp.reshape(-1))
    return (cost, errors, U, gk, W, Vb, gp) if jacobian else (cost, errors)
