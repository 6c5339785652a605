"""How well the corners determine a camera where it will be used: the predicted held-out error of
a whole target (central models, and the non-central corner route's splines: below).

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

**Why that formula.** Linearised at the adjustment, a held-out view j of the whole target, its
intrinsics off by ``dk`` and its corners noisy by ``n``, refits its pose ``dp`` on its own
corners: ``e = Jk_j dk + Jp_j dp + n`` with ``dp`` the least-squares pose, i.e. ``e = Q_j (Jk_j dk
+ n)``, ``Q_j = I - Jp_j V_j^+ Jp_j^T`` the projector off the pose's 6 directions. ``dk`` and
the held-out noise are independent, so ``E|e|^2 = (2 N_j - 6) sigma^2 + trace(Sigma_k Jk_j^T Q_j
Jk_j)`` and ``Jk_j^T Q_j Jk_j = U_j - W_j V_j^+ W_j^T``: the Schur complement above. The noise term
is taken as ``2 sigma^2`` per corner (a whole target of N_T >> 3 corners a view).

**Non-central and axial winners** (:class:`~raycam.models.SplineNoncentral`,
:class:`~raycam.models.SplineAxial`). The same derivation holds for any pixel residual, and
the non-central corner route's is one: each corner's reprojection error through the spline's
own ``project``, started from its observed pixel, plus the route's prior rows
(:class:`~raycam.calib.corners_noncentral.PixelPrior`: smoothness in pixels, the frame's gauge
rows, the null-space ties). So:

- ``Sigma_k = sigma^2 S^+ S_d S^+`` is that route's covariance
  (:func:`~raycam.calib.ray_uncertainty.intrinsics_covariance`, ``S = S_d + L``, ``L`` the
  prior's information), for the route's own model (the prior it was adjusted with: the chosen
  weight, its ties); a bare spline is put in the route's default prior as
  ``intrinsics_covariance`` puts it
  (:func:`~raycam.calib.ray_uncertainty.corner_cost_model`);
- ``S_T`` is the data's information only: ``L`` taken out (a view's corners are not charged by
  the prior);
- the gauge needs no removal. An exact gauge of the line field
  (:meth:`~raycam.calib.corners_noncentral.PixelPrior.gauge_directions`, docs/noncentral_gauge.md:
  the frame's translation, axial along its axis; on a pixel grid also its rotation, axial about
  the axis, the directions' common scale and the points slid along them) is a change ``g`` of
  the controls that a change ``h_j`` of every pose undoes: ``Jk_j g = -Jp_j h_j``, so
  ``Q_j Jk_j g = 0`` and ``S_T g = 0``. Whatever part of ``Sigma_k`` lies along ``g`` (the prior's
  gauge rows hold the frame at the start's; any other choice differs by such ``g``) adds
  nothing to ``trace(Sigma_k S_T)``: the refitted pose absorbs the frame's motion, as it does a
  held-out view's; of a motion the poses absorb only in part (a rotation in base mode) the rest
  is counted, as a held-out view would see it. (The line uncertainty of
  :func:`~raycam.calib.ray_uncertainty.line_sigma` compares lines in the camera frame and
  removes the frame's motion explicitly: its ``align``.)
- the whole target is projected from the training poses by the spline's own ``project`` (from
  the supported line nearest each point); a point is kept where the line field is defined (its
  ``in_domain``: the training corners' support) and inside the image, and its Jacobian is taken
  from that pixel. A spline says nothing where it has no support, so neither does the
  prediction.

Measured (benchmarks/RESULTS.md, section w-ncdet): the simulated non-central fisheye (4-knot
axial / non-central spline devices, 0.2 px): 12 whole boards 1.03-1.07, no warning; 80 views of
6-12 corners 1.18-1.25, warned; against a seeded Monte Carlo at the training poses (40 patchy
views) sqrt(measured / predicted excess^2) 1.09 axial, 1.03 non-central. BabelCalib plane
(spline-noncentral) 1.007, cube (spline-axial) 1.023.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..models.camera import in_image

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

    @property
    def uncertain(self) -> bool:
        """The warning INTRINSICS_UNCERTAIN: :attr:`ratio` above :data:`MAX_PREDICTED_RATIO`."""
        return self.ratio > MAX_PREDICTED_RATIO

    def note(self, model: str = "") -> str:
        """The diagnosis' sentence of INTRINSICS_UNCERTAIN (``model``: the model it is about,
        named when it is not the chosen central one)."""
        about = f" ({model}: its own covariance)" if model else ""
        return (f"the corners leave the camera uncertain{about}: a whole target at the training poses is predicted "
                f"to reproject at {self.heldout_px:.3g} px RMS, {self.ratio:.2f}x the corner noise's "
                f"{math.sqrt(2) * self.sigma_px:.3g} px (the intrinsics' uncertainty adds {self.excess_px:.3g} px): "
                f"calibrate from more views, or views holding more of the target")


def predicted_heldout(camera, table, R: NDArray[np.float64], t: NDArray[np.float64], *,
                      smoothness: float | None = None) -> HeldoutPrediction | None:
    """The predicted held-out error of a whole target for an adjusted ``camera`` (module docstring).

    Args:
        camera: the adjusted model (``params``, ``project(points, return_jacobian=True)``): a
            central one, a non-central spline (wrapped in the corner route's prior as
            :func:`~raycam.calib.ray_uncertainty.intrinsics_covariance` wraps it), or the
            route's own :class:`~raycam.calib.corners_noncentral.PixelPrior` (its prior, gauge
            rows and null-space ties as adjusted).
        table: the :class:`~raycam.calib.corner_bundle.CornerTable` it was adjusted on (views
            without a finite pose in ``R, t`` are left out).
        R, t: (V,3,3), (V,3) the adjusted poses ``cam_from_target`` of the table's views.
        smoothness: a bare non-central spline's prior weight (as ``intrinsics_covariance``).

    Returns:
        The prediction, or None where it is not defined (no residual degree of freedom, fewer
        than 2 posed views, the target seen nowhere).
    """
    from .corner_bundle import CornerTable, intrinsics_information
    from .ray_uncertainty import _prior_information, corner_cost_model, intrinsics_covariance

    R, t = np.asarray(R, float), np.asarray(t, float)
    b = table.bounds
    posed = [j for j in range(table.n_views) if np.isfinite(R[j]).all() and np.isfinite(t[j]).all()
             and b[j + 1] > b[j]]
    if len(posed) < 2:
        return None
    train = table.subset(np.array(posed))
    camera = corner_cost_model(camera, train, R[posed], t[posed], smoothness)[0]
    observed = getattr(camera, "with_observed", None)  # a route's model: its projections start at the corners
    try:
        cov = intrinsics_covariance(camera if observed is None else observed(train.pixels),
                                    [train.pixels[train.view == i] for i in range(len(posed))],
                                    [train.points[train.view == i] for i in range(len(posed))], R[posed], t[posed])
    except ValueError:  # no residual degree of freedom
        return None
    target = np.unique(table.points, axis=0)
    target = target[:: max(1, math.ceil(len(target) / MAX_POINTS))]
    use = [posed[i] for i in np.unique(np.round(np.linspace(0, len(posed) - 1, min(len(posed), MAX_VIEWS)))
                                       .astype(int))]
    W, H = camera.width, camera.height
    free = camera if observed is None else observed(None)  # a whole target: no observed pixels
    pix, pts, Rs, ts = [], [], [], []
    for j in use:
        Xc = target @ R[j].T + t[j]
        q, ok = free.project(Xc)[:2]
        ok = ok & (Xc[:, 2] > 0) & np.all(np.isfinite(q), axis=1)
        ok &= in_image(q, W, H)
        if ok.sum() >= 4:  # a pose needs more corners than its 6 unknowns / 2 coordinates
            pix.append(q[ok])
            pts.append(target[ok])
            Rs.append(R[j])
            ts.append(t[j])
    if not pix:
        return None
    whole = CornerTable.from_views(pix, pts)
    S = intrinsics_information(camera if observed is None else observed(whole.pixels), whole, np.array(Rs),
                               np.array(ts))[0]
    S = S - _prior_information(camera, len(S))  # the data's information only: the prior is not an error of a view
    # trace(Sigma_k S_T) as the sum of an elementwise product: O(P^2), where the product's trace is O(P^3)
    excess2 = max(float(np.sum(cov.covariance * S.T)), 0.0) / len(whole.pixels)
    return HeldoutPrediction(cov.sigma_px, math.sqrt(excess2), len(whole.pixels))
