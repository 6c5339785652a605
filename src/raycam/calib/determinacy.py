"""How well the corners determine a central camera where it will be used: the predicted
held-out error of a whole target.

Cross-validation scores a model on views like the training ones. When every view holds a few
corners of a patch of the target (a partial detection, an occluded board), the held-out views
are patches too, and the score does not see that the camera between the patches rests on little
data: the simulated 30 views of 6-12 corners choose a model whose cross-validated error is at
the noise (0.245 px) while whole boards reproject at 0.45 px, 1.6x the noise.

The first-order prediction: with ``Sigma_k`` the intrinsics' covariance after the adjustment
(:func:`~raycam.calib.ray_uncertainty.intrinsics_covariance`), a held-out view whose pose is
refitted on its own corners gains, per corner, the mean squared error

    excess^2 = trace(Sigma_k S_T) / N_T,   S_T = sum_j (U_j - W_j V_j^+ W_j^T)

over a *whole* target ``T`` (the union of the target points of every view) seen from the
training poses (``U_j, W_j, V_j`` the data blocks of that view's pixel Jacobians, its pose
eliminated: the part of an intrinsics error the pose cannot absorb), so its RMS is predicted as
``sqrt(2 sigma^2 + excess^2)`` against the noise-only ``sqrt(2) sigma`` (Euclidean, sigma per
coordinate). On the shared real sets and whole simulated boards the ratio is 1.00-1.03; on the
patches above 1.31-1.45.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["HeldoutPrediction", "predicted_heldout", "MAX_PREDICTED_RATIO"]

#: warn (INTRINSICS_UNCERTAIN) above this predicted whole-target held-out RMS over the noise's:
#: well above the 1.00-1.03 of whole boards (real and simulated), below the patches' 1.31-1.45
MAX_PREDICTED_RATIO = 1.15
#: the whole target is projected from at most this many training poses, spread over the views
#: (the excess is a mean per corner: a spread subset estimates it)
MAX_VIEWS = 100
#: and with at most this many of its points (every k-th)
MAX_POINTS = 4096


@dataclass(frozen=True)
class HeldoutPrediction:
    """The predicted held-out error of a whole target (module docstring).

    Attributes:
        sigma_px: corner noise per coordinate, from the training residuals.
        excess_px: RMS (Euclidean, px) the intrinsics' uncertainty adds per corner of a whole
            target at the training poses, its pose refitted.
        n_points: target points projected (over all poses used).
    """

    sigma_px: float
    excess_px: float
    n_points: int

    @property
    def heldout_px(self) -> float:
        """Predicted held-out RMS (Euclidean, px) of a whole target."""
        return math.sqrt(2.0 * self.sigma_px ** 2 + self.excess_px ** 2)

    @property
    def ratio(self) -> float:
        """:attr:`heldout_px` over the noise's own ``sqrt(2) sigma``."""
        return self.heldout_px / (math.sqrt(2.0) * self.sigma_px) if self.sigma_px > 0 else 1.0  # exact data


def predicted_heldout(camera, table, R: NDArray[np.float64], t: NDArray[np.float64]) -> HeldoutPrediction | None:
    """The predicted held-out error of a whole target for an adjusted central ``camera``.

    Args:
        camera: the adjusted model (``params``, ``project(points, return_jacobian=True)``).
        table: the :class:`~raycam.calib.corner_bundle.CornerTable` it was adjusted on (views
            without a finite pose in ``R, t`` are left out).
        R, t: (V,3,3), (V,3) the adjusted poses ``cam_from_target`` of the table's views.

    Returns:
        The prediction, or None where it is not defined (no residual degree of freedom, fewer
        than 2 posed views, the target seen nowhere).
    """
    from .corner_bundle import CornerTable, intrinsics_information
    from .ray_uncertainty import _prior_information, intrinsics_covariance

    R, t = np.asarray(R, float), np.asarray(t, float)
    b = table.bounds
    posed = [j for j in range(table.n_views) if np.isfinite(R[j]).all() and np.isfinite(t[j]).all()
             and b[j + 1] > b[j]]
    if len(posed) < 2:
        return None
    try:
        cov = intrinsics_covariance(camera, [table.pixels[b[j]:b[j + 1]] for j in posed],
                                    [table.points[b[j]:b[j + 1]] for j in posed], R[posed], t[posed])
    except ValueError:  # no residual degree of freedom
        return None
    target = np.unique(table.points, axis=0)
    target = target[:: max(1, math.ceil(len(target) / MAX_POINTS))]
    use = [posed[i] for i in np.unique(np.round(np.linspace(0, len(posed) - 1, min(len(posed), MAX_VIEWS)))
                                       .astype(int))]
    W, H = camera.width, camera.height
    pix, pts, Rs, ts = [], [], [], []
    for j in use:
        Xc = target @ R[j].T + t[j]
        q, ok = camera.project(Xc)[:2]
        ok = ok & (Xc[:, 2] > 0) & np.all(np.isfinite(q), axis=1)
        ok &= (q[:, 0] >= -0.5) & (q[:, 0] <= W - 0.5) & (q[:, 1] >= -0.5) & (q[:, 1] <= H - 0.5)
        if ok.sum() >= 4:  # a pose needs more corners than its 6 unknowns / 2 coordinates
            pix.append(q[ok])
            pts.append(target[ok])
            Rs.append(R[j])
            ts.append(t[j])
    if not pix:
        return None
    whole = CornerTable.from_views(pix, pts)
    S = intrinsics_information(camera, whole, np.array(Rs), np.array(ts))[0]
    S = S - _prior_information(camera, len(S))  # the data's information only: the prior is not an error of a view
    excess2 = max(float(np.trace(cov.covariance @ S)), 0.0) / len(whole.pixels)
    return HeldoutPrediction(cov.sigma_px, math.sqrt(excess2), len(whole.pixels))
