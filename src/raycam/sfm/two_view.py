"""Two-camera structure-from-motion with mixed camera types (seed section 7, Figs. 5-6).

Each camera is anything with ``rays(pixels) -> (Rays, valid)`` in its own frame (a calibrated
``raycam`` camera, a ``raycam.sim`` device). Observations are tracks: pixels of camera 1 and
of camera 2, each labelled with the id of the scene point it sees; a non-central camera (a
stereo rig) may see a point several times, so a point has two or more rays.

Pipeline: rays -> every (camera 1 ray, camera 2 ray) pair of a point -> robust generalized
relative pose (:func:`raycam.pose.relative.estimate_relative_pose`: metric scale when a camera
is non-central) -> mid-point triangulation over all rays of each point in frame 1
(:func:`raycam.triangulate_midpoint` with ``track``) -> joint refinement of the motion and
the points on angular errors (scipy least squares, sparse Jacobian).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, as_index_array
from ..geometry import Pose, so3_exp, so3_log
from ..pose.relative import RelativePoseOptions, RelativePoseResult, estimate_relative_pose
from ..triangulate import triangulate_midpoint

__all__ = ["TwoViewReconstruction", "reconstruct_two_view"]


@dataclass(frozen=True)
class TwoViewReconstruction:
    """Result of :func:`reconstruct_two_view`.

    Attributes:
        success: a motion was found and at least one point triangulated.
        cam2_from_cam1: the motion (x2 = R x1 + t); metric when ``scale_observable``, else
            with the camera centres one unit apart.
        points: (M,3) points in frame 1, NaN where not valid (M = max point id + 1).
        valid: (M,) bool, triangulated with inlier rays.
        scale_observable: the length of the baseline is determined by the data.
        degeneracy: from the relative pose (``"none"``, ``"central"``, ``"axial"``, ...).
        rms_angle_rad: RMS angle between inlier rays and the directions to their points,
            after refinement.
        relative_pose: the RelativePoseResult before refinement (its inliers index the pairs).
    """

    success: bool
    cam2_from_cam1: Pose | None
    points: NDArray[np.float64]
    valid: NDArray[np.bool_]
    scale_observable: bool
    degeneracy: str
    rms_angle_rad: float
    relative_pose: RelativePoseResult


def _angular_residuals(rotvec, t, X, o, d, cam, pt):
    """Residuals d x unit(X_c - o) per observation (3 components, ~ the angle when small)."""
    Xc = X[pt]
    if np.any(cam):
        R = so3_exp(rotvec)
        Xc = Xc.copy()
        Xc[cam] = Xc[cam] @ R.T + t
    v = Xc - o
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    return np.cross(d, v)


def reconstruct_two_view(
    camera1,
    camera2,
    pixels1: ArrayLike,
    point_ids1: ArrayLike,
    pixels2: ArrayLike,
    point_ids2: ArrayLike,
    *,
    options: RelativePoseOptions | None = None,
    refine: bool = True,
) -> TwoViewReconstruction:
    """Relative motion with scale, points and their joint refinement from two cameras.

    Args:
        camera1, camera2: objects with ``rays(pixels (K,2)) -> (Rays, valid (K,))``, rays in
            the camera's frame.
        pixels1: (K1,2) pixels of camera 1; point_ids1: (K1,) the scene point each sees.
        pixels2, point_ids2: the same for camera 2.
        options: for the robust relative pose (default: 5e-3 rad threshold).
        refine: run the joint refinement (motion + points).

    Returns:
        TwoViewReconstruction, points in the frame of camera 1.

    Raises:
        ValueError: bad shapes or ids; no point seen by both cameras.
    """
    fn = "reconstruct_two_view"
    q1 = as_float_array(fn, "pixels1", pixels1, (None, 2))
    q2 = as_float_array(fn, "pixels2", pixels2, (None, 2))
    p1 = as_index_array(fn, "point_ids1", point_ids1)
    p2 = as_index_array(fn, "point_ids2", point_ids2)
    if p1.shape[0] != q1.shape[0] or p2.shape[0] != q2.shape[0]:
        raise ValueError(f"{fn}: point_ids1/2 must have one id per pixel, got {p1.shape[0]} for {q1.shape[0]} and {p2.shape[0]} for {q2.shape[0]}")
    r1, v1 = camera1.rays(q1)
    r2, v2 = camera2.rays(q2)
    o1, d1, p1 = r1.origins[v1], r1.directions[v1], p1[v1]
    o2, d2, p2 = r2.origins[v2], r2.directions[v2], p2[v2]
    # every (camera 1 ray, camera 2 ray) pair of a point
    i1, i2 = np.nonzero(p1[:, None] == p2[None, :])
    if i1.size < 8:
        raise ValueError(f"{fn}: needs at least 8 ray pairs of points seen by both cameras, got {i1.size}")
    opts = options or RelativePoseOptions(max_error_rad=5e-3)
    rel = estimate_relative_pose(o1[i1], d1[i1], o2[i2], d2[i2], opts)
    n_pts = int(max(p1.max(initial=-1), p2.max(initial=-1))) + 1
    empty = np.full((n_pts, 3), np.nan)
    if not rel.success:
        return TwoViewReconstruction(False, None, empty, np.zeros(n_pts, bool), False, rel.degeneracy, float("nan"), rel)
    pose = rel.pose
    # observations kept: rays of points with at least one inlier pair
    good = np.zeros(n_pts, dtype=bool)
    good[p1[i1[rel.inliers]]] = True
    k1, k2 = good[p1], good[p2]
    R_inv = pose.R.T
    o_all = np.vstack([o1[k1], (o2[k2] - pose.t) @ R_inv.T])  # camera 2 rays in frame 1
    d_all = np.vstack([d1[k1], d2[k2] @ R_inv.T])
    tr = np.concatenate([p1[k1], p2[k2]])
    X, valid = triangulate_midpoint(o_all, d_all, track=tr, n_points=n_pts)
    rot, t = so3_log(pose.R), pose.t.copy()
    o_obs = np.vstack([o1[k1], o2[k2]])
    d_obs = np.vstack([d1[k1], d2[k2]])
    cam = np.concatenate([np.zeros(k1.sum(), bool), np.ones(k2.sum(), bool)])
    keep = valid[tr]
    o_obs, d_obs, cam, tr = o_obs[keep], d_obs[keep], cam[keep], tr[keep]
    if refine and valid.sum() >= 3:
        from scipy.optimize import least_squares
        from scipy.sparse import lil_matrix

        idx = np.nonzero(valid)[0]
        remap = -np.ones(n_pts, dtype=np.int64)
        remap[idx] = np.arange(idx.size)
        pt = remap[tr]
        x0 = np.concatenate([rot, t, X[idx].ravel()])

        def fun(x):
            return _angular_residuals(x[:3], x[3:6], x[6:].reshape(-1, 3), o_obs, d_obs, cam, pt).ravel()

        S = lil_matrix((3 * tr.size, x0.size), dtype=np.int8)
        rows = np.arange(3 * tr.size)
        for k in range(3):
            for j in range(3):
                S[rows[k::3], 6 + 3 * pt + j] = 1
        for j in range(6):
            S[rows.reshape(-1, 3)[cam].ravel(), j] = 1
        sol = least_squares(fun, x0, jac_sparsity=S, method="trf", x_scale="jac", max_nfev=50)
        rot, t = sol.x[:3], sol.x[3:6]
        X[idx] = sol.x[6:].reshape(-1, 3)
        pose = Pose(so3_exp(rot), t)
        if not rel.scale_observable:
            # gauge: the centres one unit apart, as the relative pose reports
            c1 = o1[0]
            c2 = o2[0]
            b = pose.t + pose.R @ c1 - c2
            s = 1.0 / np.linalg.norm(b)
            pose = Pose(pose.R, s * b - pose.R @ c1 + c2)
            X[idx] = c1 + s * (X[idx] - c1)
    res = _angular_residuals(so3_log(pose.R), pose.t, X, o_obs, d_obs, cam, tr)
    rms = float(np.sqrt(np.mean(np.arcsin(np.clip(np.linalg.norm(res, axis=1), 0, 1)) ** 2))) if tr.size else float("nan")
    X[~valid] = np.nan
    return TwoViewReconstruction(True, pose, X, valid, rel.scale_observable, rel.degeneracy, rms, rel)
