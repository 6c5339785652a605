"""n-ray mid-point triangulation (seed section 5) and its angular refinement."""

from __future__ import annotations

import math
from typing import Literal, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._validate import as_float_array, as_index_array, check_positive, unit_vectors

__all__ = ["triangulate_midpoint", "triangulate_midpoint_reference", "refine_points_angular"]

_REASONS = {1: "must be finite, got NaN or inf", 2: "must be non-zero", 3: "is out of range"}


def _min_eigenvalue(min_angle_rad: float) -> float:
    # smallest eigenvalue of sum_k (I - d_k d_k^T) for two rays at angle a: 1 - cos a
    return 2.0 * math.sin(0.5 * min_angle_rad) ** 2


def _exact_threshold(o, d, group, points, min_eig, X, valid, rms) -> None:
    """Re-decide the points the kernel called invalid with the exact smallest eigenvalue.

    The kernel's test uses ``det(A) / (sum of principal 2x2 minors)``, a lower bound of the
    smallest eigenvalue of A that is tight only for small angles (at 0.3 rad it is 4 % low);
    the documented threshold is on the eigenvalue itself. Rays ``o, d`` (M,3) belong to
    ``points[group]``; rows of X, valid and rms are updated in place.
    """
    m = points.size
    dn = d / np.linalg.norm(d, axis=1, keepdims=True)
    P = np.eye(3) - dn[:, :, None] * dn[:, None, :]
    first = np.full(m, -1, dtype=np.int64)
    first[group[::-1]] = np.arange(group.size)[::-1]  # centre each point's rays on its first origin
    has = first >= 0
    ref = np.zeros((m, 3))
    ref[has] = o[first[has]]
    oc = o - ref[group]
    A = np.zeros((m, 3, 3))
    b = np.zeros((m, 3))
    np.add.at(A, group, P)
    np.add.at(b, group, np.einsum("nij,nj->ni", P, oc))
    ok = has & (np.linalg.eigvalsh(A)[:, 0] > min_eig)
    if not ok.any():
        return
    Xi = np.linalg.solve(A[ok], b[ok][..., None])[..., 0] + ref[ok]
    X[points[ok]] = Xi
    valid[points[ok]] = True
    if rms is not None:
        pos = np.full(m, -1, dtype=np.int64)
        pos[np.flatnonzero(ok)] = np.arange(int(ok.sum()))
        r = ok[group]
        v = Xi[pos[group[r]]] - o[r]
        dist2 = np.sum(np.cross(v, dn[r]) ** 2, axis=1)
        num = np.bincount(pos[group[r]], weights=dist2, minlength=int(ok.sum()))
        cnt = np.bincount(pos[group[r]], minlength=int(ok.sum()))
        rms[points[ok]] = np.sqrt(num / cnt)


def _raise_issue(index: int, reason: int, k: int | None) -> None:
    where = f"ray {index}" if k is None else f"point {index // k}, ray {index % k}"
    if reason == 3:
        raise ValueError(f"triangulate_midpoint: track is out of range at ray {index}")
    name = "directions" if reason == 2 else "origins and directions"
    raise ValueError(f"triangulate_midpoint: {name} {_REASONS[reason]} at {where}")


@overload
def triangulate_midpoint(origins: ArrayLike, directions: ArrayLike, *, track: ArrayLike | None = ..., n_points: int | None = ...,
                         min_angle_rad: float = ..., return_rms: Literal[False] = ...) -> tuple[NDArray, NDArray]: ...
@overload
def triangulate_midpoint(origins: ArrayLike, directions: ArrayLike, *, track: ArrayLike | None = ..., n_points: int | None = ...,
                         min_angle_rad: float = ..., return_rms: Literal[True]) -> tuple[NDArray, NDArray, NDArray]: ...


def triangulate_midpoint(
    origins: ArrayLike,
    directions: ArrayLike,
    *,
    track: ArrayLike | None = None,
    n_points: int | None = None,
    min_angle_rad: float = 1e-6,
    return_rms: bool = False,
):
    """The point closest (in summed squared distance) to each set of n >= 2 rays.

    Solves the seed's mid-point problem ``min_{C, lambda} sum_i |A_i + lambda_i B_i - C|^2`` in
    closed form: with ``P_i = I - B_i B_i^T``, ``C = (sum P_i)^-1 sum P_i A_i``. Rays may be
    non-central; all rays of a point must be in one frame, and so is the point.

    Args:
        origins: ray origins, (N,K,3) with K >= 2 rays per point, or (M,3) with ``track``.
        directions: ray directions, same shape; need not be unit length, must be non-zero.
        track: (M,) int, the point index of each ray (ragged tracks); points are
            ``0..n_points-1``, and points with fewer than 2 rays are invalid.
        n_points: number of points with ``track`` (default ``track.max() + 1``).
        min_angle_rad: points whose rays are closer to parallel are invalid. Precisely: the
            smallest eigenvalue of ``sum_i P_i`` (for two rays ``1 - cos(angle)``) must exceed
            ``1 - cos(min_angle_rad)``.
        return_rms: also return the RMS ray-point distance per point.

    Returns:
        points: (N,3) float64, NaN where not valid.
        valid: (N,) bool.
        rms: (N,) float64, only with ``return_rms``; NaN where not valid.

    Raises:
        ValueError: bad shapes, K < 2, NaN/inf or zero directions (the first bad ray is
            named), track indices out of range.
    """
    fn = "triangulate_midpoint"
    o = as_float_array(fn, "origins", origins, finite=False)
    d = as_float_array(fn, "directions", directions, finite=False)
    if o.shape != d.shape:
        raise ValueError(f"{fn}: origins and directions must have the same shape, got {o.shape} and {d.shape}")
    min_eig = _min_eigenvalue(check_positive(fn, "min_angle_rad", min_angle_rad, allow_zero=True))
    if track is None:
        if n_points is not None:
            raise ValueError(f"{fn}: n_points is only used with track")
        if o.ndim != 3 or o.shape[2] != 3:
            raise ValueError(f"{fn}: origins must have shape (N,K,3) (or (M,3) with track), got {o.shape}")
        n, k = o.shape[:2]
        if k < 2:
            raise ValueError(f"{fn}: needs K >= 2 rays per point, got K = {k}")
        X = np.empty((n, 3))
        valid = np.empty(n, dtype=bool)
        rms = np.empty(n) if return_rms else None
        index, reason = _core.triangulate_midpoint(o, d, min_eig, X, valid, rms)
        if index >= 0:
            _raise_issue(index, reason, k)
        redo = np.flatnonzero(~valid)
        if redo.size:
            _exact_threshold(o[redo].reshape(-1, 3), d[redo].reshape(-1, 3), np.repeat(np.arange(redo.size), k),
                             redo, min_eig, X, valid, rms)
    else:
        if o.ndim != 2 or o.shape[1] != 3:
            raise ValueError(f"{fn}: with track, origins must have shape (M,3), got {o.shape}")
        tr = as_index_array(fn, "track", track)
        if tr.shape[0] != o.shape[0]:
            raise ValueError(f"{fn}: track must have shape ({o.shape[0]},), got {tr.shape}")
        if n_points is None:
            n_points = int(tr.max()) + 1 if tr.size else 0
        elif isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 0:
            raise ValueError(f"{fn}: n_points must be a non-negative integer, got {n_points!r}")
        X = np.empty((int(n_points), 3))
        valid = np.empty(int(n_points), dtype=bool)
        rms = np.empty(int(n_points)) if return_rms else None
        index, reason = _core.triangulate_midpoint_tracks(o, d, tr, min_eig, X, valid, rms)
        if index >= 0:
            _raise_issue(index, reason, None)
        redo = np.flatnonzero(~valid)
        if redo.size:
            local = np.full(valid.shape[0], -1, dtype=np.int64)
            local[redo] = np.arange(redo.size)
            sel = local[tr] >= 0
            _exact_threshold(o[sel], d[sel], local[tr[sel]], redo, min_eig, X, valid, rms)
    return (X, valid, rms) if return_rms else (X, valid)


def triangulate_midpoint_reference(origins: ArrayLike, directions: ArrayLike, *, min_angle_rad: float = 1e-6):
    """NumPy reference of :func:`triangulate_midpoint` for the dense (N,K,3) form.

    Used by the tests to check the native kernel; same formulas, no validation beyond shapes.
    """
    o_world = np.asarray(origins, dtype=np.float64)
    ref = o_world[:, :1, :]  # centre on the first origin, as the kernel does
    o = o_world - ref
    d = np.asarray(directions, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    P = np.eye(3) - d[..., :, None] * d[..., None, :]  # (N,K,3,3)
    A = P.sum(axis=1)
    b = np.einsum("nkij,nkj->ni", P, o)
    w = np.linalg.eigvalsh(A)[:, 0]
    valid = w > _min_eigenvalue(min_angle_rad) * (1 - 1e-9)
    X = np.full((o.shape[0], 3), np.nan)
    if np.any(valid):
        X[valid] = np.linalg.solve(A[valid], b[valid][..., None])[..., 0] + ref[valid, 0]
    return X, valid


def refine_points_angular(
    points: ArrayLike,
    origins: ArrayLike,
    directions: ArrayLike,
    *,
    track: ArrayLike | None = None,
    iterations: int = 10,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Gauss-Newton refinement of points to minimise the summed squared angular ray error.

    The residual of ray i is ``Pi_i (X - o_i) / |X - o_i|`` (the sine of the angle between the
    ray and the direction to the point, as a 3-vector orthogonal to d_i), which weights rays by
    the inverse distance to the point, as pixel errors do for a camera.

    Args:
        points: (N,3) initial points (e.g. from :func:`triangulate_midpoint`); NaN rows are
            passed through.
        origins, directions: as for :func:`triangulate_midpoint`, dense (N,K,3) or (M,3) with
            ``track``.
        iterations: Gauss-Newton iterations (each vectorised over all points).

    Returns:
        points: (N,3) refined points.
        rms_angle_rad: (N,) RMS angle between each point's rays and the directions to it.
    """
    fn = "refine_points_angular"
    X = as_float_array(fn, "points", points, (None, 3), finite=False).copy()
    o = as_float_array(fn, "origins", origins)
    d = as_float_array(fn, "directions", directions)
    if track is None:
        if o.ndim != 3 or o.shape != d.shape or o.shape[0] != X.shape[0]:
            raise ValueError(f"{fn}: origins and directions must have shape ({X.shape[0]},K,3), got {o.shape} and {d.shape}")
        k = o.shape[1]
        tr = np.repeat(np.arange(X.shape[0]), k)
        o = o.reshape(-1, 3)
        d = d.reshape(-1, 3)
    else:
        tr = as_index_array(fn, "track", track, X.shape[0])
        if o.shape != (tr.shape[0], 3) or d.shape != o.shape:
            raise ValueError(f"{fn}: origins and directions must have shape ({tr.shape[0]},3), got {o.shape} and {d.shape}")
    d = unit_vectors(fn, "directions", d)
    n = X.shape[0]
    ok = np.all(np.isfinite(X), axis=1)
    P = np.eye(3) - d[:, :, None] * d[:, None, :]
    for _ in range(int(iterations)):
        v = X[tr] - o
        r2 = np.einsum("ij,ij->i", v, v)
        inv = 1.0 / np.sqrt(np.maximum(r2, 1e-300))
        u = v * inv[:, None]
        e = np.einsum("nij,nj->ni", P, u)  # residual
        # d e / d X = P (I - u u^T) / |v|
        J = np.einsum("nij,njk->nik", P, np.eye(3) - u[:, :, None] * u[:, None, :]) * inv[:, None, None]
        H = np.zeros((n, 3, 3))
        g = np.zeros((n, 3))
        np.add.at(H, tr, np.einsum("nji,njk->nik", J, J))
        np.add.at(g, tr, np.einsum("nji,nj->ni", J, e))
        H[~ok] = np.eye(3)
        H += 1e-12 * np.trace(H, axis1=1, axis2=2)[:, None, None] * np.eye(3)
        step = np.linalg.solve(H, g[..., None])[..., 0]
        step[~ok] = 0.0
        X -= step
    v = X[tr] - o
    sin_a = np.linalg.norm(np.cross(v / np.linalg.norm(v, axis=1, keepdims=True), d), axis=1)
    ang = np.arcsin(np.clip(sin_a, 0.0, 1.0))
    cnt = np.bincount(tr, minlength=n)
    rms = np.sqrt(np.bincount(tr, weights=ang**2, minlength=n) / np.maximum(cnt, 1))
    rms[~ok] = np.nan
    return X, rms
