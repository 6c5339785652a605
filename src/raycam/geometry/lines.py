"""Plücker line coordinates.

raycam's internal convention (DESIGN.md) is the 6-vector ``L = [d, m]`` with direction d and
moment ``m = o x d`` for any point o on the line; X is on the line iff ``X x d = m``. Lines are
homogeneous: L and s*L (s != 0) are the same line; functions here normalise to ``|d| = 1``
where they create lines, and accept any scale where they consume them.

The seed paper's equation (2) builds the 6-vector from two homogeneous points A, B as
``[A4 b - B4 a, b x a]`` (a, b the first three coordinates), which for finite points is
``[d, -m]``; convert explicitly with
:func:`plucker_to_seed` / :func:`plucker_from_seed`, never silently.

All functions are batched: lines (...,6), points (...,3).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, finite_result, unit_vectors
from .poses import Pose, hat

__all__ = [
    "plucker_from_rays",
    "plucker_from_points",
    "plucker_from_homogeneous_seed",
    "plucker_to_seed",
    "plucker_from_seed",
    "plucker_matrix",
    "klein_residual",
    "is_on_klein_quadric",
    "line_motion_matrix",
    "transform_lines",
    "reciprocal_product",
    "lines_intersect",
    "closest_points",
    "line_distance",
    "point_line_distance",
    "point_on_line",
    "normalize_lines",
]


def _lines(func: str, L: ArrayLike, name: str = "L") -> NDArray[np.float64]:
    L = as_float_array(func, name, L)
    if L.shape[-1:] != (6,):
        raise ValueError(f"{func}: {name} must have shape (...,6), got {L.shape}")
    return L


def _vec3(func: str, v: ArrayLike, name: str) -> NDArray[np.float64]:
    v = as_float_array(func, name, v)
    if v.shape[-1:] != (3,):
        raise ValueError(f"{func}: {name} must have shape (...,3), got {v.shape}")
    return v


def normalize_lines(L: ArrayLike) -> NDArray[np.float64]:
    """Scale lines to unit direction (sign kept). Lines at infinity (d = 0) raise."""
    L = _lines("normalize_lines", L)
    n = np.linalg.norm(L[..., :3], axis=-1, keepdims=True)
    if np.any(n == 0):
        raise ValueError("normalize_lines: a line has zero direction (line at infinity)")
    return L / n


def plucker_from_rays(origins: ArrayLike, directions: ArrayLike) -> NDArray[np.float64]:
    """Lines ``[d, o x d]`` with unit d, from ray origins and directions (...,3).

    Directions of any finite non-zero length (1e-320 to 1e308) are normalised exactly.

    Raises:
        ValueError: bad shapes, NaN/inf, a zero direction, or origins so large (~1e308) that
            the moment overflows.
    """
    fn = "plucker_from_rays"
    o = _vec3(fn, origins, "origins")
    d = unit_vectors(fn, "directions", _vec3(fn, directions, "directions"))
    with np.errstate(over="ignore", invalid="ignore"):
        m = np.cross(o, d)
    finite_result(fn, "the moment origins x directions", m, "origins must be below ~1e307 in magnitude")
    return np.concatenate(np.broadcast_arrays(d, m), axis=-1)


def plucker_from_points(p: ArrayLike, q: ArrayLike) -> NDArray[np.float64]:
    """The line through p and q, directed from p to q, with unit direction."""
    fn = "plucker_from_points"
    p = _vec3(fn, p, "p")
    q = _vec3(fn, q, "q")
    with np.errstate(over="ignore", invalid="ignore"):
        d = q - p
    finite_result(fn, "q - p", d, "p and q must be below ~1e307 in magnitude")
    if np.any(~np.any(d, axis=-1)):
        raise ValueError(f"{fn}: p and q coincide")
    d = unit_vectors(fn, "q - p", d)
    with np.errstate(over="ignore", invalid="ignore"):
        m = np.cross(p, d)
    finite_result(fn, "the moment p x d", m, "p must be below ~1e307 in magnitude")
    return np.concatenate(np.broadcast_arrays(d, m), axis=-1)


def plucker_from_homogeneous_seed(A: ArrayLike, B: ArrayLike) -> NDArray[np.float64]:
    """The seed's equation (2): the 6-vector of the line through homogeneous points A, B (...,4).

    Returns the *seed's* coordinates ``[A4 B1 - A1 B4, A4 B2 - A2 B4, A4 B3 - A3 B4,
    A3 B2 - A2 B3, A1 B3 - A3 B1, A2 B1 - A1 B2]``, unnormalised. For finite points with
    A4 = B4 = 1 this is ``[b - a, -(a x b)] = [d, -m]``. Use :func:`plucker_from_seed` to get
    raycam's ``[d, m]``.
    """
    A = as_float_array("plucker_from_homogeneous_seed", "A", A)
    B = as_float_array("plucker_from_homogeneous_seed", "B", B)
    if A.shape[-1:] != (4,) or B.shape[-1:] != (4,):
        raise ValueError(f"plucker_from_homogeneous_seed: A and B must have shape (...,4), got {A.shape} and {B.shape}")
    a, a4 = A[..., :3], A[..., 3:]
    b, b4 = B[..., :3], B[..., 3:]
    return np.concatenate([a4 * b - b4 * a, -np.cross(a, b)], axis=-1)


def plucker_to_seed(L: ArrayLike) -> NDArray[np.float64]:
    """raycam ``[d, m]`` -> the seed's ``[d, -m]``."""
    L = _lines("plucker_to_seed", L)
    return np.concatenate([L[..., :3], -L[..., 3:]], axis=-1)


def plucker_from_seed(L_seed: ArrayLike) -> NDArray[np.float64]:
    """The seed's ``[d, -m]`` -> raycam ``[d, m]`` (the map is its own inverse)."""
    L = _lines("plucker_from_seed", L_seed, "L_seed")
    return np.concatenate([L[..., :3], -L[..., 3:]], axis=-1)


def plucker_matrix(L: ArrayLike) -> NDArray[np.float64]:
    """The skew 4x4 Plücker matrix ``A B^T - B A^T`` of the line (seed section 6.2).

    For L = [d, m] it is ``[[-[m]x, -d], [d^T, 0]]``: the matrix ``A B^T - B A^T`` of the
    homogeneous points A = (a, 1), B = (a + d, 1) of the line, which is the same (up to scale)
    for any two points chosen. Shape (...,6) -> (...,4,4).
    """
    L = _lines("plucker_matrix", L)
    d, m = L[..., :3], L[..., 3:]
    M = np.zeros(L.shape[:-1] + (4, 4))
    M[..., :3, :3] = -hat(m)
    M[..., :3, 3] = -d
    M[..., 3, :3] = d
    return M


def klein_residual(L: ArrayLike) -> NDArray[np.float64]:
    """``d . m / (|d| |m| + |d|^2)``: zero iff the 6-vector is a line (Klein quadric)."""
    L = _lines("klein_residual", L)
    d, m = L[..., :3], L[..., 3:]
    nd = np.linalg.norm(d, axis=-1)
    nm = np.linalg.norm(m, axis=-1)
    return np.einsum("...i,...i->...", d, m) / (nd * nm + nd * nd + (nd == 0))


def is_on_klein_quadric(L: ArrayLike, tol: float = 1e-9) -> NDArray[np.bool_]:
    """Whether each 6-vector satisfies the Plücker constraint d . m = 0 (relative ``tol``)."""
    return np.abs(klein_residual(L)) <= tol


def line_motion_matrix(b_from_a: Pose) -> NDArray[np.float64]:
    """The 6x6 matrix mapping lines of frame a to frame b: ``L_b = T @ L_a``.

    With x_b = R x_a + t: d_b = R d_a and m_b = R m_a + [t]x R d_a, so
    ``T = [[R, 0], [[t]x R, R]]``. Batched poses give (B,6,6).
    """
    R, t = b_from_a.R, b_from_a.t
    T = np.zeros(R.shape[:-2] + (6, 6))
    T[..., :3, :3] = R
    T[..., 3:, 3:] = R
    T[..., 3:, :3] = hat(t) @ R
    return T


def transform_lines(b_from_a: Pose, L_a: ArrayLike) -> NDArray[np.float64]:
    """Lines (...,6) in frame a -> frame b."""
    L = _lines("transform_lines", L_a, "L_a")
    R, t = b_from_a.R, b_from_a.t
    d = L[..., :3] @ R.T if R.ndim == 2 else np.einsum("bij,b...j->b...i", R, L[..., :3])
    m = L[..., 3:] @ R.T if R.ndim == 2 else np.einsum("bij,b...j->b...i", R, L[..., 3:])
    tt = t if R.ndim == 2 else t.reshape(t.shape[:1] + (1,) * (d.ndim - 2) + (3,))
    return np.concatenate([d, m + np.cross(tt, d)], axis=-1)


def reciprocal_product(L1: ArrayLike, L2: ArrayLike) -> NDArray[np.float64]:
    """``d1 . m2 + d2 . m1``: zero iff the lines are coplanar (they meet, or are parallel).

    For unit directions its magnitude is ``distance * |sin(angle)|`` between the lines.
    """
    a = _lines("reciprocal_product", L1, "L1")
    b = _lines("reciprocal_product", L2, "L2")
    return np.einsum("...i,...i->...", a[..., :3], b[..., 3:]) + np.einsum("...i,...i->...", b[..., :3], a[..., 3:])


def point_on_line(L: ArrayLike) -> NDArray[np.float64]:
    """The point of each line closest to the origin: ``d x m / |d|^2``."""
    L = _lines("point_on_line", L)
    d, m = L[..., :3], L[..., 3:]
    return np.cross(d, m) / np.einsum("...i,...i->...", d, d)[..., None]


def closest_points(L1: ArrayLike, L2: ArrayLike, *, parallel_tol: float = 1e-12) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]]:
    """Closest points p1 on L1 and p2 on L2 (...,3), and a mask of (near-)parallel pairs.

    For parallel pairs the closest points are not unique; p1 is then the point of L1 nearest
    the origin and p2 its foot on L2.
    """
    a = normalize_lines(_lines("closest_points", L1, "L1"))
    b = normalize_lines(_lines("closest_points", L2, "L2"))
    d1, d2 = a[..., :3], b[..., :3]
    o1, o2 = point_on_line(a), point_on_line(b)
    c = np.einsum("...i,...i->...", d1, d2)
    w = o1 - o2
    e = np.einsum("...i,...i->...", d1, w)
    f = np.einsum("...i,...i->...", d2, w)
    den = 1.0 - c * c
    parallel = den <= parallel_tol
    den_safe = np.where(parallel, 1.0, den)
    s = np.where(parallel, 0.0, (c * f - e) / den_safe)
    u = np.where(parallel, f, (f - c * e) / den_safe)
    p1 = o1 + s[..., None] * d1
    p2 = o2 + u[..., None] * d2
    return p1, p2, parallel


def line_distance(L1: ArrayLike, L2: ArrayLike) -> NDArray[np.float64]:
    """Shortest distance between lines (...,6); parallel lines handled.

    Pairs closer to parallel than ``closest_points``' ``parallel_tol`` (an angle of ~1e-6) are
    measured as parallel lines: exact for parallel lines, but for lines that meet at such an
    angle it depends on the frame by up to the angle times their distance from the origin.
    """
    p1, p2, _ = closest_points(_lines("line_distance", L1, "L1"), _lines("line_distance", L2, "L2"))
    return np.linalg.norm(p1 - p2, axis=-1)


def point_line_distance(points: ArrayLike, L: ArrayLike) -> NDArray[np.float64]:
    """Distance from points (...,3) to lines (...,6): ``|X x d - m| / |d|``."""
    X = _vec3("point_line_distance", points, "points")
    L = _lines("point_line_distance", L)
    d, m = L[..., :3], L[..., 3:]
    return np.linalg.norm(np.cross(X, d) - m, axis=-1) / np.linalg.norm(d, axis=-1)


def lines_intersect(L1: ArrayLike, L2: ArrayLike, *, tol: float = 1e-9) -> NDArray[np.bool_]:
    """Whether line pairs are coplanar (meet or are parallel): reciprocal product ~ 0.

    ``tol`` is relative to ``|d1| |m2| + |d2| |m1|`` (a scale- and unit-free test).
    """
    a = _lines("lines_intersect", L1, "L1")
    b = _lines("lines_intersect", L2, "L2")
    scale = (np.linalg.norm(a[..., :3], axis=-1) * np.linalg.norm(b[..., 3:], axis=-1)
             + np.linalg.norm(b[..., :3], axis=-1) * np.linalg.norm(a[..., 3:], axis=-1))
    return np.abs(reciprocal_product(a, b)) <= tol * np.maximum(scale, 1e-300)
