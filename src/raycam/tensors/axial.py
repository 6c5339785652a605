"""Matching tensors of intermediate camera models (seed section 6.3): axial, x-slit, central.

All rays of an axial camera meet one line (the axis); all rays of an x-slit camera meet two
skew lines (the slits); all rays of a central camera pass through one point. Each of these is
a *linear* condition on the [d, m] coordinates: L meets the line A = [d_a, m_a] iff
``d . m_a + d_a . m = 0`` (reciprocal product), a hyperplane of R^6 orthogonal to
``w = [m_a, d_a]``; L passes through c iff ``m = c x d`` (a 3-dimensional subspace). So every
ray of camera i lies in a fixed linear subspace ``W_i = span(B_i)`` of R^6 (dim 5 axial, 4
x-slit, 3 central), and a tensor is only seen through its restriction

    T|_W [a', b', ...] = sum T[a, b, ...] B_1[a, a'] B_2[b, b'] ...

Linear estimation in these coordinates has as many unknowns as the restriction of the
tensor family V has dimensions (:func:`restricted_dimension`); the rest of V (the kernel of
the restriction) is unobservable from such rays, which is the null space that appears when
such rays are fed to the generic estimator. docs/tensors.md lists the counts.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array
from .construction import _check_rows
from .estimation import tensor_subspace

if TYPE_CHECKING:
    from .estimation import GeneralizedEssentialEstimate

__all__ = [
    "axial_line_subspace",
    "xslit_line_subspace",
    "central_line_subspace",
    "restrict_tensor",
    "restricted_dimension",
    "estimate_generalized_essential_axial",
]


XSLIT_SKEW_TOL = 1e-9  # relative reciprocal product below which two slits count as meeting or parallel


def _complement(func: str, W: NDArray[np.float64]) -> NDArray[np.float64]:
    """Orthonormal basis of the orthogonal complement of the rows of W (k,6)."""
    _, s, Vt = np.linalg.svd(W)
    if s[-1] <= 1e-9 * s[0]:
        raise ValueError(f"{func}: the lines are degenerate (the constraints are linearly dependent)")
    return Vt[W.shape[0]:].T.copy()


def _line(func: str, name: str, L: ArrayLike) -> NDArray[np.float64]:
    L = as_float_array(func, name, L, (6,))
    d, m = L[:3], L[3:]
    nd = np.linalg.norm(d)
    if nd == 0:
        raise ValueError(f"{func}: {name} must have a non-zero direction")
    if abs(d @ m) > 1e-9 * nd * max(nd, np.linalg.norm(m)):
        raise ValueError(f"{func}: {name} is not a line (d . m != 0)")
    return L / nd


def axial_line_subspace(axis: ArrayLike = (0.0, 0.0, 1.0, 0.0, 0.0, 0.0)) -> NDArray[np.float64]:
    """Orthonormal basis (6,5) of the [d, m] 6-vectors of all lines meeting ``axis``.

    Args:
        axis: (6,) [d, m] line, default the camera's z-axis (then the constraint is m_z = 0).
    """
    a = _line("axial_line_subspace", "axis", axis)
    return _complement("axial_line_subspace", np.concatenate([a[3:], a[:3]])[None])


def xslit_line_subspace(slit1: ArrayLike, slit2: ArrayLike) -> NDArray[np.float64]:
    """Orthonormal basis (6,4) of the [d, m] 6-vectors of all lines meeting two skew slits.

    The slits are degenerate (ValueError) when they meet or are parallel: their reciprocal
    product (unit directions: distance times the sine of their angle) is below ``1e-9`` of
    the larger moment ``|m|``. The distance between two lines is at most the sum of their
    distances ``|m|`` from the origin, so the test does not depend on the scene's unit.
    """
    fn = "xslit_line_subspace"
    a = _line(fn, "slit1", slit1)
    b = _line(fn, "slit2", slit2)
    if abs(a[:3] @ b[3:] + b[:3] @ a[3:]) <= XSLIT_SKEW_TOL * max(np.linalg.norm(a[3:]), np.linalg.norm(b[3:])):
        raise ValueError(f"{fn}: slit1 and slit2 must be skew (they meet or are parallel)")
    W = np.stack([np.concatenate([a[3:], a[:3]]), np.concatenate([b[3:], b[:3]])])
    return _complement(fn, W)


def central_line_subspace(center: ArrayLike = (0.0, 0.0, 0.0)) -> NDArray[np.float64]:
    """Orthonormal basis (6,3) of the [d, m] 6-vectors of all lines through ``center`` (3,):
    ``{[d, c x d]}``."""
    c = as_float_array("central_line_subspace", "center", center, (3,))
    C = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
    Q, _ = np.linalg.qr(np.vstack([np.eye(3), C]))
    return Q


def _bases(func: str, bases: Sequence[ArrayLike], n: int) -> list[NDArray[np.float64]]:
    if len(bases) != n:
        raise ValueError(f"{func}: need one line basis per view ({n}), got {len(bases)}")
    return [as_float_array(func, f"bases[{i}]", B, (6, None)) for i, B in enumerate(bases)]


def _kron(Bs: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
    """``B_1 (x) ... (x) B_n``: maps restricted coordinates to the C-order raveled tensor index."""
    K = Bs[0]
    for B in Bs[1:]:
        K = np.kron(K, B)
    return K


def restrict_tensor(T: ArrayLike, bases: Sequence[ArrayLike]) -> NDArray[np.float64]:
    """The tensor seen by rays in the subspaces: ``T`` contracted with ``B_i`` on axis i.

    Args:
        T: (6,)*n tensor; bases: n arrays (6, k_i).
    Returns:
        (k_1, ..., k_n); the form of rays ``L_i = B_i y_i`` equals its form of the y_i.
    """
    fn = "restrict_tensor"
    T = as_float_array(fn, "T", T)
    Bs = _bases(fn, bases, T.ndim)
    out = T
    for i, B in enumerate(Bs):
        out = np.moveaxis(np.tensordot(out, B, axes=([i], [0])), -1, i)
    return out


def restricted_dimension(rows: Sequence[Sequence[int]], bases: Sequence[ArrayLike], *, convention: str = "dm") -> tuple[int, int]:
    """(dim V, dim of V restricted to the subspaces) for a non-central row selection.

    Linear estimation from rays in the subspaces then has ``dim V|_W`` unknowns and needs
    ``dim V|_W - 1`` generic correspondences; the generic estimator (in V) sees a null space of
    dimension ``dim V - dim V|_W + 1`` from such rays.
    """
    fn = "restricted_dimension"
    sel = _check_rows(fn, rows, len(rows), 4)
    Bs = _bases(fn, bases, len(sel))
    V = tensor_subspace(sel, convention=convention)
    R = _kron(Bs).T @ V
    s = np.linalg.svd(R, compute_uv=False)  # <= 1: V and the bases are orthonormal
    return V.shape[1], int(np.sum(s > 1e-9))


def estimate_generalized_essential_axial(L1: ArrayLike, L2: ArrayLike, *, relative_tol: float = 1e-8,
                                         axis_tol: float = 1e-6) -> "GeneralizedEssentialEstimate":
    """Relative pose of two axial cameras from >= 16 correspondences (16-point linear method).

    Each camera's rays must meet its own z-axis (``m_z = 0``; move the axis there with a rigid
    change of frame first). Then R_33 multiplies only ``d2_z m1_z`` and ``m2_z d1_z`` and is
    unobservable (the generic 17-point system has a 2-dimensional null space); the 17 other
    unknowns of ``[[E, R], [R, 0]]`` are estimated linearly, R_33 is completed from the
    rotation constraint ``r_3 = r_1 x r_2`` (for ``s R``: ``s R_33 = (s r_1 x s r_2)_z / s``),
    and the pose is read off as in the generic case.

    Args:
        L1, L2: (N,6) [d, m] rays in each camera's frame, all meeting that frame's z-axis.
        axis_tol: largest allowed ``|m_z|`` of a unit-direction ray (scene units).

    Returns:
        :class:`~raycam.tensors.estimation.GeneralizedEssentialEstimate` (``null_dim`` of the
        17-unknown system: 1 for exact generic axial data).
    """
    from .construction import generalized_essential_matrix
    from .estimation import (
        GeneralizedEssentialEstimate,
        _line_pairs,
        _normalize,
        estimate_tensor,
        relative_pose_from_generalized_essential,
    )

    fn = "estimate_generalized_essential_axial"
    pair = _line_pairs(fn, L1, L2)
    for name, L in zip(("L1", "L2"), pair):
        bad = np.flatnonzero(np.abs(_normalize(L)[:, 5]) > axis_tol)
        if bad.size:
            raise ValueError(f"{fn}: rays of {name} must meet the z-axis (m_z = 0), got |m_z| > {axis_tol} at row {bad[0]}")
    B = axial_line_subspace()
    est = estimate_tensor(pair, ((0, 1, 2, 3), (0, 1, 2, 3)), relative_tol=relative_tol, line_bases=[B, B])
    nan = np.full((6, 6), np.nan)
    if not est.valid:
        return GeneralizedEssentialEstimate(nan, None, False, est.null_dim, est.singular_values, nan)
    E = (B @ est.tensor @ B.T).T  # L2^T E L1 layout; entries with m_z are 0 (unobserved)
    R = np.zeros((3, 3))
    R[:, :2], R[:2, :] = E[:3, 3:5], E[3:5, :3]  # columns from d2^T R m1, rows from m2^T R d1
    R[:2, :2] = 0.5 * (E[:3, 3:5][:2] + E[3:5, :3][:, :2])
    s = np.sqrt(0.5 * (R[:, 0] @ R[:, 0] + R[:, 1] @ R[:, 1]))
    if s == 0:
        return GeneralizedEssentialEstimate(nan, None, False, est.null_dim, est.singular_values, nan)
    # R holds s R_true with unknown sign of s: complete for both and keep the scaled rotation
    cands = []
    for sign in (1.0, -1.0):
        Rc = R.copy()
        Rc[2, 2] = np.cross(R[:, 0], R[:, 1])[2] / (sign * s)
        sv = np.linalg.svd(Rc, compute_uv=False)
        cands.append((np.ptp(sv) if np.linalg.det(Rc) * sign > 0 else np.inf, Rc))
    R = min(cands, key=lambda c: c[0])[1]
    E_full = E.copy()
    E_full[:3, 3:] = R
    E_full[3:, :3] = R
    pose = relative_pose_from_generalized_essential(E_full)
    return GeneralizedEssentialEstimate(generalized_essential_matrix(pose), pose, True, est.null_dim, est.singular_values, E_full / np.linalg.norm(E_full))
