"""Bundle adjustment of a central camera model and target poses on pixel reprojection error.

The corner route (:mod:`raycam.calib.corners`) calibrates from ordinary target corners: each
observation is one corner of one view, a pixel (u, v) and its target point. This module holds
the two numerical pieces it needs:

- :func:`pose_from_rays`: a linear pose ``cam_from_target`` from unit rays and target points
  (planar or 3D), valid for any field of view (no division by z);
- :func:`adjust`: Levenberg-Marquardt on the pixel error of all corners of all views, jointly
  over the model's intrinsics and one pose per view (either may be held fixed), with a robust
  loss (Huber or Cauchy on the Euclidean pixel error) or plain least squares. The normal
  equations are solved by the Schur complement over the 6x6 pose blocks, so the cost is
  O(P^2 M + P^3) for P intrinsics and M corners. These matrices are small (a few hundred
  rows), so an adjustment runs with one BLAS thread (:func:`raycam._threads.single_blas_thread`:
  on 2 busy cores threaded OpenBLAS made Bouguet's 25 views 13x slower).

The model is any central camera with ``params``, ``with_params(params)`` (or the class method
``from_params(params, width, height)``), ``project(points_cam, return_jacobian=True)`` ->
(pixels, valid, dpixel_dpoint, dpixel_dparams), and optionally ``regularisation(sparse=True)`` ->
(residuals (R,), d_residuals_dparams (R,P), dense or scipy sparse) appended to the cost. A model may also offer
``native_corner_blocks`` (the splines and the parametric models do): the cost, errors
and normal-equation blocks computed in C++ in one pass over the corners, so an iteration of a
spline of a few hundred parameters costs a few dense products instead of the NumPy route's
(M,2,P) Jacobian (and a parametric model's pass no NumPy temporaries); the NumPy route stays
the tests' oracle.

A corner whose point the model cannot project (behind a pinhole, beyond a fold) adds a
constant penalty to the cost and nothing to the Jacobian, so a step that loses corners is
rejected unless it gains far more elsewhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._progress import heartbeat
from .._threads import single_blas_thread
from ..geometry import hat, project_to_so3, so3_exp

__all__ = ["CornerTable", "AdjustResult", "adjust", "MIN_DAMPING", "ILL_CONDITIONED_DAMPING", "pose_from_rays", "with_params", "LOSSES"]

LOSSES = ("squared", "huber", "cauchy")
#: pixel error charged for a corner the model cannot project (squared-loss equivalent)
UNPROJECTABLE_PX = 1e3
#: an adjustment whose RMS error is below this has converged (noise-free data)
EXACT_RMS_PX = 1e-11
#: the default smallest Marquardt factor of :func:`adjust` (well-conditioned models)
MIN_DAMPING = 1e-9
#: the smallest Marquardt factor for models with nearly free directions: a non-central
#: spline's weakly supported controls and line lengths have curvatures down to ~1e-11 of the
#: diagonal's mean (measured, benchmarks/RESULTS.md section w-ncconv), which the default
#: floors (1e-9, and 1e-12 of the mean on the diagonal) damp into a linear crawl
ILL_CONDITIONED_DAMPING = 1e-18


@dataclass(frozen=True)
class CornerTable:
    """All corners of all views, sorted by view.

    Attributes:
        pixels: (M,2) observed pixels (u, v).
        points: (M,3) target points (already divided by the problem's length scale).
        view: (M,) int, the view of each corner, non-decreasing.
        n_views: number of views (a view may have no corners).
    """

    pixels: NDArray[np.float64]
    points: NDArray[np.float64]
    view: NDArray[np.int64]
    n_views: int

    @classmethod
    def from_views(cls, pixels_list, points_list) -> "CornerTable":
        view = np.concatenate([np.full(len(q), j, np.int64) for j, q in enumerate(pixels_list)]) \
            if pixels_list else np.zeros(0, np.int64)
        q = np.concatenate(pixels_list) if pixels_list else np.zeros((0, 2))
        X = np.concatenate(points_list) if points_list else np.zeros((0, 3))
        return cls(np.ascontiguousarray(q, float), np.ascontiguousarray(X, float), view, len(pixels_list))

    @property
    def bounds(self) -> NDArray[np.int64]:
        """(n_views+1,) offsets: view j holds rows bounds[j]:bounds[j+1]."""
        return np.searchsorted(self.view, np.arange(self.n_views + 1))

    def subset(self, views) -> "CornerTable":
        """The corners of ``views`` (indices, in that order), renumbered 0..len(views)-1."""
        b = self.bounds
        rows = [np.arange(b[j], b[j + 1]) for j in views]
        return CornerTable.from_views([self.pixels[r] for r in rows], [self.points[r] for r in rows])


@dataclass(frozen=True)
class AdjustResult:
    """The outcome of :func:`adjust`.

    Attributes:
        model: the adjusted camera model.
        R, t: (V,3,3), (V,3) poses ``cam_from_target`` (in the table's length unit).
        errors_px: (M,) Euclidean pixel error per corner, inf where not projectable.
        cost: final value of the loss (sum over corners, plus regularisation).
        iterations: accepted steps.
        converged: the relative cost decrease fell below the tolerance.
    """

    model: object
    R: NDArray[np.float64]
    t: NDArray[np.float64]
    errors_px: NDArray[np.float64]
    cost: float
    iterations: int
    converged: bool

    def view_rms(self, table: CornerTable) -> NDArray[np.float64]:
        """(V,) RMS pixel error per view (inf if a corner is not projectable, NaN if empty)."""
        b = table.bounds
        out = np.full(table.n_views, np.nan)
        for j in range(table.n_views):
            e = self.errors_px[b[j]:b[j + 1]]
            if e.size:
                out[j] = float(np.sqrt(np.mean(e * e)))
        return out


def with_params(model, params: NDArray[np.float64]):
    """A model like ``model`` with new parameters (``with_params`` if it has one)."""
    if hasattr(model, "with_params"):
        return model.with_params(params)
    return type(model).from_params(params, model.width, model.height)


def _rho(e2: NDArray[np.float64], loss: str, c: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Loss of squared errors e2 and the IRLS weight d rho / d e2."""
    if loss == "squared":
        return e2, np.ones_like(e2)
    if loss == "huber":
        e = np.sqrt(e2)
        inside = e <= c
        return np.where(inside, e2, 2 * c * e - c * c), np.where(inside, 1.0, c / np.maximum(e, 1e-300))
    a = 1.0 + e2 / (c * c)
    return c * c * np.log(a), 1.0 / a


def _evaluate(model, table: CornerTable, R, t, loss: str, c: float, jacobian: bool, *,
              free_intrinsics: bool = True, free_poses: bool = True, native: bool = True,
              cache: dict | None = None):
    """Cost and per-corner errors (M,) of ``model`` at poses (R, t); with ``jacobian`` also the
    Gauss-Newton blocks of :func:`_blocks` (the regularisation included). ``cache`` (a dict
    kept by one adjustment, whose models share their structure) holds the regularisation's
    constant J^T J once computed.

    A model with ``native_corner_blocks`` (a spline or a parametric model: :mod:`raycam._core`
    computes cost, errors and blocks in one pass, ``cpp/include/raycam/spline_central.h``,
    ``parametric.h``) takes that route unless ``native`` is False; every other model, and the
    tests' oracle, the NumPy route through ``project(return_jacobian=True)``."""
    kernel = getattr(model, "native_corner_blocks", None) if native else None
    if kernel is not None:
        out = kernel(table.points, table.pixels, table.view, R, t, LOSSES.index(loss), c, jacobian,
                     jacobian and free_intrinsics)
        cost, errors = out[0], out[1]
    else:
        out = _evaluate_numpy(model, table, R, t, loss, c, jacobian, free_intrinsics, free_poses)
        cost, errors = out[0], out[1]
    reg = getattr(model, "regularisation", None)
    reg_out = reg(sparse=True) if reg is not None else None
    if reg_out is not None:
        cost += float(np.sum(reg_out[0] ** 2))
    if not jacobian:
        return cost, errors
    U, gk, W, Vb, gp = out[2:]
    if not free_intrinsics:
        U = gk = None
    elif reg_out is not None:
        JtJ = None if cache is None else cache.get("reg_JtJ")
        if JtJ is None:
            JtJ = regularisation_information(reg_out[1])
            if cache is not None:
                cache["reg_JtJ"] = JtJ
        U += JtJ
        gk += reg_out[1].T @ reg_out[0]
    return cost, errors, (U, gk, W, Vb, gp)


def regularisation_information(Jr) -> NDArray[np.float64]:
    """``Jr^T Jr`` (P,P), dense, of a model's regularisation rows ``Jr`` (R,P) (sparse second
    differences: J^T J costs O(P), not O(R P^2); or dense)."""
    JtJ = Jr.T @ Jr
    return JtJ.toarray() if hasattr(JtJ, "toarray") else np.asarray(JtJ)


#: corners per pass of the NumPy route (whole views): the Jacobians of one pass stay in cache
#: (measured: 1e5 corners of OpenCV's 5-coefficient model, one pass 0.52 s, passes of 4096 0.16 s)
CHUNK_CORNERS = 4096


def _view_groups(b: NDArray[np.int64], size: int) -> list[tuple[int, int]]:
    """Consecutive view ranges [j0, j1) of about ``size`` corners each (a larger view alone)."""
    groups, j0 = [], 0
    V = len(b) - 1
    for j in range(V):
        if b[j + 1] - b[j0] >= size:
            groups.append((j0, j + 1))
            j0 = j + 1
    if j0 < V or not groups:
        groups.append((j0, V))
    return groups


def _evaluate_numpy(model, table: CornerTable, R, t, loss: str, c: float, jacobian: bool,
                    free_intrinsics: bool, free_poses: bool):
    """The NumPy route of :func:`_evaluate` (without the regularisation): cost, errors and with
    ``jacobian`` the blocks U, gk (None when the intrinsics are fixed), W, Vb, gp, summed over
    passes of whole views of about :data:`CHUNK_CORNERS` corners (one pass for a model that is not
    :func:`_row_wise`)."""
    b, V = table.bounds, table.n_views
    P = len(model.params)
    penalty = _rho(np.array([UNPROJECTABLE_PX ** 2]), loss, c)[0][0]
    RX = _rotate_views(R, table)
    Xc = RX + t[table.view]
    cost, errors = 0.0, np.empty(len(table.pixels))
    if jacobian:
        U, gk = (np.zeros((P, P)), np.zeros(P)) if free_intrinsics else (None, None)
        W, Vb, gp = np.zeros((V, P, 6)), np.zeros((V, 6, 6)), np.zeros((V, 6))
    for j0, j1 in _view_groups(b, CHUNK_CORNERS) if _row_wise(model) else [(0, V)]:
        rows = slice(b[j0], b[j1])
        if jacobian:
            pix, valid, dp_dX, dp_dk = model.project(Xc[rows], return_jacobian=True)
        else:
            pix, valid = model.project(Xc[rows])
        r = pix - table.pixels[rows]
        valid = valid & np.isfinite(r[:, 0]) & np.isfinite(r[:, 1])
        every = bool(valid.all())
        if not every:
            r[~valid] = 0.0
        e2 = r[:, 0] * r[:, 0] + r[:, 1] * r[:, 1]
        rho, w = _rho(e2, loss, c)
        cost += float((rho.sum() if every else rho[valid].sum()) + penalty * np.count_nonzero(~valid))
        errors[rows] = np.sqrt(e2) if every else np.where(valid, np.sqrt(e2), np.inf)
        if not jacobian:
            continue
        if not every:
            w = np.where(valid, w, 0.0)
            dp_dX = np.where(valid[:, None, None], dp_dX, 0.0)
            dp_dk = np.where(valid[:, None, None], dp_dk, 0.0)
        blocks = _blocks(r, w, _pose_jacobian(RX[rows], dp_dX), dp_dk, b[j0:j1 + 1] - b[j0], free_intrinsics,
                         free_poses)
        if free_intrinsics:
            U += blocks[0]
            gk += blocks[1]
        W[j0:j1], Vb[j0:j1], gp[j0:j1] = blocks[2:]
    if not jacobian:
        return cost, errors
    return cost, errors, U, gk, W, Vb, gp


def _pose_jacobian(RX: NDArray[np.float64], dp_dX: NDArray[np.float64]) -> NDArray[np.float64]:
    """(M,2,6) d pixel / d (w, dt) of ``x_cam = exp(w) R X + t + dt`` from d pixel / d x_cam:
    d x_cam / d w = -[R X]_x, so a row a of dp_dX gives -a^T [R X]_x = (R X x a)^T."""
    Jp = np.empty(dp_dX.shape[:2] + (6,))
    a0, a1, a2 = dp_dX[:, :, 0], dp_dX[:, :, 1], dp_dX[:, :, 2]
    x0, x1, x2 = RX[:, 0, None], RX[:, 1, None], RX[:, 2, None]
    Jp[:, :, 0] = x1 * a2 - x2 * a1
    Jp[:, :, 1] = x2 * a0 - x0 * a2
    Jp[:, :, 2] = x0 * a1 - x1 * a0
    Jp[:, :, 3:] = dp_dX
    return Jp


def _rotate_views(R, table: CornerTable) -> NDArray[np.float64]:
    """(M,3) ``R[view] @ X`` of every corner, one einsum per view (its rows are contiguous:
    ``table.bounds``): the same numbers as the einsum over ``R[table.view]`` (a BLAS product
    rounds differently, and a rig's noise-free calibration noticed), without the (M,3,3)
    gather (1e6 corners: 0.13 CPU s a pass, now 0.03)."""
    X, b = table.points, table.bounds
    RX = np.empty_like(X)
    for j in range(len(b) - 1):
        if b[j + 1] > b[j]:
            RX[b[j]:b[j + 1]] = np.einsum("ab,mb->ma", R[j], X[b[j]:b[j + 1]])
    return RX


def _row_wise(model) -> bool:
    """Whether ``model.project`` treats each point alone (a parametric model, or a wrapper of one
    as the corner route's truncated models), so that the corners may be projected in passes.
    Models bound to a table's rows (a rig's camera per row, a prior's observed pixels) are not."""
    from ..models.parametric import _Parametric

    return isinstance(getattr(model, "model", model), _Parametric)


def _blocks(r, w, Jp, Jk, b, free_intrinsics: bool, free_poses: bool):
    """The Gauss-Newton normal equations from residuals r (M,2), IRLS weights w (M,), the pose
    Jacobian Jp (M,2,6) and the dense parameter Jacobian Jk (M,2,P): the intrinsics' block U
    (P,P) and gradient gk (P,) (None when the intrinsics are fixed), the cross blocks W
    (V,P,6) (zero unless both are free), the pose blocks Vb (V,6,6) and gradients gp (V,6).

    One matrix product per view and block over the view's contiguous rows (``b``), so the cost
    is that of the products (a Python loop over the views, none over the corners)."""
    V, P = len(b) - 1, Jk.shape[2]
    w2 = np.repeat(w, 2)
    wr = (w[:, None] * r).ravel()
    Jp2 = Jp.reshape(-1, 6)
    Jp2w = w2[:, None] * Jp2
    U = gk = None
    W, Vb, gp = np.zeros((V, P, 6)), np.zeros((V, 6, 6)), np.zeros((V, 6))
    cross = free_intrinsics and free_poses
    if free_intrinsics:
        Jk2 = Jk.reshape(-1, P)
        U = Jk2.T @ (w2[:, None] * Jk2)
        gk = Jk2.T @ wr
    for j in range(V):
        if b[j + 1] > b[j]:
            s = slice(2 * b[j], 2 * b[j + 1])
            Vb[j] = Jp2[s].T @ Jp2w[s]
            gp[j] = wr[s] @ Jp2[s]
            if cross:
                W[j] = Jk2[s].T @ Jp2w[s]
    return U, gk, W, Vb, gp


def intrinsics_information(model, table: CornerTable, R: NDArray[np.float64], t: NDArray[np.float64]):
    """The information of the intrinsics at an adjusted ``(model, R, t)`` under the plain pixel
    cost: ``S = U - sum_j W_j V_j^+ W_j^T`` (P,P), the Schur complement over the pose blocks of
    the undamped normal equations (the regularisation included), with the residual sum of
    squares, the number of projected corners and of views holding one.

    A model of the NumPy route (a parametric one: few parameters, its (M,2,P) Jacobian small)
    has S formed from the Jacobian itself, ``sum_j Kr_j^T Kr_j`` with ``Kr_j`` view j's
    intrinsics Jacobian less its projection on the view's pose columns (an orthonormal basis by
    SVD): the normal equations' difference cancels to ~1e-6 of U (a focal length against the
    boards' distance), which left a nearly redundant model (OpenCV's rational one, whose
    Jacobian's scaled condition is ~1e11) with an indefinite S and a covariance of negative
    variances. A spline (``native_corner_blocks`` and not :func:`_row_wise`) takes the blocks.

    Returns:
        (S, rss, n_corners, n_views).
    """
    if getattr(model, "native_corner_blocks", None) is not None and not _row_wise(model):
        _, errors, (U, _, W, Vb, _) = _evaluate(model, table, R, t, "squared", 1.0, True)
        S = U - sum(Wj @ np.linalg.pinv(Vj) @ Wj.T for Wj, Vj in zip(W, Vb))
    else:
        errors = _evaluate(model, table, R, t, "squared", 1.0, False)[1]
        S = _reduced_information(model, table, R, t, np.isfinite(errors))
    seen = np.isfinite(errors)
    n_views = int(np.count_nonzero(np.bincount(table.view[seen], minlength=table.n_views)))
    return S, float(np.sum(errors[seen] ** 2)), int(seen.sum()), n_views


def _reduced_information(model, table: CornerTable, R, t, seen: NDArray[np.bool_]) -> NDArray[np.float64]:
    """:func:`intrinsics_information`'s S of a NumPy-route model from its Jacobian at the
    corners ``seen`` (M,): per view, the intrinsics' columns less their least-squares fit by
    the pose columns, plus the regularisation's ``Jr^T Jr``."""
    RX = _rotate_views(R, table)
    _, _, dX, dk = model.project(RX + t[table.view], return_jacobian=True)
    P = dk.shape[2]
    K = np.where(seen[:, None, None], dk, 0.0).reshape(-1, P)
    A = _pose_jacobian(RX, np.where(seen[:, None, None], dX, 0.0)).reshape(-1, 6)
    reg = getattr(model, "regularisation", None)
    out = reg(sparse=True) if reg is not None else None
    S = np.zeros((P, P)) if out is None else regularisation_information(out[1])
    b = 2 * table.bounds
    for j in range(table.n_views):
        Kj, Aj = K[b[j]:b[j + 1]], A[b[j]:b[j + 1]]
        n = np.linalg.norm(Aj, axis=0)
        if not n.any():
            continue
        Uj, sv, _ = np.linalg.svd(Aj / np.where(n > 0, n, 1.0), full_matrices=False)  # columns scaled: rad vs length
        Uj = Uj[:, sv > 1e-12 * sv[0]]
        Kr = Kj - Uj @ (Uj.T @ Kj)
        S += Kr.T @ Kr
    return S


def _solve(A: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """Solve the symmetric positive (semi)definite A x = b, Jacobi-scaled first: intrinsics
    span units from pixels (focal lengths ~1e3) to distortion coefficients (~1e-3), and an
    unscaled solve loses the digits a nearly redundant model (OpenCV's rational one) needs.
    Cholesky (half the flops of LU: the damped normal equations are positive definite); LU where
    rounding leaves the matrix not positive definite, least squares where it is singular."""
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    d = np.sqrt(np.maximum(np.diag(A), 1e-300))
    As = A / d[:, None] / d[None, :]
    try:
        return cho_solve(cho_factor(As, check_finite=False), b / d, check_finite=False) / d
    except LinAlgError:
        pass
    try:
        return np.linalg.solve(As, b / d) / d
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(As, b / d, rcond=None)[0] / d


def _paired(U: NDArray[np.float64]):
    """A (P/2,P/2) when ``U = A kron I_2`` (the parameters in (u, v) pairs that share their
    normal equations: a spline's control values, whose u and v outputs have the same B-spline
    weights and prior), else None. Models of fewer than 64 parameters take the general route."""
    P = len(U)
    if P < 64 or P % 2:
        return None
    A = U[0::2, 0::2]
    if np.any(U[0::2, 1::2]) or np.any(U[1::2, 0::2]) or \
            np.abs(U[1::2, 1::2] - A).max() > 1e-12 * max(np.abs(A).max(), 1e-300):
        return None
    return np.ascontiguousarray(A)


def _damped_step(U, dU, A, gk, W, Vb, gp, lam: float, eps: float, free_intrinsics: bool, free_poses: bool):
    """The Levenberg-Marquardt step (dk (P,), dpose (V,6)) of the normal equations with
    Marquardt damping ``lam diag(.)`` (plus ``eps`` on the intrinsics' diagonal).

    General route: the pose blocks eliminated (Schur complement of size P). With ``A`` (the
    intrinsics' block is ``A kron I_2``, :func:`_paired`) the intrinsics are eliminated
    instead: their damped block is ``A_d kron I_2``, one Cholesky factorisation of size P/2,
    and the reduced system has the size 6V of the poses (a spline of a few hundred parameters
    seen in 20 views: about half the work)."""
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    V, P = W.shape[:2]
    dk, dpose = np.zeros(P), np.zeros((V, 6))
    if not (free_intrinsics or free_poses):
        return dk, dpose
    if free_poses:
        Vd = Vb + lam * np.einsum("jii->ji", Vb)[:, :, None] * np.eye(6) + 1e-12 * np.eye(6)
    if not free_intrinsics:
        return dk, -np.einsum("jab,jb->ja", np.linalg.inv(Vd), gp)
    if A is not None:
        n = len(A)
        Ad = A.copy()
        dA = dU[0::2]
        Ad.flat[::n + 1] = (dA + lam * dA) + eps
        try:
            cf = cho_factor(Ad, check_finite=False)
        except LinAlgError:
            A = None
    if A is not None:
        def solve_u(X):  # (A_d kron I_2)^-1 X: rows 2a, 2a+1 of X are one row of X.reshape(n, -1)
            return cho_solve(cf, X.reshape(n, -1), check_finite=False).reshape(X.shape)

        if not free_poses:
            return -solve_u(gk), dpose
        Wf = W.transpose(1, 0, 2).reshape(P, -1)
        Y, z = solve_u(Wf), solve_u(gk)
        S = -(Wf.T @ Y)
        views = np.arange(V)
        S.reshape(V, 6, V, 6)[views, :, views, :] += Vd
        dp = _solve(S, -gp.ravel() + Wf.T @ z)
        return -z - Y @ dp, dp.reshape(V, 6)
    # U + lam diag(U) + eps I, written on the diagonal only
    Ud = U.copy()
    Ud.flat[::P + 1] = (dU + lam * dU) + eps
    if not free_poses:
        return _solve(Ud, -gk), dpose
    # the Schur complement as one BLAS product over (P, 6V) blocks
    Vinv = np.linalg.inv(Vd)
    WVi = np.matmul(W, Vinv)
    Wf = W.transpose(1, 0, 2).reshape(P, -1)
    WVf = WVi.transpose(1, 0, 2).reshape(P, -1)
    dk = _solve(Ud - WVf @ Wf.T, -gk + WVf @ gp.ravel())
    return dk, -np.einsum("jab,jb->ja", Vinv, gp + (dk @ Wf).reshape(V, 6))


def adjust(model, table: CornerTable, R: NDArray[np.float64], t: NDArray[np.float64], *,
           free_intrinsics: bool = True, free_poses: bool = True, loss: str = "squared",
           loss_scale_px: float = 2.0, max_iterations: int = 100, tolerance: float = 1e-9,
           pairs: bool = True, min_damping: float = MIN_DAMPING) -> AdjustResult:
    """Levenberg-Marquardt on the pixel reprojection error (see the module docstring).

    Args:
        model: the start model (see the module docstring for the interface).
        table: the corners.
        R, t: (V,3,3), (V,3) start poses ``cam_from_target``; views whose pose is NaN must
            have no corners in ``table``.
        free_intrinsics, free_poses: which blocks are optimised.
        loss: ``"squared"``, ``"huber"`` or ``"cauchy"`` on the Euclidean pixel error, with
            scale ``loss_scale_px``.
        max_iterations: cap on the Levenberg-Marquardt iterations.
        tolerance: stop when an accepted step lowers the cost by less than this fraction.
        pairs: eliminate the intrinsics instead of the poses where their normal equations
            come in (u, v) pairs (:func:`_damped_step`); False: always the poses (the same
            steps to rounding; for tests).
        min_damping: the smallest Marquardt factor, also the intrinsics' diagonal floor
            relative to its mean (default :data:`MIN_DAMPING`). A direction whose curvature
            is below ``min_damping`` times the diagonal converges only linearly, at a rate of
            about ``min_damping / (curvature + min_damping)`` per step: a model with nearly
            free directions (a non-central spline's line field, :data:`ILL_CONDITIONED_DAMPING`)
            needs a smaller one to converge.

    Returns:
        An :class:`AdjustResult`.
    """
    if loss not in LOSSES:
        raise ValueError(f"adjust: loss must be one of {LOSSES}, got {loss!r}")
    floor = float(min_damping)
    if not 0.0 < floor < 1e-3:
        raise ValueError(f"adjust: min_damping must be in (0, 1e-3), got {min_damping!r}")
    # its factorisations are small: BLAS threads only wait for each other (raycam._threads)
    with single_blas_thread():
        return _adjust(model, table, R, t, free_intrinsics, free_poses, loss, loss_scale_px, max_iterations,
                       tolerance, pairs, floor)


def _adjust(model, table: CornerTable, R, t, free_intrinsics: bool, free_poses: bool, loss: str,
            loss_scale_px: float, max_iterations: int, tolerance: float, pairs: bool, floor: float) -> AdjustResult:
    """The body of :func:`adjust` (its arguments checked; ``floor`` its ``min_damping``)."""
    R, t = np.array(R, float), np.array(t, float)
    c = float(loss_scale_px)
    V = table.n_views
    p = np.array(model.params, float)
    P = p.size
    if max_iterations == 0:  # the start's cost and errors only: no Jacobian pass
        cost, errors = _evaluate(model, table, R, t, loss, c, False)
        return AdjustResult(model, R, t, errors, float(cost), 0, False)
    free = {"free_intrinsics": free_intrinsics, "free_poses": free_poses, "cache": {}}
    cost, _, blocks = _evaluate(model, table, R, t, loss, c, True, **free)
    errors = None  # the errors at the last accepted step (from its cost-only pass: what a new pass gives)
    lam, it, converged = 1e-4, 0, False
    for k in range(max_iterations):
        U, gk, W, Vb, gp = blocks
        dU = None if U is None else np.diag(U).copy()
        accepted = False
        # eliminating the intrinsics pays where they outnumber the poses twice (measured: a
        # spline of 336 parameters in 20 views 2.3x faster per step, of 180 parameters 1.4x slower)
        A = _paired(U) if free_intrinsics and pairs and (P >= 12 * V or not free_poses) else None
        eps = min(floor, 1e-12) * max(np.trace(U) / P, 1e-12) if free_intrinsics else 0.0
        while lam < 1e12:
            dk, dpose = _damped_step(U, dU, A, gk, W, Vb, gp, lam, eps, free_intrinsics, free_poses)
            try:
                m_new = with_params(model, p + dk) if free_intrinsics else model
            except ValueError:  # a step out of the model's domain (e.g. fx < 0)
                lam *= 10
                continue
            R_new = so3_exp(dpose[:, :3]) @ R
            t_new = t + dpose[:, 3:]
            cost_new, errors_new = _evaluate(m_new, table, R_new, t_new, loss, c, False)
            if np.isfinite(cost_new) and cost_new < cost:
                decrease = (cost - cost_new) / max(cost, 1e-300)
                model, p, R, t, cost, errors = m_new, p + dk, R_new, t_new, cost_new, errors_new
                lam = max(lam / 5, floor)
                it += 1
                accepted = True
                converged = decrease < tolerance or cost < (EXACT_RMS_PX ** 2) * max(len(table.pixels), 1)
                break
            lam *= 10
        if not accepted:
            converged = True  # no step lowers the cost: a (local) minimum at machine precision
            break
        heartbeat(lambda: _progress_line(table, free_intrinsics, free_poses, it, cost, loss))
        if converged or k == max_iterations - 1:  # no further step: its blocks would be thrown away
            break
        blocks = _evaluate(model, table, R, t, loss, c, True, **free)[2]
    if errors is None:  # no step accepted: the start's errors (a pass without the Jacobian, as the steps')
        errors = _evaluate(model, table, R, t, loss, c, False)[1]
    return AdjustResult(model, R, t, errors, float(cost), it, converged)


def _progress_line(table: CornerTable, free_intrinsics: bool, free_poses: bool, it: int, cost: float, loss: str) -> str:
    """The heartbeat of a long adjustment (raycam._progress): what it adjusts, its iteration and cost."""
    what = " and ".join(n for n, f in (("the intrinsics", free_intrinsics), ("the poses", free_poses)) if f)
    M = len(table.pixels)
    return (f"  adjusting {what} on {M} corners of {table.n_views} views: iteration {it}, cost as RMS "
            f"{math.sqrt(cost / max(M, 1)):.4g} px ({loss} loss)")


def pose_from_rays(points: NDArray[np.float64], directions: NDArray[np.float64]):
    """Linear ``cam_from_target`` (R, t) with ``directions_i ~ R points_i + t`` (positive scale).

    Planar points (any plane) give a homography between the plane and the rays, 3D points a
    3x4 projection; both are solved from ``d x (R X + t) = 0`` by SVD, so rays at or beyond
    90 degrees from the optical axis are fine.

    Args:
        points: (N,3) target points, N >= 6 (non-collinear).
        directions: (N,3) ray directions (any length); non-finite rows are ignored.

    Returns:
        (R (3,3), t (3,)), or None when the points are too few or degenerate.
    """
    ok = np.all(np.isfinite(directions), axis=1) & np.all(np.isfinite(points), axis=1)
    X, d = points[ok], directions[ok]
    if len(X) < 6:
        return None
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    mu = X.mean(axis=0)
    s = float(np.sqrt(np.mean(np.sum((X - mu) ** 2, axis=1))))
    if not s > 0:
        return None
    Xn = (X - mu) / s
    sv, basis = np.linalg.svd(Xn, full_matrices=False)[1:]
    if sv[1] < 1e-6 * sv[0]:
        return None  # collinear
    planar = sv[2] < 1e-6 * sv[0]
    D = hat(d)  # (N,3,3): rows of d x (.)
    if planar:
        B = basis.T.copy()
        B[:, 2] = np.cross(B[:, 0], B[:, 1])  # a rotation: plane axes and normal
        ab = Xn @ B[:, :2]
        h = np.c_[ab, np.ones(len(ab))]
        A = np.einsum("nij,nk->nijk", D, h).reshape(3 * len(h), 9)
        H = np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 3)
        n1, n2 = np.linalg.norm(H[:, 0]), np.linalg.norm(H[:, 1])
        H = H * (2.0 / (n1 + n2))
        if np.sum(np.einsum("ni,ni->n", h @ H.T, d) > 0) < len(h) / 2:
            H = -H
        Rp = project_to_so3(np.c_[H[:, 0], H[:, 1], np.cross(H[:, 0], H[:, 1])])
        Rt, tn = Rp @ B.T, H[:, 2]
    else:
        h = np.c_[Xn, np.ones(len(Xn))]
        A = np.einsum("nij,nk->nijk", D, h).reshape(3 * len(h), 12)
        M = np.linalg.svd(A, full_matrices=False)[2][-1].reshape(3, 4)
        det = np.linalg.det(M[:, :3])
        if abs(det) < 1e-300:
            return None
        M = M / np.cbrt(det)  # det +1: a proper rotation up to noise
        if np.sum(np.einsum("ni,ni->n", h @ M.T, d) > 0) < len(h) / 2:
            return None  # the rays see a mirror image of the target
        Rt, tn = project_to_so3(M[:, :3]), M[:, 3]
    t = s * tn - Rt @ mu
    if not (np.all(np.isfinite(Rt)) and np.all(np.isfinite(t))):
        return None
    return Rt, t
