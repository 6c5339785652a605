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
