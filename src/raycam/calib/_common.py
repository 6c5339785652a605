"""Shared pieces of the linear calibration methods: input checks, normalisation, null-space
analysis, ray fitting and the result type.

Frames: the reference frame is the frame of object position (image) 0; each image's pose is
``ref_from_object_j``: ``X_ref = R_j @ Q_j + t_j`` (note section 1), with ``R_0 = I, t_0 = 0``.
"""

from __future__ import annotations

import dataclasses
from typing import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import as_float_array, check_options, fmt_shape
from ..geometry import Pose, Rays

__all__ = ["LinearOptions", "LinearCalibration", "STATUSES"]

#: Every status a linear calibration can report (note section 7). ``OK`` is the only success.
STATUSES = (
    "OK",
    "TOO_FEW_POINTS",  # D1
    "CAMERA_CENTRAL",  # D2: nullity of a central ray set (NC methods)
    "CAMERA_AXIAL",  # D3: nullity of an axial ray set (NC methods)
    "CAMERA_CENTRAL_OR_AXIAL",  # D2/D3 seen by the extraction checks, nullity inconclusive
    "CAMERA_XSLIT",  # the rays meet two lines (x-slit, pushbroom): NC-3D tensor rank deficient
    "OBJECT_PLANAR_IN_IMAGE",  # D5
    "RANK_DEFICIENT",  # D6 and any other null space of dimension > 1
    "GRID_PARALLEL_TO_REFERENCE",  # D7
    "GRIDS_PARALLEL",  # D8, D9
    "INVALID_METRIC_UPGRADE",  # D10
    "NO_MOTION",  # D13
    "MODEL_MISMATCH",  # D14
)


@dataclasses.dataclass(frozen=True)
class LinearOptions:
    """Thresholds of the degeneracy tests (note section 7; heuristics from simulation).

    Attributes:
        gap_threshold: fail when ``s_N / s_{N-1}`` of the design matrix exceeds this.
        nullity_factor: singular values within this factor of ``s_N`` count towards the
            nullity estimate (together with those below ``1e-10 s_1``).
        near_degenerate: warn ``NEAR_DEGENERATE`` when ``s_{N-1} / s_1`` is below this.
        planarity_threshold: a 3D method fails with ``OBJECT_PLANAR_IN_IMAGE`` when, in some
            image, the smallest/largest singular value of the centred object points is below.
        parallel_threshold: planar methods: a grid counts as parallel to another when the sine
            of the angle between their normals, as seen by the algebra, is below this.
        max_rms_residual: if given, fail with ``MODEL_MISMATCH`` when the RMS ray-point
            distance after extraction exceeds it (unit of the object).
    """

    gap_threshold: float = 0.2
    nullity_factor: float = 10.0
    near_degenerate: float = 1e-4
    planarity_threshold: float = 1e-3
    parallel_threshold: float = 1e-3
    max_rms_residual: float | None = None

    def __post_init__(self) -> None:
        check_options(self)
        for name in ("gap_threshold", "nullity_factor", "near_degenerate", "planarity_threshold", "parallel_threshold"):
            if not getattr(self, name) > 0:
                raise ValueError(f"LinearOptions: {name} must be positive, got {getattr(self, name)!r}")
        if self.max_rms_residual is not None and not self.max_rms_residual > 0:
            raise ValueError(f"LinearOptions: max_rms_residual must be positive or None, got {self.max_rms_residual!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class LinearCalibration:
    """Result of a linear calibration.

    Attributes:
        method: ``"noncentral_3d"``, ``"central_3d"``, ``"noncentral_planar"``,
            ``"central_planar"`` or ``"axial_3d"``.
        status: one of :data:`STATUSES`; ``"OK"`` on success.
        diagnosis: a sentence explaining the status (and what to do about it).
        warnings: tuple of warning codes (``NEAR_DEGENERATE``, ``AMBIGUOUS_SIDE``, ...).
        ref_from_object: batch of n poses (image j maps object to reference coordinates,
            image 0 is the identity), or None when the calibration failed.
        rays: (N,) rays in the reference frame, one per input pixel row; rows with
            ``valid == False`` hold NaN. None when the calibration failed.
        valid: (N,) bool, the pixels that received a ray.
        center: (3,) optical centre in the reference frame (central methods), else None.
        axis: (6,) Plücker line ``[d, m]`` of the camera axis (axial method), else None.
        singular_values: (K,) singular values of the (main) design matrix, descending.
        nullity: estimated dimension of its null space (1 is well posed).
        gap_ratio: ``s_N / s_{N-1}``.
        residuals: (n, N) distance of each used object point to its pixel's ray (NaN where
            not observed or not valid), in object units.
        rms_residual: RMS of the finite residuals (NaN if none).
        pixel_ids: (N,) the pixel id of each row.
        mirror_ref_from_object: planar methods: the mirrored solution rejected by the side
            convention, else None.
    """

    method: str
    status: str
    diagnosis: str
    warnings: tuple[str, ...]
    ref_from_object: Pose | None
    rays: Rays | None
    valid: NDArray[np.bool_]
    center: NDArray[np.float64] | None
    axis: NDArray[np.float64] | None
    singular_values: NDArray[np.float64]
    nullity: int
    gap_ratio: float
    residuals: NDArray[np.float64] | None
    rms_residual: float
    pixel_ids: NDArray[np.int64]
    mirror_ref_from_object: Pose | None = None

    @property
    def ok(self) -> bool:
        return self.status == "OK"


# input ------------------------------------------------------------------------------------

def as_observations(
    func: str,
    object_points: Sequence[ArrayLike] | ArrayLike,
    valid: ArrayLike | None,
    *,
    n_images: int | None,
    min_images: int,
    planar: bool,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Check and stack per-image object points.

    Args:
        object_points: n arrays (N,3) (planar: (N,2) or (N,3) with z = 0), row i = pixel i.
        valid: (n,N) bool or None (then everything must be finite).

    Returns:
        P: (n,N,3) float64 with NaN where not valid; V: (n,N) bool.
    """
    if isinstance(object_points, np.ndarray) and object_points.ndim == 3:
        seq = list(object_points)
    elif isinstance(object_points, (list, tuple)):
        seq = list(object_points)
    else:
        raise TypeError(f"{func}: object_points must be a sequence of (N,3) arrays, got {type(object_points).__name__}")
    n = len(seq)
    if n_images is not None and n != n_images:
        raise ValueError(f"{func}: object_points must hold exactly {n_images} images, got {n}")
    if n < min_images:
        raise ValueError(f"{func}: object_points must hold at least {min_images} images, got {n}")
    shapes = [(None, 2), (None, 3)] if planar else [(None, 3)]
    arrs = [as_float_array(func, f"object_points[{j}]", a, shapes, finite=False) for j, a in enumerate(seq)]
    N = arrs[0].shape[0]
    for j, a in enumerate(arrs):
        if a.shape[0] != N:
            raise ValueError(f"{func}: object_points[{j}] must have {N} rows like object_points[0], got {a.shape[0]}")
    P = np.zeros((n, N, 3))
    for j, a in enumerate(arrs):
        P[j, :, : a.shape[1]] = a
    if valid is None:
        V = np.ones((n, N), dtype=bool)
    else:
        V = np.asarray(valid)
        if V.dtype != bool:
            raise TypeError(f"{func}: valid must be a bool array, got dtype {V.dtype}")
        if V.shape != (n, N):
            raise ValueError(f"{func}: valid must have shape ({n},{N}), got {fmt_shape(V.shape)}")
    for j in range(n):
        bad = V[j] & ~np.isfinite(P[j]).all(axis=1)
        if bad.any():
            raise ValueError(f"{func}: object_points[{j}] must be finite where valid, got NaN or inf at row {int(np.argmax(bad))}")
        if planar:
            z = np.abs(P[j, V[j], 2])
            scale = max(1.0, float(np.abs(P[j, V[j], :2]).max(initial=0.0)))
            if z.size and z.max() > 1e-12 * scale:
                raise ValueError(f"{func}: object_points[{j}] must lie on z = 0 (planar grid), got |z| = {z.max():.3g}")
    P = P.copy()
    P[~V] = np.nan
    return P, V


# normalisation ----------------------------------------------------------------------------

def normalise(P: NDArray[np.float64], V: NDArray[np.bool_], planar: bool) -> tuple[NDArray[np.float64], float, NDArray[np.float64]]:
    """Hartley normalisation with ONE common scale and per-image centroids (note section 2.3).

    Returns ``(Pn, s, c)`` with ``Pn[j] = s (P[j] - c[j])``; the mean distance to the
    centroid over all valid points is sqrt(3) (planar: sqrt(2), z stays 0).
    """
    n = P.shape[0]
    c = np.zeros((n, 3))
    dist = []
    for j in range(n):
        if V[j].any():
            c[j] = P[j, V[j]].mean(axis=0)
            dist.append(np.linalg.norm(P[j, V[j]] - c[j], axis=1))
    if planar:
        c[:, 2] = 0.0
    d = np.concatenate(dist) if dist else np.ones(1)
    mean = float(d.mean()) if d.size else 1.0
    s = (np.sqrt(2.0) if planar else np.sqrt(3.0)) / mean if mean > 0 else 1.0
    return s * (P - c[:, None, :]), s, c


def denormalise_poses(R: NDArray[np.float64], tn: NDArray[np.float64], s: float, c: NDArray[np.float64]) -> Pose:
    """``t_j = tn_j / s - R_j c_j + c_0`` (note section 2.3)."""
    t = tn / s - np.einsum("jab,jb->ja", R, c) + c[0]
    return Pose(R, t, check=False)


# null space -------------------------------------------------------------------------------

def null_space(M: NDArray[np.float64], opts: LinearOptions) -> tuple[NDArray[np.float64], NDArray[np.float64], int, float]:
    """Smallest right singular vector(s) of M and the gap diagnostics.

    Returns:
        Vt: (K,K) right singular vectors (rows), descending singular values.
        s: (K,) singular values, padded with zeros when M has fewer rows than columns.
        nullity: estimated null-space dimension.
        gap: s_N / s_{N-1}.
    """
    K = M.shape[1]
    if M.shape[0] > 4 * K:  # many pixels: SVD of the K x K triangular factor (stable, unlike M^T M)
        M = np.linalg.qr(M, mode="r")
    _, s, Vt = np.linalg.svd(M, full_matrices=True)
    s = np.concatenate([s, np.zeros(K - s.size)])
    gap = float(s[-1] / s[-2]) if s[-2] > 0 else 1.0
    tol = max(opts.nullity_factor * s[-1], 1e-10 * s[0])
    nullity = int(np.sum(s <= tol)) if s[0] > 0 else K
    return Vt, s, max(nullity, 1), gap


def design_null_space(design: Callable[..., NDArray[np.float64]], arrays: Sequence[NDArray[np.float64]],
                      opts: LinearOptions, block: int = 2048) -> tuple[NDArray[np.float64], NDArray[np.float64], int, float]:
    """:func:`null_space` of the design matrix ``design(*arrays)`` (rows per pixel), built and
    triangularised block by block: the R factor of the stacked rows is updated with
    ``qr([R; rows of the next block])``. Memory stays O(block) instead of the full matrix
    (300,000 x 69 for 100,000 pixels) and it ran 4x faster than one QR of that matrix
    (measured, single-threaded); the singular values agree to 1e-13 relative."""
    n = arrays[0].shape[0]
    R = None
    for i in range(0, max(n, 1), block):
        B = design(*(a[i : i + block] for a in arrays))
        if R is not None:
            B = np.vstack([R, B])
        R = np.linalg.qr(B, mode="r") if B.shape[0] > B.shape[1] else B
    return null_space(R, opts)


def is_degenerate(s: NDArray[np.float64], gap: float, opts: LinearOptions) -> bool:
    """The null space is not 1-D: the gap test ``s_N / s_{N-1} > gap_threshold`` (note section
    7), or a second singular value that is numerically zero (``s_{N-1} <= 1e-10 s_1``, which
    the ratio of two rounding errors would not show). The nullity estimate is a report only:
    with noise, ``s_{N-1}`` can come within its factor of ``s_N`` in well-posed problems."""
    return bool(gap > opts.gap_threshold or s[-2] <= 1e-10 * s[0])


# rays -------------------------------------------------------------------------------------

def rays_unchecked(origins: NDArray[np.float64], directions: NDArray[np.float64]) -> Rays:
    """Rays whose invalid rows hold NaN (the NaN + valid-mask convention); rows are unit."""
    out = Rays.__new__(Rays)
    out.origins = np.ascontiguousarray(origins, dtype=np.float64)
    out.directions = np.ascontiguousarray(directions, dtype=np.float64)
    return out


def fit_lines(X: NDArray[np.float64], V: NDArray[np.bool_], min_points: int = 2) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Orthogonal-regression line through each pixel's points (note section 2.6).

    Args:
        X: (n,N,3) points in the reference frame; V: (n,N) which are observed.

    Returns:
        origins (N,3) (the point of the line closest to the origin), directions (N,3) unit,
        valid (N,) -- pixels with fewer than ``min_points`` points get NaN.
    """
    cnt = V.sum(axis=0)
    ok = cnt >= min_points
    w = V[..., None].astype(float)
    Xz = np.where(V[..., None], X, 0.0)
    mean = Xz.sum(axis=0) / np.maximum(cnt, 1)[:, None]
    D = Xz - mean[None]
    D = np.where(V[..., None], D, 0.0)
    S = np.einsum("jna,jnb->nab", D * w, D)
    _, vec = np.linalg.eigh(S)
    d = vec[:, :, -1]
    o = mean - np.einsum("na,na->n", mean, d)[:, None] * d
    o[~ok] = np.nan
    d[~ok] = np.nan
    return o, d, ok


def index_groups(index: NDArray[np.int64]):
    """``(k, rows)`` for each distinct value k of ``index`` (M,), ascending, with the rows
    where it occurs (ascending): for sorted indices (observations usually come sorted by
    image) ``rows`` is a slice (no gather), otherwise an index array from a stable argsort;
    no per-value mask of all M rows."""
    ordered = bool(np.all(index[1:] >= index[:-1]))
    order = None if ordered else np.argsort(index, kind="stable")
    ks = index if ordered else index[order]
    cuts = np.flatnonzero(ks[1:] != ks[:-1]) + 1
    for a, b in zip(np.r_[0, cuts].tolist(), np.r_[cuts, ks.size].tolist()):
        if b > a:
            yield int(ks[a]), (slice(a, b) if ordered else order[a:b])


def top_eigen(S: NDArray[np.float64], threads: int = 1) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The largest eigenvalue (n,) and a unit eigenvector (n,3) of it of each symmetric 3x3
    matrix of S (n,3,3), read from its lower triangle as :func:`numpy.linalg.eigh` reads it;
    the batched C++ kernel (``raycam/sym3_eigen.h``, 10-20x eigh's per-matrix LAPACK calls).
    The eigenvector's sign is arbitrary (as eigh's): callers orient it. NaN for a matrix with
    a non-finite entry."""
    S = np.ascontiguousarray(S, dtype=np.float64)
    w, v = np.empty(S.shape[0]), np.empty((S.shape[0], 3))
    _core.sym3_top_eigen(S, w, v, threads)
    return w, v


def fit_central(X: NDArray[np.float64], V: NDArray[np.bool_], O: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Line through O and each pixel's points (note section 3.2 step 5), oriented so the points
    lie in front (positive lambda)."""
    ok = V.any(axis=0)
    Y = np.where(V[..., None], X - O, 0.0)
    S = np.einsum("jna,jnb->nab", Y, Y)
    d = top_eigen(S)[1]
    sgn = np.sign(np.einsum("jna,na->n", Y, d))
    sgn[sgn == 0] = 1.0
    d = d * sgn[:, None]
    o = np.broadcast_to(O, d.shape).copy()
    o[~ok] = np.nan
    d[~ok] = np.nan
    return o, d, ok


def point_ray_residuals(X: NDArray[np.float64], V: NDArray[np.bool_], o: NDArray[np.float64], d: NDArray[np.float64], ok: NDArray[np.bool_]) -> tuple[NDArray[np.float64], float]:
    """(n,N) distances of the observed points to their rays (NaN elsewhere) and their RMS
    (computed at the observed points only: the same numbers as over the whole (n,N) array)."""
    j, i = np.nonzero(V & ok[None])
    r = np.full(V.shape, np.nan)
    ri = np.linalg.norm(np.cross(X[j, i] - o[i], d[i]), axis=1)
    r[j, i] = ri
    fin = ri[np.isfinite(ri)]
    return r, float(np.sqrt(np.mean(fin**2))) if fin.size else float("nan")


def to_reference(P: NDArray[np.float64], poses: Pose) -> NDArray[np.float64]:
    """(n,N,3) object points mapped to the reference frame by ``ref_from_object``."""
    return np.einsum("jab,jnb->jna", poses.R, P) + poses.t[:, None, :]


def planarity(P: NDArray[np.float64], V: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Per image: smallest / largest singular value of the centred valid object points."""
    out = np.zeros(P.shape[0])
    for j in range(P.shape[0]):
        Y = P[j, V[j]]
        if Y.shape[0] >= 3:
            s = np.linalg.svd(Y - Y.mean(axis=0), compute_uv=False)
            out[j] = s[-1] / s[0] if s[0] > 0 else 0.0
    return out


def no_motion(P: NDArray[np.float64], V: NDArray[np.bool_]) -> int | None:
    """Index of the first image whose object points coincide with image 0's (D13), else None."""
    scale = float(np.nanmax(np.abs(P))) if np.isfinite(P).any() else 1.0
    for j in range(1, P.shape[0]):
        both = V[0] & V[j]
        if both.sum() >= 2 and np.abs(P[j, both] - P[0, both]).max() <= 1e-12 * max(scale, 1.0):
            return j
    return None


def failed(method: str, status: str, diagnosis: str, N: int, s: NDArray[np.float64], nullity: int, gap: float,
           pixel_ids: NDArray[np.int64], warnings: tuple[str, ...] = ()) -> LinearCalibration:
    """A result without a model."""
    return LinearCalibration(method, status, diagnosis, warnings, None, None, np.zeros(N, dtype=bool), None, None,
                             s, nullity, gap, None, float("nan"), pixel_ids)

