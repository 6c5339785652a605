"""Least-squares fits of the entities of seed Table 1 (points, lines, a plane) to a ray set.

Everything here works in the *normalised frame* of :class:`Frame`: scene coordinates
``x' = (x - centre) / scale``, so the rays have unit spread and the scene scale is 1. The
caller (:func:`raycam.classify.classify`) builds the frame and maps the fitted entities and
residuals back to scene units.

Residuals are the distances of each ray from the entities of a class, one component per
constraint the class puts on a ray (its codimension in the 4-dimensional space of lines):

- point C: the 3-vector ``(I - d d^T)(C - o)`` from the ray to C (2 independent components,
  its norm is the ray-point distance);
- finite line W = [e, mu]: the signed ray-line distance ``(d . mu + e . m) / |d x e|``
  (the reciprocal product over the sine of the angle; 1 component);
- line at infinity [0, n] (the direction plane with normal n): ``d . n / sqrt(2)``, the sine
  of the angle between the ray and the plane times the scene scale 1 over sqrt(2) (1
  component): the direction error of a ray through two points one scene scale apart, each
  displaced by sigma, is sqrt(2) sigma per axis;
- point at infinity e (all rays parallel to e): ``(d x e) / sqrt(2)`` (2 components), idem;
- plane (n, c): the signed distances from the plane of two points of the ray: its origin and
  the point 1 (the scene scale) further along it, where a calibration measures a ray
  (2 components).

Every fit takes the frame and the noise level sigma (normalised units; only the x-slit uses
it) and returns a :class:`Fit`; the squared residual norms per ray are in
``sq_residuals`` (normalised units squared).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..geometry import closest_points
from ..triangulate import triangulate_midpoint

__all__ = [
    "Frame",
    "Fit",
    "klein_project",
    "line_set_null_space",
    "line_distances",
    "line_distances_jacobian",
    "fit_central",
    "fit_axial",
    "fit_x_slit",
    "fit_plane",
    "fit_central_1d",
    "fit_single_ray",
    "fit_two_coplanar_lines",
    "skewness",
    "SKEW_Z",
]

SKEW_Z = 5.0
"""An x-slit fit is proper only if the skewness of its slits (:func:`skewness`: distance times
sine of the angle) exceeds this many of its standard errors (propagated from the ray noise
through the fit): otherwise the slits are coplanar (two-coplanar-lines) or coincident (axial)
within the noise, a degenerate x-slit, and the fit is marked invalid."""

# |d x e| below this counts as parallel: the ray meets the line at infinity (projectively),
# the residual is then the reciprocal product itself (which is ~0 for a parallel pair).
_SIN_MIN = 1e-9
# a root of the line fit with |e| / |W| below this (the line is > 10 scene scales away) is
# also tried as a line at infinity
_FAR_LINE = 0.1


@dataclass(frozen=True)
class Frame:
    """Rays in the normalised frame ``x' = (x - centre) / scale``.

    Attributes:
        centre: (3,) scene-frame centre (the centroid of the ray origins).
        scale: scene scale (scene units per normalised unit).
        o: (N,3) ray origins, normalised frame.
        d: (N,3) unit directions.
        m: (N,3) moments ``o x d`` (normalised frame).
        feet: (N,3) the point of each ray nearest the normalised origin.
    """

    centre: NDArray[np.float64]
    scale: float
    o: NDArray[np.float64]
    d: NDArray[np.float64]
    m: NDArray[np.float64] = field(init=False)
    feet: NDArray[np.float64] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "m", np.cross(self.o, self.d))
        object.__setattr__(self, "feet", self.o - np.einsum("ij,ij->i", self.o, self.d)[:, None] * self.d)

    @property
    def n(self) -> int:
        return self.o.shape[0]

    def to_scene_points(self, X: NDArray[np.float64]) -> NDArray[np.float64]:
        return self.centre + self.scale * X.reshape(-1, 3)

    def to_scene_lines(self, W: NDArray[np.float64]) -> NDArray[np.float64]:
        """Lines (k,6) normalised -> scene; finite ones get |d| = 1, at infinity [0, unit n]."""
        out = []
        for w in W.reshape(-1, 6):
            e, mu = w[:3], w[3:]
            ne = np.linalg.norm(e)
            if ne == 0.0:
                out.append(np.concatenate([np.zeros(3), mu / np.linalg.norm(mu)]))
                continue
            e, mu = e / ne, mu / ne
            p = self.centre + self.scale * np.cross(e, mu)  # point of the line nearest the centre
            out.append(np.concatenate([e, np.cross(p, e)]))
        return np.array(out).reshape(-1, 6)


@dataclass(frozen=True)
class Fit:
    """Entities of one class fitted to the rays, in the normalised frame.

    Attributes:
        points: (k,3) finite points.
        points_at_infinity: (j,3) unit directions of points at infinity.
        lines: (l,6) lines [e, mu]; a row with e = 0 is a line at infinity.
        sq_residuals: (N,) squared norm of each ray's residual vector.
    """

    points: NDArray[np.float64]
    points_at_infinity: NDArray[np.float64]
    lines: NDArray[np.float64]
    sq_residuals: NDArray[np.float64]
    valid: bool = True

    @property
    def rss(self) -> float:
        return float(np.sum(self.sq_residuals))


def _fit(points=(), points_at_infinity=(), lines=(), res=None, valid=True) -> Fit:
    return Fit(np.array(points, dtype=float).reshape(-1, 3), np.array(points_at_infinity, dtype=float).reshape(-1, 3),
               np.array(lines, dtype=float).reshape(-1, 6), res, valid)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v)


def _refine(fun, x0: NDArray[np.float64], jac=None) -> NDArray[np.float64]:
    """Levenberg-Marquardt on a residual function (gauge freedoms are damped, not removed);
    ``jac`` is the analytic Jacobian, forward differences without it."""
    from scipy.optimize import least_squares  # here, not at import: scipy.optimize costs 0.3-2 s to import

    r0 = fun(x0)
    if not np.all(np.isfinite(r0)) or r0.size < x0.size:
        return x0
    sol = least_squares(fun, x0, jac=jac or (lambda x: _forward_jacobian(fun, x)), method="lm",
                        xtol=1e-10, ftol=1e-12, gtol=1e-12, max_nfev=100)
    return sol.x if np.sum(sol.fun**2) <= np.sum(r0**2) else x0


def _forward_jacobian(fun, x: NDArray[np.float64]) -> NDArray[np.float64]:
    """Forward-difference Jacobian (cheaper than scipy's generic one for these small problems)."""
    f0 = fun(x)
    J = np.empty((f0.size, x.size))
    for j in range(x.size):
        h = 1e-8 * max(1.0, abs(x[j]))
        xj = x.copy()
        xj[j] += h
        J[:, j] = (fun(xj) - f0) / h
    return J


def _eig(M: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    w, V = np.linalg.eigh(M)
    return w, V  # ascending


_HALF_SQRT2 = np.sqrt(0.5)

# ---------------------------------------------------------------- residuals

def _on_quadric(W: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The line used for a 6-vector W = [e, mu]: e and mu made orthogonal by removing the
    component of mu along e (the identity on the Klein quadric)."""
    e, mu = W[:3], W[3:]
    ee = float(e @ e)
    return e, (mu - (e @ mu) / ee * e if ee > 0 else mu)


def point_offsets(C: NDArray[np.float64], fr: Frame) -> NDArray[np.float64]:
    """(N,3) vectors from each ray to the point C (their norms are the distances)."""
    v = C - fr.o
    return v - np.einsum("ij,ij->i", v, fr.d)[:, None] * fr.d


def line_distances(W: NDArray[np.float64], fr: Frame) -> NDArray[np.float64]:
    """(N,) signed ray-line distances for a finite line W = [e, mu] (any scale; the moment is
    made orthogonal to e first, i.e. W is taken on the Klein quadric)."""
    e, mu = _on_quadric(W)
    ee = float(e @ e)
    if ee == 0.0:
        return np.full(fr.n, np.inf)
    sin = np.linalg.norm(np.cross(fr.d, e), axis=1)
    return (fr.d @ mu + fr.m @ e) / np.maximum(sin, _SIN_MIN * np.sqrt(ee))


def line_distances_jacobian(W: NDArray[np.float64], fr: Frame) -> NDArray[np.float64]:
    """(N,6) derivatives of :func:`line_distances` with respect to W = [e, mu].

    With g = d . mu' + m . e (mu' = mu - (e . mu / e . e) e) and h = |d x e|, r = g / h:
    dg/dmu = d - (d . e / e . e) e, dg/de = m - (mu (d . e) + (e . mu) d) / e.e
    + 2 (e . mu)(d . e) e / (e . e)^2, dh/de = (e - (d . e) d) / h.
    """
    e, mu = W[:3], W[3:]
    ee, em = float(e @ e), float(e @ mu)
    if ee == 0.0:  # a line at infinity has no finite distance (line_distances gives inf)
        return np.zeros((fr.n, 6))
    de = fr.d @ e
    mup = mu - em / ee * e
    h = np.maximum(np.sqrt(np.maximum(ee - de * de, 0.0)), _SIN_MIN * np.sqrt(ee))
    g = fr.d @ mup + fr.m @ e
    dg_dmu = fr.d - (de / ee)[:, None] * e
    dg_de = fr.m - (np.outer(de, mu) + em * fr.d) / ee + (2 * em * de / ee**2)[:, None] * e
    dh_de = (e - de[:, None] * fr.d) / h[:, None]
    J = np.empty((fr.n, 6))
    J[:, :3] = dg_de / h[:, None] - (g / h**2)[:, None] * dh_de
    J[:, 3:] = dg_dmu / h[:, None]
    return J


def infinite_line_residuals(n: NDArray[np.float64], fr: Frame) -> NDArray[np.float64]:
    """(N,) sine of the angle between each ray and the direction plane with normal n, / sqrt 2."""
    return fr.d @ _unit(n) * _HALF_SQRT2


def plane_residuals(n: NDArray[np.float64], c: float, fr: Frame) -> NDArray[np.float64]:
    """(N,2) signed distances from the plane n.x = c (n unit) of the points o and o + d."""
    base = fr.o @ n - c
    return np.stack([base, base + fr.d @ n], axis=1)


# ---------------------------------------------------------------- line algebra

def klein_project(W: NDArray[np.float64]) -> NDArray[np.float64]:
    """The nearest 6-vector with e . mu = 0 to W = [e, mu], up to scale (unit norm out).

    With u = e + mu, v = e - mu the constraint is |u| = |v|; the nearest point keeps the
    directions of u and v and gives both the mean length.
    """
    e, mu = W[:3], W[3:]
    u, v = e + mu, e - mu
    nu, nv = np.linalg.norm(u), np.linalg.norm(v)
    r = 0.5 * (nu + nv)
    u = u * (r / nu) if nu > 0 else u
    v = v * (r / nv) if nv > 0 else v
    out = np.concatenate([0.5 * (u + v), 0.5 * (u - v)])
    return out / np.linalg.norm(out)


def line_set_null_space(fr: Frame) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """SVD of the reciprocal-product system: row i of A is [m_i, d_i], so that
    ``A @ [e, mu] = d_i . mu + e . m_i`` vanishes iff the line [e, mu] meets ray i.

    Returns:
        singular values (6,) ascending and the matching right singular vectors (6,6) as rows.
    """
    A = np.concatenate([fr.m, fr.d], axis=1)
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    return s[::-1], Vt[::-1]


def _pencil_on_quadric(W1: NDArray[np.float64], W2: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """Lines a W1 + b W2 of the pencil on the Klein quadric: the real roots of
    ``a^2 q11 + 2 a b q12 + b^2 q22 = 0`` with ``q_jk = (e_j . mu_k + e_k . mu_j) / 2``.

    Two real roots for two skew (or distinct) lines; an (almost) double root when the pencil
    lies on the quadric (two coplanar lines) or just touches it. Complex roots give [].
    """
    def q(A, B):
        return 0.5 * (A[:3] @ B[3:] + B[:3] @ A[3:])

    q11, q12, q22 = q(W1, W1), q(W1, W2), q(W2, W2)
    disc = q12 * q12 - q11 * q22
    if disc < 0:
        return []
    # t = a / b solves q11 t^2 + 2 q12 t + q22 = 0; the stable pair of roots, homogeneous
    big = -(q12 + np.copysign(np.sqrt(disc), q12))
    if big == 0.0:  # q12 = 0 and q11 q22 = 0: a double root at W1 (q11 = 0) or W2
        roots = [(1.0, 0.0)] * 2 if q11 == 0.0 else [(0.0, 1.0)] * 2
    else:
        roots = [(big, q11), (q22, big)]
    return [_unit(a * W1 + b * W2) for a, b in roots]


# ---------------------------------------------------------------- line-set refinement

def _refine_lines(fr: Frame, lines: list[NDArray[np.float64]], at_infinity: list[bool],
                  sigma: float = 0.0) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Refine lines (finite: 6 params; at infinity: a 3-vector normal) to minimise the summed
    squared ray-line residuals. Returns the lines (k,6), the residuals (N,k) and, for two
    lines, the standard error of their :func:`skewness` under residual noise ``sigma``
    (first-order propagation of the covariance ``sigma^2 (J^T J)^+``; NaN otherwise)."""
    sizes = [3 if inf else 6 for inf in at_infinity]

    def unpack(x):
        out, i = [], 0
        for sz in sizes:
            out.append(x[i:i + sz])
            i += sz
        return out

    def resid(x):
        cols = [infinite_line_residuals(p, fr) if inf else line_distances(p, fr) for p, inf in zip(unpack(x), at_infinity)]
        return np.stack(cols, axis=1)

    def jac(x):
        J = np.zeros((fr.n, len(sizes), x.size))
        i = 0
        for j, (p, inf) in enumerate(zip(unpack(x), at_infinity)):
            if inf:
                nn = np.linalg.norm(p)
                u = p / nn
                J[:, j, i:i + 3] = (fr.d - np.outer(fr.d @ u, u)) * (_HALF_SQRT2 / nn)
            else:
                J[:, j, i:i + 6] = line_distances_jacobian(p, fr)
            i += sizes[j]
        return J.reshape(-1, x.size)

    def as_lines(x):
        return np.array([np.concatenate([np.zeros(3), _unit(p)]) if inf else _unit(np.concatenate(_on_quadric(p)))
                         for p, inf in zip(unpack(x), at_infinity)])

    x0 = np.concatenate([w[3:] if inf else w for w, inf in zip(lines, at_infinity)])
    x = _refine(lambda x: resid(x).ravel(), x0, jac=jac)
    L = as_lines(x)
    std = float("nan")
    if len(sizes) == 2 and sigma > 0:
        g = _forward_jacobian(lambda y: np.array([skewness(*as_lines(y))]), x)[0]
        J = jac(x)
        cov = sigma * sigma * np.linalg.pinv(J.T @ J, rcond=1e-12, hermitian=True)
        std = float(np.sqrt(max(g @ cov @ g, 0.0)))
    return L, resid(x), std


def _best_line_set(fr: Frame, inits: list[list[NDArray[np.float64]]], sigma: float | None = None) -> Fit:
    """Refine every initial line set, also trying far lines as lines at infinity; keep the one
    of least RSS. With ``sigma`` (two lines), prefer pairs whose skewness exceeds SKEW_Z
    standard errors: a pair of coincident or coplanar lines is a degenerate x-slit, and the
    fit is marked ``valid = False`` when no proper pair is found."""
    found = []
    for lines in inits:
        flags = [False] * len(lines)
        variants = [flags]
        for j, w in enumerate(lines):
            if np.linalg.norm(w[:3]) < _FAR_LINE * np.linalg.norm(w):
                variants.append(flags[:j] + [True] + flags[j + 1:])
        for fl in variants:
            L, r, std = _refine_lines(fr, lines, fl, sigma or 0.0)
            rss = float(np.sum(r**2))
            if np.isfinite(rss):
                ok = sigma is None or skewness(L[0], L[1]) > max(SKEW_Z * std, 1e-12)
                found.append((not ok, rss, L, r))
    bad, rss, L, r = min(found, key=lambda f: (f[0], f[1]))
    return _fit(lines=L, res=np.sum(r**2, axis=1), valid=not bad)


def skewness(L1: NDArray[np.float64], L2: NDArray[np.float64]) -> float:
    """Normalised-frame length measuring how skew two lines are: |reciprocal product| with unit
    directions (distance times sine of the angle); for a line at infinity [0, n] and a finite
    line, the sine of the angle between the line and the planes, / sqrt 2 (zero iff coplanar)."""
    def unit_dir(L):
        ne = np.linalg.norm(L[:3])
        return L / ne if ne > 0 else L / np.linalg.norm(L[3:]) * _HALF_SQRT2

    a, b = unit_dir(L1), unit_dir(L2)
    return float(abs(a[:3] @ b[3:] + b[:3] @ a[3:]))


# ---------------------------------------------------------------- the fits

def fit_central(fr: Frame, sigma: float = 0.0) -> Fit:
    """One point closest to all rays (mid-point least squares: the exact minimiser of the summed
    squared ray-point distances, no refinement needed); also a point at infinity (the direction
    closest to all ray directions, residual |d x e|), whichever fits better."""
    C, valid = triangulate_midpoint(fr.o[None], fr.d[None], min_angle_rad=0.0)
    best = None
    if valid[0]:
        r = np.sum(point_offsets(C[0], fr) ** 2, axis=1)
        best = _fit(points=C[0], res=r)
    _, V = _eig(fr.d.T @ fr.d)
    e = V[:, 2]
    r_inf = 0.5 * np.sum(np.cross(fr.d, e) ** 2, axis=1)
    if best is None or r_inf.sum() < best.rss:
        best = _fit(points_at_infinity=e, res=r_inf)
    return best


def fit_axial(fr: Frame, sigma: float = 0.0) -> Fit:
    """One line meeting all rays: the smallest right singular vector of the reciprocal-product
    system, projected onto the Klein quadric, refined; a line at infinity (rays parallel to a
    plane: the smallest eigenvector of sum d d^T, exact) is also tried."""
    _, V = line_set_null_space(fr)
    fit = _best_line_set(fr, [[klein_project(V[0])]])
    _, E = _eig(fr.d.T @ fr.d)
    r_inf = 0.5 * (fr.d @ E[:, 0]) ** 2
    if r_inf.sum() < fit.rss:
        fit = _fit(lines=np.concatenate([np.zeros(3), E[:, 0]]), res=r_inf)
    return fit


def fit_x_slit(fr: Frame, sigma: float) -> Fit:
    """Two skew lines meeting all rays. The pencil of the two smallest right singular vectors
    meets the Klein quadric in the two slits (real roots of a quadratic). Also tried: the two
    vectors themselves projected on the quadric (for complex roots), and, for a slit at
    infinity (pushbroom), the direction plane of the rays with the pencil line that is
    orthogonal to it. The slits must be skew by more than SKEW_Z standard errors."""
    _, V = line_set_null_space(fr)
    inits = [[klein_project(V[0]), klein_project(V[1])]]
    roots = _pencil_on_quadric(V[0], V[1])
    if roots:
        inits.insert(0, [klein_project(w) for w in roots])
    _, E = _eig(fr.d.T @ fr.d)
    w_inf = np.concatenate([np.zeros(3), E[:, 0]])
    w_fin = V[0] * (V[1] @ w_inf) - V[1] * (V[0] @ w_inf)
    if np.linalg.norm(w_fin[:3]) > 0:
        inits.append([klein_project(w_fin), w_inf])
    return _best_line_set(fr, inits, sigma=sigma)


def _plane_through(points: NDArray[np.float64], anchor: NDArray[np.float64] | None = None) -> tuple[NDArray[np.float64], float]:
    """Total least-squares plane (n unit, c) of points (M,3), through ``anchor`` if given."""
    c0 = points.mean(axis=0) if anchor is None else anchor
    _, V = _eig((points - c0).T @ (points - c0))
    n = V[:, 0]
    return n, float(n @ c0)


def _plane_lines(n: NDArray[np.float64], c: float, count: int, through: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
    """``count`` lines in the plane (n, c): through ``through`` (a pencil, 2 lines) or the sides
    of a triangle of circumradius 1 around the foot of the origin (3 lines, no common point)."""
    u = _unit(np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0]))
    v = np.cross(n, u)
    if through is not None:
        return np.array([np.concatenate([a, np.cross(through, a)]) for a in (u, v)][:count])
    p0 = c * n
    corners = [p0 + np.cos(t) * u + np.sin(t) * v for t in (0.0, 2 * np.pi / 3, 4 * np.pi / 3)]
    out = []
    for i in range(3):
        p, q = corners[i], corners[(i + 1) % 3]
        a = _unit(q - p)
        out.append(np.concatenate([a, np.cross(p, a)]))
    return np.array(out)


def fit_plane(fr: Frame, sigma: float = 0.0) -> Fit:
    """Non-central 1D: all rays in one plane (they then meet any 3 non-concurrent lines of it).
    The plane minimising the plane residuals is the total least-squares plane of the 2N
    points o and o + d (exact, closed form). Entities: 3 lines of the plane (a triangle)."""
    n, c = _plane_through(np.concatenate([fr.o, fr.o + fr.d]))
    r = np.sum(plane_residuals(n, c, fr) ** 2, axis=1)
    return _fit(lines=_plane_lines(n, c, 3), res=r)


def _central_1d_residuals(x: NDArray[np.float64], fr: Frame) -> NDArray[np.float64]:
    """(N,4): the 3-vector to the centre C and the out-of-plane offset of the ray point at
    distance 1 (scene scale) beyond its foot on C, for the plane through C with normal n."""
    C, n = x[:3], _unit(x[3:])
    off = point_offsets(C, fr)  # from the ray foot to C
    r3 = fr.d @ n - off @ n
    return np.concatenate([off, r3[:, None]], axis=1)


def fit_central_1d(fr: Frame, sigma: float = 0.0) -> Fit:
    """A point C and a line L: all rays through C in one plane. Starts from the mid-point and the
    plane of the directions, refined jointly (C, n). Entity L is the line of the plane
    perpendicular to the mean in-plane ray direction u, at distance 1 (scene scale) from C."""
    C0 = fit_central(fr).points
    C0 = C0[0] if len(C0) else np.zeros(3)
    _, V = _eig(fr.d.T @ fr.d)
    x = _refine(lambda x: _central_1d_residuals(x, fr).ravel(), np.concatenate([C0, V[:, 0]]))
    C, n = x[:3], _unit(x[3:])
    r = np.sum(_central_1d_residuals(x, fr) ** 2, axis=1)
    dp = fr.d - np.outer(fr.d @ n, n)
    u = dp.mean(axis=0)
    if np.linalg.norm(u) < 1e-6:
        u = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
    u = _unit(u - (u @ n) * n)
    a = np.cross(n, u)
    p = C + u
    return _fit(points=C, lines=np.concatenate([a, np.cross(p, a)]), res=r)


def _single_ray_residuals(x: NDArray[np.float64], fr: Frame) -> NDArray[np.float64]:
    c, e = x[:3], _unit(x[3:])
    return np.concatenate([point_offsets(c + e, fr), point_offsets(c - e, fr)], axis=1)


def fit_single_ray(fr: Frame, sigma: float = 0.0) -> Fit:
    """Two points P1, P2 on all rays (all rays are one line). The points are the points of the
    line at distance 1 (scene scale) on either side of its point c nearest the scene centre;
    the line (c, e) is refined from the mean direction and the mean ray foot."""
    _, V = _eig(fr.d.T @ fr.d)
    x = _refine(lambda x: _single_ray_residuals(x, fr).ravel(), np.concatenate([fr.feet.mean(axis=0), V[:, 2]]))
    c, e = x[:3], _unit(x[3:])
    r = np.sum(_single_ray_residuals(x, fr) ** 2, axis=1)
    return _fit(points=[c + e, c - e], res=r)


def _two_lines_residuals(x: NDArray[np.float64], fr: Frame, through: NDArray[np.bool_]) -> NDArray[np.float64]:
    """(N,3): rays assigned to the point X get their 3-vector to X, the others their two plane
    residuals (plane through X with normal n) and a zero."""
    X, n = x[:3], _unit(x[3:])
    out = np.zeros((fr.n, 3))
    out[through] = point_offsets(X, fr)[through]
    out[~through, :2] = plane_residuals(n, float(n @ X), fr)[~through]
    return out


def fit_two_coplanar_lines(fr: Frame, sigma: float = 0.0) -> Fit:
    """Two coplanar lines (meeting at X, spanning the plane P): each ray passes through X or lies
    in P, and its residual is that of the nearer branch. The flat pencil spanned by the two
    smallest right singular vectors of the reciprocal-product system gives X and P; then a
    few rounds of branch assignment and joint refinement of (X, n)."""
    _, V = line_set_null_space(fr)
    W1, W2 = klein_project(V[0]), klein_project(V[1])
    if min(np.linalg.norm(W1[:3]), np.linalg.norm(W2[:3])) > 0:
        p1, p2, parallel = closest_points(W1, W2)
        X = 0.5 * (p1 + p2)
        n = np.cross(W1[:3], W2[:3]) if not parallel else np.cross(W1[:3], p2 - p1)
    else:
        X, n = np.zeros(3), np.array([0.0, 0.0, 1.0])
    if not np.all(np.isfinite(X)) or np.linalg.norm(n) == 0:
        X, n = np.zeros(3), np.array([0.0, 0.0, 1.0])
    x = np.concatenate([X, _unit(n)])
    through = None
    for _ in range(4):
        rp = np.sum(point_offsets(x[:3], fr) ** 2, axis=1)
        n_ = _unit(x[3:])
        rl = np.sum(plane_residuals(n_, float(n_ @ x[:3]), fr) ** 2, axis=1)
        new = rp <= rl
        if through is not None and np.array_equal(new, through):
            break
        through = new
        x = _refine(lambda x: _two_lines_residuals(x, fr, through).ravel(), x)
    X, n = x[:3], _unit(x[3:])
    rp = np.sum(point_offsets(X, fr) ** 2, axis=1)
    rl = np.sum(plane_residuals(n, float(n @ X), fr) ** 2, axis=1)
    return _fit(points=X, lines=_plane_lines(n, float(n @ X), 2, through=X), res=np.minimum(rp, rl))


