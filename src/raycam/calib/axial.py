"""Linear calibration of axial cameras from 3 images of a 3D object (our own derivation).

An axial camera (all rays meet one line: every spherical-mirror catadioptric camera, any
two-camera rig, x-slit, pushbroom, ...) makes the non-central 69-unknown system degenerate: its
null space is 4-dimensional (note D3). Two facts turn that into a calibration:

1. **Rotations survive.** Every vector of that null space has rotation blocks proportional to
   the true rotations, each with its own factor (note D2/D3, verified here in the tests):
   the 9 x k matrix stacking the ``R'`` blocks of the k null vectors has rank 1, and so has
   the one of the ``R''`` blocks. Its principal left singular vector, scaled to a rotation
   (``|lambda| = ||A||_F / sqrt(3)``, sign from the determinant), is ``R'`` (resp. ``R''``).
2. **With the rotations known, the translations are linear and well posed.** Write the
   points of pixel i in the reference frame ``p = Q``, ``p' = u + t'``, ``p'' = w + t''``
   with ``u = R' Q'``, ``w = R'' Q''``, and ``a = u - p``, ``b = w - p``. Collinearity
   ``(p' - p) x (p'' - p) = 0`` reads

       a x b  +  a x t''  -  b x t'  +  t' x t''  =  0,

   linear in ``y = (t', t'', z = t' x t'', 1)``: three rows ``[-[b]x, [a]x, I, a x b]`` per
   pixel, 10 homogeneous unknowns. Its null space is 1-dimensional for axial, central and
   non-central ray sets alike (verified numerically in the tests): the lifting of the
   bilinear term costs only 3 unknowns, against the 48 bilinear coefficients of the full
   tensor, which is where the axial degeneracy lived. The consistency ``z = t' x t''`` is
   reported as a check.

The camera axis is then the line meeting every fitted ray: with rays ``[d_i, m_i]`` and
axis ``[d_A, m_A]``, the reciprocal products ``d_A . m_i + m_A . d_i = 0`` form a
homogeneous linear system in the axis (6 unknowns), solved by SVD and projected to the
Klein quadric. The same route calibrates central cameras too (their rays meet any line
through O, so no axis is reported then), which makes it the from-scratch initialisation
for every device class; a non-linear bundle adjustment should follow.

Reference for the problem (not consulted for this derivation): S. Ramalingam, P. Sturm,
S. K. Lodha, "Theory and calibration for axial cameras", ACCV 2006.
"""

from __future__ import annotations

from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import hat
from ._common import (
    LinearCalibration,
    LinearOptions,
    as_observations,
    denormalise_poses,
    failed,
    is_degenerate,
    fit_lines,
    normalise,
    null_space,
    point_ray_residuals,
    rays_unchecked,
    so3,
    to_reference,
)
from .linear import _checks_3d, _gap_warnings, _ids, noncentral_3d_design

__all__ = ["calibrate_axial_3d", "fit_axis", "solve_known_rotations", "KnownRotationSolve"]

_R1_BLOCKS = (slice(0, 3), slice(7, 10), slice(14, 17))
_R2_BLOCKS = (slice(3, 6), slice(10, 13), slice(17, 20))


def _structural_nullity(s: NDArray[np.float64], max_k: int = 11) -> int:
    """The k (1..max_k) after which the ascending singular values jump the most."""
    asc = s[::-1]
    ratios = asc[1 : max_k + 1] / np.maximum(asc[:max_k], 1e-300)
    return int(np.argmax(ratios)) + 1


def _rotation_from_blocks(N: NDArray[np.float64], blocks: Sequence[slice]) -> tuple[NDArray[np.float64], float]:
    """Principal 3x3 block direction over the null vectors N (k,69), scaled to a rotation.

    Returns the rotation and the rank-1 ratio sigma_2 / sigma_1 of the block matrix."""
    A = np.stack([np.concatenate([v[b] for b in blocks]) for v in N], axis=1)  # (9,k)
    U, sv, _ = np.linalg.svd(A, full_matrices=False)
    M = U[:, 0].reshape(3, 3)  # lambda R up to sign; det(lambda R) = lambda^3 fixes it
    det = np.linalg.det(M)
    M = M * np.sign(det) if det != 0 else M
    ratio = float(sv[1] / sv[0]) if sv.size > 1 and sv[0] > 0 else 0.0
    return so3(M), ratio


def fit_axis(origins: ArrayLike, directions: ArrayLike, valid: ArrayLike | None = None) -> tuple[NDArray[np.float64], float]:
    """The line meeting all rays (least squares on the reciprocal products).

    Args:
        origins, directions: (N,3) rays (directions unit); valid: (N,) bool or None.

    Returns:
        axis: (6,) Plücker line ``[d, m]`` with ``|d| = 1`` and ``d . m = 0``.
        gap: ``s_6 / s_5`` of the (N,6) system; near 0 when a unique axis exists, large for
            a central ray set (every line through O qualifies) or a non-axial one.
    """
    o = np.asarray(origins, dtype=float)
    d = np.asarray(directions, dtype=float)
    ok = np.ones(len(o), bool) if valid is None else np.asarray(valid, bool)
    o, d = o[ok], d[ok]
    m = np.cross(o, d)
    scale = max(float(np.abs(o).max(initial=0.0)), 1.0)
    M = np.hstack([m / scale, d])  # unknowns (d_A, m_A / scale)
    _, s, Vt = np.linalg.svd(M, full_matrices=False)
    L = Vt[-1]
    dA, mA = L[:3], L[3:] * scale
    n = np.linalg.norm(dA)
    dA, mA = dA / n, mA / n
    mA = mA - np.dot(mA, dA) * dA
    # a second (numerically) null direction: many lines meet all rays (central set) -> gap 1
    gap = float(s[-1] / s[-2]) if s[-2] > 1e-10 * s[0] else 1.0
    return np.concatenate([dA, mA]), gap


class KnownRotationSolve(NamedTuple):
    """Outcome of :func:`solve_known_rotations` (normalised coordinates)."""

    error: str | None
    k: int
    R1: NDArray[np.float64]
    R2: NDArray[np.float64]
    r1: float
    r2: float
    t1: NDArray[np.float64]
    t2: NDArray[np.float64]
    z: NDArray[np.float64]
    s: NDArray[np.float64]
    nullity: int
    gap: float


def solve_known_rotations(Q0: NDArray[np.float64], Q1: NDArray[np.float64], Q2: NDArray[np.float64],
                          Vt: NDArray[np.float64], s69: NDArray[np.float64], opts: LinearOptions) -> KnownRotationSolve:
    """Steps 1 and 2 of the module docstring on K pixels (normalised (K,3) points of the
    3 images), given the SVD (``Vt``, ``s69``) of the 69-unknown design matrix."""
    k = _structural_nullity(s69)
    Nv = Vt[-k:]
    R1, r1 = _rotation_from_blocks(Nv, _R1_BLOCKS)
    R2, r2 = _rotation_from_blocks(Nv, _R2_BLOCKS)
    nan3 = np.full(3, np.nan)
    if max(r1, r2) > 0.1:
        return KnownRotationSolve(
            f"the rotation blocks of the {k}-dimensional null space are not of rank 1 (ratios {r1:.2g}, {r2:.2g}): "
            "the object does not constrain the rotations (e.g. a two-plane object, D6)",
            k, R1, R2, r1, r2, nan3, nan3, nan3, s69, k, float(s69[-1] / s69[-2]))
    K = Q0.shape[0]
    a = Q1 @ R1.T - Q0
    b = Q2 @ R2.T - Q0
    M = np.concatenate([-hat(b), hat(a), np.broadcast_to(np.eye(3), (K, 3, 3)), np.cross(a, b)[:, :, None]], axis=2)
    Vt10, s, nullity, gap = null_space(M.reshape(3 * K, 10), opts)
    y = Vt10[-1]
    if is_degenerate(s, gap, opts) or abs(y[9]) < 1e-12:
        return KnownRotationSolve(f"the translation system is degenerate (nullity {nullity}, gap {gap:.2g})",
                                  k, R1, R2, r1, r2, nan3, nan3, nan3, s, nullity, gap)
    y = y / y[9]
    return KnownRotationSolve(None, k, R1, R2, r1, r2, y[0:3], y[3:6], y[6:9], s, nullity, gap)


def calibrate_axial_3d(object_points: Sequence[ArrayLike], valid: ArrayLike | None = None, *,
                       pixel_ids: ArrayLike | None = None, options: LinearOptions | None = None) -> LinearCalibration:
    """Axial (and central or non-central) camera from 3 images of a 3D object.

    Args:
        object_points: 3 arrays (N,3), row i = pixel i, in each image's object frame.
        valid: (3,N) bool or None; pixel_ids, options: as
            :func:`raycam.calib.calibrate_noncentral_3d`.

    Returns:
        LinearCalibration with ``method="axial_3d"``; ``axis`` is the camera axis
        ``[d, m]`` in the reference frame when the rays determine one (warning
        ``AXIS_UNDETERMINED`` otherwise, e.g. for a central camera); ``singular_values``,
        ``nullity`` and ``gap_ratio`` are those of the translation system (10 unknowns),
        ``nullity`` of the 69-unknown system is in the diagnosis. Statuses: OK,
        TOO_FEW_POINTS (< 23 pixels), NO_MOTION, OBJECT_PLANAR_IN_IMAGE, RANK_DEFICIENT (the
        rotation blocks are not of rank 1, or the translation system is degenerate).
    """
    func = "calibrate_axial_3d"
    meth = "axial_3d"
    opts = options or LinearOptions()
    P, V = as_observations(func, object_points, valid, n_images=3, min_images=3, planar=False)
    N = P.shape[1]
    ids = _ids(N, pixel_ids)
    common = V.all(axis=0)
    K = int(common.sum())
    empty = np.zeros(0)
    if K < 23:
        return failed(meth, "TOO_FEW_POINTS", f"{K} pixels are seen in all 3 images; at least 23 are needed (D1)",
                      N, empty, 0, float("nan"), ids)
    chk = _checks_3d(meth, P, V, opts)
    if chk:
        return failed(meth, chk[0], chk[1], N, empty, 0, float("nan"), ids)
    Pn, scale, c = normalise(P, V, planar=False)
    Q0, Q1, Q2 = Pn[0, common], Pn[1, common], Pn[2, common]
    Vt, s69, _, _ = null_space(noncentral_3d_design(Q0, Q1, Q2), opts)
    sol = solve_known_rotations(Q0, Q1, Q2, Vt, s69, opts)
    if sol.error:
        return failed(meth, "RANK_DEFICIENT", sol.error, N, sol.s, sol.nullity, sol.gap, ids)
    k, R1, R2, r1, r2, t1, t2, z, s, nullity, gap = (sol.k, sol.R1, sol.R2, sol.r1, sol.r2, sol.t1, sol.t2, sol.z,
                                                       sol.s, sol.nullity, sol.gap)
    poses = denormalise_poses(np.stack([np.eye(3), R1, R2]), np.stack([np.zeros(3), t1, t2]), scale, c)
    X = to_reference(np.where(V[..., None], P, 0.0), poses)
    o, d, ok = fit_lines(X, V)
    res, rms = point_ray_residuals(X, V, o, d, ok)
    axis, agap = fit_axis(o, d, ok)
    warnings = _gap_warnings(s, opts)
    if agap > opts.gap_threshold:
        axis = None
        warnings += ("AXIS_UNDETERMINED",)
    zres = float(np.linalg.norm(z - np.cross(t1, t2)) / max(np.linalg.norm(z), 1e-300))
    diag = (f"69-unknown system nullity {k} (4 = axial, 11 = central, 1 = non-central); rotation blocks rank-1 ratios "
            f"{r1:.2g}, {r2:.2g}; translation system gap {gap:.2g}; |z - t' x t''| / |z| = {zres:.2g}; axis gap {agap:.2g}")
    status = "OK"
    if opts.max_rms_residual is not None and rms > opts.max_rms_residual:
        status, diag = "MODEL_MISMATCH", diag + f"; RMS residual {rms:.3g} > max_rms_residual"
    return LinearCalibration(meth, status, diag, warnings, poses, rays_unchecked(o, d), ok, None, axis,
                             s, nullity, gap, res, rms, ids)
