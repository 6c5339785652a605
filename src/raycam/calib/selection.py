"""Central versus non-central: model selection by prediction and by a penalised criterion.

The non-central model always fits the calibration data at least as well as the central one
(it has 4 instead of 2 parameters per ray), but on a nearly central camera it can predict worse
(seed, Tables 3 and 4: overfitting). This module measures both:

* **Prediction (cross-validation over images).** Images are held out in folds (never image 0,
  which defines the reference frame). Both models are calibrated by bundle adjustment on the
  remaining images; then the pose of every held-out image is estimated from its observations
  with each model's rays (generalised pose without a starting value:
  :func:`raycam.pose.estimate_absolute_pose`, LO-RANSAC over gP3P, then
  :func:`raycam.pose.refine_absolute_pose` on its inliers), and the RMS ray-point distance of the held-out
  observations is the prediction error. Both models are scored on the same held-out observations (rays valid in both).
* **Penalised criteria** on a bundle adjustment over all images, on the same data for both
  models (rays with >= 3 observations): with RSS the sum of squared ray-point distances, N the
  number of scalar residuals (2 per observation: the distance is a 2-D perpendicular offset)
  and k the number of parameters,
      AIC = N log(RSS / N) + 2 k,     BIC = N log(RSS / N) + k log N,
  k = 4 r + 6 (n-1) (non-central) or 2 r + 3 + 6 (n-1) (central). Lower is better.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import as_float_array, check_options, check_options_type, check_positive
from ..geometry import Pose, Rays
from ..triangulate import triangulate_midpoint
from .bundle import RayPointOptions, RayPointResult, _check_observations, _check_rays_poses, refine_ray_point

__all__ = [
    "SelectionOptions",
    "ModelScore",
    "ModelSelectionResult",
    "select_camera_model",
    "select_camera_model_from",
    "format_model_selection",
    "ModelChoice",
    "choose_model",
]

_MODELS = ("central", "noncentral")


@dataclass(frozen=True)
class SelectionOptions:
    """Options of :func:`select_camera_model`.

    Attributes:
        n_folds: number of cross-validation folds over images 1..n-1 (clipped to n-1).
        bundle: options for the bundle adjustments (``model`` is set per model).
        pose_iterations: Levenberg-Marquardt iterations of the held-out pose refinement
            (:func:`raycam.pose.refine_absolute_pose` on the RANSAC inliers).
        max_angle_rad: RANSAC inlier threshold of the held-out pose estimation (the prediction
            error is scored on all held-out observations, inliers or not).
    """

    n_folds: int = 5
    bundle: RayPointOptions = field(default_factory=RayPointOptions)
    pose_iterations: int = 20
    max_angle_rad: float = 0.01

    def __post_init__(self) -> None:
        check_options(self)
        if not isinstance(self.n_folds, (int, np.integer)) or isinstance(self.n_folds, bool) or self.n_folds < 1:
            raise ValueError(f"SelectionOptions: n_folds must be a positive integer, got {self.n_folds!r}")
        if not isinstance(self.bundle, RayPointOptions):
            raise TypeError(f"SelectionOptions: bundle must be a RayPointOptions, got {type(self.bundle).__name__}")
        if not isinstance(self.pose_iterations, (int, np.integer)) or self.pose_iterations < 1:
            raise ValueError(f"SelectionOptions: pose_iterations must be a positive integer, got {self.pose_iterations!r}")
        check_positive("SelectionOptions", "max_angle_rad", self.max_angle_rad)


@dataclass(frozen=True)
class ModelScore:
    """One model's scores.

    Attributes:
        model: ``"central"`` or ``"noncentral"``.
        n_params: k of the full-data adjustment.
        n_residuals: N (2 per observation).
        rss: sum of squared ray-point distances of the full-data adjustment.
        rms: its RMS distance.
        aic, bic: the penalised criteria.
        holdout_rms: RMS ray-point distance of the held-out observations (prediction error).
        holdout_rms_per_image: (n,) per held-out image (NaN for image 0 and failed poses).
        full: the full-data :class:`~raycam.calib.bundle.RayPointResult`.
    """

    model: str
    n_params: int
    n_residuals: int
    rss: float
    rms: float
    aic: float
    bic: float
    holdout_rms: float
    holdout_rms_per_image: NDArray[np.float64]
    full: RayPointResult


@dataclass(frozen=True)
class ModelSelectionResult:
    """Both models side by side.

    Attributes:
        central, non_central: the two :class:`ModelScore`.
        by_prediction: the model with the lower held-out RMS.
        by_bic: the model with the lower BIC.
        by_aic: the model with the lower AIC.
        holdout_observations: number of held-out observations scored (same for both models).
        skipped_folds: folds that could not be trained (holding their images out left another
            image with fewer than 3 points of adjustable rays); their images are not scored.
    """

    central: ModelScore
    non_central: ModelScore
    by_prediction: str
    by_bic: str
    by_aic: str
    holdout_observations: int
    skipped_folds: tuple[int, ...] = ()


def _criteria(res: RayPointResult, n_poses: int) -> tuple[int, int, float, float, float]:
    r = int(np.count_nonzero(res.in_bundle))
    k = (2 * r + 3 if res.model == "central" else 4 * r) + 6 * (n_poses - 1)
    d = res.distances[res.in_bundle_observation]
    N = 2 * d.size
    rss = float(np.sum(d * d))
    ll = N * np.log(max(rss, 1e-300) / N)
    return k, N, rss, ll + 2 * k, ll + k * np.log(N)


def select_camera_model(
    rays: Rays,
    poses: Pose,
    ray_index: ArrayLike,
    pose_index: ArrayLike,
    object_points: ArrayLike,
    *,
    centre: ArrayLike | None = None,
    options: SelectionOptions | None = None,
) -> ModelSelectionResult:
    """Compare the central and the non-central model on the same calibration data.

    Args:
        rays: initial rays (R of them, reference frame), e.g. from a linear calibration.
        poses: initial ``ref_from_object`` poses, a batch of n >= 3 (image 0 is the gauge).
        ray_index, pose_index, object_points: (M,), (M,), (M,3) observations as for
            :func:`~raycam.calib.bundle.refine_ray_point`.
        centre: (3,) initial centre of the central model; default the point closest to all
            initial rays (mid-point of the rays).
        options: :class:`SelectionOptions`.

    Returns:
        :class:`ModelSelectionResult`. Only rays with >= 3 observations are used, so both models
        see the same data.

    Raises:
        TypeError, ValueError: as :func:`~raycam.calib.bundle.refine_ray_point`; fewer than 3
            images.
    """
    fn = "select_camera_model"
    opt = check_options_type(fn, options, SelectionOptions)
    _check_rays_poses(fn, rays, poses)
    n = len(poses)
    if n < 3:
        raise ValueError(f"{fn}: needs at least 3 images (one to hold out besides the reference), got {n}")
    obs = _check_observations(fn, len(rays), n, ray_index, pose_index, object_points)
    if centre is None:
        X, ok = triangulate_midpoint(rays.origins, rays.directions, track=np.zeros(len(rays), np.int64))
        if not ok[0]:
            raise ValueError(f"{fn}: the initial rays do not determine a centre; give centre")
        O = X[0]
    else:
        O = as_float_array(fn, "centre", centre, (3,))
    # the same data for both models: rays with >= 3 observations
    keep = (np.bincount(obs.ray_index, minlength=len(rays)) >= 3)[obs.ray_index]
    ri, pj, P = obs.ray_index[keep], obs.pose_index[keep], obs.points[keep]

    def fit(model, sel):
        """Adjust on the observations sel; the images they use keep their order (0 first)."""
        used = np.unique(pj[sel])
        renum = np.full(n, -1, dtype=np.int64)
        renum[used] = np.arange(used.size)
        bo = RayPointOptions(**{**opt.bundle.__dict__, "model": model})
        return refine_ray_point(rays, poses[used], ri[sel], renum[pj[sel]], P[sel],
                                centre=O if model == "central" else None, options=bo)

    full = {m: fit(m, np.ones(ri.size, bool)) for m in _MODELS}

    # cross-validation over images 1..n-1
    images = np.arange(1, n)
    n_folds = min(opt.n_folds, images.size)
    sq = {m: np.full(ri.size, np.nan) for m in _MODELS}
    skipped: list[int] = []
    for f in range(n_folds):
        held = images[f::n_folds]
        test = np.isin(pj, held)
        try:
            trained = {m: fit(m, ~test) for m in _MODELS}
        except ValueError:  # without these images another one is left with too few points
            skipped.append(f)
            continue
        for h in held:
            sel = np.flatnonzero(pj == h)
            both = trained["central"].valid[ri[sel]] & trained["noncentral"].valid[ri[sel]]
            sel = sel[both]
            for m in _MODELS:
                tr = trained[m]
                pose = _held_out_pose(tr.rays.origins[ri[sel]], tr.rays.directions[ri[sel]], P[sel], opt)
                if pose is None:
                    continue
                X = P[sel] @ pose.R.T + pose.t
                c = tr.rays.origins[ri[sel]]
                d = tr.rays.directions[ri[sel]]
                sq[m][sel] = np.sum(np.cross(X - c, d) ** 2, axis=1)
    scored = np.isfinite(sq["central"]) & np.isfinite(sq["noncentral"])
    scores = {}
    for m in _MODELS:
        k, N, rss, aic, bic = _criteria(full[m], n)
        per_image = np.full(n, np.nan)
        for h in images:
            s = scored & (pj == h)
            if np.any(s):
                per_image[h] = np.sqrt(np.mean(sq[m][s]))
        hold = float(np.sqrt(np.mean(sq[m][scored]))) if np.any(scored) else float("nan")
        scores[m] = ModelScore(model=m, n_params=k, n_residuals=N, rss=rss, rms=full[m].rms, aic=float(aic),
                               bic=float(bic), holdout_rms=hold, holdout_rms_per_image=per_image, full=full[m])
    c, nc = scores["central"], scores["noncentral"]
    return ModelSelectionResult(
        central=c, non_central=nc,
        by_prediction="central" if c.holdout_rms <= nc.holdout_rms else "noncentral",
        by_bic="central" if c.bic <= nc.bic else "noncentral",
        by_aic="central" if c.aic <= nc.aic else "noncentral",
        holdout_observations=int(np.count_nonzero(scored)),
        skipped_folds=tuple(skipped),
    )


def _held_out_pose(o, d, P, opt: SelectionOptions) -> Pose | None:
    """``ref_from_object`` of a held-out image from the trained rays, without a start."""
    from ..pose import AbsolutePoseOptions, estimate_absolute_pose, refine_absolute_pose

    if P.shape[0] < 3:
        return None
    res = estimate_absolute_pose(o, d, P, AbsolutePoseOptions(max_angle_rad=opt.max_angle_rad))
    if not res.success:
        return None
    inl = res.inliers
    return refine_absolute_pose(o[inl], d[inl], P[inl], res.cam_from_world, max_iterations=opt.pose_iterations)


def select_camera_model_from(calibration, corr, *, options: SelectionOptions | None = None) -> ModelSelectionResult:
    """:func:`select_camera_model` started from a :func:`raycam.calib.calibrate` result.

    The data are the posed images of ``calibration`` in its ``order`` (the reference image
    first: it is the gauge and is never held out) and their observations of the calibrated
    pixels; the start is the calibration's rays, poses and centre (if central). Images that
    see fewer than 3 points of rays observed >= 3 times cannot be adjusted and are left out.
    Either model's calibration is a valid start: both models are re-adjusted from it.

    Args:
        calibration: a successful :class:`raycam.calib.Calibration`.
        corr: the :class:`raycam.capture.Correspondences` it was computed from.
        options: :class:`SelectionOptions`.

    Returns:
        :class:`ModelSelectionResult`; its per-image arrays are indexed by position in
        ``[j for j in calibration.order if j was kept]``.

    Raises:
        TypeError: wrong argument types. ValueError: an unsuccessful calibration, a
            ``corr`` of another size, or fewer than 3 usable images.
    """
    from ..capture import Correspondences
    from .pipeline import Calibration

    fn = "select_camera_model_from"
    if not isinstance(calibration, Calibration):
        raise TypeError(f"{fn}: calibration must be a raycam.calib.Calibration, got {type(calibration).__name__}")
    if not isinstance(corr, Correspondences):
        raise TypeError(f"{fn}: corr must be a Correspondences, got {type(corr).__name__}")
    if not calibration.success:
        raise ValueError(f"{fn}: calibration must be successful, got status {calibration.status}")
    if corr.n_images != len(calibration.posed) or corr.n_pixels != len(calibration.valid):
        raise ValueError(f"{fn}: corr must be the calibration's data ({len(calibration.posed)} images, "
                         f"{len(calibration.valid)} pixels), got {corr.n_images} images, {corr.n_pixels} pixels")
    P, V = corr.dense(list(calibration.order))
    V = V & calibration.valid[None]
    use = np.ones(len(calibration.order), bool)
    while True:  # drop the images the adjustment cannot pose (the reference stays)
        strong = (V & use[:, None]).sum(axis=0) >= 3
        weak = use & ((V & strong[None]).sum(axis=1) < 3)
        weak[0] = False
        if not weak.any():
            break
        use &= ~weak
    images = np.asarray(calibration.order)[use]
    P, V = P[use], V[use]
    pix = np.flatnonzero(V.any(axis=0))
    pj, k = np.nonzero(V[:, pix])
    rays = Rays(calibration.rays.origins[pix], calibration.rays.directions[pix])
    poses = calibration.ref_from_object[images]
    centre = calibration.centre if calibration.model == "central" else None
    return select_camera_model(rays, Pose(poses.R, poses.t, check=False), k, pj, P[pj, pix[k]], centre=centre,
                               options=options)


def format_model_selection(result: ModelSelectionResult, *, scene_size: float | None = None) -> str:
    """The two models side by side; RMS values also in percent of ``scene_size`` when given."""
    check_positive("format_model_selection", "scene_size", scene_size) if scene_size is not None else None

    def fmt(x):
        return f"{x:.4g}" + (f" ({100 * x / scene_size:.3f}%)" if scene_size else "")

    rows = [("parameters", lambda s: f"{s.n_params}"), ("RMS fit", lambda s: fmt(s.rms)),
            ("RMS held-out", lambda s: fmt(s.holdout_rms)), ("AIC", lambda s: f"{s.aic:.1f}"),
            ("BIC", lambda s: f"{s.bic:.1f}")]
    out = [f"{'':<14}{'central':>24}{'noncentral':>24}"]
    for name, f in rows:
        out.append(f"{name:<14}{f(result.central):>24}{f(result.non_central):>24}")
    out.append(f"selected: by prediction {result.by_prediction}, by BIC {result.by_bic}, by AIC {result.by_aic} "
               f"({result.holdout_observations} held-out observations)")
    return "\n".join(out)


#: ``calibrate(model="auto")``'s parsimony rule: the non-central model (twice the parameters per
#: ray) is chosen only when its held-out RMS is at most this fraction of the central model's,
#: and the improvement exceeds one standard error (see :func:`choose_model`)
NONCENTRAL_MAX_HOLDOUT_RATIO = 0.9


@dataclass(frozen=True, eq=False)
class ModelChoice:
    """Which model ``raycam.calibrate(model="auto")`` chose, and why.

    Attributes:
        chosen: ``"central"`` or ``"noncentral"``.
        reason: a sentence: the held-out scores and the rule that decided.
        holdout_rms: ``{"central": ..., "noncentral": ...}``, RMS ray-point distance of the
            held-out observations (object units; NaN where not measured).
        improvement_sigma: the non-central model's held-out improvement in units of its
            standard error (paired over the held-out images); NaN where not measured.
        selection: the full comparison (:class:`ModelSelectionResult`: AIC, BIC, per-image
            errors), None where it could not be made (a model failed, too few images).
        candidates: ``{"central": Calibration, "noncentral": Calibration}``, both models as
            calibrated.
    """

    chosen: str
    reason: str
    holdout_rms: dict
    improvement_sigma: float
    selection: ModelSelectionResult | None
    candidates: dict

    def to_dict(self) -> dict:
        """The report entry (JSON-ready: numbers, strings, lists)."""
        out = {"chosen": self.chosen, "reason": self.reason, "improvement_sigma": self.improvement_sigma,
               "rule": f"noncentral only if its held-out RMS <= {NONCENTRAL_MAX_HOLDOUT_RATIO} x central's and "
                       f"its improvement exceeds one standard error (paired over held-out images)",
               "success": self.selection is not None}
        for m, cal in self.candidates.items():
            out[m] = {"success": cal.success, "status": cal.status, "holdout_rms": self.holdout_rms[m]}
        res = self.selection
        if res is not None:
            out.update(by_prediction=res.by_prediction, by_bic=res.by_bic, by_aic=res.by_aic,
                       holdout_observations=res.holdout_observations, skipped_folds=list(res.skipped_folds))
            for sc in (res.central, res.non_central):
                out[sc.model].update(n_params=sc.n_params, n_residuals=sc.n_residuals, rss=sc.rss, rms=sc.rms,
                                     aic=sc.aic, bic=sc.bic)
        return out


def _improvement_sigma(res: ModelSelectionResult) -> float:
    """Mean over held-out images of (central MSE - non-central MSE), in units of its standard
    error; +inf for a consistent improvement without spread, NaN with fewer than 2 images."""
    c, nc = res.central.holdout_rms_per_image ** 2, res.non_central.holdout_rms_per_image ** 2
    diff = (c - nc)[np.isfinite(c) & np.isfinite(nc)]
    if diff.size < 2:
        return float("nan")
    se = float(np.std(diff, ddof=1) / np.sqrt(diff.size))
    mean = float(np.mean(diff))
    return mean / se if se > 0 else (float("inf") if mean > 0 else 0.0)


def choose_model(central, noncentral, corr, *, options: SelectionOptions | None = None) -> ModelChoice:
    """The model of ``raycam.calibrate(model="auto")`` from both calibrations of ``corr``.

    Both are compared by :func:`select_camera_model_from` (cross-validated held-out error, both
    models re-adjusted from the non-central calibration, or the central one if that failed).
    Parsimony: the central model is kept unless the non-central one predicts clearly better:
    its held-out RMS at most :data:`NONCENTRAL_MAX_HOLDOUT_RATIO` times the central one's AND
    its mean per-image improvement of the held-out squared error above one standard error (the
    one-standard-error rule of cross-validation). The non-central model always fits better, has
    twice the parameters per ray, and was measured worse than central on every real set tried
    (issue 10), so a tie or a gain within the noise of the estimate goes to central. Where a
    model failed the other is chosen; where the comparison cannot be made (too few usable
    images) the central model is kept if it calibrated.

    Args:
        central, noncentral: :class:`raycam.calib.Calibration` of ``corr`` with each model.
        corr: the :class:`raycam.capture.Correspondences` both were computed from.
        options: :class:`SelectionOptions` of the comparison.

    Returns:
        :class:`ModelChoice`.
    """
    cands = {"central": central, "noncentral": noncentral}
    nan = float("nan")
    ok = [m for m, c in cands.items() if c.success]
    if not ok:
        why = f"neither model calibrated (central: {central.status}, noncentral: {noncentral.status})"
        return ModelChoice("central", why, {"central": nan, "noncentral": nan}, nan, None, cands)
    try:  # the scores, also where one model failed (its re-adjustment from the other's start may work)
        res = select_camera_model_from(cands[ok[-1]], corr, options=options)
    except ValueError as exc:
        res, missing = None, f"the held-out comparison is not available ({exc})"
    hold = {"central": nan, "noncentral": nan} if res is None else \
        {"central": res.central.holdout_rms, "noncentral": res.non_central.holdout_rms}
    z = nan if res is None else _improvement_sigma(res)
    if len(ok) == 1:
        return ModelChoice(ok[0], f"{ok[0]}: the other model failed ({cands[_other(ok[0])].status})", hold, z,
                           res, cands)
    hc, hn = hold["central"], hold["noncentral"]
    if res is None or not (np.isfinite(hc) and np.isfinite(hn)):
        why = missing if res is None else "no held-out observation could be scored"
        return ModelChoice("central", f"central by parsimony: {why}", hold, z, res, cands)
    ratio = hn / hc if hc > 0 else (1.0 if hn == 0 else np.inf)
    clear = ratio <= NONCENTRAL_MAX_HOLDOUT_RATIO and z > 1.0
    scores = (f"held-out RMS noncentral {hn:.4g} vs central {hc:.4g} (ratio {ratio:.3g}, improvement "
              f"{z:.3g} standard errors, {res.holdout_observations} observations)")
    if clear:
        why = f"noncentral: it predicts clearly better ({scores})"
    elif ratio >= 1.0:
        why = f"central: it predicts better ({scores})"
    else:
        why = (f"central by parsimony: noncentral does not predict clearly better ({scores}; it needs a ratio "
               f"<= {NONCENTRAL_MAX_HOLDOUT_RATIO} and > 1 standard error)")
    return ModelChoice("noncentral" if clear else "central", why, hold, z, res, cands)


def _other(model: str) -> str:
    return "noncentral" if model == "central" else "central"


# ------------------------------------------------------------------------------ corner route screens
#
# ``calibrate_corners(model="auto")`` compares the central models with the non-central splines
# and the per-pixel model. The per-pixel model is screened here by its coverage (it cannot project
# a held-out corner that fewer than two training views see). The non-central splines start in
# base mode on the central spline, whose support covers every corner, so a support screen has
# nothing to say about them; they are screened by one fold instead
# (:func:`raycam.calib.corners_noncentral.first_fold_errors`, in ``calib.corners``).


def views_covering(pixels: NDArray[np.float64], view: NDArray[np.int64], n_views: int) -> NDArray[np.bool_]:
    """(V, M) whether corner m lies inside the convex hull of view j's corners (the region in
    which view j can give a pixel a target point); a view with fewer than 3 corners, or all on
    a line, covers nothing.

    Inside means on the inner side of every facet line of the hull (to 1e-12 of the corners'
    extent): the same test as ``Delaunay(q).find_simplex(p) >= 0``, which was measured at
    3 ms per query point with SciPy 1.17 (10 s for 3000 points, the screen's whole time)."""
    from scipy.spatial import ConvexHull, QhullError

    out = np.zeros((n_views, len(pixels)), bool)
    for j in range(n_views):
        q = pixels[view == j]
        if len(q) < 3:
            continue
        try:
            eq = ConvexHull(q).equations  # (F,3): unit outward normal n, offset c; inside n.p + c <= 0
        except QhullError:  # collinear corners
            continue
        tol = 1e-12 * max(float(np.ptp(q, axis=0).max()), 1.0)
        out[j] = np.all(pixels @ eq[:, :2].T + eq[:, 2] <= tol, axis=1)
    return out


def heldout_uncovered(pixels: NDArray[np.float64], view: NDArray[np.int64], fold_of: NDArray[np.int64],
                      min_views: int = 2) -> NDArray[np.bool_]:
    """(M,) the held-out corners that fewer than ``min_views`` training views of their fold see
    the target at: a per-pixel central ray needs the target at its pixel in at least two posed
    views, so the per-pixel model calibrated on that fold cannot project them."""
    cover = views_covering(pixels, view, len(fold_of))
    train = fold_of[:, None] != fold_of[view][None, :]  # (V, M): view j trains corner m's fold
    return np.count_nonzero(cover & train, axis=0) < min_views
