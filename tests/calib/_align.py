"""Shared by the corner-route tests: the rigid motion that maps calibrated board corners onto
the true ones, and ray errors after it."""

from __future__ import annotations

import numpy as np


def board_alignment(board, R_est, t_est, R_true, t_true):
    """(A, b) with A rotation: true corners ~ A @ estimated + b, over every view given; ``board``
    (N,3), or a list of each view's corners (N_j,3)."""
    boards = board if isinstance(board, (list, tuple)) else [board] * len(R_est)
    Pe = np.concatenate([X @ R.T + t for X, R, t in zip(boards, R_est, t_est)])
    Pt = np.concatenate([X @ R.T + t for X, R, t in zip(boards, R_true, t_true)])
    ma, mb = Pe.mean(0), Pt.mean(0)
    U, _, Vt = np.linalg.svd((Pt - mb).T @ (Pe - ma))
    A = U @ np.diag([1.0, 1.0, np.linalg.det(U @ Vt)]) @ Vt
    return A, mb - A @ ma


def line_errors(camera, device, pixels, A, b, depth):
    """Angles (rad) between the device's rays and the camera's (mapped by A, b), distances of
    the true ray's point at ``depth`` from the camera's line, and the pixels both cover."""
    rt, okt = device.rays(pixels)
    re, oke = camera.rays(pixels)
    ok = okt & oke
    if hasattr(camera, "in_domain"):
        ok &= camera.in_domain(pixels)
    de = re.directions[ok] @ A.T
    oe = re.origins[ok] @ A.T + b
    # atan2 of |cross| and dot: arccos of the dot cannot resolve angles below ~1.5e-8 rad
    dt = rt.directions[ok]
    ang = np.arctan2(np.linalg.norm(np.cross(de, dt), axis=1), np.sum(de * dt, axis=1))
    v = rt.origins[ok] + depth * rt.directions[ok] - oe
    return ang, np.linalg.norm(v - np.sum(v * de, axis=1, keepdims=True) * de, axis=1), ok
