"""Linear estimation of matching tensors from ray correspondences, pose read-off, residuals.

Estimation is linear in the tensor: each correspondence tuple (L_1..L_n) gives one equation
``<T, L_1 (x) ... (x) L_n> = 0``. Not every tensor of size 6^n is a matching tensor: the
tensors of one row selection, over all poses, span a linear subspace V (e.g. for two views the
18-dimensional ``{[[E, R], [R, 0]]}``: E and R free 3x3, the generalized essential matrices
with the known zero block and the repeated R block). Estimating in V is the structured linear
estimate (Pless's 17-point method for two views); ``dim V - 1`` generic correspondences fix
T up to scale. :func:`tensor_subspace` computes V (an orthonormal basis) by evaluating the
tensor at random poses; its dimension per Table 2 case is documented in docs/tensors.md.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_choice, check_positive
from ..geometry.poses import Pose, project_to_so3
from .construction import (
    RowSelection,
    _check_rows,
    _check_tensor,
    _lines_stack,
    _tensor_batch,
    contract,
    dm_signs,
    generalized_essential_matrix,
)

__all__ = [
    "TensorEstimate",
    "GeneralizedEssentialEstimate",
    "tensor_subspace",
    "design_matrix",
    "estimate_tensor",
    "estimate_generalized_essential",
    "relative_pose_from_generalized_essential",
    "tensor_residual",
    "matching_residual",
    "FamilyEstimate",
    "estimate_tensor_family",
]

_FULL2 = ((0, 1, 2, 3), (0, 1, 2, 3))


@functools.lru_cache(maxsize=None)
def _subspace_cached(sel: RowSelection, central: bool, convention: str) -> NDArray[np.float64]:
    n = len(sel)
    rng = np.random.default_rng(20240613)  # fixed: V is a property of the selection, not of data
    # more random rigid pose sets than the number of entries that can be non-zero
    n_samples = int(np.prod([len(v) * (len(v) - 1) // 2 if not central else len(v) for v in sel])) + 20
    P = Pose.random(rng, n_samples * n)
    mats = P.matrix() if central else P.matrix4()
    S = _tensor_batch(mats.reshape((n_samples, n) + mats.shape[1:]), sel, central).reshape(n_samples, -1)
    if not central and convention == "dm":
        S = S * dm_signs(n).ravel()
    support = np.flatnonzero(np.abs(S).max(axis=0) > 0)  # entries that can be non-zero at all
    _, s, Vt = np.linalg.svd(S[:, support], full_matrices=False)
    r = int(np.sum(s > 1e-9 * s[0]))
    basis = np.zeros((S.shape[1], r))
    basis[support] = Vt[:r].T
    basis.setflags(write=False)
    return basis


def tensor_subspace(rows: Sequence[Sequence[int]], *, central: bool = False, convention: str = "dm") -> NDArray[np.float64]:
    """Orthonormal basis (6^n, r) of the span V of the tensors of one row selection.

    V is spanned by :func:`~raycam.tensors.matching_tensor` over random rigid poses (fixed
    seed; r is read off a singular value gap of 1e-9). Central: (3^n, r).
    """
    fn = "tensor_subspace"
    check_choice(fn, "convention", convention, ("dm", "seed"))
    n = len(rows)
    sel = _check_rows(fn, rows, n, 3 if central else 4)
    return _subspace_cached(sel, bool(central), convention)


def design_matrix(lines: ArrayLike) -> NDArray[np.float64]:
    """Rows ``L_1 (x) ... (x) L_n`` (N, dim^n) of the linear equations ``<T, ...> = 0``.

    Args:
        lines: (n, N, dim) lines (dim 6) or image points (dim 3) per view.
    """
    L = as_float_array("design_matrix", "lines", lines, ("n", "N", "dim"))
    out = L[0]
    for i in range(1, L.shape[0]):
        out = (out[:, :, None] * L[i][:, None, :]).reshape(L.shape[1], -1)
    return out


def _normalize(L: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit direction for lines (..., 6), unit length for image points (..., 3)."""
    k = 3 if L.shape[-1] == 6 else L.shape[-1]
    n = np.linalg.norm(L[..., :k], axis=-1, keepdims=True)
    return L / np.where(n == 0, 1.0, n)


@dataclass(frozen=True)
class TensorEstimate:
    """A linear tensor estimate.

    Attributes:
        tensor: (6,)*n (central (3,)*n), unit Frobenius norm, in the convention of the
            input lines; NaN when not ``valid``.
        valid: the least-squares solution is unique up to scale (``null_dim <= 1``).
        null_dim: dimension of the (numerical) null space of the design matrix restricted to
            V (``relative_tol``); 1 for enough exact generic correspondences, 0 with noise,
            larger when the data are degenerate (too few, central or axial rays given to a
            non-central tensor, ...).
        n_unknowns: dim V (structured) or dim^n (unstructured).
        singular_values: of the restricted design matrix, descending.
        rows: the row selection.
    """

    tensor: NDArray[np.float64]
    valid: bool
    null_dim: int
    n_unknowns: int
    singular_values: NDArray[np.float64]
    rows: RowSelection


def _null_space(D: NDArray[np.float64], relative_tol: float) -> tuple[NDArray[np.float64], int, NDArray[np.float64]]:
    # full Vt is needed only when there are fewer equations than unknowns
    _, s, Vt = np.linalg.svd(D, full_matrices=D.shape[0] < D.shape[1])
    k = D.shape[1]
    s_full = np.zeros(k)
    s_full[: s.size] = s
    scale = s_full[0] if s_full[0] > 0 else 1.0
    null_dim = int(np.sum(s_full <= relative_tol * scale))
    return Vt[-1], null_dim, s_full


def estimate_tensor(lines: ArrayLike, rows: Sequence[Sequence[int]], *, central: bool = False,
                    structured: bool = True, convention: str = "dm", relative_tol: float = 1e-8,
                    line_bases: Sequence[ArrayLike] | None = None) -> TensorEstimate:
    """Linear estimate of one matching tensor from N correspondence tuples.

    Args:
        lines: (n, N, 6) Plücker lines (each view's rays in its own camera frame, in
            ``convention``), or central (n, N, 3) image points / ray directions.
        rows: the row selection of the tensor (see :func:`~raycam.tensors.useful_row_selections`).
        central: estimate a central tensor.
        structured: estimate within V (``dim V`` unknowns); else all ``dim^n`` entries.
        relative_tol: singular values below ``relative_tol * s_max`` count as null.
        line_bases: optional, non-central only: per view a (6, k_i) orthonormal basis of a
            linear subspace holding all its rays (axial, x-slit, central cameras, see
            :mod:`raycam.tensors.axial`); the estimate is then the restricted tensor
            ``T|_W`` (shape (k_1, ..., k_n)) with ``dim V|_W`` unknowns, the part of T such
            rays can observe.

    Returns:
        :class:`TensorEstimate`. Needs ``N >= n_unknowns - 1`` generic tuples for ``valid``.
    """
    fn = "estimate_tensor"
    dim = 3 if central else 6
    L = as_float_array(fn, "lines", lines, ("n", "N", dim))
    n = L.shape[0]
    sel = _check_rows(fn, rows, n, 3 if central else 4)
    check_positive(fn, "relative_tol", relative_tol)
    L = _normalize(L)
    shape = (dim,) * n
    V = tensor_subspace(sel, central=central, convention=convention) if structured else np.eye(dim**n)
    if line_bases is not None:
        if central:
            raise ValueError(f"{fn}: line_bases applies to non-central tensors only")
        from .axial import _bases, _kron

        Bs = _bases(fn, line_bases, n)
        if len({B.shape[1] for B in Bs}) != 1:
            raise ValueError(f"{fn}: line_bases must all have the same number of columns")
        L = np.stack([L[i] @ B for i, B in enumerate(Bs)])
        U, sv, _ = np.linalg.svd(_kron(Bs).T @ V, full_matrices=False)
        V = U[:, sv > 1e-9]  # singular values <= 1 (orthonormal V and bases)
        if V.shape[1] == 0:
            raise ValueError(f"{fn}: rays in these line subspaces cannot observe this tensor (it restricts to 0)")
        shape = tuple(B.shape[1] for B in Bs)
    D = design_matrix(L) @ V
    v, null_dim, s = _null_space(D, relative_tol)
    T = V @ v
    valid = null_dim <= 1  # unique least-squares solution (noisy data: null_dim 0)
    T = (T / np.linalg.norm(T)).reshape(shape) if valid else np.full(shape, np.nan)
    return TensorEstimate(T, valid, null_dim, D.shape[1], s, sel)


@dataclass(frozen=True)
class GeneralizedEssentialEstimate:
    """Two-view estimate (17-point linear method) and the pose read off it.

    Attributes:
        E: (6,6) generalized essential matrix with ``L2^T E L1 = 0``, structure enforced
            (``[[ [t]x R, R ], [R, 0]]`` exactly for the returned pose, in ``[d, m]``); NaN
            when not ``valid``.
        cam2_from_cam1: the pose (R and metric t), ``x2 = R x1 + t``; None when not valid.
        valid: the linear least-squares solution was unique (``null_dim <= 1``).
        null_dim: dimension of the numerical null space (1 exact generic non-central data, 0
            noisy; docs/tensors.md gives it for central, axial and x-slit ray sets).
        singular_values: (18,) of the 18-unknown design matrix, descending.
        E_linear: (6,6) the raw linear estimate (unit norm), NaN when not valid.
    """

    E: NDArray[np.float64]
    cam2_from_cam1: Pose | None
    valid: bool
    null_dim: int
    singular_values: NDArray[np.float64]
    E_linear: NDArray[np.float64]


def relative_pose_from_generalized_essential(E: ArrayLike) -> Pose:
    """Read R and metric t off a (noisy, arbitrarily scaled) 6x6 E with ``L2^T E L1 = 0``.

    ``E ~ s [[ [t]x R, R ], [R, 0]]`` ([d, m] lines): the mean of the two R blocks is s R;
    s is fixed (sign included) by the mean singular value and the sign of the determinant, R is
    its projection onto SO(3), and t minimises ``|[t]x R - E_11 / s|_F``, i.e.
    ``[t]x = skew(E_11 R^T) / s``. The lower-right block is ignored (it is 0 in theory).

    Args:
        E: (6,6) finite.
    Returns:
        ``cam2_from_cam1`` (x2 = R x1 + t, t in the unit of the ray moments).
    """
    fn = "relative_pose_from_generalized_essential"
    E = as_float_array(fn, "E", E, (6, 6))
    Rs = 0.5 * (E[:3, 3:] + E[3:, :3])
    sv = np.linalg.svd(Rs, compute_uv=False)
    det = np.linalg.det(Rs)
    if sv[-1] <= 1e-12 * max(sv[0], 1e-300) or det == 0:
        raise ValueError(f"{fn}: the R blocks of E are singular (not a generalized essential matrix)")
    s = np.sign(det) * sv.mean()
    R = project_to_so3(Rs / s)
    X = E[:3, :3] @ R.T / s
    W = 0.5 * (X - X.T)
    t = np.array([W[2, 1], W[0, 2], W[1, 0]])
    return Pose(R, t, check=False)


KLEIN_TOL = 1e-6  # |d . m| / (|d| |m| + |d|^2) above this: the 6-vector is not a line


def _check_rays_are_lines(fn: str, name: str, L: NDArray[np.float64]) -> None:
    """Every row a Plücker line of a ray: non-zero direction and on the Klein quadric."""
    from ..geometry.lines import klein_residual

    zero = ~np.any(L[:, :3], axis=1)
    if zero.any():
        raise ValueError(f"{fn}: {name} must be rays with a non-zero direction d, got d = 0 at row {int(np.argmax(zero))}")
    scale = np.max(np.abs(L), axis=1, keepdims=True)  # klein_residual is scale-free: avoid overflow
    off = np.abs(klein_residual(L / scale)) > KLEIN_TOL
    if off.any():
        i = int(np.argmax(off))
        raise ValueError(f"{fn}: {name} must be Plücker lines [d, m] with d . m = 0, got a 6-vector off the "
                         f"Klein quadric at row {i} (relative d . m = {float(klein_residual(L[i] / scale[i])):.3g})")


def _line_pairs(fn: str, L1: ArrayLike, L2: ArrayLike) -> NDArray[np.float64]:
    """(2, N, 6) from two (N,6) arrays of ray lines of equal length (checked to be lines)."""
    L1 = as_float_array(fn, "L1", L1, (None, 6))
    L2 = as_float_array(fn, "L2", L2, (None, 6))
    if L1.shape[0] != L2.shape[0]:
        raise ValueError(f"{fn}: L1 and L2 must have the same length, got {L1.shape[0]} and {L2.shape[0]}")
    _check_rays_are_lines(fn, "L1", L1)
    _check_rays_are_lines(fn, "L2", L2)
    # lines are homogeneous: scale each row to max |entry| = 1 so products cannot overflow
    return np.stack([L1 / np.max(np.abs(L1), axis=1, keepdims=True), L2 / np.max(np.abs(L2), axis=1, keepdims=True)])


def estimate_generalized_essential(L1: ArrayLike, L2: ArrayLike, *, relative_tol: float = 1e-8) -> GeneralizedEssentialEstimate:
    """Linear 17-point estimate of the generalized essential matrix and the relative pose.

    Unknowns are the 18 entries of E and R in ``[[E, R], [R, 0]]`` (the zero block and the
    equal R blocks are imposed, so 17 generic correspondences fix them up to scale); then the
    pose is read off (:func:`relative_pose_from_generalized_essential`) and the structure is
    rebuilt from it.

    Args:
        L1: (N,6) rays of camera 1 in its frame, raycam ``[d, m]``; L2: (N,6) in camera 2's.
        relative_tol: singular values below this (relative) count as null.

    Raises:
        ValueError: bad shapes, NaN/inf, or a row that is not the line of a ray (zero
            direction, or ``|d . m| > 1e-6 (|d| |m| + |d|^2)``: off the Klein quadric).

    Returns:
        :class:`GeneralizedEssentialEstimate`; ``valid`` False (E NaN, pose None) when the
        null space is not one-dimensional: fewer than 17 correspondences, or degenerate rays
        (central, axial, x-slit: docs/tensors.md gives the null-space dimensions).
    """
    res = estimate_tensor(_line_pairs("estimate_generalized_essential", L1, L2), _FULL2, relative_tol=relative_tol)
    nan = np.full((6, 6), np.nan)
    if not res.valid:
        return GeneralizedEssentialEstimate(nan, None, False, res.null_dim, res.singular_values, nan)
    E_lin = res.tensor.T
    pose = relative_pose_from_generalized_essential(E_lin)
    return GeneralizedEssentialEstimate(generalized_essential_matrix(pose), pose, True, res.null_dim, res.singular_values, E_lin)


def tensor_residual(T: ArrayLike, lines: ArrayLike) -> NDArray[np.float64]:
    """Sampson-like first-order distance of N correspondence tuples to a tensor's constraint.

    Each line is scaled to unit direction; the residual is ``f / |P g|`` with f the
    multilinear form and g = (g_1..g_n) its gradient w.r.t. the line coordinates, each g_i
    projected (P) onto the tangent space of unit-direction lines at L_i = [d, m], i.e.
    orthogonal to ``[d, 0]`` (|d| = 1) and ``[m, d]`` (the Klein constraint d.m = 0): the
    length of the smallest first-order change of the 6-vectors (directions in radians, moments
    in scene units) that satisfies the constraint. Scale-free in T. Central tensors: image
    points are scaled to unit length and g_i projected orthogonal to q_i, giving the angular
    (radian) Sampson distance.

    Args:
        T: (6,)*n or (3,)*n, in the convention of ``lines`` (the projection is the same for
            [d, m] and [d, -m]).
        lines: (n, N, 6) or (n, N, 3); (n, 6) for one tuple.

    Returns:
        (N,) non-negative float64; NaN where the gradient vanishes (undefined distance).
    """
    fn = "tensor_residual"
    T = _check_tensor(fn, T)
    L = _normalize(_lines_stack(fn, T, lines))
    # only the coordinates a tensor uses (a 3-row view uses 3 of 6) enter the contractions
    active = [np.flatnonzero(np.abs(np.moveaxis(T, i, 0)).reshape(T.shape[0], -1).max(axis=1) > 0) for i in range(T.ndim)]
    if any(a.size == 0 for a in active):
        return np.full(L.shape[1], np.nan)
    Tc = T[np.ix_(*active)]
    Lc = [L[i][:, a] for i, a in enumerate(active)]
    f = contract(Tc, Lc)
    g2 = np.zeros_like(f)
    for i in range(T.ndim):
        g = np.zeros_like(L[i])
        g[:, active[i]] = contract(Tc, Lc, skip=i)
        if T.shape[0] == 6:
            d, m = L[i][:, :3], L[i][:, 3:]
            n1 = np.concatenate([d, np.zeros_like(d)], axis=1)
            n2 = np.concatenate([m, d], axis=1)
            g = g - np.sum(g * n1, 1, keepdims=True) * n1 - (np.sum(g * n2, 1) / np.sum(n2 * n2, 1))[:, None] * n2
        else:
            q = L[i]
            g = g - np.sum(g * q, 1, keepdims=True) * q
        g2 = g2 + np.sum(g * g, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(f) / np.sqrt(g2)
    return np.where(g2 > 0, r, np.nan)


def matching_residual(tensors: ArrayLike, lines: ArrayLike) -> NDArray[np.float64]:
    """The largest :func:`tensor_residual` over several tensors of the same views.

    Each residual is a first-order distance to one constraint's zero set, so their maximum is
    a (first-order) lower bound on the distance of the tuple to the set of matching tuples;
    with all useful tensors of Table 2 (``matching_tensors(...).tensors``) one constraint that
    a false match happens to satisfy does not let it through.

    Args:
        tensors: (K, 6, ..., 6) (or (K, 3, ..., 3)); lines: (n, N, 6) (or (n, N, 3)).

    Returns:
        (N,) float64, NaN where every tensor's gradient vanishes.
    """
    Ts = as_float_array("matching_residual", "tensors", tensors)
    if Ts.ndim < 3:
        raise ValueError(f"matching_residual: tensors must have shape (K,6,...,6), got {Ts.shape}")
    r = np.stack([tensor_residual(T, lines) for T in Ts])
    with np.errstate(invalid="ignore"):
        return np.where(np.all(np.isnan(r), 0), np.nan, np.nanmax(np.where(np.isnan(r), -np.inf, r), 0))


@functools.lru_cache(maxsize=None)
def _family_cached(sels: tuple[RowSelection, ...], convention: str) -> tuple[tuple[NDArray[np.int64], ...], tuple[NDArray[np.float64], ...]]:
    n = len(sels[0])
    rng = np.random.default_rng(20240614)
    n_samples = 300
    while True:
        P = Pose.random(rng, n_samples * n).matrix4().reshape(n_samples, n, 4, 4)
        blocks = []
        supports = []
        for sel in sels:
            T = _tensor_batch(P, sel, False).reshape(n_samples, -1)
            if convention == "dm":
                T = T * dm_signs(n).ravel()
            sup = np.flatnonzero(np.abs(T).max(axis=0) > 0)
            supports.append(sup)
            blocks.append(T[:, sup])
        S = np.concatenate(blocks, axis=1)
        _, s, Vt = np.linalg.svd(S, full_matrices=False)
        r = int(np.sum(s > 1e-9 * s[0]))
        if r < n_samples - 50:
            break
        n_samples *= 2
    splits = np.cumsum([b.shape[1] for b in blocks])[:-1]
    parts = tuple(np.ascontiguousarray(p) for p in np.split(Vt[:r].T, splits, axis=0))
    for p in parts:
        p.setflags(write=False)
    return tuple(supports), parts


@dataclass(frozen=True)
class FamilyEstimate:
    """A joint linear estimate of several tensors of the same views from the same tuples.

    Attributes:
        tensors: (K, 6, ..., 6), each of unit norm with a common scale factor (one null vector
            of the joint system), NaN when not valid.
        valid: unique least-squares solution (``null_dim <= 1``).
        null_dim: null-space dimension of the joint design matrix.
        n_unknowns: dimension of the joint family (span of the K tensors over all poses).
        rows: the K row selections.
    """

    tensors: NDArray[np.float64]
    valid: bool
    null_dim: int
    n_unknowns: int
    rows: tuple[RowSelection, ...]


def estimate_tensor_family(lines: ArrayLike, rows: Sequence[Sequence[Sequence[int]]], *, convention: str = "dm",
                           relative_tol: float = 1e-8) -> FamilyEstimate:
    """Joint linear estimate of K non-central tensors (e.g. all useful ones of n views).

    The K tensors of one pose set are not independent: over all poses, their concatenation
    spans a family space of dimension r much smaller than the sum of the dim V, and each tuple
    gives K equations, several of them independent (a 3-row view's plane through its ray is any
    plane of a 2-dimensional pencil, so up to 2 per 3-row view: 4 per triplet for the 16
    tensors with a fixed 4-row view, 12 for all 48, 16 per quadruplet for all 256). Measured
    family dimensions and minimal counts are in docs/tensors.md (e.g. 3 views, all 48 tensors:
    r = 135, 12 triplets; 4 views, all 256: r = 189, 12 quadruplets).

    Args:
        lines: (n, N, 6) rays in each camera's frame.
        rows: K row selections of n views (:func:`~raycam.tensors.useful_row_selections`).

    Returns:
        :class:`FamilyEstimate`.
    """
    fn = "estimate_tensor_family"
    check_choice(fn, "convention", convention, ("dm", "seed"))
    L = as_float_array(fn, "lines", lines, ("n", "N", 6))
    n = L.shape[0]
    if len(rows) == 0:
        raise ValueError(f"{fn}: rows must hold at least one row selection")
    sels = tuple(_check_rows(fn, r, n, 4) for r in rows)
    check_positive(fn, "relative_tol", relative_tol)
    supports, parts = _family_cached(sels, convention)
    D = design_matrix(_normalize(L))
    A = np.concatenate([D[:, sup] @ V for sup, V in zip(supports, parts)], axis=0)
    v, null_dim, _ = _null_space(A, relative_tol)
    valid = null_dim <= 1
    T = np.full((len(sels), 6**n), np.nan)
    if valid:
        T[:] = 0.0
        for k, (sup, V) in enumerate(zip(supports, parts)):
            T[k, sup] = V @ v
        T /= np.linalg.norm(T, axis=1).max()
    return FamilyEstimate(T.reshape((len(sels),) + (6,) * n), valid, null_dim, parts[0].shape[1], sels)
