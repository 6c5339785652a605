"""Per-ray direction covariances for :func:`raycam.pose.estimate_relative_pose`
(``ray_covariances1/2``): image-plane noise carried to the rays.

A pixel's noise is isotropic in the image, not on the sphere of directions: a pinhole pixel
theta off the axis spans ``cos(theta)**2 / f`` radially and ``cos(theta) / f`` tangentially, so
the same pixel noise is a smaller angle at the image edge, and a smaller one radially than
tangentially. With ``A = d pixel / d direction`` on the ray's tangent plane (2 x 2 in a tangent
basis T), isotropic pixel noise ``sigma`` is, to first order, the direction covariance
``sigma^2 T A^-1 A^-T T^T``; the estimator's Sampson error then weights each ray by its variance
along the common normal of its pair (docs/relative_pose.md, "Sampson error").

Why covariances and not the Jacobians as the estimator's input: the error needs only a ray's
variance along one direction (``n^T C n``), which a covariance gives with one product where a
Jacobian needs its inverse per pair and evaluation; a covariance is the camera model's business
once (here), states any noise (pixel noise, a calibration's ray uncertainty, their sum) in one
form, turns with a frame as ``R C R^T`` and holds the isotropic scale as ``k^2 I``.
The one home of the conversion is :func:`ray_covariances_from_jacobians`; :func:`ray_covariances`
takes the Jacobians from any camera of the Camera protocol (``project(points,
return_jacobian=True)``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_positive
from ..models.camera import focal_on_axis

__all__ = ["ray_covariances", "ray_covariances_from_jacobians"]


def _tangent_bases(u: NDArray[np.float64]) -> NDArray[np.float64]:
    """(N,3,2) orthonormal bases of the planes orthogonal to the unit vectors u (N,3)."""
    helper = np.where((np.abs(u[:, 0]) < 0.9)[:, None], np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return np.stack([e1, np.cross(u, e1)], axis=2)


def ray_covariances_from_jacobians(dpixel_dpoint: ArrayLike, directions: ArrayLike, *, pixel_rad: float,
                                   pixel_sigma: float = 1.0) -> NDArray[np.float64]:
    """Direction covariances of rays from the pixel Jacobians at a point one unit along each ray.

    Args:
        dpixel_dpoint: (N,2,3) d pixel / d point at ``origin + direction / |direction|`` (the
            point one unit from the ray's origin, so that a point's move across the ray is the
            direction's change in radians). Its part along the ray is ignored.
        directions: (N,3) the rays' directions (any non-zero length), in the frame of the
            Jacobians; the covariances are in that frame.
        pixel_rad: the reference angle, in radians, of one unit of the estimator's error (its
            ``max_error_rad`` is in these units times this angle): ``1 / f`` of a pinhole, so that
            a threshold of ``thr_px / f`` means ``thr_px`` pixels.
        pixel_sigma: the pixels' noise (standard deviation per coordinate, pixels).

    Returns:
        (N,3,3) symmetric covariances of rank 2 (zero along each ray), in units of
        ``pixel_rad**2``: ``pixel_sigma**2 T A^-1 A^-T T^T / pixel_rad**2`` with T (3 x 2) a
        tangent basis of the ray and ``A = dpixel_dpoint T``. At the principal point of a pinhole
        with f = 1 / pixel_rad: ``I - d d^T`` (the plain angular error).

    Raises:
        ValueError: shapes other than (N,2,3) and (N,3), NaN/inf, zero directions, a Jacobian that
            is singular across its ray (the pixel does not move with the direction), pixel_rad or
            pixel_sigma not > 0.
    """
    fn = "ray_covariances_from_jacobians"
    d = as_float_array(fn, "directions", directions, (None, 3))
    J = as_float_array(fn, "dpixel_dpoint", dpixel_dpoint, (d.shape[0], 2, 3))
    check_positive(fn, "pixel_rad", pixel_rad)
    check_positive(fn, "pixel_sigma", pixel_sigma)
    norm = np.linalg.norm(d, axis=1)
    if np.any(norm == 0):
        raise ValueError(f"{fn}: directions must be non-zero, got a zero vector at row {int(np.argmin(norm))}")
    T = _tangent_bases(d / norm[:, None])
    A = J @ T  # (N,2,2): d pixel / d angle across the ray
    a, b, c, e = A[:, 0, 0], A[:, 0, 1], A[:, 1, 0], A[:, 1, 1]
    det = a * e - b * c
    bad = np.flatnonzero(~(np.abs(det) > 1e-12 * np.abs(A).max(axis=(1, 2)) ** 2))
    if bad.size:
        raise ValueError(f"{fn}: dpixel_dpoint must be invertible across its ray, got a singular one at row {int(bad[0])}")
    # A^-1 A^-T in closed form (A^-1 = [[e, -b], [-c, a]] / det), times the noise in reference units
    w = (pixel_sigma / pixel_rad) ** 2 / (det * det)
    M = np.empty_like(A)
    M[:, 0, 0], M[:, 1, 1] = w * (e * e + b * b), w * (c * c + a * a)
    M[:, 0, 1] = M[:, 1, 0] = -w * (e * c + b * a)
    return T @ M @ T.transpose(0, 2, 1)


def ray_covariances(camera, directions: ArrayLike, origins: ArrayLike | None = None, *, pixel_rad: float | None = None,
                    pixel_sigma: float = 1.0) -> NDArray[np.float64]:
    """Direction covariances of a camera's rays under isotropic pixel noise.

    Args:
        camera: any camera of the Camera protocol whose ``project(points, return_jacobian=True)``
            returns ``d pixel / d point`` third (raycam's parametric, spline and generic models).
        directions: (N,3) the rays' directions in the camera frame (e.g. ``camera.rays(pixels)``).
        origins: (N,3) their origins (None: the camera's centre, zeros). The Jacobian is taken
            one unit along each ray; for a non-central camera, whose rays also move their origin
            with the pixel, this is the change of the direction about the origin, the part the
            estimator's error models.
        pixel_rad: the reference angle of the estimator's error (see
            :func:`ray_covariances_from_jacobians`); None: ``1 / sqrt(fx fy)`` of the camera's
            pixels on its optical axis (``raycam.models.focal_on_axis``).
        pixel_sigma: the pixels' noise (standard deviation per coordinate, pixels).

    Returns:
        (N,3,3) covariances in the camera frame (turn them with a rig's rotation ``R C R^T``).

    Raises:
        ValueError: shapes, NaN/inf, a ray that the camera does not project (not valid), no
            ``pixel_rad`` and no focal length on the axis.
    """
    fn = "ray_covariances"
    d = as_float_array(fn, "directions", directions, (None, 3))
    o = np.zeros_like(d) if origins is None else as_float_array(fn, "origins", origins, (d.shape[0], 3))
    norm = np.linalg.norm(d, axis=1, keepdims=True)
    if np.any(norm == 0):
        raise ValueError(f"{fn}: directions must be non-zero, got a zero vector at row {int(np.argmin(norm))}")
    if pixel_rad is None:
        f = focal_on_axis(camera)
        if f is None:
            raise ValueError(f"{fn}: pixel_rad is needed: the camera has no focal length on its optical axis")
        pixel_rad = 1.0 / float(np.sqrt(f[0] * f[1]))
    out = camera.project(o + d / norm, return_jacobian=True)
    valid, J = np.asarray(out[1], dtype=bool).reshape(-1), out[2]
    if not valid.all():
        raise ValueError(f"{fn}: the camera does not project the ray at row {int(np.argmin(valid))}")
    return ray_covariances_from_jacobians(J, d, pixel_rad=pixel_rad, pixel_sigma=pixel_sigma)
