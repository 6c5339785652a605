"""First-order uncertainty of a corner calibration: the intrinsics' covariance and each pixel's
ray-direction standard deviation over the image.

The bundle adjustment of the corner route minimises the pixel error of every corner over the
intrinsics ``k`` and one pose per view. At its minimum, with corner noise of standard
deviation ``sigma`` per coordinate, the intrinsics' covariance is, to first order,

    Sigma_k = sigma^2 S^+ S_d S^+,   S = S_d + L,   S_d = U - sum_j W_j V_j^-1 W_j^T

(the Schur complement over the 6x6 pose blocks of the data: ``U = Jk^T Jk``,
``W_j = Jk_j^T Jp_j``, ``V_j = Jp_j^T Jp_j``; ``L = Jr^T Jr`` the model's regularisation if it
has one), the spread of the estimate over re-noised corners (the data's information between
two inverses of the whole; without a prior it is ``sigma^2 S^+``), with ``sigma^2`` estimated
from the residuals, ``RSS / (2M - p - 6V)``, ``p = trace(S^+ S_d)`` the parameters the data fit
(a spline's prior holds most of its controls: counting all of them overstated sigma 1.17-1.24x on
the non-central test devices). ``S^+`` is the pseudo-inverse of the Jacobi-scaled S (a
direction the data and the regularisation leave free, such as a gauge, adds nothing; cut below
1e-12 of the largest eigenvalue), and the covariance is formed as ``F F^T``, positive
semi-definite by construction (:func:`_covariance_factor`); a parametric model's S comes from its
Jacobian, not from the normal equations, whose Schur complement cancels to ~1e-6
(:func:`~raycam.calib.corner_bundle.intrinsics_information`): both were needed for a nearly
redundant model, whose ray variances had come out negative. A pixel's ray then has the angular standard deviation
``sqrt(trace(J Sigma_k J^T))`` with ``J`` the derivative of its unit direction by ``k``
(:func:`ray_jacobian`, from one ``project`` call with its Jacobians, for any model).

Most of that is a rotation of the whole camera frame: a shift of the principal point (or an
affine change of a spline's control values, which its smoothness penalty leaves free) turns
every ray alike, and the poses turn the other way; the data cannot tell. So the figure's
number removes, for each perturbation, the rotation that best fits the change of the rays where
the corners were seen (:func:`ray_sigma` with ``align``): the uncertainty of the rays relative
to one another, the part that moves a projected point. Both are stored.

**Non-central and axial cameras** (:class:`~raycam.models.SplineNoncentral`,
:class:`~raycam.models.SplineAxial`, :class:`~raycam.models.KannalaBrandtAxial`): a pixel's ray is a line (a unit direction d through a
point; Plücker ``[d, o x d]``), 4 degrees of freedom, reported as two numbers per pixel:

- ``sigma_direction`` (rad): ``sqrt(trace(Jd Sigma_k Jd^T))``, ``Jd = dd/dk`` at the fixed
  pixel, the RMS angle between the perturbed and the nominal direction;
- ``sigma_position`` (the set's length unit) at the reference depth ``D``: with ``o`` the foot of
  the perpendicular from the frame origin to the line and ``X = o + D d`` its reference point,
  the RMS displacement of the line at X perpendicular to it, ``(I - d d^T)(dx + s dd)`` (``x``
  any point of the line, ``s = (X - x) . d``). ``D`` defaults to the corners' median distance
  from the camera (:attr:`IntrinsicsCovariance.depth`): the line's error where the boards
  were, its direction's error included (``D`` times the angle for a central-like line).

Both come from the model's ``line_jacobian`` (:meth:`~raycam.models.SplineNoncentral.line_jacobian`:
the line is linear in the 16 controls of its cell;
:meth:`~raycam.models.KannalaBrandtAxial.line_jacobian`: Kannala-Brandt's direction and the
pupil's shift along the axis) and :func:`line_sigma`. The covariance is
:func:`intrinsics_covariance` under the cost the corner route minimises: a spline wrapped in its
pixel-unit prior (:class:`~raycam.calib.corners_noncentral.PixelPrior`, smoothness and gauge
rows), each corner projected from its observed pixel; the axial Kannala-Brandt as it is (its
frame is fixed by its parameters: the axis ray's pupil at the origin). The frame gauge of a line field is a rigid motion
``x -> x + w x x + tau`` of the whole camera (the poses absorb it): it turns every direction by
``w x d`` and moves each line at X by ``(I - d d^T)(w x X + tau)``. With ``align``, for every
perturbation of the parameters the rigid motion (6 dof) that best fits its change of the lines
over the ``align`` pixels is removed (least squares over the stacked ``D dd`` and the
displacements at X: both lengths at the reference depth); ``sigma_position`` is then what
moves a projected point at that depth. The removal is a projection onto the complement of the
rigid motions, so the numbers do not depend on how a model fixes its frame (an axial camera's
origin on its axis, a spline's gauge rows): adding any rigid motion to a perturbation leaves
them unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..geometry import hat

__all__ = ["IntrinsicsCovariance", "intrinsics_covariance", "line_difference", "line_sigma", "ray_jacobian",
           "ray_sigma", "ray_uncertainty_grid"]


@dataclass(frozen=True)
class IntrinsicsCovariance:
    """The intrinsics' first-order covariance (:func:`intrinsics_covariance`).

    Attributes:
        covariance: (P,P) covariance of the camera's ``params``.
        sigma_px: the corner noise estimated from the residuals (px, per coordinate).
        n_corners: corners used (M).
        n_views: posed views used (V).
        dof: 2M - p - 6V, p = trace(S^+ S_d) the parameters the data fit (P without a prior).
        depth: the corners' median distance from the camera (the set's length unit): the
            reference depth of a non-central camera's ``sigma_position``.
    """

    covariance: NDArray[np.float64]
    sigma_px: float
    n_corners: int
    n_views: int
    dof: float
    depth: float = float("nan")


def intrinsics_covariance(camera, pixels_list, points_list, R, t, *,
                          smoothness: float | None = None) -> IntrinsicsCovariance:
    """The covariance of ``camera.params`` after a bundle adjustment (module docstring).

    Args:
        camera: the adjusted model: ``params``, ``project(points, return_jacobian=True)``
            -> (pixels, valid, dpixel_dpoint, dpixel_dparams), optionally ``regularisation()``;
            a non-central spline (:class:`~raycam.models.SplineNoncentral`) is wrapped in the corner route's
            :class:`~raycam.calib.corners_noncentral.PixelPrior` (module docstring).
        pixels_list, points_list: per view, the observed corners (N_j,2) and target points (N_j,3).
        R, t: (V,3,3), (V,3) the adjusted poses ``cam_from_target``; views with a NaN pose are
            left out.
        smoothness: a non-central spline's prior weight (None: the route's default,
            :class:`~raycam.calib.corners_noncentral.NoncentralOptions`). An axial spline's
            axis is held, as the route holds it by default (``NoncentralOptions.free_axis``
            False); after a free-axis fit its uncertainty is understated by the axis' share.

    Raises:
        ValueError: fewer corner coordinates than unknowns (no residual degree of freedom).
    """
    from .corner_bundle import CornerTable, intrinsics_information

    posed = [j for j, (Rj, tj) in enumerate(zip(R, t)) if np.isfinite(Rj).all() and np.isfinite(tj).all()]
    table = CornerTable.from_views([np.asarray(pixels_list[j], float) for j in posed],
                                   [np.asarray(points_list[j], float) for j in posed])
    R, t = np.asarray(R, float)[posed], np.asarray(t, float)[posed]
    camera, depth = corner_cost_model(camera, table, R, t, smoothness)
    S, rss, M, V = intrinsics_information(camera, table, R, t)
    prior = _prior_information(camera, len(S))
    F, p_eff = _covariance_factor(S, prior)
    dof = 2 * M - p_eff - 6 * V
    if dof <= 0:
        raise ValueError(f"intrinsics_covariance: {M} corners in {V} views give {2 * M} coordinates for "
                         f"{p_eff:.4g} effective intrinsics and {6 * V} pose unknowns: no residual degree of freedom")
    sigma2 = rss / dof
    return IntrinsicsCovariance(sigma2 * (F @ F.T), float(np.sqrt(sigma2)), M, V, dof, depth)


#: directions of the (Jacobi-scaled) information below this fraction of its largest eigenvalue
#: are left free (a gauge, or a combination the data do not determine in double precision)
_RCOND = 1e-12


def _covariance_factor(S, prior) -> tuple[NDArray[np.float64], float]:
    """F (P,r) with ``S^+ S_d S^+ = F F^T`` (``S_d = S - prior``), and ``p = trace(S^+ S_d)``.

    Positive semi-definite by construction: in the eigenbasis of the Jacobi-scaled S (the
    parameters' units differ by 1e6 and more) the kept eigenvalues ``lam`` give
    ``S^+ S_d S^+ = D V lam^-1 (V^T S_d V) lam^-1 V^T D``, and the middle factor's rounding
    (negative eigenvalues of a PSD matrix) is clipped. The product of two pseudo-inverses and an
    unscaled pinv (as before) came out indefinite for OpenCV's rational model (eigenvalues of
    -1e-2 times its largest), and a ray along such a direction had a negative variance, shown as
    an exact 0."""
    S = 0.5 * (S + S.T)
    d = np.sqrt(np.diag(S))
    d = 1.0 / np.where(d > 0, d, 1.0)
    lam, Vs = np.linalg.eigh(S * d[:, None] * d[None, :])
    keep = lam > _RCOND * max(lam[-1], 0.0)
    lam, B = lam[keep], (d[:, None] * Vs[:, keep]) / lam[keep]  # B = D V lam^-1
    if not np.any(prior):
        return B * np.sqrt(lam), float(keep.sum())  # S_d = S: V^T S_d V = lam
    middle = Vs[:, keep].T @ ((S - prior) * d[:, None] * d[None, :]) @ Vs[:, keep]
    mu, W = np.linalg.eigh(0.5 * (middle + middle.T))
    return B @ (W * np.sqrt(np.maximum(mu, 0.0))), float(np.sum(np.diag(middle) / lam))


def corner_cost_model(camera, table, R, t, smoothness: float | None = None):
    """The model whose cost the corner route minimised, and the corners' median distance from
    the camera: ``camera`` itself, a non-central spline (:class:`~raycam.models.SplineNoncentral`) wrapped in the
    route's pixel-unit prior (:func:`_with_prior`, module docstring), its projections started
    from ``table``'s observed pixels.

    Args:
        table: the :class:`~raycam.calib.corner_bundle.CornerTable` of the posed views.
        R, t: (V,3,3), (V,3) their poses ``cam_from_target``.
        smoothness: as :func:`intrinsics_covariance`.

    Returns:
        (model, depth).
    """
    Xc = np.einsum("mab,mb->ma", R[table.view], table.points) + t[table.view]
    depth = float(np.median(np.linalg.norm(Xc, axis=1))) if len(Xc) else float("nan")
    from ..models import SplineNoncentral

    if isinstance(camera, SplineNoncentral):  # its route's prior (a parametric axial model has none)
        camera = _with_prior(camera, table, Xc, depth, smoothness)
    return camera, depth


def _prior_information(camera, P: int) -> NDArray[np.float64]:
    """``Jr^T Jr`` (P,P) of the model's regularisation rows (its smoothness prior, a
    non-central spline's gauge rows); zeros without one."""
    from .corner_bundle import regularisation_information

    reg = getattr(camera, "regularisation", None)
    out = reg(sparse=True) if reg is not None else None
    return np.zeros((P, P)) if out is None else regularisation_information(out[1])


def _with_prior(camera, table, Xc, depth: float, smoothness: float | None):
    """A non-central spline in the corner route's pixel-unit prior, its reference the model's
    own (the route's start), pixels per radian the median at the corners (the projection's
    derivative across the line of sight times the distance)."""
    from .corners_noncentral import NoncentralOptions, PixelPrior

    _, ok, dX, _ = camera.project(Xc, return_jacobian=True, start=table.pixels)
    if not ok.any():
        raise ValueError("intrinsics_covariance: the camera projects none of the corners")
    f = np.linalg.norm(dX[ok], axis=(1, 2)) / np.sqrt(2.0) * np.linalg.norm(Xc[ok], axis=1)
    ref = None if camera.reference is None else np.asarray(camera.reference, float).ravel()
    w = NoncentralOptions().smoothness if smoothness is None else float(smoothness)
    return PixelPrior(camera, float(np.median(f)), depth, w, reference=ref, observed=table.pixels)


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


def line_sigma(camera, pixels, covariance, depth: float, *, align: NDArray[np.bool_] | None = None):
    """Standard deviations of the lines of ``pixels`` (N,2) of a non-central camera (module
    docstring): the direction's angle and the line's displacement at ``depth``.

    Args:
        camera: a model with ``line_jacobian(pixels, depth)``
            (:meth:`~raycam.models.SplineNoncentral.line_jacobian`,
            :meth:`~raycam.models.KannalaBrandtAxial.line_jacobian`).
        covariance: (P,P) covariance of its ``params``.
        depth: the reference distance along each line from its foot (the model's unit).
        align: (N,) bool, the pixels over which the best-fitting rigid motion of the camera
            frame is removed; None: nothing removed.

    Returns:
        sigma_direction: (N,) radians; sigma_position: (N,) the model's length unit; NaN where
        not valid; valid: (N,) bool.
    """
    if not callable(getattr(camera, "line_jacobian", None)):
        raise ValueError(f"line_sigma: camera must be non-central (a line per pixel, line_jacobian); "
                         f"{type(camera).__name__} is not")
    return _line_sigma(*camera.line_jacobian(pixels, depth), covariance, depth, align)


def _line_sigma(d, X, J, valid, covariance, depth: float, align):
    """:func:`line_sigma` from the directions, reference points, line Jacobians (N,6,P) and validity."""
    J = _without_rigid_motion(d, X, np.where(valid[:, None, None], J, 0.0), valid, depth, align, "line_sigma")
    J2 = J.reshape(-1, J.shape[2])
    var = np.sum((J2 @ np.asarray(covariance, float)) * J2, axis=1).reshape(len(J), 6)  # one BLAS product
    var_d, var_x = var[:, :3].sum(axis=1), var[:, 3:].sum(axis=1)
    return (np.where(valid, np.sqrt(np.maximum(var_d, 0.0)), np.nan),
            np.where(valid, np.sqrt(np.maximum(var_x, 0.0)), np.nan), valid)


def _without_rigid_motion(d, X, J, valid, depth: float, align, func: str):
    """``J`` (N,6,K), changes of the lines (d, X) (N,3) (direction; displacement at X), less the
    rigid motion of the frame that best fits them over the ``align`` pixels (least squares, each
    of the K columns alone; None: ``J`` as it is)."""
    if align is None:
        return J
    use = np.asarray(align, bool) & valid
    if use.sum() < 3:
        raise ValueError(f"{func}: align selects {int(use.sum())} valid pixels, need 3")
    # a rigid motion (w, tau) turns d by w x d and moves the line at X by (I - d d^T)(w x X + tau)
    d0, X0 = np.where(valid[:, None], d, 0.0), np.where(valid[:, None], X, 0.0)
    Pd = np.eye(3) - d0[:, :, None] * d0[:, None, :]
    G = np.zeros((len(d), 6, 6))
    G[:, :3, :3] = -hat(d0)
    G[:, 3:, :3] = -Pd @ hat(X0)
    G[:, 3:, 3:] = Pd
    wt = np.r_[np.full(3, depth), np.ones(3)][:, None]  # both as lengths at the reference depth
    g = np.linalg.lstsq((wt * G[use]).reshape(-1, 6), (wt * J[use]).reshape(-1, J.shape[2]), rcond=None)[0]
    return J - G @ g


def line_difference(camera, other, pixels, depth: float, *, align: NDArray[np.bool_] | None = None):
    """How each pixel's line moves from ``camera`` to ``other`` (e.g. a refit): the sample of
    what :func:`line_sigma` predicts, in its two numbers.

    Args:
        camera: the nominal model (``line_jacobian``); other: any model with ``rays`` (in its
            own camera frame).
        pixels: (N,2); depth: the reference distance of :func:`line_sigma`.
        align: (N,) bool, the pixels over which the rigid motion of the frame that best fits
            the change is removed (:func:`line_sigma`'s); None: in the camera frame.

    Returns:
        change: (N,6) the change of the unit direction and the displacement of ``other``'s line
        at ``camera``'s reference point X, perpendicular to it; zeros where not valid;
        valid: (N,) both models have the pixel's line.
    """
    d, X, _, ok = camera.line_jacobian(pixels, depth)
    r, ok_other = other.rays(pixels)
    valid = ok & np.asarray(ok_other, bool)
    v = X - r.origins
    change = np.c_[r.directions - d, -(v - np.sum(v * r.directions, axis=1)[:, None] * r.directions)]
    change = np.where(valid[:, None], change, 0.0)
    return _without_rigid_motion(d, X, change[:, :, None], valid, depth, align, "line_difference")[:, :, 0], valid


def ray_uncertainty_grid(camera, covariance, *, observed=None, columns: int = 40, depth: float | None = None) -> dict:
    """The ray uncertainty on a grid over the image, JSON-ready (the report.json entry).

    Args:
        observed: (M,2) the calibration's corners; the common rotation is removed over the grid
            cells that hold one (all valid cells when None).
        depth: a non-central camera's reference depth (required for one; the model's unit).

    Returns:
        ``{"u": (nu,), "v": (nv,), "sigma_deg": (nv, nu), "sigma_camera_frame_deg": (nv, nu)}``:
        pixel centres from 0 to width - 1 and height - 1; ``sigma_deg`` with the common rotation
        removed (:func:`ray_sigma`), ``sigma_camera_frame_deg`` in the camera's own frame; None
        where the camera does not unproject. A non-central camera (:func:`line_sigma`): the
        direction's angle in those two, the common rigid motion removed, and besides
        ``"position_sigma"`` and ``"position_sigma_camera_frame"`` (nv, nu), the line's
        displacement at ``"reference_depth"``.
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

    def table(sig, scale=1.0):
        val = (scale * sig).reshape(nv, nu)
        return [[float(x) if np.isfinite(x) else None for x in row] for row in val]

    deg = np.degrees(1.0)
    if callable(getattr(camera, "line_jacobian", None)):
        if depth is None or not np.isfinite(depth) or depth <= 0:
            raise ValueError(f"ray_uncertainty_grid: depth must be a positive distance for a non-central camera, "
                             f"got {depth!r}")
        lines = camera.line_jacobian(q, depth)  # once for both
        rel_d, rel_x, _ = _line_sigma(*lines, covariance, depth, cells.ravel())
        abs_d, abs_x, _ = _line_sigma(*lines, covariance, depth, None)
        return {"u": u.tolist(), "v": v.tolist(), "sigma_deg": table(rel_d, deg),
                "sigma_camera_frame_deg": table(abs_d, deg), "position_sigma": table(rel_x),
                "position_sigma_camera_frame": table(abs_x), "reference_depth": float(depth)}
    rays = ray_jacobian(camera, q)  # once: an unprojection is the slow part
    rel, _ = _sigma(*rays, covariance, cells.ravel())
    absolute, _ = _sigma(*rays, covariance, None)
    return {"u": u.tolist(), "v": v.tolist(), "sigma_deg": table(rel, deg), "sigma_camera_frame_deg": table(absolute, deg)}
