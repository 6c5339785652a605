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

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array
from .construction import _check_rows
from .estimation import tensor_subspace

__all__ = [
    "axial_line_subspace",
    "xslit_line_subspace",
    "central_line_subspace",
    "restrict_tensor",
    "restricted_dimension",
]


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
    """Orthonormal basis (6,4) of the [d, m] 6-vectors of all lines meeting two skew slits."""
    fn = "xslit_line_subspace"
    a = _line(fn, "slit1", slit1)
    b = _line(fn, "slit2", slit2)
    if abs(a[:3] @ b[3:] + b[:3] @ a[3:]) < 1e-12:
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
    K = Bs[0]
    for B in Bs[1:]:
        K = np.kron(K, B)
    R = K.T @ V
    s = np.linalg.svd(R, compute_uv=False)
    return V.shape[1], int(np.sum(s > 1e-9 * s[0]))
