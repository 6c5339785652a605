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

import dataclasses
from typing import NamedTuple, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import hat
from ._common import (
    LinearCalibration,
    LinearOptions,
    denormalise_poses,
    failed,
    is_degenerate,
    fit_lines,
    normalise,
    design_null_space,
    point_ray_residuals,
    rays_unchecked,
    to_reference,
)
from .linear import (
    R1_BLOCKS,
    R2_BLOCKS,
    _gap_warnings,
    null_dimension,
    _setup,
    noncentral_3d_design,
    rotation_from_blocks,
    structural_nullity,
)

__all__ = ["calibrate_axial_3d", "calibrate_axial_planar", "fit_axis", "meeting_lines_dimension", "solve_known_rotations", "translation_design",
           "KnownRotationSolve"]


def _meeting_system(origins: ArrayLike, directions: ArrayLike, valid: ArrayLike | None):
    """SVD of the (N,6) system ``d_A . m_i + m_A . d_i = 0`` (unknowns ``(d_A, m_A / scale)``)."""
    o = np.asarray(origins, dtype=float)
    d = np.asarray(directions, dtype=float)
    ok = np.ones(len(o), bool) if valid is None else np.asarray(valid, bool)
    o, d = o[ok], d[ok]
    scale = max(float(np.abs(o).max(initial=0.0)), 1.0)
    _, s, Vt = np.linalg.svd(np.hstack([np.cross(o, d) / scale, d]), full_matrices=False)
    return s, Vt, scale


def meeting_lines_dimension(origins: ArrayLike, directions: ArrayLike, valid: ArrayLike | None = None, *,
                            gap_threshold: float = 0.2) -> int:
    """Dimension of the linear family of lines meeting every ray: the camera class in one number.

    The reciprocal-product system has a null space of dimension 0 for non-central rays, 1 for
    axial rays (the axis), 2 for an x-slit (its two lines span it) and 3 for central rays
    (the lines through O). Counted as the singular values below ``1e-8 s_1`` (exact data);
    if there is none, 1 when ``s_6 / s_5 <= gap_threshold`` (a noisy axis), else 0. A relative
    jump alone is not used: a near-central non-central camera has three small singular values
    (measured ~0.01 s_1 against 0.45 s_1) without any line meeting its rays.
    """
    s, _, _ = _meeting_system(origins, directions, valid)
    k = int(np.sum(s <= 1e-8 * s[0]))
    if k:
        return min(k, 4)
    return 1 if s[-1] <= gap_threshold * s[-2] else 0


def fit_axis(origins: ArrayLike, directions: ArrayLike, valid: ArrayLike | None = None) -> tuple[NDArray[np.float64], float]:
    """The line meeting all rays (least squares on the reciprocal products).

    Args:
        origins, directions: (N,3) rays (directions unit); valid: (N,) bool or None.

    Returns:
        axis: (6,) Plücker line ``[d, m]`` with ``|d| = 1`` and ``d . m = 0``.
        gap: ``s_6 / s_5`` of the (N,6) system; near 0 when a unique axis exists, large for
            a central ray set (every line through O qualifies) or a non-axial one.
    """
    s, Vt, scale = _meeting_system(origins, directions, valid)
    L = Vt[-1]
    dA, mA = L[:3], L[3:] * scale
    n = np.linalg.norm(dA)
    dA, mA = dA / n, mA / n
    mA = mA - np.dot(mA, dA) * dA
    # a second (numerically) null direction: many lines meet all rays (central set) -> gap 1
    gap = float(s[-1] / s[-2]) if s[-2] > 1e-10 * s[0] else 1.0
    return np.concatenate([dA, mA]), gap


def translation_design(Q0: NDArray[np.float64], Q1: NDArray[np.float64], Q2: NDArray[np.float64],
                       R1: NDArray[np.float64], R2: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows ``[-[b]x, [a]x, I, a x b]`` (3 per pixel, (3K,10)) of the collinearity with known
    rotations, unknowns ``(t', t'', t' x t'', 1)``; ``a = R1 Q1 - Q0``, ``b = R2 Q2 - Q0``."""
    K = Q0.shape[0]
    a = Q1 @ R1.T - Q0
    b = Q2 @ R2.T - Q0
    M = np.concatenate([-hat(b), hat(a), np.broadcast_to(np.eye(3), (K, 3, 3)), np.cross(a, b)[:, :, None]], axis=2)
    return M.reshape(3 * K, 10)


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
    k = null_dimension(s69)
    R1, r1 = rotation_from_blocks(Vt[-k:], R1_BLOCKS)
    R2, r2 = rotation_from_blocks(Vt[-k:], R2_BLOCKS)
    nan3 = np.full(3, np.nan)
    if max(r1, r2) > 0.1:
        return KnownRotationSolve(
            f"the rotation blocks of the {k}-dimensional null space are not of rank 1 (ratios {r1:.2g}, {r2:.2g}): "
            "the object does not constrain the rotations (e.g. a two-plane object, D6)",
            k, R1, R2, r1, r2, nan3, nan3, nan3, s69, k, float(s69[-1] / s69[-2]))
    Vt10, s, nullity, gap = design_null_space(lambda q0, q1, q2: translation_design(q0, q1, q2, R1, R2), (Q0, Q1, Q2), opts)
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
    meth = "axial_3d"
    opts, P, V, ids, common, fail = _setup("calibrate_axial_3d", meth, object_points, valid, pixel_ids, options,
                                           n_images=3, min_pixels=23, planar=False)
    if fail:
        return fail
    N = P.shape[1]
    Pn, scale, c = normalise(P, V, planar=False)
    Q0, Q1, Q2 = Pn[0, common], Pn[1, common], Pn[2, common]
    Vt, s69, _, _ = design_null_space(noncentral_3d_design, (Q0, Q1, Q2), opts)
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


def calibrate_axial_planar(object_points: Sequence[ArrayLike], valid: ArrayLike | None = None, *,
                           pixel_ids: ArrayLike | None = None, options: LinearOptions | None = None) -> LinearCalibration:
    """Axial (or non-central) camera from 3 images of a planar grid (our derivation).

    For axial rays the 23-unknown system S1 (note 4.1) has a 3-D null space (D3). Measured
    (``test_axial_planar_null_space_structure``): over that null space the ``a3`` block
    ``(R'_31, R'_32, -R''_31, -R''_32, t'_3 - t''_3)`` spans one direction, so the two
    spurious directions live in the ``B`` blocks only. The true vector also satisfies
    ``vec(B_m[:2,:2]) = G y_m`` (note 4.1 step 2), i.e. ``vec(B_m[:2,:2])`` is orthogonal to
    the left null vector ``g`` of the rank-3 matrix ``G(u, v)``, with u, v read from that
    ``a3`` direction: two linear equations (m = 1, 2) on the 3 null-space coefficients, which
    leave exactly one vector. The note's extraction (rigidity, mirror choice, translations)
    then runs unchanged. Non-central rays (a 1-D null space) go straight to the extraction.

    Args, returns: as :func:`raycam.calib.calibrate_noncentral_planar`
    (``method="axial_planar"``), with ``axis`` as in :func:`calibrate_axial_3d`. Statuses:
    those of the planar method, plus RANK_DEFICIENT when the null space is neither 1-D nor
    of the axial structure (central rays: use :func:`raycam.calib.calibrate_central_planar`).
    """
    from .linear import _extract_planar, noncentral_planar_design, s1_system, shift_matrix

    meth = "axial_planar"
    sys1 = s1_system("calibrate_axial_planar", meth, object_points, valid, pixel_ids, options)
    if isinstance(sys1, LinearCalibration):
        return sys1
    (opts, P, V, ids, common, _), Pn, scale, c, Vt, s, nullity, gap = sys1
    N, K = P.shape[1], int(common.sum())
    k = structural_nullity(s, 10) if is_degenerate(s, gap, opts) else 1
    if k == 1:
        x, diag = Vt[-1], f"null space of dimension 1 (gap {gap:.2g}): non-central rays, from {K} pixels"
    else:
        Nv = Vt[-k:]
        U, sa, _ = np.linalg.svd(Nv[:, :5].T)
        a3_ratio = float(sa[1] / sa[0]) if sa[0] > 0 else 1.0
        if k != 3 or a3_ratio > 0.1:
            return failed(meth, "RANK_DEFICIENT", f"null space of dimension {k} (gap {gap:.2g}), a3-block rank-1 ratio "
                          f"{a3_ratio:.2g}: not the axial structure (3, rank 1); central rays give 8 "
                          "(use calibrate_central_planar)", N, s, nullity, gap, ids)
        u, v = U[0:2, 0], -U[2:4, 0]
        g = np.linalg.svd(shift_matrix(u, v).T)[2][-1]  # left null vector of G
        # the 2 constraints g . vec(B_m[:2,:2]) = 0 on x (23,), imposed on the whole system
        C = np.zeros((2, 23))
        for r, off in enumerate((5, 14)):
            C[r, off + np.array([0, 1, 3, 4])] = g  # B_m[:2,:2] = entries (0,0), (0,1), (1,0), (1,1) of the 3x3
        Z = np.linalg.svd(C)[2][2:].T  # (23,21) basis of null(C)
        Vz, sz, nz, gz = design_null_space(lambda a, b, cc: noncentral_planar_design(a, b, cc) @ Z,
                                           (Pn[0, common], Pn[1, common], Pn[2, common]), opts)
        if is_degenerate(sz, gz, opts):
            return failed(meth, "RANK_DEFICIENT", f"the axial constraints do not single out one vector (nullity {nz}, "
                          f"gap {gz:.2g})", N, sz, nz, gz, ids)
        x = Z @ Vz[-1]
        s, nullity, gap = sz, nz, gz
        diag = (f"S1 null space of dimension 3 with a rank-1 a3 block (ratio {a3_ratio:.2g}): axial rays; with the 2 "
                f"shift-matrix constraints the null space is 1-D (gap {gz:.2g}), from {K} pixels")
    res = _extract_planar(meth, x, P, V, scale, c, s, nullity, gap, ids, opts, diag)
    if not res.ok:
        return res
    axis, agap = fit_axis(res.rays.origins, res.rays.directions, res.valid)
    if agap > opts.gap_threshold:
        return dataclasses.replace(res, warnings=res.warnings + ("AXIS_UNDETERMINED",))
    return dataclasses.replace(res, axis=axis)
