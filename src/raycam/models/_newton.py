"""Vectorised damped Newton iteration for many independent 2-D equations F(z) = target."""

from __future__ import annotations

from typing import Callable

import numpy as np
from numpy.typing import NDArray

Fun = Callable[[NDArray, bool], tuple[NDArray, "NDArray | None"]]


def newton_2d(fun: Fun, target: NDArray, z0: NDArray, tol: NDArray, *, iters: int = 50,
              backtracks: int = 20, final_tol: NDArray | None = None) -> tuple[NDArray, NDArray]:
    """Solve ``fun(z) = target`` row by row by Newton steps with backtracking.

    Args:
        fun: ``fun(z (M,2), with_jacobian) -> (F (M,2), dF_dz (M,2,2) or None)``.
        target: (N,2) right-hand sides.
        z0: (N,2) starts.
        tol: (N,) a row has converged when ``|F - target| <= tol``.
        iters: Newton steps at most.
        backtracks: step halvings at most while the residual grows.
        final_tol: (N,) tolerance of the last check of rows still iterating when the steps
            run out or stall (default ``tol``).

    Returns:
        z: (N,2) the last iterate.
        converged: (N,) bool.
    """
    z = z0.copy()
    done = np.zeros(len(z), dtype=bool)
    active = np.arange(len(z))
    for _ in range(iters):
        if not active.size:
            break
        za = z[active]
        F, J = fun(za, True)
        res = F - target[active]
        err = np.linalg.norm(res, axis=1)
        fin = err <= tol[active]
        done[active[fin]] = True
        keep = ~fin
        active, za, J, res, err = active[keep], za[keep], J[keep], res[keep], err[keep]
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        good = np.abs(det) > 1e-300
        dets = np.where(good, det, 1.0)
        step = np.stack([J[:, 1, 1] * res[:, 0] - J[:, 0, 1] * res[:, 1],
                         J[:, 0, 0] * res[:, 1] - J[:, 1, 0] * res[:, 0]], axis=1) / dets[:, None]
        step[~good] = 0.0
        alpha = np.ones(len(za))
        zn = za
        for _ in range(backtracks):  # halve the step where the residual grows
            zn = za - alpha[:, None] * step
            grew = np.linalg.norm(fun(zn, False)[0] - target[active], axis=1) > err
            if not grew.any():
                break
            alpha[grew] *= 0.5
        z[active] = zn
        moved = good & (np.linalg.norm(alpha[:, None] * step, axis=1) > 0)
        active = active[moved]
    left = np.flatnonzero(~done)
    if left.size:  # rows that converged on the final step, or stalled at the tolerance
        tl = tol if final_tol is None else final_tol
        done[left] = np.linalg.norm(fun(z[left], False)[0] - target[left], axis=1) <= tl[left]
    return z, done
