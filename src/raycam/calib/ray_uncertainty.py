"""First-order uncertainty of a corner calibration: the intrinsics' covariance and each pixel's
ray-direction standard deviation over the image.

The bundle adjustment of the corner route minimises the pixel error of every corner over the
intrinsics ``k`` and one pose per view. At its minimum, with corner noise of standard
deviation ``sigma`` per coordinate, the intrinsics' covariance is, to first order,

    Sigma_k = sigma^2 S^+,   S = U - sum_j W_j V_j^-1 W_j^T

(the Schur complement over the 6x6 pose blocks: ``U = Jk^T Jk`` plus the model's
regularisation ``Jr^T Jr`` if it has one, ``W_j = Jk_j^T Jp_j``, ``V_j = Jp_j^T Jp_j``), with
``sigma^2`` estimated from the residuals, ``RSS / (2M - P - 6V)``. ``S^+`` is the
pseudo-inverse (a direction the data and the regularisation leave free, such as a gauge,
adds nothing). A pixel's ray then has the angular standard deviation
``sqrt(trace(J Sigma_k J^T))`` with ``J`` the derivative of its unit direction by ``k``
(:func:`ray_jacobian`, from one ``project`` call with its Jacobians, for any model).

Most of that is a rotation of the whole camera frame: a shift of the principal point (or an
affine change of a spline's control values, which its smoothness penalty leaves free) turns
every ray alike, and the poses turn the other way; the data cannot tell. So the figure's
number removes, for each perturbation, the rotation that best fits the change of the rays where
the corners were seen (:func:`ray_sigma` with ``align``): the uncertainty of the rays relative
to one another, the part that moves a projected point. Both are stored.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import hat

__all__ = ["IntrinsicsCovariance", "intrinsics_covariance", "ray_jacobian", "ray_sigma", "ray_uncertainty_grid"]


@dataclass(frozen=True)
class IntrinsicsCovariance:
    """The intrinsics' first-order covariance (:func:`intrinsics_covariance`).

    Attributes:
        covariance: (P,P) covariance of the camera's ``params``.
        sigma_px: the corner noise estimated from the residuals (px, per coordinate).
        n_corners: corners used (M).
        n_views: posed views used (V).
        dof: 2M - P - 6V.
    """

    covariance: NDArray[np.float64]
    sigma_px: float
    n_corners: int
    n_views: int
    dof: int


def intrinsics_covariance(camera, pixels_list, points_list, R, t) -> IntrinsicsCovariance:
    """The covariance of ``camera.params`` after a bundle adjustment (module docstring).

    Args:
        camera: the adjusted central model: ``params``, ``project(points, return_jacobian=True)``
            -> (pixels, valid, dpixel_dpoint, dpixel_dparams), optionally ``regularisation()``.
        pixels_list, points_list: per view, the observed corners (N_j,2) and target points (N_j,3).
        R, t: (V,3,3), (V,3) the adjusted poses ``cam_from_target``; views with a NaN pose are
            left out.

    Raises:
        ValueError: fewer corner coordinates than unknowns (no residual degree of freedom).
    """
    from .corner_bundle import CornerTable, intrinsics_information

    posed = [j for j, (Rj, tj) in enumerate(zip(R, t)) if np.isfinite(Rj).all() and np.isfinite(tj).all()]
    table = CornerTable.from_views([np.asarray(pixels_list[j], float) for j in posed],
                                   [np.asarray(points_list[j], float) for j in posed])
    S, rss, M, V = intrinsics_information(camera, table, np.asarray(R, float)[posed], np.asarray(t, float)[posed])
    P = len(camera.params)
    dof = 2 * M - P - 6 * V
    if dof <= 0:
        raise ValueError(f"intrinsics_covariance: {M} corners in {V} views give {2 * M} coordinates for {P} "
                         f"intrinsics and {6 * V} pose unknowns: no residual degree of freedom")
    sigma2 = rss / dof
    cov = sigma2 * np.linalg.pinv(0.5 * (S + S.T), hermitian=True, rcond=1e-12)
    return IntrinsicsCovariance(cov, float(np.sqrt(sigma2)), M, V, dof)


def ray_jacobian(camera, pixels) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Unit ray directions of ``pixels`` (N,2) and their derivatives by ``camera.params``.

    At a fixed pixel the direction d moves with the parameters k so that
    ``project(d(k); k)`` stays the pixel: with ``T`` (3,2) a basis of the tangent plane of the
    unit sphere at d, ``A = dpixel/dpoint``, ``B = dpixel/dparams``,
    ``dd/dk = -T (A T)^-1 B`` (the implicit function theorem; one ``project`` call).

    Returns:
        directions: (N,3) unit, NaN where not valid.
        dd_dk: (N,3,P), NaN where not valid.
        valid: (N,) the camera unprojects the pixel and projects the direction back.
    """
    if not callable(getattr(camera, "unproject", None)):  # a non-central camera: a line per pixel, not a direction
        raise ValueError(f"ray_jacobian: camera must be central (a direction per pixel, unproject); "
                         f"{type(camera).__name__} is not")
    pixels = np.asarray(pixels, float)
    d, valid = camera.unproject(pixels)
    d = np.where(valid[:, None], d, [0.0, 0.0, 1.0])
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    _, ok, A, B = camera.project(d, return_jacobian=True)[:4]
    valid = valid & ok
    a = np.where(np.abs(d[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(d, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    T = np.stack([e1, np.cross(d, e1)], axis=2)  # (N,3,2)
    AT = np.where(valid[:, None, None], A @ T, np.eye(2))
    J = -T @ np.linalg.solve(AT, np.where(valid[:, None, None], B, 0.0))
    J[~valid] = np.nan
    d[~valid] = np.nan
    return d, J, valid


def ray_sigma(camera, pixels, covariance, *, align: NDArray[np.bool_] | None = None):
    """Angular standard deviation (radians) of the rays of ``pixels`` (N,2).

    Args:
        camera, covariance: the model and the (P,P) covariance of its ``params``.
        align: (N,) bool, the pixels over which a common rotation of all rays is removed (the
            poses absorb one: a perturbation of the intrinsics that turns every ray alike is a
            change of the camera frame, not of the camera). None: nothing removed.

    Returns:
        sigma: (N,) radians, NaN where not valid; with ``align``, after removing, for every
            perturbation of the parameters, the rotation that best fits (least squares) its
            change of the ``align`` rays.
        valid: (N,) bool.
    """
    return _sigma(*ray_jacobian(camera, pixels), covariance, align)


def _sigma(d, J, valid, covariance, align):
    """:func:`ray_sigma` from the directions, their Jacobian and validity."""
    if align is not None:
        use = np.asarray(align, bool) & valid
        if use.sum() < 3:
            raise ValueError(f"ray_sigma: align selects {int(use.sum())} valid pixels, need 3")
        # a rotation w moves d by w x d = Bm w with Bm = -hat(d); fit w = G dk over the align rays
        Bm = -hat(d[use])
        G = np.linalg.solve(np.einsum("nji,njk->ik", Bm, Bm), np.einsum("nji,njp->ip", Bm, J[use]))
        J = J + hat(np.where(valid[:, None], d, 0.0)) @ G
    var = np.einsum("nik,kl,nil->n", np.where(valid[:, None, None], J, 0.0), np.asarray(covariance, float),
                    np.where(valid[:, None, None], J, 0.0))
    return np.where(valid, np.sqrt(np.maximum(var, 0.0)), np.nan), valid


def ray_uncertainty_grid(camera, covariance, *, observed=None, columns: int = 40) -> dict:
    """The ray uncertainty on a grid over the image, JSON-ready (the report.json entry).

    Args:
        observed: (M,2) the calibration's corners; the common rotation is removed over the grid
            cells that hold one (all valid cells when None).

    Returns:
        ``{"u": (nu,), "v": (nv,), "sigma_deg": (nv, nu), "sigma_camera_frame_deg": (nv, nu)}``:
        pixel centres from 0 to width - 1 and height - 1; ``sigma_deg`` with the common rotation
        removed (:func:`ray_sigma`), ``sigma_camera_frame_deg`` in the camera's own frame; None
        where the camera does not unproject.
    """
    W, H = camera.width, camera.height
    nu = max(2, int(columns))
    nv = max(2, int(round(nu * H / W)))
    u, v = np.linspace(0, W - 1, nu), np.linspace(0, H - 1, nv)
    U, Vg = np.meshgrid(u, v)
    q = np.c_[U.ravel(), Vg.ravel()]
    cells = np.ones((nv, nu), bool)
    if observed is not None and len(observed):
        obs = np.asarray(observed, float)
        iu = np.clip(np.rint(obs[:, 0] / (W - 1) * (nu - 1)).astype(int), 0, nu - 1)
        iv = np.clip(np.rint(obs[:, 1] / (H - 1) * (nv - 1)).astype(int), 0, nv - 1)
        cells[:] = False
        cells[iv, iu] = True
    rays = ray_jacobian(camera, q)  # once: an unprojection is the slow part
    rel, _ = _sigma(*rays, covariance, cells.ravel())
    absolute, _ = _sigma(*rays, covariance, None)

    def table(sig):
        deg = np.degrees(sig).reshape(nv, nu)
        return [[float(x) if np.isfinite(x) else None for x in row] for row in deg]

    return {"u": u.tolist(), "v": v.tolist(), "sigma_deg": table(rel), "sigma_camera_frame_deg": table(absolute)}
