"""Absolute orientation: the similarity or rigid motion that best aligns two point sets."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._validate import as_float_array, check_same_length
from .poses import Pose

__all__ = ["absolute_orientation"]


def absolute_orientation(
    points_a: ArrayLike,
    points_b: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    with_scale: bool = False,
) -> tuple[Pose, float]:
    """Least-squares ``b_from_a`` with ``points_b ~ s * R @ points_a + t`` (Horn / Umeyama).

    Minimises ``sum_i w_i ||points_b[i] - (s R points_a[i] + t)||^2`` in closed form.

    Args:
        points_a: (N,3) points in frame a.
        points_b: (N,3) the same points in frame b.
        weights: (N,) non-negative weights (default all 1).
        with_scale: estimate the scale s as well (Umeyama); otherwise s = 1.

    Returns:
        b_from_a: the rigid part (R, t) of the transform; with a scale, ``t`` includes it so
            that ``points_b ~ s R a + t``.
        scale: s (1.0 when ``with_scale`` is False).

    Raises:
        ValueError: fewer than 3 points, all (weighted) points collinear, or bad shapes.

    References:
        S. Umeyama, "Least-squares estimation of transformation parameters between two point
        patterns", TPAMI 1991.
    """
    fn = "absolute_orientation"
    a = as_float_array(fn, "points_a", points_a, (None, 3))
    b = as_float_array(fn, "points_b", points_b, (None, 3))
    n = check_same_length(fn, points_a=a, points_b=b)
    if weights is None:
        w = np.ones(n)
    else:
        w = as_float_array(fn, "weights", weights, (n,))
        if np.any(w < 0):
            raise ValueError(f"{fn}: weights must be non-negative")
    if np.count_nonzero(w) < 3:
        raise ValueError(f"{fn}: needs at least 3 points with non-zero weight, got {np.count_nonzero(w)}")
    w = w / w.sum()
    ca = w @ a
    cb = w @ b
    A = a - ca
    B = b - cb
    cov = (B * w[:, None]).T @ A
    var_a = float(w @ np.einsum("ij,ij->i", A, A))
    # collinear (or coincident) points: the centred set has rank <= 1
    sa = np.linalg.svd((A * np.sqrt(w)[:, None]), compute_uv=False)
    if sa[0] == 0 or sa[1] <= 1e-10 * sa[0]:
        raise ValueError(f"{fn}: points_a are collinear or coincident; a rotation is not determined")
    U, S, Vt = np.linalg.svd(cov)
    D = np.ones(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        D[2] = -1.0
    R = (U * D) @ Vt
    s = float((S * D).sum() / var_a) if with_scale else 1.0
    t = cb - s * R @ ca
    return Pose(R, t, check=False), s
