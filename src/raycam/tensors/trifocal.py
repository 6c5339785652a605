"""Reading both relative poses (with metric scale) off one non-central 3-view tensor.

The 4-3-3 tensor of rows ``TRIFOCAL_ROWS`` (view 1 all rows, views 2 and 3 without row W) has
a closed form. Without row W, view k's equations say that ``P_k Q`` lies on the plane through
camera k's origin and its ray, whose normal is the ray's moment m_k ([d, m] convention); in
camera 1's frame (world = camera 1, ``x_k = R_k x_1 + t_k``) that plane is
``pi_k = (R_k^T m_k, t_k . m_k)``. With all four rows, view 1 says Q is on L_1. So the
constraint is: L_1 meets the line ``pi_2 ^ pi_3``, whose [d, m] coordinates are
``[n_2 x n_3, delta_2 n_3 - delta_3 n_2]`` for planes ``(n, delta)``, and the determinant is
exactly (verified to round-off in the tests) the reciprocal product

    T(L1, L2, L3) = d_1 . (delta_2 n_3 - delta_3 n_2) + m_1 . (n_2 x n_3),

i.e. with r_{k,i} the columns of R_k:

    T[m1_i, m2_a, m3_b] = eps_ijk R_2[a, j] R_3[b, k]                 (the rotations)
    T[d1_i, m2_a, m3_b] = t_2[a] R_3[b, i] - R_2[a, i] t_3[b]           (the translations)

and T vanishes on every other index (54 unknowns, 53 correspondences). Read-off: with
``X = R_3 R_2^T`` every ``M_i X`` (M_i the slice of m1_i) is skew, 27 linear equations for
the 9 entries of X; ``vee(M_i X) = -c r_{2,i}`` gives R_2 and the tensor's scale c; the
translation slices are then linear in (t_2, t_3) with metric scale.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array
from ..geometry.poses import Pose, project_to_so3
from .construction import matching_tensor, useful_row_selections
from .estimation import estimate_tensor, estimate_tensor_family

__all__ = ["TRIFOCAL_ROWS", "ThreeViewEstimate", "poses_from_trifocal_tensor", "estimate_three_view_poses"]

#: rows (0..3 = X, Y, Z, W) of the 4-3-3 submatrix whose tensor :func:`poses_from_trifocal_tensor` reads.
TRIFOCAL_ROWS = ((0, 1, 2, 3), (0, 1, 2), (0, 1, 2))

_CYCLIC = ((0, 1, 2), (1, 2, 0), (2, 0, 1))


def _vee(S: NDArray[np.float64]) -> NDArray[np.float64]:
    A = 0.5 * (S - S.T)
    return np.array([A[2, 1], A[0, 2], A[1, 0]])


def poses_from_trifocal_tensor(T: ArrayLike) -> tuple[Pose, Pose]:
    """``(cam2_from_cam1, cam3_from_cam1)`` from a (noisy, arbitrarily scaled) 4-3-3 tensor.

    Args:
        T: (6,6,6) tensor of rows :data:`TRIFOCAL_ROWS` in [d, m] coordinates, axis k = view k.

    Returns:
        The two poses, translations in the unit of the ray moments.

    Raises:
        ValueError: T has no rotation part (its m1 slices are rank deficient).
    """
    fn = "poses_from_trifocal_tensor"
    T = as_float_array(fn, "T", T, (6, 6, 6))
    M = T[3:, 3:, 3:]
    D = T[:3, 3:, 3:]
    # M_i X + (M_i X)^T = 0 for X = R3 R2^T: 27 equations (6 independent per i) in vec(X)
    rows = []
    for i in range(3):
        for a in range(3):
            for b in range(a, 3):
                row = np.zeros((3, 3))
                row[:, b] += M[i, a]  # (M_i X)[a, b] = sum_k M_i[a, k] X[k, b]
                row[:, a] += M[i, b]
                rows.append(row.ravel())
    _, s, Vt = np.linalg.svd(np.array(rows))
    if s[-2] <= 1e-9 * s[0]:
        raise ValueError(f"{fn}: T does not determine the rotations (not a 4-3-3 tensor of rows {TRIFOCAL_ROWS})")
    X = Vt[-1].reshape(3, 3)
    X = project_to_so3(np.sign(np.linalg.det(X)) * X)
    V = np.stack([_vee(M[i] @ X) for i in range(3)], axis=1)  # = -c R2
    sigma = np.sign(np.linalg.det(V))
    R2 = project_to_so3(sigma * V)
    c = -sigma * np.linalg.svd(V, compute_uv=False).mean()
    R3 = X @ R2
    # D_i / c = t2 r3_i^T - r2_i t3^T: linear least squares in (t2, t3)
    A = np.zeros((27, 6))
    y = np.zeros(27)
    for i in range(3):
        for a in range(3):
            for b in range(3):
                r = 9 * i + 3 * a + b
                A[r, a] = R3[b, i]
                A[r, 3 + b] = -R2[a, i]
                y[r] = D[i, a, b] / c
    t = np.linalg.lstsq(A, y, rcond=None)[0]
    return Pose(R2, t[:3], check=False), Pose(R3, t[3:], check=False)


@dataclass(frozen=True)
class ThreeViewEstimate:
    """Linear 4-3-3 tensor estimate and the two relative poses read off it.

    Attributes:
        tensor: (6,6,6) unit-norm linear estimate ([d, m]), NaN when not valid.
        tensor_from_poses: (6,6,6) the tensor of the read-off poses (the structure enforced),
            unit norm with the sign of ``tensor``; NaN when not valid.
        cam2_from_cam1, cam3_from_cam1: poses (None when not valid).
        valid: unique least-squares solution and a successful read-off.
        null_dim: null-space dimension of the 54-unknown design matrix.
    """

    tensor: NDArray[np.float64]
    tensor_from_poses: NDArray[np.float64]
    cam2_from_cam1: Pose | None
    cam3_from_cam1: Pose | None
    valid: bool
    null_dim: int


def estimate_three_view_poses(lines: ArrayLike, *, joint: bool = False, relative_tol: float = 1e-8) -> ThreeViewEstimate:
    """Relative poses of three non-central cameras from ray triplets, linearly.

    Args:
        lines: (3, N, 6) [d, m] rays of each correspondence in each camera's frame.
        joint: estimate all 48 useful 3-view tensors jointly
            (:func:`~raycam.tensors.estimation.estimate_tensor_family`, 12 equations per
            triplet, >= 12 triplets) and read the poses off its :data:`TRIFOCAL_ROWS` member;
            else the 54-unknown single tensor (>= 53 triplets).
        relative_tol: null-space tolerance of the linear solve.

    Returns:
        :class:`ThreeViewEstimate` with metric ``cam2_from_cam1`` and ``cam3_from_cam1``.
    """
    fn = "estimate_three_view_poses"
    L = as_float_array(fn, "lines", lines, (3, None, 6))
    nan = np.full((6, 6, 6), np.nan)
    if joint:
        sels = useful_row_selections(3)
        fam = estimate_tensor_family(L, sels, relative_tol=relative_tol)
        valid, null_dim = fam.valid, fam.null_dim
        T_est = fam.tensors[sels.index(TRIFOCAL_ROWS)] if valid else nan
        T_est = T_est / np.linalg.norm(T_est) if valid else T_est
    else:
        est = estimate_tensor(L, TRIFOCAL_ROWS, relative_tol=relative_tol)
        valid, null_dim, T_est = est.valid, est.null_dim, est.tensor
    if not valid:
        return ThreeViewEstimate(nan, nan, None, None, False, null_dim)
    try:
        p2, p3 = poses_from_trifocal_tensor(T_est)
    except ValueError:
        return ThreeViewEstimate(nan, nan, None, None, False, null_dim)
    T = matching_tensor([Pose.identity(), p2, p3], TRIFOCAL_ROWS)
    T = T / np.linalg.norm(T)
    T = T if np.sum(T * T_est) >= 0 else -T
    return ThreeViewEstimate(T_est, T, p2, p3, True, null_dim)
