"""The basic linear calibration methods (seed section 3.1; derivations in
``shared/design/calibration_math.md``, the "note").

Four variants, each a homogeneous linear system ``M x = 0`` solved by SVD:

=====================  ======  =============================================  ==============
variant                images  unknowns                                       min. pixels
=====================  ======  =============================================  ==============
non-central, 3D        3       69 ("full": minors mu1, mu2, mu3; note 2.3)    23
central, 3D            2       24 ("full": minors nu1, nu2, nu3; note 3.1)    8
non-central, planar    3       23 (system S1; note 4.1)                       11
central, planar        >= 3    9 per pair (0, j) (homography) + IAC (4.2)     4 per pair
=====================  ======  =============================================  ==============

Frames and gauge: the reference frame is the object frame of image 0. Every method returns
``ref_from_object`` (a batch of poses, ``X_ref = R_j Q_j + t_j``, image 0 the identity) and
the rays in the reference frame. Object coordinates are metric, so everything is metric.

Degeneracies (note section 7) are reported as a result with ``status != "OK"`` (never as an
exception, never as a confident wrong answer); bad input (shapes, NaN at valid entries, the
wrong number of images) raises ValueError or TypeError naming the argument.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_index_array
from ..geometry import Pose
from ..geometry import project_to_so3 as so3
from ._common import (
    LinearCalibration,
    LinearOptions,
    as_observations,
    denormalise_poses,
    design_null_space,
    failed,
    is_degenerate,
    fit_central,
    fit_lines,
    no_motion,
    normalise,
    null_space,
    planarity,
    point_ray_residuals,
    rays_unchecked,
    to_reference,
)

__all__ = [
    "calibrate_linear",
    "calibrate_linear_dense",
    "calibrate_noncentral_3d",
    "calibrate_central_3d",
    "calibrate_noncentral_planar",
    "calibrate_central_planar",
    "noncentral_3d_design",
    "central_3d_design",
    "noncentral_planar_design",
]

# --------------------------------------------------------------------------------------------
# design matrices (in normalised coordinates). Kept public for tests and the axial method.


def noncentral_3d_design(Q: NDArray[np.float64], Q1: NDArray[np.float64], Q2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows mu1, mu2, mu3 (note 2.3) for K pixels: (3K, 69).

    Unknowns ``x = [a1; a2; a3; b12; b13; b23]`` (widths 7,7,7,16,16,16) with
    ``a_m = (R'_m, -R''_m, t'_m - t''_m)`` and ``b_mn = vec_row(F_mn)``,
    ``(F_mn)_jk = T'_mj T''_nk - T'_nj T''_mk``. Q, Q1, Q2: (K,3) object points of images 0, 1, 2.
    """
    K = Q.shape[0]
    one = np.ones((K, 1))
    alpha = np.hstack([Q1, Q2, one])
    beta = np.einsum("ka,kb->kab", np.hstack([Q1, one]), np.hstack([Q2, one])).reshape(K, 16)
    M = np.zeros((K, 3, 69))
    x, y, z = Q[:, :1], Q[:, 1:2], Q[:, 2:3]
    # mu1 = Q2 a3.alpha - Q3 a2.alpha + b23.beta
    M[:, 0, 7:14], M[:, 0, 14:21], M[:, 0, 53:69] = -z * alpha, y * alpha, beta
    # mu2 = Q1 a3.alpha - Q3 a1.alpha + b13.beta
    M[:, 1, 0:7], M[:, 1, 14:21], M[:, 1, 37:53] = -z * alpha, x * alpha, beta
    # mu3 = Q1 a2.alpha - Q2 a1.alpha + b12.beta
    M[:, 2, 0:7], M[:, 2, 7:14], M[:, 2, 21:37] = -y * alpha, x * alpha, beta
    return M.reshape(3 * K, 69)


def central_3d_design(Q: NDArray[np.float64], Q1: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows nu1, nu2, nu3 (note 3.1) for K pixels: (3K, 24).

    Unknowns ``x = [d1; d2; d3; c12; c13; c23]`` (4 each) with ``d_m = (R'_m, t'_m - O_m)`` and
    ``c_mn = (O_m R'_n - O_n R'_m, O_m t'_n - O_n t'_m)``.
    """
    K = Q.shape[0]
    q = np.hstack([Q1, np.ones((K, 1))])
    x, y, z = Q[:, :1], Q[:, 1:2], Q[:, 2:3]
    M = np.zeros((K, 3, 24))
    M[:, 0, 4:8], M[:, 0, 8:12], M[:, 0, 20:24] = z * q, -y * q, q
    M[:, 1, 0:4], M[:, 1, 8:12], M[:, 1, 16:20] = z * q, -x * q, q
    M[:, 2, 0:4], M[:, 2, 4:8], M[:, 2, 12:16] = y * q, -x * q, q
    return M.reshape(3 * K, 24)


def noncentral_planar_design(Q: NDArray[np.float64], Q1: NDArray[np.float64], Q2: NDArray[np.float64]) -> NDArray[np.float64]:
    """System S1 (note 4.1) for K pixels on planar grids: (2K, 23).

    Unknowns ``x1 = [a3; b13; b23]`` (5, 9, 9): ``a3 = (R'_31, R'_32, -R''_31, -R''_32,
    t'_3 - t''_3)`` and ``b_m3 = F_m3`` restricted to the indices {1,2,4}.
    """
    K = Q.shape[0]
    one = np.ones((K, 1))
    alpha = np.hstack([Q1[:, :2], Q2[:, :2], one])
    beta = np.einsum("ka,kb->kab", np.hstack([Q1[:, :2], one]), np.hstack([Q2[:, :2], one])).reshape(K, 9)
    M = np.zeros((K, 2, 23))
    M[:, 0, 0:5], M[:, 0, 14:23] = Q[:, 1:2] * alpha, beta
    M[:, 1, 0:5], M[:, 1, 5:14] = Q[:, 0:1] * alpha, beta
    return M.reshape(2 * K, 23)


# --------------------------------------------------------------------------------------------
# helpers


def _ids(func: str, N: int, pixel_ids: ArrayLike | None) -> NDArray[np.int64]:
    if pixel_ids is None:
        return np.arange(N, dtype=np.int64)
    ids = as_index_array(func, "pixel_ids", pixel_ids)
    if ids.shape[0] != N:
        raise ValueError(f"{func}: pixel_ids must have {N} entries (one per row of object_points), got {ids.shape[0]}")
    return ids


def _gap_warnings(s: NDArray[np.float64], opts: LinearOptions) -> tuple[str, ...]:
    return ("NEAR_DEGENERATE",) if s[-2] < opts.near_degenerate * s[0] else ()


def _finish(method: str, P: NDArray[np.float64], V: NDArray[np.bool_], poses: Pose, center: NDArray[np.float64] | None,
            s: NDArray[np.float64], nullity: int, gap: float, ids: NDArray[np.int64], opts: LinearOptions,
            warnings: tuple[str, ...], diagnosis: str, mirror: Pose | None = None, min_points: int = 2) -> LinearCalibration:
    """Rays from the recovered points, residuals and the model-mismatch check."""
    X = to_reference(np.where(V[..., None], P, 0.0), poses)
    if center is None:
        o, d, ok = fit_lines(X, V, min_points)
    else:
        o, d, ok = fit_central(X, V, center)
    res, rms = point_ray_residuals(X, V, o, d, ok)
    status = "OK"
    if opts.max_rms_residual is not None and rms > opts.max_rms_residual:
        status = "MODEL_MISMATCH"
        diagnosis = (f"RMS ray-point distance {rms:.3g} exceeds max_rms_residual = {opts.max_rms_residual:.3g}: "
                     "the camera does not fit this model (e.g. a non-central camera given to a central method)")
    return LinearCalibration(method, status, diagnosis, warnings, poses, rays_unchecked(o, d), ok, center, None,
                             s, nullity, gap, res, rms, ids, mirror)


#: Slices of the R' and R'' blocks (rows m = 1..3) in the 69-unknown vector (note 2.3).
R1_BLOCKS = (slice(0, 3), slice(7, 10), slice(14, 17))
R2_BLOCKS = (slice(3, 6), slice(10, 13), slice(17, 20))


BLOCKS_VANISH = 1e-6  # sigma_1 of the 9 x k block matrix of unit null vectors below which R is not read


def structural_nullity(s: NDArray[np.float64], max_k: int = 11) -> int:
    """The k (1..max_k) after which the ascending singular values jump the most: the null
    space dimension the data structure implies (1 NC, 4 axial, 11 central for NC-3D)."""
    asc = s[::-1]
    ratios = asc[1 : max_k + 1] / np.maximum(asc[:max_k], 1e-300)
    return int(np.argmax(ratios)) + 1


def rotation_from_blocks(null_vectors: NDArray[np.float64], blocks: Sequence[slice]) -> tuple[NDArray[np.float64], float]:
    """The rotation that the 3x3 blocks of k null vectors (k,69) are multiples of.

    Stacks the blocks into a 9 x k matrix; for central or axial rays (note D2/D3) it has rank
    1 and its principal left singular vector is ``lambda R``, made a rotation by the sign of
    its determinant (``det(lambda R) = lambda^3``) and ``project_to_so3``.

    Returns:
        (R, ratio) with ratio = sigma_2 / sigma_1 of the block matrix (0 for k = 1), and 1
        (not rank 1) when its sigma_1 is below :data:`BLOCKS_VANISH`: the null vectors'
        blocks all vanish and R is not determined.
    """
    A = np.stack([np.concatenate([v[b] for b in blocks]) for v in null_vectors], axis=1)  # (9,k)
    U, sv, _ = np.linalg.svd(A, full_matrices=False)
    M = U[:, 0].reshape(3, 3)
    det = np.linalg.det(M)
    M = M * np.sign(det) if det != 0 else M
    if not sv[0] > BLOCKS_VANISH:
        return so3(M), 1.0  # every null vector has (numerically) zero blocks: nothing to read R from
    ratio = float(sv[1] / sv[0]) if sv.size > 1 else 0.0
    return so3(M), ratio


def null_dimension(s: NDArray[np.float64], max_k: int = 11) -> int:
    """The null space dimension to read the rotation blocks from: :func:`structural_nullity`,
    or more when more singular values are numerically zero (``<= 1e-10 s_1``; e.g. 14 for
    central rays on a two-plane object). Taking fewer would read the blocks from an arbitrary
    part of the null space, which can hold vectors whose blocks vanish (issue 12)."""
    return max(structural_nullity(s, max_k), int(np.sum(s <= 1e-10 * s[0])))


def _axial_or_object(P, V, Pn, common, scale, c, Vt, s, nullity, gap, ids, opts) -> LinearCalibration:
    """A degenerate NC-3D system whose rotation blocks survive (rank 1): axial rays (D3), an
    x-slit, or a degenerate object (D6, e.g. two planes). Tell them apart by solving with the
    known rotations (raycam.calib.axial) and counting the lines that meet all the rays
    recovered then (1 axial, 2 x-slit, 0 a non-central camera: the object is to blame)."""
    from .axial import meeting_lines_dimension, solve_known_rotations  # axial builds on this module

    N = P.shape[1]
    head = f"null space of dimension {nullity} (gap {gap:.2g}) with rotation blocks of rank 1"
    sol = solve_known_rotations(Pn[0, common], Pn[1, common], Pn[2, common], Vt, s, opts)
    if not sol.error:
        poses = denormalise_poses(np.stack([np.eye(3), sol.R1, sol.R2]), np.stack([np.zeros(3), sol.t1, sol.t2]), scale, c)
        o, d, ok = fit_lines(to_reference(np.where(V[..., None], P, 0.0), poses), V)
        k = meeting_lines_dimension(o, d, ok, gap_threshold=opts.gap_threshold)
        if k == 1:
            return failed("noncentral_3d", "CAMERA_AXIAL", f"{head}, and the rays meet one line: the camera is axial "
                          "(D3); use calibrate_axial_3d", N, s, nullity, gap, ids)
        if k == 2:
            return failed("noncentral_3d", "CAMERA_XSLIT", f"{head}, and the rays meet two lines: the camera is an x-slit "
                          "(or pushbroom); use calibrate_axial_3d", N, s, nullity, gap, ids)
        if k == 3:
            return failed("noncentral_3d", "CAMERA_CENTRAL", f"{head}, and the rays meet in a point: the camera is "
                          "central (D2); use calibrate_central_3d", N, s, nullity, gap, ids)
    return failed("noncentral_3d", "RANK_DEFICIENT",
                  f"{head}, but the rays recovered with those rotations are general: the object is degenerate for the "
                  "69-unknown tensor (e.g. two planes, D6); calibrate_axial_3d (rotations from the null space) may "
                  "still solve it, or use >= 3 non-parallel faces seen in every image", N, s, nullity, gap, ids)


def _checks(P: NDArray[np.float64], V: NDArray[np.bool_], opts: LinearOptions, planar: bool) -> tuple[str, str] | None:
    """Data-level degeneracies found before any SVD: D13 (no motion), D5 (3D methods only)."""
    j = no_motion(P, V)
    if j is not None:
        return "NO_MOTION", f"image {j} shows the object at the same place as image 0: no constraint (D13)"
    if planar:
        return None
    pl = planarity(P, V)
    if (pl < opts.planarity_threshold).any():
        j = int(np.argmax(pl < opts.planarity_threshold))
        return ("OBJECT_PLANAR_IN_IMAGE",
                f"the object points seen in image {j} are (nearly) coplanar (singular-value ratio {pl[j]:.2g}); "
                "use the planar method (D5)")
    return None


class _Input(NamedTuple):
    opts: LinearOptions
    P: NDArray[np.float64]  # (n,N,3) object points, NaN where not valid
    V: NDArray[np.bool_]  # (n,N)
    ids: NDArray[np.int64]
    common: NDArray[np.bool_]  # (N,) seen in every image
    fail: LinearCalibration | None  # set when the input is degenerate before any SVD


def _setup(func: str, meth: str, object_points: Sequence[ArrayLike], valid: ArrayLike | None, pixel_ids: ArrayLike | None,
           options: LinearOptions | None, *, n_images: int, min_pixels: int, planar: bool) -> _Input:
    """Validation and the pre-SVD degeneracy checks shared by the fixed-image-count methods."""
    opts = options or LinearOptions()
    P, V = as_observations(func, object_points, valid, n_images=n_images, min_images=n_images, planar=planar)
    N = P.shape[1]
    ids = _ids(func, N, pixel_ids)
    common = V.all(axis=0)
    K = int(common.sum())
    fail = None
    if K < min_pixels:
        fail = failed(meth, "TOO_FEW_POINTS", f"{K} pixels are seen in all {n_images} images; at least {min_pixels} are "
                      "needed (D1)", N, np.zeros(0), 0, float("nan"), ids)
    else:
        chk = _checks(P, V, opts, planar)
        if chk:
            fail = failed(meth, chk[0], chk[1], N, np.zeros(0), 0, float("nan"), ids)
    return _Input(opts, P, V, ids, common, fail)


# --------------------------------------------------------------------------------------------
# non-central, 3D object, 3 images


def calibrate_noncentral_3d(object_points: Sequence[ArrayLike], valid: ArrayLike | None = None, *,
                            pixel_ids: ArrayLike | None = None, options: LinearOptions | None = None) -> LinearCalibration:
    """Non-central camera from 3 images of a 3D object (note section 2, full 69-unknown variant).

    Args:
        object_points: 3 arrays (N,3), the object point (object frame of that image) seen by
            pixel i in row i.
        valid: (3,N) bool, which observations exist (default: all; then NaN raises).
        pixel_ids: (N,) ids reported back in the result (default ``arange(N)``).
        options: thresholds of the degeneracy tests.

    Returns:
        LinearCalibration with ``method="noncentral_3d"``. Pixels seen in all 3 images build
        the system; every pixel with >= 2 observations gets a ray (orthogonal regression).
        Statuses: OK, TOO_FEW_POINTS (< 23 pixels), NO_MOTION, OBJECT_PLANAR_IN_IMAGE,
        CAMERA_CENTRAL (nullity >= 8, or the rays recovered with the surviving rotations meet
        in a point), CAMERA_AXIAL (they meet one line: use
        :func:`raycam.calib.calibrate_axial_3d`), CAMERA_XSLIT (they meet two lines: idem),
        RANK_DEFICIENT (e.g. a two-plane object, D6), CAMERA_CENTRAL_OR_AXIAL (extraction
        checks failed).

    Raises:
        ValueError: not exactly 3 images, mismatched shapes, NaN at a valid entry.
    """
    opts, P, V, ids, common, fail = _setup("calibrate_noncentral_3d", "noncentral_3d", object_points, valid, pixel_ids,
                                           options, n_images=3, min_pixels=23, planar=False)
    if fail:
        return fail
    N, K = P.shape[1], int(common.sum())
    Pn, scale, c = normalise(P, V, planar=False)
    Vt, s, nullity, gap = design_null_space(noncentral_3d_design, (Pn[0, common], Pn[1, common], Pn[2, common]), opts)
    if is_degenerate(s, gap, opts):
        k = max(null_dimension(s), 2)
        if max(rotation_from_blocks(Vt[-k:], R1_BLOCKS)[1], rotation_from_blocks(Vt[-k:], R2_BLOCKS)[1]) < 0.1:
            if k >= 8:
                return failed("noncentral_3d", "CAMERA_CENTRAL",
                              f"null space of dimension {nullity} (gap {gap:.2g}) with rotation blocks of rank 1: the rays "
                              "are central (D2); use calibrate_central_3d", N, s, nullity, gap, ids)
            return _axial_or_object(P, V, Pn, common, scale, c, Vt, s, nullity, gap, ids, opts)
        return failed("noncentral_3d", "RANK_DEFICIENT",
                      f"null space of dimension {nullity} (gap {gap:.2g}): the object/motion does not constrain the "
                      "problem, e.g. a two-plane object (D6); use >= 3 non-parallel faces seen in every image",
                      N, s, nullity, gap, ids)
    x = Vt[-1]
    a = x[:21].reshape(3, 7)
    Rt1, Rt2 = a[:, 0:3], -a[:, 3:6]
    lam = np.sqrt((np.sum(Rt1**2) + np.sum(Rt2**2)) / 6.0)
    d1, d2 = np.linalg.det(Rt1), np.linalg.det(Rt2)
    n1, n2 = np.linalg.norm(Rt1), np.linalg.norm(Rt2)
    if np.sign(d1) != np.sign(d2) or not 0.5 < n1 / n2 < 2.0:
        return failed("noncentral_3d", "CAMERA_CENTRAL_OR_AXIAL",
                      f"extraction checks failed (det signs {np.sign(d1):+.0f}/{np.sign(d2):+.0f}, block norm ratio "
                      f"{n1 / n2:.3g}): the rays are (nearly) central or axial (D2/D3)", N, s, nullity, gap, ids)
    x = x / (lam * np.sign(d1))
    a = x[:21].reshape(3, 7)
    R1, R2 = so3(a[:, 0:3]), so3(-a[:, 3:6])
    F = {(0, 1): x[21:37].reshape(4, 4), (0, 2): x[37:53].reshape(4, 4), (1, 2): x[53:69].reshape(4, 4)}
    A, b = [], []
    for m in range(3):  # t'_m - t''_m = a_m(7)
        row = np.zeros(6)
        row[m], row[3 + m] = 1.0, -1.0
        A.append(row), b.append(a[m, 6])
    for (m, n), Fm in F.items():
        for j in range(3):  # F(j,4) = R'_mj t''_n - R'_nj t''_m
            row = np.zeros(6)
            row[3 + n] += R1[m, j]
            row[3 + m] -= R1[n, j]
            A.append(row), b.append(Fm[j, 3])
        for k in range(3):  # F(4,k) = R''_nk t'_m - R''_mk t'_n
            row = np.zeros(6)
            row[m] += R2[n, k]
            row[n] -= R2[m, k]
            A.append(row), b.append(Fm[3, k])
    tau = np.linalg.lstsq(np.array(A), np.array(b), rcond=None)[0]
    R = np.stack([np.eye(3), R1, R2])
    tn = np.stack([np.zeros(3), tau[:3], tau[3:]])
    poses = denormalise_poses(R, tn, scale, c)
    return _finish("noncentral_3d", P, V, poses, None, s, nullity, gap, ids, opts, _gap_warnings(s, opts),
                   f"well posed: null space of dimension 1 (gap {gap:.2g}) from {K} pixels")


# --------------------------------------------------------------------------------------------
# central, 3D object, 2 images


def calibrate_central_3d(object_points: Sequence[ArrayLike], valid: ArrayLike | None = None, *,
                         pixel_ids: ArrayLike | None = None, options: LinearOptions | None = None) -> LinearCalibration:
    """Central camera from 2 images of a 3D object (note section 3, full 24-unknown variant).

    Args:
        object_points: 2 arrays (N,3) in the object frames of images 0 and 1.
        valid: (2,N) bool or None. pixel_ids, options: as :func:`calibrate_noncentral_3d`.

    Returns:
        LinearCalibration with ``method="central_3d"`` and ``center`` (optical centre O in the
        reference frame). Pixels seen in both images build the system; every pixel with an
        observation gets a ray through O. Statuses: OK, TOO_FEW_POINTS (< 8 pixels),
        NO_MOTION, OBJECT_PLANAR_IN_IMAGE, RANK_DEFICIENT, MODEL_MISMATCH (only when
        ``options.max_rms_residual`` is set: the central model does not fit, D14).
    """
    opts, P, V, ids, common, fail = _setup("calibrate_central_3d", "central_3d", object_points, valid, pixel_ids,
                                           options, n_images=2, min_pixels=8, planar=False)
    if fail:
        return fail
    N, K = P.shape[1], int(common.sum())
    Pn, scale, c = normalise(P, V, planar=False)
    Vt, s, nullity, gap = design_null_space(central_3d_design, (Pn[0, common], Pn[1, common]), opts)
    if is_degenerate(s, gap, opts):
        return failed("central_3d", "RANK_DEFICIENT", f"null space of dimension {nullity} (gap {gap:.2g})",
                      N, s, nullity, gap, ids)
    x = Vt[-1]
    d = x[:12].reshape(3, 4)
    Rt = d[:, :3]
    det = np.linalg.det(Rt)
    if det == 0:
        return failed("central_3d", "RANK_DEFICIENT", "the rotation block is singular", N, s, nullity, gap, ids)
    x = x / (np.linalg.norm(Rt) / np.sqrt(3.0) * np.sign(det))
    d = x[:12].reshape(3, 4)
    R1 = so3(d[:, :3])
    delta = d[:, 3]
    A, b = [], []
    for (m, n), cv in {(0, 1): x[12:16], (0, 2): x[16:20], (1, 2): x[20:24]}.items():
        for j in range(3):  # c_mn(j) = O_m R'_nj - O_n R'_mj
            row = np.zeros(3)
            row[m], row[n] = R1[n, j], -R1[m, j]
            A.append(row), b.append(cv[j])
        row = np.zeros(3)  # c_mn(4) = O_m delta_n - O_n delta_m
        row[m], row[n] = delta[n], -delta[m]
        A.append(row), b.append(cv[3])
    On = np.linalg.lstsq(np.array(A), np.array(b), rcond=None)[0]
    R = np.stack([np.eye(3), R1])
    tn = np.stack([np.zeros(3), On + delta])
    poses = denormalise_poses(R, tn, scale, c)
    O = On / scale + c[0]
    return _finish("central_3d", P, V, poses, O, s, nullity, gap, ids, opts, _gap_warnings(s, opts),
                   f"well posed: null space of dimension 1 (gap {gap:.2g}) from {K} pixels")


# --------------------------------------------------------------------------------------------
# planar grids: side convention and mirror


_FLIP = np.diag([1.0, 1.0, -1.0])


def _mirror(poses: Pose) -> Pose:
    """The mirror solution (reflection in the plane of grid 0, note 4.1):
    ``R_j -> F R_j F``, ``t_j -> F t_j`` with ``F = diag(1,1,-1)``."""
    return Pose(_FLIP @ poses.R @ _FLIP, poses.t @ _FLIP, check=False)


def _viewpoint(o: NDArray[np.float64], d: NDArray[np.float64], ok: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Point closest (least squares) to all valid rays (note 4.1 step 7)."""
    dd = d[ok]
    Pm = np.eye(3)[None] - dd[:, :, None] * dd[:, None, :]
    return np.linalg.lstsq(Pm.sum(0), np.einsum("nab,nb->a", Pm, o[ok]), rcond=None)[0]


def _side_ok(c: NDArray[np.float64], poses: Pose) -> bool:
    """The viewpoint lies on the -z (printed) side of every grid."""
    return bool(np.all(np.einsum("ja,ja->j", c[None] - poses.t, poses.R[:, :, 2]) < 0))


# --------------------------------------------------------------------------------------------
# non-central, planar grids, 3 images


def calibrate_noncentral_planar(object_points: Sequence[ArrayLike], valid: ArrayLike | None = None, *,
                                pixel_ids: ArrayLike | None = None, options: LinearOptions | None = None) -> LinearCalibration:
    """Non-central camera from 3 images of a planar grid (note section 4.1, system S1).

    The grid's frame has the target on z = 0 and the camera on its -z side (the side
    convention that resolves the mirror ambiguity). This problem is about 10x more
    sensitive to noise than the 3D one: use it as an initialisation for bundle adjustment.

    Args:
        object_points: 3 arrays (N,2) or (N,3) with z = 0, in each grid's frame.
        valid, pixel_ids, options: as :func:`calibrate_noncentral_3d`.

    Returns:
        LinearCalibration with ``method="noncentral_planar"`` and the rejected mirror solution
        in ``mirror_ref_from_object``. Statuses: OK, TOO_FEW_POINTS (< 11 pixels), NO_MOTION,
        CAMERA_CENTRAL (nullity 8), CAMERA_AXIAL (nullity 3; use the central model then
        refine, or a 3D object with :func:`raycam.calib.calibrate_axial_3d`), RANK_DEFICIENT
        (other nullities, e.g. x-slit or pushbroom rays),
        GRID_PARALLEL_TO_REFERENCE (D7), GRIDS_PARALLEL (D8), INVALID_METRIC_UPGRADE (D10).
        Warning ``AMBIGUOUS_SIDE`` when the viewpoint is not on the -z side of every grid.
    """
    meth = "noncentral_planar"
    sys1 = s1_system("calibrate_noncentral_planar", meth, object_points, valid, pixel_ids, options)
    if isinstance(sys1, LinearCalibration):
        return sys1
    (opts, P, V, ids, common, _), Pn, scale, c, Vt, s, nullity, gap = sys1
    N, K = P.shape[1], int(common.sum())
    if is_degenerate(s, gap, opts):
        k = structural_nullity(s, 10)
        if k == 8:
            return failed(meth, "CAMERA_CENTRAL", f"null space of dimension 8 (gap {gap:.2g}): the rays are central "
                          "(D2); use calibrate_central_planar", N, s, nullity, gap, ids)
        if k == 3:
            return failed(meth, "CAMERA_AXIAL", f"null space of dimension 3 (gap {gap:.2g}): the rays are axial (D3); "
                          "initialise with the central model and refine, or use a 3D object and calibrate_axial_3d",
                          N, s, nullity, gap, ids)
        return failed(meth, "RANK_DEFICIENT", f"null space of dimension {k} (gap {gap:.2g}): not the signature of central "
                      "(8) or axial (3) rays; x-slit and pushbroom ray sets give 5 and 7, degenerate grid poses others",
                      N, s, nullity, gap, ids)
    return _extract_planar(meth, Vt[-1], P, V, scale, c, s, nullity, gap, ids, opts,
                           f"well posed: null space of dimension 1 (gap {gap:.2g}) from {K} pixels")


def s1_system(func: str, meth: str, object_points: Sequence[ArrayLike], valid: ArrayLike | None,
              pixel_ids: ArrayLike | None, options: LinearOptions | None):
    """Set-up, normalisation and SVD of system S1 for the two planar 3-image methods; a failed
    LinearCalibration when the input is degenerate before any SVD."""
    inp = _setup(func, meth, object_points, valid, pixel_ids, options, n_images=3, min_pixels=11, planar=True)
    if inp.fail:
        return inp.fail
    Pn, scale, c = normalise(inp.P, inp.V, planar=True)
    cm = inp.common
    Vt, s, nullity, gap = design_null_space(noncentral_planar_design, (Pn[0, cm], Pn[1, cm], Pn[2, cm]), inp.opts)
    return inp, Pn, scale, c, Vt, s, nullity, gap


def shift_matrix(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """G (4,4) with ``vec(B_m[:2,:2]) = G y_m`` for ``y_m = (R'_m1, R'_m2, R''_m1, R''_m2)``
    (note 4.1 step 2: ``(B_m)_jk = R'_mj v_k - u_j R''_mk``). Rank 3, null vector (u, v)."""
    G = np.zeros((4, 4))
    for jj in range(2):
        for kk in range(2):
            G[2 * jj + kk, jj] = v[kk]
            G[2 * jj + kk, 2 + kk] = -u[jj]
    return G


def _extract_planar(meth: str, x: NDArray[np.float64], P: NDArray[np.float64], V: NDArray[np.bool_], scale: float,
                    c: NDArray[np.float64], s: NDArray[np.float64], nullity: int, gap: float, ids: NDArray[np.int64],
                    opts: LinearOptions, diagnosis: str) -> LinearCalibration:
    """Note 4.1 steps 1-7 from the S1 vector x (23,) in normalised coordinates."""
    N = P.shape[1]
    u, v, w = x[0:2], -x[2:4], x[4]
    B = [x[5:14].reshape(3, 3), x[14:23].reshape(3, 3)]
    bnorm = max(np.linalg.norm(B[0]), np.linalg.norm(B[1]))
    for name, vec, g in (("u", u, 1), ("v", v, 2)):
        if np.linalg.norm(vec) < opts.parallel_threshold * bnorm:
            return failed(meth, "GRID_PARALLEL_TO_REFERENCE", f"grid {g} is parallel to grid 0 (|{name}| = "
                          f"{np.linalg.norm(vec) / bnorm:.2g} relative): it gives no constraint (D7)", N, s, nullity, gap, ids)
    e = np.concatenate([u, v])
    # rows 1, 2 of R', R'' (first two columns) up to the shift kappa_m e: (B_m)_jk = y_m[j] v_k - u_j y_m[2+k]
    Gp = np.linalg.pinv(shift_matrix(u, v), rcond=1e-10)
    y0 = [Gp @ B[m][:2, :2].reshape(4) for m in range(2)]
    # rigidity of grids 1 and 2: linear in (kappa1, kappa2, D), D = kappa1^2 + kappa2^2 + lambda^-2
    A, rhs = [], []
    for off in (0, 2):
        for p, q in ((0, 0), (1, 1), (0, 1)):
            p_, q_ = p + off, q + off
            A.append([y0[0][p_] * e[q_] + y0[0][q_] * e[p_], y0[1][p_] * e[q_] + y0[1][q_] * e[p_], e[p_] * e[q_]])
            rhs.append((1.0 if p == q else 0.0) - y0[0][p_] * y0[0][q_] - y0[1][p_] * y0[1][q_])
    A = np.array(A)
    sA = np.linalg.svd(A, compute_uv=False)
    if sA[-1] < opts.parallel_threshold * sA[0]:
        return failed(meth, "GRIDS_PARALLEL", f"the rigidity system has rank < 3 (singular-value ratio {sA[-1] / sA[0]:.2g}):"
                      " grids 1 and 2 are parallel (D8)", N, s, nullity, gap, ids)
    k1, k2, D = np.linalg.lstsq(A, np.array(rhs), rcond=None)[0]
    inv_l2 = D - k1**2 - k2**2
    if not inv_l2 > 0:
        return failed(meth, "INVALID_METRIC_UPGRADE", f"lambda^-2 = {inv_l2:.3g} <= 0: noise or a degenerate configuration (D10)",
                      N, s, nullity, gap, ids)
    lam = 1.0 / np.sqrt(inv_l2)
    y = [y0[0] + k1 * e, y0[1] + k2 * e]
    cands = []
    for sg in (1.0, -1.0):
        L = sg * lam
        Rs = []
        for off in (0, 2):
            c1 = np.array([y[0][off], y[1][off], e[off] / L])
            c2 = np.array([y[0][off + 1], y[1][off + 1], e[off + 1] / L])
            Rs.append(so3(np.stack([c1, c2, np.cross(c1, c2)], axis=1)))
        R1, R2 = Rs
        Bl = [Bm / L for Bm in B]
        Am, bm = [[0, 0, 1, 0, 0, -1]], [w / L]
        for m in range(2):
            for jj in range(2):  # (B_m)_j3 = R'_mj t''_3 - R'_3j t''_m
                row = np.zeros(6)
                row[5] += R1[m, jj]
                row[3 + m] -= R1[2, jj]
                Am.append(row), bm.append(Bl[m][jj, 2])
            for kk in range(2):  # (B_m)_3k = R''_3k t'_m - R''_mk t'_3
                row = np.zeros(6)
                row[m] += R2[2, kk]
                row[2] -= R2[m, kk]
                Am.append(row), bm.append(Bl[m][2, kk])
        tau = np.linalg.lstsq(np.array(Am, dtype=float), np.array(bm), rcond=None)[0]
        poses = denormalise_poses(np.stack([np.eye(3), R1, R2]), np.stack([np.zeros(3), tau[:3], tau[3:]]), scale, c)
        X = to_reference(np.where(V[..., None], P, 0.0), poses)
        o, d, ok = fit_lines(X, V)
        cands.append((poses, _viewpoint(o, d, ok)))
    pick = 0 if cands[0][1][2] < cands[1][1][2] else 1
    poses, view = cands[pick]
    warnings = _gap_warnings(s, opts)
    if not _side_ok(view, poses):
        warnings += ("AMBIGUOUS_SIDE",)
    return _finish(meth, P, V, poses, None, s, nullity, gap, ids, opts, warnings,
                   diagnosis + "; mirror solution rejected by the side convention", mirror=cands[1 - pick][0])


# --------------------------------------------------------------------------------------------
# central, planar grids, >= 3 images


def homography_design(q0: NDArray[np.float64], qj: NDArray[np.float64]) -> NDArray[np.float64]:
    """DLT rows of ``q0 ~ H qj`` (nu1, nu2 of note 4.2) for (K,2) points: (2K, 9), unknowns the
    rows of H."""
    K = q0.shape[0]
    qp = np.hstack([qj, np.ones((K, 1))])
    M = np.zeros((K, 2, 9))
    M[:, 0, 3:6], M[:, 0, 6:9] = -qp, q0[:, 1:2] * qp
    M[:, 1, 0:3], M[:, 1, 6:9] = -qp, q0[:, 0:1] * qp
    return M.reshape(2 * K, 9)


def _homography(q0: NDArray[np.float64], qj: NDArray[np.float64], opts: LinearOptions):
    """H (||H||_F = 1) of grid j onto grid 0 and the DLT diagnostics; normalised coordinates."""
    Vt, s, nullity, gap = design_null_space(homography_design, (q0, qj), opts)
    H = Vt[-1].reshape(3, 3)
    return H / np.linalg.norm(H), s, nullity, gap


def _iac_rows(H: NDArray[np.float64]) -> NDArray[np.float64]:
    def g(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
        return np.array([a[0] * b[0] + a[1] * b[1], a[0] * b[2] + a[2] * b[0], a[1] * b[2] + a[2] * b[1], a[2] * b[2]])
    h1, h2 = H[:, 0], H[:, 1]
    return np.stack([g(h1, h2), g(h1, h1) - g(h2, h2)])


def calibrate_central_planar(object_points: Sequence[ArrayLike], valid: ArrayLike | None = None, *,
                             pixel_ids: ArrayLike | None = None, options: LinearOptions | None = None) -> LinearCalibration:
    """Central camera from n >= 3 images of a planar grid (note section 4.2).

    The homography ``q0 ~ H_j qj`` of each pair (grid 0, grid j) is the central tensor; it
    equals ``K [r1 r2 t_j - O]`` with ``K = [[-O3, 0, O1], [0, -O3, O2], [0, 0, 1]]``
    (Zhang's plane-based calibration with focal -O3 and principal point (O1, O2)); the image
    of the absolute conic gives O linearly from >= 2 homographies. ``O3 < 0`` by the side
    convention; each grid's half-ray sign puts its points in front of O.

    Args:
        object_points: n arrays (N,2) or (N,3) with z = 0. A pixel must be seen in grid 0 and
            grid j to constrain ``H_j``; any observed pixel gets a ray through O.
        valid, pixel_ids, options: as :func:`calibrate_noncentral_3d`.

    Returns:
        LinearCalibration with ``method="central_planar"``, ``center`` and
        ``mirror_ref_from_object``; ``singular_values``, ``nullity`` and ``gap_ratio`` are
        those of the IAC system. Statuses: OK, TOO_FEW_POINTS (< 4 pixels shared by grid 0 and
        some grid j), NO_MOTION, RANK_DEFICIENT (a homography not determined),
        GRID_PARALLEL_TO_REFERENCE (D7), GRIDS_PARALLEL (D8/D9), INVALID_METRIC_UPGRADE (D10).
    """
    func = "calibrate_central_planar"
    opts = options or LinearOptions()
    P, V = as_observations(func, object_points, valid, n_images=None, min_images=3, planar=True)
    n, N = P.shape[:2]
    ids = _ids(func, N, pixel_ids)
    meth = "central_planar"
    empty = np.zeros(0)
    for j in range(1, n):
        Kj = int((V[0] & V[j]).sum())
        if Kj < 4:
            return failed(meth, "TOO_FEW_POINTS", f"grid {j} shares {Kj} pixels with grid 0; at least 4 are needed (D1)",
                          N, empty, 0, float("nan"), ids)
    chk = _checks(P, V, opts, planar=True)
    if chk:
        return failed(meth, chk[0], chk[1], N, empty, 0, float("nan"), ids)
    Pn, scale, c = normalise(P, V, planar=True)
    Hs, rows = [], []
    for j in range(1, n):
        both = V[0] & V[j]
        H, sh, nh, gh = _homography(Pn[0, both, :2], Pn[j, both, :2], opts)
        if is_degenerate(sh, gh, opts):
            return failed(meth, "RANK_DEFICIENT", f"the homography of grid {j} is not determined (nullity {nh}, gap {gh:.2g})",
                          N, sh, nh, gh, ids)
        Hs.append(H)
        rows.append(_iac_rows(H))
    norms = np.array([np.linalg.norm(r) for r in rows])  # ||H_j||_F = 1: O(1) unless grid j || grid 0
    flat = np.flatnonzero(norms < opts.parallel_threshold)
    if n - 1 - flat.size < 2:
        return failed(meth, "GRID_PARALLEL_TO_REFERENCE", f"grid(s) {', '.join(str(f + 1) for f in flat)} parallel to "
                      "grid 0 give no constraint on O, fewer than 2 tilted grids remain (D7)", N, empty, 0, float("nan"), ids)
    Vt, s, nullity, gap = null_space(np.concatenate([r for r, nr in zip(rows, norms) if nr >= opts.parallel_threshold]), opts)
    if is_degenerate(s, gap, opts):
        return failed(meth, "GRIDS_PARALLEL", f"the IAC system has nullity {nullity} (gap {gap:.2g}): the tilted grids are "
                      "parallel to each other (D8/D9)", N, s, nullity, gap, ids)
    w = Vt[-1]
    O1, O2 = -w[1] / w[0], -w[2] / w[0]
    O3sq = w[3] / w[0] - O1**2 - O2**2
    if not O3sq > 0:
        return failed(meth, "INVALID_METRIC_UPGRADE", f"O3^2 = {O3sq:.3g} <= 0: noise or degeneracy (D10)", N, s, nullity, gap, ids)
    On = np.array([O1, O2, -np.sqrt(O3sq)])
    Kinv = np.linalg.inv(np.array([[-On[2], 0.0, O1], [0.0, -On[2], O2], [0.0, 0.0, 1.0]]))
    R, tn = [np.eye(3)], [np.zeros(3)]
    for j, H in enumerate(Hs, start=1):
        Bm = Kinv @ H
        mu = 2.0 / (np.linalg.norm(Bm[:, 0]) + np.linalg.norm(Bm[:, 1]))
        both = V[0] & V[j]
        qp = np.hstack([Pn[j, both, :2], np.ones((int(both.sum()), 1))])
        front = np.einsum("ka,ka->k", qp @ Bm.T, Pn[0, both] - On)
        if np.sum(front > 0) < np.sum(front < 0):
            mu = -mu
        b1, b2 = mu * Bm[:, 0], mu * Bm[:, 1]
        R.append(so3(np.stack([b1, b2, np.cross(b1, b2)], axis=1)))
        tn.append(On + mu * Bm[:, 2])
    poses = denormalise_poses(np.stack(R), np.stack(tn), scale, c)
    O = On / scale + c[0]
    warnings = _gap_warnings(s, opts)
    if not _side_ok(O, poses):
        warnings += ("AMBIGUOUS_SIDE",)
    return _finish(meth, P, V, poses, O, s, nullity, gap, ids, opts, warnings,
                   f"well posed: IAC null space of dimension 1 (gap {gap:.2g}) from {n - 1} homographies",
                   mirror=_mirror(poses))


# --------------------------------------------------------------------------------------------
# front end on the data model


def calibrate_linear(corr, *, model: str, images: Sequence[int] | None = None,
                     options: LinearOptions | None = None) -> LinearCalibration:
    """Run the linear method that fits ``model`` and the object type of ``corr``.

    Args:
        corr: a :class:`raycam.capture.Correspondences`.
        model: ``"noncentral"``, ``"central"`` or ``"axial"``.
        images: indices of the images to use, the first being the reference; default the
            first 3 (non-central, axial), the first 2 (central, 3D object) or all (central,
            planar grids).
        options: degeneracy thresholds.

    Returns:
        The LinearCalibration; its rows are the pixels observed in at least one of the used
        images, ``pixel_ids`` gives their ids, and ``ref_from_object[k]`` is the pose of image
        ``images[k]``.

    Raises:
        TypeError: corr is not a Correspondences. ValueError: unknown model, axial with a
        planar object, bad image indices or the wrong number of images.
    """
    from ..capture import Correspondences  # capture sits below calib; imported lazily for speed
    from .._validate import check_choice

    func = "calibrate_linear"
    if not isinstance(corr, Correspondences):
        raise TypeError(f"{func}: corr must be a Correspondences, got {type(corr).__name__}")
    check_choice(func, "model", model, ("noncentral", "central", "axial"))
    if images is None:
        count = {"noncentral": 3, "axial": 3, "central": 2 if not corr.planar else corr.n_images}[model]
        if corr.n_images < count:
            raise ValueError(f"{func}: corr must hold at least {count} images for model {model!r}, got {corr.n_images}")
        images = list(range(count))
    return calibrate_linear_dense(*corr.dense(images), corr.planar, model, options)


def calibrate_linear_dense(points: NDArray[np.float64], valid: NDArray[np.bool_], planar: bool, model: str,
                           options: LinearOptions | None = None) -> LinearCalibration:
    """:func:`calibrate_linear` on the dense observations of the chosen images (reference first):
    ``points`` (n, n_pixels, 3), ``valid`` (n, n_pixels), as ``Correspondences.dense(images)``
    gives them (the calibration engine's starts slice them from the one table it built)."""
    keep = valid.any(axis=0)
    pts, val, ids = points[:, keep], valid[:, keep], np.flatnonzero(keep)
    if model == "axial":
        from .axial import calibrate_axial_3d, calibrate_axial_planar
        fn = calibrate_axial_planar if planar else calibrate_axial_3d
    elif planar:
        fn = calibrate_noncentral_planar if model == "noncentral" else calibrate_central_planar
    else:
        fn = calibrate_noncentral_3d if model == "noncentral" else calibrate_central_3d
    return fn(list(pts), val, pixel_ids=ids, options=options)
