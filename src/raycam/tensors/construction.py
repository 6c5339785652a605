"""Matching matrices and matching tensors of seed section 6 (Table 2).

Rays of n views match when one 3D point Q lies on all of them. For non-central cameras with
pose matrices ``P_i = cam_i_from_world`` (4x4) and each ray spanned by two homogeneous points
A_i, B_i (4,) in camera i's frame, ``lambda_i A_i + mu_i B_i = P_i Q`` for all i, i.e. the
``4n x (4+2n)`` matrix (seed section 6.2)::

    M = [[P_1, A_1, B_1, 0,   0,   ...],
         [P_2, 0,   0,   A_2, B_2, ...],
         ...                            ]

has the null vector ``(Q, -lambda_1, -mu_1, ...)`` and every ``(4+2n)``-square submatrix N
has ``det N = 0``. ``det N`` is multilinear and alternating in each view's column pair
``(A_i, B_i)``, so it is a linear function of ``A_i ^ B_i``: writing ``f`` for ``det N`` as a
function of one pair with the others fixed,

    f(A, B) = sum_p (A_j B_k - A_k B_j) f(e_j, e_k),     p = (j, k) over the 6 pairs of (2),

and ``A_j B_k - A_k B_j`` is the seed's Plücker coordinate ``L_p`` of equation (2). Applied to
every view, ``det N = sum T[p_1..p_n] L_{1,p_1} ... L_{n,p_n}`` with

    T[p_1..p_n] = det N with view i's columns (A_i, B_i) replaced by (e_{j(p_i)}, e_{k(p_i)}),

(the unit vectors restricted to the rows of N that view i contributes), a number that depends
on the poses only. :func:`matching_tensor` evaluates exactly this, so ``det N`` equals the
multilinear form of the tensor identically (not only up to scale), which the tests check.

Central cameras (seed section 6.1): ``3n x (4+n)`` with 3x4 projection matrices and image
points q_i (3,); ``det N`` is linear in each q_i and ``T[i_1..i_n]`` is ``det N`` with q_i
replaced by the unit vector ``e_{i_i}``.

Plücker conventions: the seed's coordinates from (2) are ``[d, -m]``; raycam's are ``[d, m]``
(DESIGN.md). Tensors are returned in raycam's ``[d, m]`` by default (``convention="dm"``): the
entries whose index is a moment coordinate (3, 4, 5) of an odd number of views change sign.
``convention="seed"`` returns the coefficients of the seed's coordinates. Rows of a view are
numbered 0..3 (central: 0..2), the coordinates X, Y, Z, W of ``P_i Q``.

Axis k of a tensor belongs to view k, so the form is ``T[a, b, ...] L1[a] L2[b] ...``; the
2-view tensor is therefore the *transpose* of the 6x6 generalized essential matrix written
``L2^T E L1 = 0`` (:func:`generalized_essential_matrix`).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_choice
from ..geometry.poses import Pose, hat, rotation_defect

__all__ = [
    "SEED_PLUCKER_PAIRS",
    "MatchingTensors",
    "noncentral_matching_matrix",
    "central_matching_matrix",
    "row_count_patterns",
    "useful_row_selections",
    "matching_tensor",
    "matching_tensors",
    "generalized_essential_matrix",
    "multilinear_form",
    "dm_signs",
]

#: The seed's equation (2) as index pairs (0-based): ``L_p = A_j B_k - A_k B_j`` for (j, k).
SEED_PLUCKER_PAIRS: tuple[tuple[int, int], ...] = ((3, 0), (3, 1), (3, 2), (2, 1), (0, 2), (1, 0))

_CONVENTIONS = ("dm", "seed")

RowSelection = tuple[tuple[int, ...], ...]


def dm_signs(n_views: int) -> NDArray[np.float64]:
    """The (6,)*n array of signs s with ``T_dm = s * T_seed`` ([d, m] vs the seed's [d, -m])."""
    s1 = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
    out = np.ones(())
    for _ in range(n_views):
        out = np.multiply.outer(out, s1)
    return out


def _check_rigid(func: str, mats: NDArray[np.float64]) -> None:
    """Refuse a 4x4 matrix that is not a rigid motion [R t; 0 0 0 1], naming its index."""
    R = mats[:, :3, :3]
    not_rotation, err = rotation_defect(R)
    bottom = np.abs(mats[:, 3] - [0.0, 0.0, 0.0, 1.0]).max(axis=1, initial=0.0)
    bad = np.flatnonzero(not_rotation | (bottom > 1e-12))
    if bad.size:
        i = int(bad[0])
        raise ValueError(f"{func}: cams_from_world[{i}] must be a rigid motion [R t; 0 0 0 1] with R a rotation "
                         f"(orthonormal, det +1); |R^T R - I| = {err[i]:.2e}, det {np.linalg.det(R[i]):+.3f}, "
                         f"last row {mats[i, 3].tolist()}")


def _pose_stack(func: str, poses: Pose | Sequence[Pose] | ArrayLike, rows: int) -> NDArray[np.float64]:
    """(n, rows, 4) matrices: 4x4 pose matrices (rows=4) or 3x4 projections (rows=3)."""
    if isinstance(poses, Pose):
        if not poses.is_batch:
            raise ValueError(f"{func}: cams_from_world must be a batch of n >= 2 poses, got a single Pose")
        mats = poses.matrix4() if rows == 4 else poses.matrix()
    elif isinstance(poses, (list, tuple)) and poses and all(isinstance(p, Pose) for p in poses):
        if any(p.is_batch for p in poses):
            raise ValueError(f"{func}: cams_from_world must hold single poses, got a batch inside the list")
        mats = np.stack([p.matrix4() if rows == 4 else p.matrix() for p in poses])
    else:
        mats = as_float_array(func, "cams_from_world", poses, (None, rows, 4))
        if rows == 4:  # rigid motions: any 4x4 was taken (a scaled R gave tensors of no camera pair)
            _check_rigid(func, mats)
    if mats.shape[0] < 2:
        raise ValueError(f"{func}: need at least 2 views, got {mats.shape[0]}")
    return mats


def _points(func: str, name: str, x: ArrayLike, n: int, dim: int) -> NDArray[np.float64]:
    return as_float_array(func, name, x, (n, dim))


def noncentral_matching_matrix(cams_from_world: Pose | Sequence[Pose] | ArrayLike, A: ArrayLike, B: ArrayLike) -> NDArray[np.float64]:
    """The seed's ``4n x (4+2n)`` matrix M of one ray per view (section 6.2).

    Args:
        cams_from_world: n poses (a batched :class:`Pose`, a list of Poses, or (n,4,4)
            matrices ``P_i``) mapping world points into camera i's frame.
        A, B: (n,4) homogeneous points spanning each view's ray, in its camera frame.

    Returns:
        (4n, 4+2n) float64. Matching rays make it rank deficient, with null vector
        ``(Q, -lambda_1, -mu_1, ...)`` where ``lambda_i A_i + mu_i B_i = P_i Q``.
    """
    fn = "noncentral_matching_matrix"
    P = _pose_stack(fn, cams_from_world, 4)
    n = P.shape[0]
    A = _points(fn, "A", A, n, 4)
    B = _points(fn, "B", B, n, 4)
    M = np.zeros((4 * n, 4 + 2 * n))
    for i in range(n):
        M[4 * i:4 * i + 4, :4] = P[i]
        M[4 * i:4 * i + 4, 4 + 2 * i] = A[i]
        M[4 * i:4 * i + 4, 5 + 2 * i] = B[i]
    return M


def central_matching_matrix(projections: Pose | Sequence[Pose] | ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """The seed's ``3n x (4+n)`` matrix M of one image point per view (section 6.1).

    Args:
        projections: n projection matrices (n,3,4), or poses (then ``P_i = [R_i | t_i]``,
            calibrated cameras with q the ray directions in camera i's frame).
        q: (n,3) homogeneous image points.

    Returns:
        (3n, 4+n) float64 with null vector ``(Q, -lambda_1, ...)``, ``lambda_i q_i = P_i Q``.
    """
    fn = "central_matching_matrix"
    P = _pose_stack(fn, projections, 3)
    n = P.shape[0]
    q = _points(fn, "q", q, n, 3)
    M = np.zeros((3 * n, 4 + n))
    for i in range(n):
        M[3 * i:3 * i + 3, :4] = P[i]
        M[3 * i:3 * i + 3, 4 + i] = q[i]
    return M


def row_count_patterns(n_views: int, *, central: bool, min_rows: int = 0) -> list[tuple[int, ...]]:
    """All ways to pick a square submatrix of M: rows per view (c_1..c_n), sum = columns of M.

    ``0 <= c_i <= rows per view`` (4 non-central, 3 central) and ``c_i >= min_rows``. With
    ``min_rows`` 3 (non-central) or 2 (central) these are the patterns of Table 2 that link
    all views; for n > 4 there are none, since ``3n > 4 + 2n`` (``2n > 4 + n``).
    """
    if not isinstance(n_views, (int, np.integer)) or n_views < 1:
        raise ValueError(f"row_count_patterns: n_views must be a positive integer, got {n_views!r}")
    per_view, cols = (3, 4 + n_views) if central else (4, 4 + 2 * n_views)
    rng = range(max(0, min_rows), per_view + 1)
    return [c for c in itertools.product(rng, repeat=int(n_views)) if sum(c) == cols]


def useful_row_selections(n_views: int, *, central: bool = False) -> list[RowSelection]:
    """Row selections of the useful submatrices of Table 2 (every view >= 3 rows, central >= 2).

    Returns:
        A list of selections; a selection holds, per view, the sorted tuple of its rows (0..3,
        central 0..2) in the submatrix. Non-central: n=2 one (4-4), n=3 48 (4-3-3, 3 choices
        of the 4-row view times 4 x 4 choices of the dropped rows), n=4 256 (3-3-3-3).
        Central: n=2 one (3-3), n=3 27 (3-2-2), n=4 81 (2-2-2-2). n > 4: empty.
    """
    per_view = 3 if central else 4
    out: list[RowSelection] = []
    for counts in row_count_patterns(n_views, central=central, min_rows=2 if central else 3):
        for sel in itertools.product(*(itertools.combinations(range(per_view), c) for c in counts)):
            out.append(tuple(sel))
    return out


def _check_rows(func: str, rows: Sequence[Sequence[int]], n: int, per_view: int) -> RowSelection:
    try:
        sel = tuple(tuple(sorted(int(r) for r in view)) for view in rows)
    except TypeError:
        raise TypeError(f"{func}: rows must be a sequence of per-view row sequences, got {rows!r}") from None
    if len(sel) != n:
        raise ValueError(f"{func}: rows must give one row tuple per view ({n}), got {len(sel)}")
    for view in sel:
        if len(set(view)) != len(view) or any(r < 0 or r >= per_view for r in view):
            raise ValueError(f"{func}: rows of a view must be distinct integers in 0..{per_view - 1}, got {view}")
    cols = 4 + (1 if per_view == 3 else 2) * n
    if sum(len(v) for v in sel) != cols:
        raise ValueError(f"{func}: a square submatrix needs {cols} rows in total, got {sum(len(v) for v in sel)}")
    return sel


def matching_tensor(cams_from_world: Pose | Sequence[Pose] | ArrayLike, rows: Sequence[Sequence[int]], *,
                    central: bool = False, convention: str = "dm") -> NDArray[np.float64]:
    """The matching tensor of one square submatrix of M, from the poses.

    ``T[p_1..p_n]`` is the determinant of the submatrix with view i's ray columns replaced by
    the unit element of coordinate p_i (module docstring), so for any rays
    ``det(submatrix of M) == multilinear_form(T, lines)`` exactly, lines from
    :func:`~raycam.geometry.plucker_from_homogeneous_seed` (seed) or its ``[d, m]`` conversion.

    Args:
        cams_from_world: n poses or (n,4,4) matrices (central: (n,3,4) projections or poses).
        rows: per view, the rows (0..3; central 0..2) of its block kept in the submatrix; the
            total must equal the number of columns of M.
        central: central cameras (3x3x... tensor on image points) instead of non-central.
        convention: ``"dm"`` (raycam [d, m] lines) or ``"seed"`` (the seed's [d, -m]).
            Ignored for central cameras.

    Returns:
        (6,)*n float64 (central (3,)*n); axis i belongs to view i.
    """
    fn = "matching_tensor"
    check_choice(fn, "convention", convention, _CONVENTIONS)
    per_view = 3 if central else 4
    P = _pose_stack(fn, cams_from_world, per_view)
    n = P.shape[0]
    sel = _check_rows(fn, rows, n, per_view)
    T = _tensor_batch(P[None], sel, central)[0]
    if not central and convention == "dm":
        T = T * dm_signs(n)
    return T


def _tensor_batch(P: NDArray[np.float64], sel: RowSelection, central: bool) -> NDArray[np.float64]:
    """Seed-convention tensors (S, dim, ..., dim) of S pose sets P (S, n, rows, 4)."""
    S, n = P.shape[:2]
    size = 4 + (1 if central else 2) * n
    N0 = np.zeros((S, size, size))
    offsets = np.cumsum([0] + [len(v) for v in sel])
    for i, view in enumerate(sel):
        N0[:, offsets[i]:offsets[i + 1], :4] = P[:, i][:, list(view)]
    # per view and coordinate index: the local rows of its unit column(s), -1 = row not kept
    if central:
        units = [np.array([[view.index(c) if c in view else -1] for c in range(3)]) for view in sel]
    else:
        units = [np.array([[view.index(r) if r in view else -1 for r in pair] for pair in SEED_PLUCKER_PAIRS]) for view in sel]
    dim, k = (3, 1) if central else (6, 2)
    idx = np.indices((dim,) * n).reshape(n, -1).T  # (dim^n, n) multi-indices, C order
    alive = np.ones(idx.shape[0], dtype=bool)
    for i in range(n):
        alive &= (units[i][idx[:, i]] >= 0).all(axis=1)
    live = idx[alive]
    stack = np.repeat(N0[:, None], len(live), axis=1)  # (S, K, size, size)
    ar = np.arange(len(live))
    for i in range(n):
        local = units[i][live[:, i]]  # (K, k)
        for c in range(k):
            stack[:, ar, offsets[i] + local[:, c], 4 + k * i + c] = 1.0
    T = np.zeros((S, idx.shape[0]))
    T[:, alive] = np.linalg.det(stack)
    return T.reshape((S,) + (dim,) * n)


@dataclass(frozen=True)
class MatchingTensors:
    """All useful matching tensors of n views (seed Table 2).

    Attributes:
        tensors: (K, 6, ..., 6) (central (K, 3, ..., 3)), one tensor per row selection.
        rows: K row selections; ``rows[k][i]`` is the tuple of rows (0..3, X Y Z W of
            ``P_i Q``; central 0..2) that view i contributes to tensor k's submatrix.
        patterns: K strings such as ``"4-3-3"``: rows per view, in view order.
        central: whether these are central (image point) tensors.
        convention: ``"dm"`` or ``"seed"`` Plücker coordinates (non-central only).
    """

    tensors: NDArray[np.float64]
    rows: tuple[RowSelection, ...]
    patterns: tuple[str, ...]
    central: bool
    convention: str


def matching_tensors(cams_from_world: Pose | Sequence[Pose] | ArrayLike, *, central: bool = False,
                     convention: str = "dm") -> MatchingTensors:
    """Every useful tensor of Table 2 for n = 2, 3, 4 views (see :func:`useful_row_selections`).

    Args and conventions as :func:`matching_tensor`. For n > 4 views there is no useful
    submatrix and a ValueError is raised.
    """
    fn = "matching_tensors"
    P = _pose_stack(fn, cams_from_world, 3 if central else 4)
    n = P.shape[0]
    sels = useful_row_selections(n, central=central)
    if not sels:
        raise ValueError(f"{fn}: no submatrix links all of {n} views (only n <= 4 have matching tensors)")
    T = np.stack([matching_tensor(P, s, central=central, convention=convention) for s in sels])
    pats = tuple("-".join(str(len(v)) for v in s) for s in sels)
    return MatchingTensors(T, tuple(sels), pats, central, convention)


def generalized_essential_matrix(cam2_from_cam1: Pose, *, convention: str = "dm") -> NDArray[np.float64]:
    """The 6x6 generalized essential matrix E with ``L2^T E L1 = 0`` for rays of one point.

    With ``x2 = R x1 + t`` (``cam2_from_cam1``), L1 in camera 1's frame and L2 in camera 2's:
    ``[[ [t]x R, R ], [R, 0]]`` for raycam's ``[d, m]`` (convention "dm") and the seed's
    ``[[ -[t]x R, R ], [R, 0]]`` for its ``[d, -m]`` (convention "seed"). It equals (up to
    scale) the transpose of the 4-4 matching tensor of poses (identity, cam2_from_cam1).
    """
    fn = "generalized_essential_matrix"
    check_choice(fn, "convention", convention, _CONVENTIONS)
    if not isinstance(cam2_from_cam1, Pose) or cam2_from_cam1.is_batch:
        raise TypeError(f"{fn}: cam2_from_cam1 must be a single Pose, got {type(cam2_from_cam1).__name__}")
    R, t = cam2_from_cam1.R, cam2_from_cam1.t
    E = np.zeros((6, 6))
    E[:3, :3] = (1.0 if convention == "dm" else -1.0) * hat(t) @ R
    E[:3, 3:] = R
    E[3:, :3] = R
    return E


def _lines_stack(func: str, T: NDArray[np.float64], lines: ArrayLike | Sequence[ArrayLike]) -> NDArray[np.float64]:
    dim = T.shape[0]
    L = as_float_array(func, "lines", lines)
    if L.ndim == 2:
        L = L[:, None, :]
    if L.ndim != 3 or L.shape[0] != T.ndim or L.shape[2] != dim:
        raise ValueError(f"{func}: lines must have shape ({T.ndim},N,{dim}) (one row per view), got {L.shape}")
    return L


def _check_tensor(func: str, T: ArrayLike) -> NDArray[np.float64]:
    T = as_float_array(func, "T", T)
    if T.ndim < 2 or T.shape[0] not in (3, 6) or any(s != T.shape[0] for s in T.shape):
        raise ValueError(f"{func}: T must have shape (6,)*n or (3,)*n with n >= 2, got {T.shape}")
    return T


def contract(T: NDArray[np.float64], L: Sequence[NDArray[np.float64]], skip: int | None = None) -> NDArray[np.float64]:
    """Contract T ((k_1, ..., k_n)) with L[i] ((N, k_i) per view) on every axis but ``skip``.

    Returns (N,) without ``skip``, else (N, k_skip): the gradient of the form w.r.t. that view.
    """
    order = [i for i in range(T.ndim) if i != skip]
    out = np.tensordot(L[order[0]], T, axes=([1], [order[0]]))  # (N, remaining axes of T)
    remaining = [i for i in range(T.ndim) if i != order[0]]
    for i in order[1:]:
        ax = 1 + remaining.index(i)
        out = np.einsum("na...,na->n...", np.moveaxis(out, ax, 1), L[i])
        remaining.remove(i)
    return out


def multilinear_form(T: ArrayLike, lines: ArrayLike) -> NDArray[np.float64]:
    """``sum T[a, b, ...] L1[a] L2[b] ...`` for N correspondence tuples (seed eqs. (1), (3)).

    Args:
        T: (6,)*n tensor (central: (3,)*n); axis i belongs to view i.
        lines: (n, N, 6) lines (central: image points (n, N, 3)), or (n, 6) for one tuple, in
            the tensor's convention.

    Returns:
        (N,) float64 values; zero for matching tuples.
    """
    fn = "multilinear_form"
    T = _check_tensor(fn, T)
    L = _lines_stack(fn, T, lines)
    return contract(T, L)
