"""Absolute pose of generic cameras: the minimal gp3p solver and the robust estimator.

Convention (DESIGN.md): the pose is ``cam_from_world`` with ``o_i + lambda_i d_i = R X_i + t``,
the ray origins o_i and directions d_i in the camera (or rig) frame, the points X_i in the
world frame and ``lambda_i > 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._stats import binomial_isf
from .._validate import as_float_array, check_options, check_options_type, check_same_length, unit_vectors
from ..geometry import Pose

__all__ = [
    "AbsolutePoseOptions",
    "AbsolutePoseResult",
    "estimate_absolute_pose",
    "gp3p",
    "gp3p_batch",
    "min_significant_inliers",
    "refine_absolute_pose",
]


def _check_directions(fn: str, d: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit directions, scaled without overflow; a zero vector is a ValueError naming its row."""
    return unit_vectors(fn, "directions", d)


def _normalise(o: NDArray[np.float64], X: NDArray[np.float64]):
    """Centre origins and points (..., k, 3) and divide both by one scale per problem.

    ``o + lambda d = R X + t`` holds for ``o' = (o - co) / s``, ``X' = (X - cX) / s`` with
    ``t' = (R cX + t - co) / s``; :func:`_denormalise_t` maps t' back. The solvers then see
    O(1) coordinates whatever the unit (a scene of size 1e150 or 1e-150).
    """
    co = o.mean(axis=-2, keepdims=True)
    cX = X.mean(axis=-2, keepdims=True)
    s = np.maximum(np.abs(X - cX).max(axis=(-2, -1), keepdims=True), np.abs(o - co).max(axis=(-2, -1), keepdims=True))
    s = np.where(s > 0, s, 1.0)
    return np.ascontiguousarray((o - co) / s), np.ascontiguousarray((X - cX) / s), (co[..., 0, :], cX[..., 0, :], s[..., 0, 0])


def _denormalise_t(R: NDArray[np.float64], t: NDArray[np.float64], frame) -> NDArray[np.float64]:
    """t = s t' + co - R cX for R (..., 3, 3), t (..., 3); frame from :func:`_normalise`."""
    co, cX, s = frame
    return s[..., None] * t + co - np.einsum("...ij,...j->...i", R, cX)


def _pose(R: NDArray[np.float64], t: NDArray[np.float64]) -> Pose:
    """A Pose from solver output that is a rotation by construction (skips re-validation)."""
    p = Pose.__new__(Pose)
    p.R, p.t = R, t
    return p


def gp3p_batch(
    origins: ArrayLike, directions: ArrayLike, points_world: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Generalized three-point pose for N problems at once (seed section 4.1).

    Each problem has three rays (origin o_i, direction d_i in the camera frame) and the world
    points X_i they see; every ``cam_from_world = (R, t)`` with ``o_i + lambda_i d_i = R X_i + t``
    and all ``lambda_i > 0`` is returned (up to 8; central triples, with coinciding origins,
    have at most 4). The solver eliminates the pose through the three pairwise point distances
    to an octic in the first depth (see ``cpp/include/raycam/gp3p.h``).

    Args:
        origins: (N,3,3) ray origins o_i, camera frame.
        directions: (N,3,3) ray directions d_i, camera frame; any non-zero length.
        points_world: (N,3,3) the points X_i, world frame.

    Returns:
        R: (N,8,3,3) rotations of cam_from_world, NaN beyond each problem's count.
        t: (N,8,3) translations, NaN beyond the count.
        n_solutions: (N,) int64 number of solutions, 0 for a degenerate problem (collinear or
            coincident points) or when no pose puts all three points in front of their rays.

    Raises:
        ValueError: bad shapes, NaN/inf, zero directions.
    """
    fn = "gp3p_batch"
    o = as_float_array(fn, "origins", origins, (None, 3, 3))
    d = as_float_array(fn, "directions", directions, (None, 3, 3))
    X = as_float_array(fn, "points_world", points_world, (None, 3, 3))
    if not (o.shape[0] == d.shape[0] == X.shape[0]):
        raise ValueError(
            f"{fn}: origins, directions and points_world must have the same length, "
            f"got {o.shape[0]}, {d.shape[0]} and {X.shape[0]}"
        )
    d = _check_directions(fn, d)
    o, X, frame = _normalise(o, X)
    n = o.shape[0]
    R = np.empty((n, 8, 3, 3))
    t = np.empty((n, 8, 3))
    count = np.empty(n, dtype=np.int64)
    _core.gp3p_batch(o, d, X, R, t, count)
    co, cX, sc = frame
    return R, _denormalise_t(R, t, (co[:, None], cX[:, None], sc[:, None])), count


def gp3p(origins: ArrayLike, directions: ArrayLike, points_world: ArrayLike) -> list[Pose]:
    """Generalized three-point pose of one problem (seed section 4.1).

    Finds every ``cam_from_world = (R, t)`` with ``o_i + lambda_i d_i = R X_i + t`` and
    ``lambda_i > 0``, i = 1..3: up to 8 poses for generic rays, up to 4 when the origins
    coincide (central P3P). See :func:`gp3p_batch`.

    Args:
        origins: (3,3) ray origins o_i (rows), camera frame.
        directions: (3,3) ray directions d_i (rows), camera frame; any non-zero length.
        points_world: (3,3) the points X_i (rows), world frame.

    Returns:
        The solutions as ``Pose`` objects (cam_from_world), possibly empty: collinear or
        coincident points are degenerate (a rotation about their line is free) and give none.

    Raises:
        ValueError: bad shapes, NaN/inf, zero directions.

    Example:
        >>> X = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])   # world
        >>> cam_from_world = Pose(np.eye(3), [0, 0, 5])          # camera 5 units behind
        >>> o = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]])  # three ray origins (cam)
        >>> d = cam_from_world.apply(X) - o
        >>> any(np.allclose(p.t, [0, 0, 5]) for p in gp3p(o, d, X))
        True
    """
    fn = "gp3p"
    o = as_float_array(fn, "origins", origins, (3, 3))
    d = as_float_array(fn, "directions", directions, (3, 3))
    X = as_float_array(fn, "points_world", points_world, (3, 3))
    _check_directions(fn, d)  # the errors name gp3p; gp3p_batch normalises the same way
    R, t, count = gp3p_batch(o[None], d[None], X[None])
    return [_pose(R[0, k], t[0, k]) for k in range(int(count[0]))]


@dataclass(frozen=True)
class AbsolutePoseOptions:
    """Options of :func:`estimate_absolute_pose`.

    Attributes:
        max_angle_rad: inlier threshold on the angle between a ray and the direction from its
            origin to its transformed point, in (0, pi/2). About 3 sigma of the angular noise
            (1 px is 1/f rad for a pinhole of focal length f px).
        max_iterations: upper bound on RANSAC iterations (the loop always terminates).
        min_iterations: lower bound on RANSAC iterations.
        success_prob: confidence of drawing one all-inlier sample; sets the adaptive number of
            iterations from the inlier ratio.
        seed: random seed of the sampler (runs are reproducible).
        refine: Levenberg-Marquardt refinement (local optimisation inside RANSAC and the
            final refinement on the inliers); False gives plain MSAC on minimal samples.
    """

    max_angle_rad: float = 0.005
    max_iterations: int = 10000
    min_iterations: int = 20
    success_prob: float = 0.9999
    seed: int = 0
    refine: bool = True

    def __post_init__(self) -> None:
        check_options(self)
        name = type(self).__name__
        a = self.max_angle_rad
        if isinstance(a, bool) or not isinstance(a, (int, float)) or not (0.0 < a < math.pi / 2):
            raise ValueError(f"{name}: max_angle_rad must be in (0, pi/2), got {a!r}")
        for field in ("max_iterations", "min_iterations", "seed"):
            v = getattr(self, field)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{name}: {field} must be a non-negative integer, got {v!r}")
        if self.max_iterations < 1 or self.min_iterations > self.max_iterations:
            raise ValueError(
                f"{name}: need 1 <= max_iterations and min_iterations <= max_iterations, "
                f"got {self.min_iterations} and {self.max_iterations}"
            )
        p = self.success_prob
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 < p < 1.0):
            raise ValueError(f"{name}: success_prob must be in (0, 1), got {p!r}")
        if not isinstance(self.refine, (bool, np.bool_)):
            raise ValueError(f"{name}: refine must be a bool, got {self.refine!r}")


@dataclass(frozen=True)
class AbsolutePoseResult:
    """Result of :func:`estimate_absolute_pose`.

    Attributes:
        success: the pose is trustworthy: its inlier count is one that random data cannot
            reach (``n_inliers >= min_inliers``) and the search was ``confident``.
        cam_from_world: the pose, ``o_i + lambda_i d_i = R X_i + t`` for the inliers; None
            when not successful.
        inliers: (N,) bool, angle below ``max_angle_rad`` under the returned pose (all False
            when not successful).
        n_inliers: number of inliers.
        iterations: RANSAC iterations run.
        score: MSAC score, sum_i min(sin^2 theta_i, sin^2 max_angle_rad) (lower is better).
        rms_angle_rad: RMS angle of the inliers, radians (NaN when not successful).
        confident: the iterations run reach the count that the found inlier ratio requires
            for ``success_prob``. False when ``max_iterations`` stopped the search first (too
            many outliers, or a poor best model): then the pose may be wrong.
        min_inliers: the smallest inlier count that random correspondences reach with
            probability below 1 % in the hypotheses tried (see :func:`min_significant_inliers`).
        reason: why ``success`` is False: ``"collinear"``, ``"no_model"``, ``"not_significant"``
            (too few inliers to tell from chance) or ``"not_confident"``; ``""`` on success.
    """

    success: bool
    cam_from_world: Pose | None
    inliers: NDArray[np.bool_]
    n_inliers: int
    iterations: int
    score: float
    rms_angle_rad: float
    confident: bool = False
    min_inliers: int = 4
    reason: str = ""


def _rays_and_points(fn: str, origins: ArrayLike, directions: ArrayLike, points_world: ArrayLike):
    o = as_float_array(fn, "origins", origins, (None, 3))
    d = as_float_array(fn, "directions", directions, (None, 3))
    X = as_float_array(fn, "points_world", points_world, (None, 3))
    check_same_length(fn, origins=o, directions=d)
    check_same_length(fn, origins=o, points_world=X)
    return o, _check_directions(fn, d), X


def _collinear(X: NDArray[np.float64]) -> bool:
    """All points on one line (or one point): rank of the centred set <= 1."""
    s = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    return bool(s[0] == 0 or s[1] <= 1e-9 * s[0])


_CHANCE_ALPHA = 0.01  # accepted probability that random data reach min_inliers
_LO_FACTOR = 2.0  # local optimisation pulls near-miss points in: widen the chance cone


def _chance_inlier_probability(d: NDArray[np.float64], max_angle_rad: float) -> float:
    """Probability that a random point falls within ``max_angle_rad`` of a ray.

    The larger of the uniform-sphere cap ``(1 - cos a) / 2`` and the fraction of pairs of the
    given rays (up to 400, evenly picked) closer than ``a``: a wrong pose sends points into the
    field of view the rays span, so a narrow field of view makes chance inliers likelier.
    """
    k = np.unique(np.linspace(0, d.shape[0] - 1, min(d.shape[0], 400)).astype(np.int64))
    u = d[k] / np.linalg.norm(d[k], axis=1, keepdims=True)
    m = u.shape[0]
    close = (np.count_nonzero(u @ u.T > math.cos(max_angle_rad)) - m) / max(m * (m - 1), 1)
    return float(min(1.0, _LO_FACTOR * max((1.0 - math.cos(max_angle_rad)) / 2.0, close)))


def min_significant_inliers(n: int, p_chance: float, iterations: int, *, sample_size: int = 3,
                            solutions: int = 8) -> int:
    """The smallest inlier count that random correspondences reach with probability < 1 %.

    A RANSAC hypothesis from ``sample_size`` correspondences fits them exactly; each other
    random correspondence is an inlier with probability ``p_chance``. Over the hypotheses tried
    (``min(iterations, C(n, sample_size))`` samples with up to ``solutions`` solutions each),
    the best count is below ``sample_size + q`` with probability ``>= 0.99`` for the returned
    ``sample_size + q`` (Bonferroni bound on the binomial tail). Never below
    ``sample_size + 1``.

    Args:
        n: number of correspondences.
        p_chance: probability that one random correspondence is an inlier of a given pose.
        iterations: RANSAC iterations run.
        sample_size: correspondences per sample (3 for gP3P).
        solutions: most solutions a sample gives (8 for gP3P).
    """
    hypotheses = float(solutions) * max(1, min(int(iterations), math.comb(int(n), int(sample_size))))
    m = max(int(n) - int(sample_size), 0)
    # the smallest q with P(X >= q) = sf(q - 1) <= alpha / hypotheses, X ~ Binomial(m, p)
    q_min = binomial_isf(_CHANCE_ALPHA / hypotheses, m, min(max(p_chance, 0.0), 1.0)) + 1
    return max(sample_size + 1, sample_size + q_min)


def estimate_absolute_pose(
    origins: ArrayLike,
    directions: ArrayLike,
    points_world: ArrayLike,
    options: AbsolutePoseOptions = AbsolutePoseOptions(),
) -> AbsolutePoseResult:
    """Robust generalized absolute pose from ray-point correspondences.

    LO-RANSAC (MSAC scoring, Chum et al. 2003) over :func:`gp3p` on arbitrary rays: every
    correspondence may have its own origin (rigs, non-central cameras, generic rays). The error
    of correspondence i is the angle theta_i between its ray direction d_i and
    ``R X_i + t - o_i``; points behind their ray are outliers. Each of gp3p's up to 8
    solutions is scored, so the consensus picks among them. The best pose is refined by
    Levenberg-Marquardt on the inliers' tangent-plane error (|r_i| = sin theta_i), inliers
    re-collected and refined again until the set is stable.

    Args:
        origins: (N,3) ray origins o_i, camera (rig) frame.
        directions: (N,3) ray directions d_i, camera frame, non-zero (any length).
        points_world: (N,3) points X_i, world frame.
        options: :class:`AbsolutePoseOptions`.

    Returns:
        :class:`AbsolutePoseResult`. "No model" is a result with ``success`` False and a
        ``reason``: when all points are collinear (the rotation about their line is then free;
        reported without running RANSAC), when no sample gives a pose, when the best pose has
        fewer inliers than random data reach (``min_inliers``: 100 % outliers, rays pointing
        away from their points), or when ``max_iterations`` stopped the search before it was
        ``confident``. Then ``cam_from_world`` is None and ``inliers`` all False.

    Raises:
        ValueError: fewer than 3 correspondences, mismatched lengths, NaN/inf, zero
            directions.
        TypeError: options is not an AbsolutePoseOptions.
    """
    fn = "estimate_absolute_pose"
    options = check_options_type(fn, options, AbsolutePoseOptions)
    o, d, X = _rays_and_points(fn, origins, directions, points_world)
    n = o.shape[0]
    if n < 3:
        raise ValueError(f"{fn}: needs at least 3 correspondences, got {n}")
    R = np.eye(3)
    t = np.zeros(3)
    mask = np.zeros(n, dtype=bool)
    if _collinear(X):
        return AbsolutePoseResult(False, None, mask, 0, 0, math.inf, math.nan, reason="collinear")
    on, Xn, frame = _normalise(o, X)
    ok, iterations, n_inl, score, rms, _, confident = _core.estimate_absolute_pose(
        on, d, Xn, float(options.max_angle_rad), int(options.max_iterations), int(options.min_iterations),
        float(options.success_prob), int(options.seed), bool(options.refine), R, t, mask,
    )
    k_min = min_significant_inliers(n, _chance_inlier_probability(d, float(options.max_angle_rad)), int(iterations))
    reason = ("no_model" if not ok else "not_significant" if n_inl < k_min
              else "not_confident" if not confident else "")
    if reason:
        mask[:] = False
        return AbsolutePoseResult(False, None, mask, 0, int(iterations), float(score), math.nan, bool(confident),
                                  k_min, reason)
    return AbsolutePoseResult(True, Pose(R, _denormalise_t(R, t, frame), check=False), mask, int(n_inl), int(iterations), float(score), float(rms),
                              True, k_min)


def refine_absolute_pose(
    origins: ArrayLike,
    directions: ArrayLike,
    points_world: ArrayLike,
    cam_from_world: Pose,
    *,
    max_iterations: int = 50,
) -> Pose:
    """Levenberg-Marquardt refinement of a pose on all given correspondences (no outliers).

    Minimises ``sum_i |B_i^T v_i / |v_i||^2`` with ``v_i = R X_i + t - o_i`` and B_i an
    orthonormal basis of the plane normal to d_i: the squared sines of the ray angles.

    Args:
        origins, directions, points_world: as for :func:`estimate_absolute_pose`, (N,3) each,
            N >= 3, all inliers.
        cam_from_world: initial pose.
        max_iterations: LM iterations.

    Returns:
        The refined cam_from_world.
    """
    fn = "refine_absolute_pose"
    o, d, X = _rays_and_points(fn, origins, directions, points_world)
    if o.shape[0] < 3:
        raise ValueError(f"{fn}: needs at least 3 correspondences, got {o.shape[0]}")
    if not isinstance(cam_from_world, Pose) or cam_from_world.is_batch:
        raise TypeError(f"{fn}: cam_from_world must be a single Pose")
    R = np.ascontiguousarray(cam_from_world.R, dtype=np.float64).copy()
    on, Xn, frame = _normalise(o, X)
    co, cX, sc = frame
    t = np.ascontiguousarray((R @ cX + cam_from_world.t - co) / sc, dtype=np.float64)
    _core.refine_absolute_pose(on, d, Xn, int(max_iterations), R, t)
    return Pose(R, _denormalise_t(R, t, frame), check=False)
