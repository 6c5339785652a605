"""Generalized relative pose (seed section 4.2): the linear 17-point method on the 6x6
generalized essential matrix, its degenerate cases, a near-minimal solver for sampling, and a
robust estimator.

Convention (DESIGN.md): results are ``cam2_from_cam1`` (x2 = R x1 + t) such that every
inlier pair of rays meets, ``R (o1 + l1 d1) + t = o2 + l2 d2`` with l1, l2 > 0; in Plücker
``[d, m]`` coordinates ``L2^T [[[t]x R, R], [R, 0]] L1 = 0``. Rays are arbitrary: one origin per
ray, each side in its own camera frame. The native core is ``cpp/include/raycam/
gen_relpose_17pt.h`` (linear solver, degeneracies), ``gen_relpose_minimal.h`` (near-minimal
solver) and ``relative_pose.h`` (LO-RANSAC, LM).
See docs/relative_pose.md.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .. import _core
from .._validate import as_float_array, check_choice, check_finite, check_options, check_options_type, check_positive, fmt_shape
from ..geometry import Pose
from .absolute import _LO_FACTOR, min_significant_inliers
from .absolute import _pose as _trusted_pose  # a Pose without Pose()'s coercions (most of relpose_5pt's time)

__all__ = [
    "DEGENERACIES",
    "RelativePoseOptions",
    "RelativePoseResult",
    "estimate_relative_pose",
    "gen_relpose_17pt",
    "gen_relpose_17pt_batch",
    "gen_relpose_minimal",
    "gec_residuals",
    "relpose_5pt",
]

#: Sampling solvers of :class:`RelativePoseOptions`.
SAMPLERS = ("minimal", "17pt")

#: Degeneracy names, indexed by the native code; ``"planar"`` (index 5) is set by
#: :func:`estimate_relative_pose` only (central data that a homography explains).
DEGENERACIES = ("none", "central", "locally-central", "axial", "unobservable", "planar")

# the central result is flagged when a homography explains this share of its inliers
_PLANAR_SHARE = 0.9


@dataclass(frozen=True)
class RelativePoseResult:
    """Outcome of :func:`gen_relpose_17pt` or :func:`estimate_relative_pose`.

    Attributes:
        success: a pose was found; ``pose`` is None otherwise.
        pose: cam2_from_cam1 (x2 = R x1 + t). When ``scale_observable`` is False only the
            direction of the baseline is known: where the geometry has no scale (central) the
            pose is scaled so that the two camera centres are one unit apart; where the scale
            is only too uncertain (``scale_sigma`` above the option's bound) it keeps its
            estimate.
        scale_observable: the metric length of t is determined by the data: the geometry
            fixes it (not central, not a pure translation of a locally central rig) and its
            relative standard deviation ``scale_sigma`` is at most
            ``RelativePoseOptions.max_scale_sigma`` (estimator only), and it does not hinge on a
            few pairs: refitted without the pairs that alone move it by more than 0.4 sigma
            (``relpose_scale_influential``, ``cpp/include/raycam/relative_pose.h``), it moves by
            at most twice ``max_scale_sigma`` and its sigma there is at most 1.25
            ``max_scale_sigma`` (``scale_refit_sigma``), and no single pair outside the
            refinement's window holds a scale more than twice ``max_scale_sigma`` away that fits
            the pairs as well (``scale_shift``; ``relpose_contested_scale_shift``).
        degeneracy: ``"none"`` (generic rays, 17-point), ``"central"`` (both sides central:
            essential matrix on bearings), ``"locally-central"`` (every pair inside one camera
            of a rig: the reduced problem of Li, Hartley & Kim 2008), ``"axial"`` (a side whose
            rays all meet one line: reduced problem), ``"unobservable"`` (no pose returned),
            ``"planar"`` (both sides central and one homography maps the bearings of the
            inliers within the threshold: a planar scene or a rotation without baseline,
            where the essential matrix is not determined; ``success`` False, no pose).
        inliers: (N,) bool, pairs consistent with the pose (all True for the linear solver
            when it succeeds).
        iterations: RANSAC iterations (0 for the linear solver).
        null_dim: measured dimension of the null space of the n x 18 GEC design matrix
            (-1 when not measured: fewer than 18 pairs, or the estimator).
        expected_null_dim: the dimension the ray geometry predicts (1 generic).
        side_nullity: per side, the dimension of the space of lines meeting all its rays
            (0 generic, 1 axial, >= 3 central).
        rms_error_rad: RMS angular error of the inliers (estimator only, NaN otherwise; the
            error of the final stage: in reference radians where per-ray scales or covariances
            weigh there).
        min_inliers: the smallest inlier count that random pairs reach with probability below
            1 % over the hypotheses tried (estimator only; 0 otherwise): a pose with fewer
            inliers is not told apart from chance, and ``success`` is False.
        confident: the estimator's iterations reach the count that the found inlier ratio
            requires for ``success_prob`` (True for a successful linear solve, False for the
            local :func:`gen_relpose_minimal`). False
            when ``max_iterations`` stopped the search first (e.g. the 17-point sampler at 50 %
            outliers and more): then the pose may be wrong.
        scale_sigma: relative standard deviation of the metric scale (of the translation of
            the rays' centroid, from the Gauss-Newton covariance of the final refinement's pairs,
            those within max(tau, 4 noise sigma) of the pose, with the noise variance of their
            residuals: the inliers inside a threshold near the noise level are a truncated
            sample whose variance comes out too small; computed natively,
            ``relpose_scale_sigma`` in ``cpp/include/raycam/relative_pose.h``; estimator only,
            NaN where the geometry leaves the scale free or for the linear solver). A rig whose
            matches all stay inside one camera sees the scale only through the rotation: at
            1 px noise and a rotation under ~1 deg it exceeds 0.1 (benchmarks/RESULTS.md,
            session 8).
        scale_shift: the largest relative change of the metric scale among the refits that test
            it (0 where none applies; NaN where ``scale_sigma`` is): refitted without the pairs
            that alone move it by more than 0.4 ``scale_sigma`` (a few chance pairs can hold a
            weak scale in a wrong basin with a small sigma; benchmarks/RESULTS.md, branch
            w-relpose4), and refitted to a pair outside the refinement's window that the scale's
            profile brings within it, where that refit takes the pair in, fits all pairs as well
            (its sum of errors truncated at the window within one window of the estimate's) and
            determines the scale with at most a third of ``scale_sigma`` (one true pair across
            the cameras of a rig, left out by a scale 20 % off, fixes it: branch w-relfail).
        scale_refit_sigma: ``scale_sigma`` at the refit without those influential pairs
            (``scale_sigma`` where there are none, NaN where it is NaN): a scale held by a few
            pairs must be determined without them too (at most 1.25 ``max_scale_sigma``).
        scale_refused_by: the tests that refused the scale where the geometry fixes it
            (empty where it is claimed or the geometry leaves it free): ``"sigma"``
            (``scale_sigma`` above ``max_scale_sigma``), ``"influential"`` (the refit without
            the influential pairs moved it too far), ``"contested"`` (a pair outside the window
            holds another scale: the two parts of ``scale_shift``), ``"refit-sigma"``
            (``scale_refit_sigma`` too large); in this order. A test that is not run (where the
            sigma is not finite) does not refuse.
        ransac_stats: where the estimator's time went (estimator only; empty otherwise):
            ``refinements`` (local optimisations run), ``models`` (hypotheses scored),
            ``solve_s``, ``score_s``, ``lo_s`` (seconds in sampling + minimal solving, in
            scoring, in local optimisation), ``final_s`` (the final refinement and
            classification), ``significance_s`` (the ``min_inliers`` test) and
            ``termination_ratio`` (the inlier ratio the adaptive iteration count used last;
            see ``RelativePoseOptions.noise_corrected_ratio``).
    """

    success: bool
    pose: Pose | None
    scale_observable: bool
    degeneracy: str
    inliers: NDArray[np.bool_]
    iterations: int = 0
    null_dim: int = -1
    expected_null_dim: int = 1
    side_nullity: tuple[int, int] = (0, 0)
    rms_error_rad: float = float("nan")
    confident: bool = False
    min_inliers: int = 0
    ransac_stats: dict = field(default_factory=dict)
    scale_sigma: float = float("nan")
    scale_shift: float = float("nan")
    scale_refit_sigma: float = float("nan")
    scale_refused_by: tuple[str, ...] = ()


#: the native estimator's counters copied into RelativePoseResult.ransac_stats
_STAT_KEYS = ("refinements", "models", "solve_s", "score_s", "lo_s", "final_s", "termination_ratio")


@dataclass(frozen=True)
class RelativePoseOptions:
    """Options of :func:`estimate_relative_pose`.

    Attributes:
        max_error_rad: inlier threshold on the angular error of the mid-point of a pair (see
            docs/relative_pose.md), radians.
        max_iterations, min_iterations: bounds on the RANSAC iterations (the adaptive count
            stops earlier when the inlier ratio allows; it never exceeds max_iterations).
        success_prob: probability of drawing at least one all-inlier sample.
        seed: RNG seed of the sampler.
        refine_iterations: Levenberg-Marquardt iterations of the final refinement.
        lo_iterations: LM iterations inside the local optimisation of RANSAC.
        sampler: solver of the RANSAC samples for generic (non-degenerate) rays:
            ``"minimal"`` (:func:`gen_relpose_minimal` on ``minimal_pairs`` pairs) or
            ``"17pt"`` (the linear solver on 17 pairs). Pairs grouped by camera (at least
            half of them locally central with a common origin, several cameras) sample 5 + 1
            pairs (:func:`relpose_5pt` plus a scale pair) unless ``"17pt"`` is asked for on
            generic data; central, axial and other locally central data sample the linear
            solver and its reductions (8 pairs when both sides are central).
        minimal_pairs: pairs per sample of the minimal sampler, 6 (minimal) to 16.
        noise_corrected_ratio: the adaptive iteration count uses the estimated share of true
            inliers of the best model (the pairs within 3 ``max_error_rad`` less the chance
            pairs among them, counted in the band from 3 to 4 ``max_error_rad``; never below
            the share inside the threshold) instead of the share inside the threshold, which
            misses the true inliers whose noise puts them outside a tight threshold (1 px noise,
            1 px threshold: 75 % inside, so 5.5x the samples a 6-pair sample needs;
            docs/relative_pose.md, "Termination"). False: the share inside the threshold.
        max_scale_sigma: the largest relative standard deviation of the metric scale
            (``RelativePoseResult.scale_sigma``) at which ``scale_observable`` is True; a
            larger one leaves the pose usable up to scale. 0.06 puts a 20 % error at 3.3
            sigma: on the surround rig of issue 14 (1 px noise, 400 results at 1 and 3 px, 30 %
            and 70 % outliers) the two problems whose claimed scale came out 22-27 % off had a
            sigma of 0.065-0.084 (0.1 claimed them); claims fell 365 -> 328, 35 of the 37
            results that lost theirs within 20 % (benchmarks/RESULTS.md, branch w-relpose4). A
            large value (1e9): the geometry alone decides.
    """

    max_error_rad: float = 1e-3
    max_iterations: int = 100000
    min_iterations: int = 20
    success_prob: float = 0.999
    seed: int = 0
    refine_iterations: int = 20
    lo_iterations: int = 3
    sampler: str = "minimal"
    minimal_pairs: int = 6
    noise_corrected_ratio: bool = True
    max_scale_sigma: float = 0.06

    def __post_init__(self) -> None:
        fn = "RelativePoseOptions"
        check_options(self)
        check_positive(fn, "max_error_rad", self.max_error_rad)
        check_positive(fn, "max_scale_sigma", self.max_scale_sigma)
        for name in ("max_iterations", "min_iterations", "seed", "refine_iterations", "lo_iterations", "minimal_pairs"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
                raise ValueError(f"{fn}: {name} must be a non-negative integer, got {v!r}")
        if self.max_iterations < 1:
            raise ValueError(f"{fn}: max_iterations must be >= 1, got {self.max_iterations}")
        if self.min_iterations > self.max_iterations:
            raise ValueError(f"{fn}: min_iterations must be <= max_iterations, got {self.min_iterations} > {self.max_iterations}")
        if not 0.0 < self.success_prob < 1.0:
            raise ValueError(f"{fn}: success_prob must be in (0, 1), got {self.success_prob!r}")
        check_choice(fn, "sampler", self.sampler, SAMPLERS)
        if not 6 <= self.minimal_pairs <= 16:
            raise ValueError(f"{fn}: minimal_pairs must be in [6, 16], got {self.minimal_pairs}")
        if not isinstance(self.noise_corrected_ratio, (bool, np.bool_)):
            raise TypeError(f"{fn}: noise_corrected_ratio must be a bool, got {type(self.noise_corrected_ratio).__name__}")


def _rays(fn: str, origins1, directions1, origins2, directions2, min_pairs: int):
    arrs = []
    for name, v in (("origins1", origins1), ("directions1", directions1), ("origins2", origins2), ("directions2", directions2)):
        arrs.append(as_float_array(fn, name, v, (None, 3)))
    n = arrs[0].shape[0]
    for name, a in zip(("directions1", "origins2", "directions2"), arrs[1:]):
        if a.shape[0] != n:
            raise ValueError(f"{fn}: origins1 and {name} must have the same length, got {n} and {a.shape[0]}")
    if n < min_pairs:
        raise ValueError(f"{fn}: needs at least {min_pairs} ray pairs, got {n}")
    for name, d in (("directions1", arrs[1]), ("directions2", arrs[3])):
        norm = np.linalg.norm(d, axis=1)
        if np.any(norm == 0):
            raise ValueError(f"{fn}: {name} must be non-zero, got a zero vector at row {int(np.argmin(norm))}")
    return arrs


def _pose(d: dict) -> Pose:
    return Pose(np.asarray(d["R"]).reshape(3, 3), np.asarray(d["t"]), check=False)


def gen_relpose_17pt(origins1: ArrayLike, directions1: ArrayLike, origins2: ArrayLike, directions2: ArrayLike) -> RelativePoseResult:
    """Linear 17-point generalized relative pose (Pless 2003) with degeneracy handling.

    Solves the GEC ``d2^T E d1 + d2^T R m1 + m2^T R d1 = 0`` (E = [t]x R) linearly in the 18
    entries of (E, R) by least squares, reads R off the R block and t from E R^T. Degenerate
    ray geometries (central, axial, locally central) enlarge the null space; they are
    detected from the rays and reduced (docs/relative_pose.md), and a configuration without
    a reduction gives ``success=False`` with ``degeneracy="unobservable"``.

    Args:
        origins1, directions1: (N,3) rays of camera 1 in its frame, N >= 17 (N >= 8 when both
            cameras are central). Directions need not be unit length.
        origins2, directions2: (N,3) the matching rays of camera 2 in its frame.

    Returns:
        RelativePoseResult with ``pose`` cam2_from_cam1, ``null_dim`` measured on the design
        matrix and ``expected_null_dim`` from the ray geometry.

    Raises:
        ValueError: shapes (N,3) differ, N < 8, NaN/inf (first bad row named), zero direction.
    """
    fn = "gen_relpose_17pt"
    o1, d1, o2, d2 = _rays(fn, origins1, directions1, origins2, directions2, 8)
    r = _core.gen_relpose_17pt(o1, d1, o2, d2)
    ok = bool(r["success"])
    return RelativePoseResult(
        success=ok,
        pose=_pose(r["pose"]) if ok else None,
        scale_observable=bool(r["scale_observable"]) and ok,
        degeneracy=DEGENERACIES[r["degeneracy"]],
        inliers=np.full(o1.shape[0], ok),
        null_dim=int(r["null_dim"]),
        expected_null_dim=int(r["expected_null_dim"]),
        side_nullity=tuple(int(p) for p in r["side_nullity"]),
        confident=ok,
    )


def gen_relpose_17pt_batch(origins1: ArrayLike, directions1: ArrayLike, origins2: ArrayLike, directions2: ArrayLike):
    """:func:`gen_relpose_17pt` for B problems of N pairs each in one call (as ``gp3p_batch``).

    Args:
        origins1, directions1, origins2, directions2: (B,N,3) rays of the B problems, N >= 17
            (N >= 8 when both cameras of a problem are central); directions any non-zero
            length.

    Returns:
        R: (B,3,3) rotations of cam2_from_cam1, NaN where not ``success``.
        t: (B,3) translations, NaN where not ``success``.
        success: (B,) bool.
        scale_observable: (B,) bool (see :class:`RelativePoseResult`).
        degeneracy: (B,) str, names of :data:`DEGENERACIES`.

    Raises:
        ValueError: shapes differ or are not (B,N,3), N < 8, NaN/inf (first bad index
            named), zero directions.
    """
    fn = "gen_relpose_17pt_batch"
    arrs = [as_float_array(fn, nm, v, (None, None, 3)) for nm, v in
            (("origins1", origins1), ("directions1", directions1), ("origins2", origins2), ("directions2", directions2))]
    shape = arrs[0].shape
    for nm, a in zip(("directions1", "origins2", "directions2"), arrs[1:]):
        if a.shape != shape:
            raise ValueError(f"{fn}: origins1 and {nm} must have the same shape, got {fmt_shape(shape)} and {fmt_shape(a.shape)}")
    if shape[1] < 8:
        raise ValueError(f"{fn}: needs at least 8 ray pairs per problem, got {shape[1]}")
    for nm, d in (("directions1", arrs[1]), ("directions2", arrs[3])):
        zero = ~np.any(d, axis=-1)
        if zero.any():
            b, i = np.argwhere(zero)[0]
            raise ValueError(f"{fn}: {nm} must be non-zero, got a zero vector at index ({b}, {i})")
    nb = shape[0]
    R, t = np.empty((nb, 3, 3)), np.empty((nb, 3))
    ok, obs = np.empty(nb, dtype=bool), np.empty(nb, dtype=bool)
    deg = np.empty(nb, dtype=np.int32)
    _core.gen_relpose_17pt_batch(*arrs, R, t, ok, obs, deg)
    return R, t, ok, obs, np.array(DEGENERACIES[:5], dtype=object)[deg]


def gen_relpose_minimal(
    origins1: ArrayLike,
    directions1: ArrayLike,
    origins2: ArrayLike,
    directions2: ArrayLike,
    rotation0: ArrayLike | None = None,
    max_iterations: int = 20,
) -> RelativePoseResult:
    """Near-minimal generalized relative pose from 6 to 16 pairs, by local search from a start.

    For a fixed R the GEC is linear in t, ``((R d1) x d2) . t + d2 . R m1 + m2 . R d1 = 0``;
    t is eliminated by least squares and the remaining cost minimised over R by
    Levenberg-Marquardt (variable projection; ``cpp/include/raycam/gen_relpose_minimal.h``).
    It converges to the solution whose basin holds ``rotation0``; with 6 pairs the problem has
    up to 64 solutions, so the result must be checked against further data (RANSAC does).

    Args:
        origins1, directions1: (K,3) rays of camera 1 in its frame, 6 <= K <= 16, generic
            (not central, axial or locally central).
        origins2, directions2: (K,3) the matching rays of camera 2 in its frame.
        rotation0: (3,3) start rotation of cam2_from_cam1 (identity if None).
        max_iterations: LM iterations.

    Returns:
        RelativePoseResult: ``success`` the iteration converged (to a stationary point, not
        necessarily the true pose), pose cam2_from_cam1, ``iterations`` the LM iterations.

    Raises:
        ValueError: shapes, K outside [6, 16], NaN/inf, zero directions, rotation0 not (3,3).
    """
    fn = "gen_relpose_minimal"
    o1, d1, o2, d2 = _rays(fn, origins1, directions1, origins2, directions2, 6)
    if o1.shape[0] > 16:
        raise ValueError(f"{fn}: takes at most 16 ray pairs, got {o1.shape[0]}")
    R0 = np.eye(3) if rotation0 is None else as_float_array(fn, "rotation0", rotation0, (3, 3))
    check_positive(fn, "max_iterations", max_iterations)
    r = _core.gen_relpose_minimal(o1, d1, o2, d2, np.ascontiguousarray(R0), int(max_iterations))
    ok = bool(r["converged"]) and np.all(np.isfinite(r["pose"]["t"]))
    return RelativePoseResult(
        success=ok,
        pose=_pose(r["pose"]) if ok else None,
        scale_observable=ok,
        degeneracy="none",
        inliers=np.full(o1.shape[0], ok),
        iterations=int(r["iterations"]),
    )


def relpose_5pt(bearings1: ArrayLike, bearings2: ArrayLike) -> list[Pose]:
    """Minimal relative pose of two central cameras from 5 bearing pairs (essential matrix).

    Nistér / Stewénius style: the 4-dimensional null space of the five epipolar equations
    ``y2 . E y1 = 0``, the cubic trace and determinant constraints, elimination of the cubic
    monomials and the roots from a 10 x 10 action matrix
    (``cpp/include/raycam/relpose_5pt.h``). Bearings are directions of lines through the
    centres, any direction on the sphere (wide fields of view, behind the image plane).

    Args:
        bearings1: (5,3) directions from camera 1's centre (any non-zero length).
        bearings2: (5,3) the matching directions from camera 2's centre.

    Returns:
        list of Pose: up to 10 candidates cam2_from_cam1 (``x2 = R x1 + t``) with ``|t| = 1``
        and all five points in front of both cameras; empty for a degenerate sample.

    Raises:
        ValueError: shapes other than (5,3), NaN/inf, zero directions.
    """
    fn = "relpose_5pt"
    ys = []
    for name, v in (("bearings1", bearings1), ("bearings2", bearings2)):
        if type(v) is np.ndarray and v.dtype == np.float64 and v.shape == (5, 3) and v.flags.c_contiguous:
            y = v  # what as_float_array returns for it, without its generic checks (a RANSAC's inner call)
            check_finite(fn, name, y)
        else:
            y = as_float_array(fn, name, v, (5, 3))
        sq = np.einsum("ij,ij->i", y, y)
        if not sq.all():
            raise ValueError(f"{fn}: {name} must be non-zero, got a zero vector at row {int(np.argmin(sq))}")
        ys.append(y)
    Rt = _core.relpose_5pt(ys[0], ys[1])  # (n, 3, 4): [R | t], computed here: no checks
    return [_trusted_pose(Rt[k, :, :3].copy(), Rt[k, :, 3].copy()) for k in range(Rt.shape[0])]


def estimate_relative_pose(
    origins1: ArrayLike,
    directions1: ArrayLike,
    origins2: ArrayLike,
    directions2: ArrayLike,
    options: RelativePoseOptions | None = None,
    *,
    ray_scales1: ArrayLike | None = None,
    ray_scales2: ArrayLike | None = None,
    ray_scales_in: str = "all",
    ray_covariances1: ArrayLike | None = None,
    ray_covariances2: ArrayLike | None = None,
) -> RelativePoseResult:
    """Robust generalized relative pose: LO-RANSAC, then Levenberg-Marquardt.

    Samples ``options.minimal_pairs`` pairs for :func:`gen_relpose_minimal` on generic rays
    (started from the best model so far and from the identity), 17 pairs for the linear solver
    when the rays are degenerate or ``options.sampler="17pt"`` (8 when both cameras are
    central), each plus one probe pair. When at least half of the pairs stay inside one
    camera of a rig (the same origin in both frames: "locally central" data, e.g. a moving
    multi-camera rig whose cameras each match with themselves), it samples 5 pairs of one
    camera for :func:`relpose_5pt` (rotation and that camera's translation direction) and one
    pair of another camera, which fixes the metric scale linearly (no probe pair;
    ``cpp/include/raycam/gen_relpose_5p1pt.h``); with a single camera the scale is
    unobservable (``degeneracy="central"``). Scores by the
    angular error of the mid-point of each pair (docs/relative_pose.md), refines on the
    inliers. Terminates on every input (at most ``options.max_iterations`` samples); "no
    model" is a result with ``success=False``.

    Args:
        origins1, directions1: (N,3) rays of camera 1 (frame 1); any origin per ray, with the
            scene in front (positive depth along the directions).
        origins2, directions2: (N,3) the matching rays of camera 2 (frame 2).
        options: RelativePoseOptions (defaults if None).
        ray_scales1, ray_scales2: optional (N,) positive per-ray error scales k: ray i's
            angular noise is k_i times the reference noise. The error of a pair then counts
            each ray's angle in units of its own noise, ``e^2 = r^2 / (k1^2 s^2 + k2^2 u^2)``
            (docs/relative_pose.md, "Per-ray scales"), in scoring, local optimisation and the
            final refinement, and ``max_error_rad`` is the threshold at k = 1. To weight the
            pairs as a pixel error does, pass the angle of one pixel at each ray divided by
            the angle of one pixel at the image centre (``1 / f``): for a pinhole pixel at
            angle theta off the axis ``cos(theta)**1.5`` (the square root of the pixel's solid
            angle, ``sqrt(|dd/du x dd/dv|)``, times ``f``; any camera model's ray Jacobians give
            it). None: 1 for every ray (the plain angular error).
        ray_covariances1, ray_covariances2: optional (N,3,3) per-ray covariances of the
            directions (side 1 in frame 1, side 2 in frame 2), symmetric, positive on the ray's
            tangent plane (the part along the ray is ignored), in units of the reference noise
            squared (``k**2 * np.eye(3)`` is the scale k). The error becomes the Sampson error of
            the generalized epipolar constraint under them (first-order ML; docs/
            relative_pose.md, "Sampson error"): each ray counts its variance along the common
            normal of the pair, so a pixel's anisotropic angle (a pinhole pixel theta off the
            axis spans ``cos(theta)**2 / f`` radially, ``cos(theta) / f`` tangentially) is
            weighted as image-plane noise. :func:`raycam.pose.relative_noise.ray_covariances`
            gives them from a camera. Not with ``ray_scales`` on the same call; a side without
            them has the plain angle. ``ray_scales_in`` says where they weigh (``"final"``
            recommended: benchmarks/RESULTS.md, branch w-samp).
        ray_scales_in: where the scales (or covariances) weigh: ``"all"`` (scoring, local
            optimisation, the final refinement and the significance test), ``"final"`` (the
            search, RANSAC and its local optimisation, on the plain angle, so its model is the
            plain estimator's; the final stage with them: its selections of pairs, the
            refinement, the reported inliers, the scale tests and the significance test) or
            ``"refinement"`` (the final refinement only: the search, the inlier sets and the
            reported inliers on the plain angle, so a pixel-like weighting does not tighten the
            threshold at the image edge; benchmarks/RESULTS.md, branch w-relpose3).

    Returns:
        RelativePoseResult: pose cam2_from_cam1, inliers (N,) bool, iterations, degeneracy
        and scale observability of the final inlier set.

    Raises:
        ValueError: bad shapes, NaN/inf, zero directions, N < 8, ray scales not (N,) or
            not > 0, ray covariances not (N,3,3), not symmetric or not positive on the tangent
            plane, or given together with ray scales.
        TypeError: options of the wrong type.
    """
    fn = "estimate_relative_pose"
    options = check_options_type(fn, options, RelativePoseOptions)
    o1, d1, o2, d2 = _rays(fn, origins1, directions1, origins2, directions2, 8)
    k1, k2 = (_ray_scales(fn, name, k, o1.shape[0]) for name, k in (("ray_scales1", ray_scales1), ("ray_scales2", ray_scales2)))
    c1, c2 = (_ray_covariances(fn, name, c, o1.shape[0]) for name, c in (("ray_covariances1", ray_covariances1),
                                                                            ("ray_covariances2", ray_covariances2)))
    if (c1 is not None or c2 is not None) and (k1 is not None or k2 is not None):
        raise ValueError(f"{fn}: give ray_scales1/2 or ray_covariances1/2, not both")
    check_choice(fn, "ray_scales_in", ray_scales_in, _SCALES_IN)
    inl = np.zeros(o1.shape[0], dtype=bool)
    op = options
    r = _core.estimate_relative_pose(
        o1, d1, o2, d2, float(op.max_error_rad), int(op.max_iterations), int(op.min_iterations), float(op.success_prob),
        int(op.seed), int(op.refine_iterations), int(op.lo_iterations), int(op.minimal_pairs) if op.sampler == "minimal" else 0, inl,
        np.empty(0) if k1 is None else k1, np.empty(0) if k2 is None else k2, bool(op.noise_corrected_ratio),
        _SCALES_IN.index(ray_scales_in), _NO_COVARIANCES if c1 is None else c1, _NO_COVARIANCES if c2 is None else c2)
    if ray_scales_in == "refinement":
        k1 = k2 = c1 = c2 = None  # the significance test counts chance inliers as the scoring does
    ok = bool(r["success"])
    degeneracy = DEGENERACIES[r["degeneracy"]]
    if ok and degeneracy == "central" and _homography_explains(d1[inl], d2[inl], float(op.max_error_rad)):
        ok, degeneracy = False, "planar"
    k_min = 0
    stats = {k: r[k] for k in _STAT_KEYS if k in r}
    if ok:
        t0 = time.perf_counter()
        p_chance = _chance_pair_probability(_pose(r["pose"]), o1, d1, o2, d2, float(op.max_error_rad), k1, k2, c1, c2)
        k_min = min_significant_inliers(o1.shape[0], p_chance, int(r["iterations"]), sample_size=_SAMPLE_PAIRS,
                                        solutions=_SAMPLE_SOLUTIONS)
        ok = int(inl.sum()) >= k_min
        stats["significance_s"] = time.perf_counter() - t0
    scale_obs, sigma, shift, refit_sigma = bool(r["scale_observable"]) and ok, float("nan"), float("nan"), float("nan")
    refused: tuple[str, ...] = ()
    if scale_obs:
        sigma, shift, refit_sigma = float(r["scale_sigma"]), float(r["scale_shift"]), float(r["scale_refit_sigma"])
        max_shift = _MAX_SCALE_SHIFT * op.max_scale_sigma
        run = bool(np.isfinite(sigma))  # the other tests run where sigma is finite (NaN otherwise)
        gates = (("sigma", not sigma <= op.max_scale_sigma),
                 ("influential", run and not float(r["scale_shift_influential"]) <= max_shift),
                 ("contested", run and not float(r["scale_shift_contested"]) <= max_shift),
                 ("refit-sigma", run and not refit_sigma <= _MAX_REFIT_SIGMA * op.max_scale_sigma))
        refused = tuple(name for name, fails in gates if fails)
        scale_obs = not refused
    return RelativePoseResult(
        success=ok,
        pose=_pose(r["pose"]) if ok else None,
        scale_observable=scale_obs,
        scale_sigma=sigma,
        scale_shift=shift,
        scale_refit_sigma=refit_sigma,
        scale_refused_by=refused,
        degeneracy=degeneracy,
        inliers=inl if ok else np.zeros_like(inl),
        iterations=int(r["iterations"]),
        side_nullity=tuple(int(p) for p in r["side_nullity"]),
        rms_error_rad=float(r["rms_error_rad"]) if ok else float("nan"),
        confident=ok and bool(r["confident"]),
        min_inliers=k_min,
        ransac_stats=stats,
    )


#: a scale whose refit without its most influential pairs moves by more than this many
#: ``max_scale_sigma`` is not claimed (RelativePoseResult.scale_shift)
_MAX_SCALE_SHIFT = 2.0
#: nor one whose sigma at that refit exceeds this many ``max_scale_sigma``
#: (RelativePoseResult.scale_refit_sigma; on the surround grid of issue 14, 1700 problems, the
#: refits of correct claims reach 1.07 and the 25 % wrong one 1.49: benchmarks/RESULTS.md,
#: branch w-relfail)
_MAX_REFIT_SIGMA = 1.25
#: the significance test of :func:`estimate_relative_pose` counts a sample as 6 pairs (the
#: 5 + 1 and near-minimal samplers; the larger linear samples make it conservative) with up
#: to 10 solutions (the 5-point solver's bound)
_SAMPLE_PAIRS = 6
_SAMPLE_SOLUTIONS = 10
#: random pairs tried per pose when estimating the chance of an inlier
_CHANCE_PAIRS = 2000


def _ray_scales(fn: str, name: str, k, n: int) -> NDArray[np.float64] | None:
    """(N,) finite positive per-ray error scales, or None."""
    if k is None:
        return None
    k = as_float_array(fn, name, k, (n,))
    bad = np.flatnonzero(~(k > 0))
    if bad.size:
        raise ValueError(f"{fn}: {name} must be > 0, got {float(k[bad[0]])!r} at row {int(bad[0])}")
    return k


#: where the per-ray scales or covariances weigh (estimate_relative_pose's ray_scales_in), in the
#: native estimator's order (RelativePoseOptions::ScalesIn)
_SCALES_IN = ("all", "final", "refinement")
#: the native estimator's "no covariances" (a (0,3,3) array)
_NO_COVARIANCES = np.empty((0, 3, 3))


def _ray_covariances(fn: str, name: str, c, n: int) -> NDArray[np.float64] | None:
    """(N,3,3) finite per-ray direction covariances, or None (symmetry and positivity across each
    ray are checked natively, ``set_ray_covariances`` in cpp/bindings/relpose.cc)."""
    return None if c is None else as_float_array(fn, name, c, (n, 3, 3))


def _pair_squared_errors(pose: Pose, o1, d1, o2, d2, k1=None, k2=None, c1=None, c2=None) -> NDArray[np.float64]:
    """The estimator's squared angular error e^2 = r^2 / (k1^2 s^2 + k2^2 u^2) per pair (docs/
    relative_pose.md, "Error"; k = 1 without per-ray scales; with direction covariances c1, c2
    k_j^2 = n^T C_j n / |n|^2 along the common normal n, C1 turned into frame 2: the Sampson
    error); inf for pairs behind a camera or parallel rays."""
    a = d1 / np.linalg.norm(d1, axis=1, keepdims=True) @ pose.R.T
    b = d2 / np.linalg.norm(d2, axis=1, keepdims=True)
    w = o1 @ pose.R.T + pose.t - o2
    c = np.einsum("ij,ij->i", a, b)
    den = 1.0 - c * c
    bw, aw = np.einsum("ij,ij->i", b, w), np.einsum("ij,ij->i", a, w)
    ps, pu = c * bw - aw, bw - c * aw  # depths times den
    n = np.cross(a, b)
    g = np.einsum("ij,ij->i", w, n)
    a1 = 1.0 if k1 is None else k1 * k1
    a2 = 1.0 if k2 is None else k2 * k2
    with np.errstate(divide="ignore", invalid="ignore"):
        nn = np.einsum("ij,ij->i", n, n)
        if c1 is not None:
            m = n @ pose.R  # R^T n: the normal in frame 1
            a1 = np.einsum("ni,ni->n", m, np.einsum("nij,nj->ni", c1, m)) / nn
        if c2 is not None:
            a2 = np.einsum("ni,ni->n", n, np.einsum("nij,nj->ni", c2, n)) / nn
        e2 = g * g * den / (a1 * ps * ps + a2 * pu * pu)
    return np.where((den > 1e-12) & (ps > 0) & (pu > 0), e2, np.inf)


def _row_groups(a: NDArray) -> NDArray[np.int64]:
    """Index of each row of ``a`` among its distinct rows in lexicographic order (the inverse
    of ``np.unique(a, axis=0)``, which costs ~10x more: issue 14)."""
    order = np.lexsort(a.T[::-1])
    srt = a[order]
    new = np.ones(len(a), dtype=bool)
    new[1:] = np.any(srt[1:] != srt[:-1], axis=1)
    group = np.empty(len(a), dtype=np.int64)
    group[order] = np.cumsum(new) - 1
    return group


def _chance_pair_probability(pose: Pose, o1, d1, o2, d2, max_error_rad: float, k1=None, k2=None, c1=None,
                             c2=None) -> float:
    """Probability that a random pair is an inlier of ``pose``: the inlier share of pairs
    re-matched at random (a fixed permutation per round, so runs are reproducible), with
    Laplace's (k + 1) / (m + 2) so that a count of zero does not claim certainty, widened by
    the local optimisation's factor as in the absolute pose test. Pairs are re-matched among
    pairs of the same camera pair where rays come grouped by their origins (a rig: a wrong
    match is a wrong pixel of the same camera, and across cameras chance inliers are rarer)."""
    n = o1.shape[0]
    group = _row_groups(np.hstack([o1, o2]))
    if group.max() + 1 > n // 2:  # no grouping: any pair with any pair
        group = np.zeros(n, dtype=np.int64)
    order = np.argsort(group, kind="stable")
    rng = np.random.default_rng(0)
    rounds = max(1, -(-_CHANCE_PAIRS // n))
    hits = tried = 0
    for _ in range(rounds):
        # a random key per pair, sorted inside each group: a permutation within the groups
        j = order[np.lexsort((rng.random(n), group[order]))]
        pi = np.empty(n, dtype=np.int64)
        pi[order] = j
        keep = pi != np.arange(n)
        e2 = _pair_squared_errors(pose, o1[keep], d1[keep], o2[pi[keep]], d2[pi[keep]],
                                  None if k1 is None else k1[keep], None if k2 is None else k2[pi[keep]],
                                  None if c1 is None else c1[keep], None if c2 is None else c2[pi[keep]])
        hits += int(np.count_nonzero(e2 < max_error_rad**2))
        tried += int(keep.sum())
    return min(1.0, _LO_FACTOR * (hits + 1) / (tried + 2))


def _homography_explains(y1: NDArray, y2: NDArray, max_error_rad: float) -> bool:
    """Whether one homography maps the bearings y1 to y2 (central cameras; directions from
    the centres) within ``max_error_rad`` for at least ``_PLANAR_SHARE`` of the pairs.

    Then the epipolar constraints of the pairs have a 3-dimensional solution space
    (``[s]x H`` for every s), so the 8-point essential matrix, and the pose read off it, is
    arbitrary inside it (a planar scene, or a rotation about the centre)."""
    n = len(y1)
    if n < 8:
        return False
    y1 = y1 / np.linalg.norm(y1, axis=1, keepdims=True)
    y2 = y2 / np.linalg.norm(y2, axis=1, keepdims=True)
    # DLT: y2 x (H y1) = 0, three rows per pair (rank 2), vec H row-major
    A = np.zeros((n, 3, 9))
    S = np.zeros((n, 3, 3))  # [y2]x
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -y2[:, 2], y2[:, 1], -y2[:, 0]
    S -= S.transpose(0, 2, 1)
    for j in range(3):
        A[:, :, 3 * j : 3 * j + 3] = S[:, :, j : j + 1] * y1[:, None, :]
    H = np.linalg.svd(A.reshape(-1, 9), full_matrices=False)[2][-1].reshape(3, 3)
    Hy = y1 @ H.T
    Hy /= np.maximum(np.linalg.norm(Hy, axis=1, keepdims=True), 1e-300)
    err = np.linalg.norm(np.cross(Hy, y2), axis=1)  # sine of the transfer angle (either sign)
    return bool(np.mean(err < max_error_rad) >= _PLANAR_SHARE)


def gec_residuals(pose: Pose, origins1: ArrayLike, directions1: ArrayLike, origins2: ArrayLike, directions2: ArrayLike) -> NDArray[np.float64]:
    """GEC residuals ``d2^T [t]x R d1 + d2^T R m1 + m2^T R d1`` per pair (NumPy reference).

    Equal to the reciprocal product of ray 1 moved into frame 2 with ray 2: zero iff the two
    lines meet. (N,) float64, with unit directions.
    """
    fn = "gec_residuals"
    o1, d1, o2, d2 = _rays(fn, origins1, directions1, origins2, directions2, 1)
    d1 = d1 / np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = d2 / np.linalg.norm(d2, axis=1, keepdims=True)
    m1, m2 = np.cross(o1, d1), np.cross(o2, d2)
    R, t = pose.R, pose.t
    E = np.cross(t, R.T).T  # [t]x R, column by column
    return np.einsum("ni,ij,nj->n", d2, E, d1) + np.einsum("ni,ij,nj->n", d2, R, m1) + np.einsum("ni,ij,nj->n", m2, R, d1)
