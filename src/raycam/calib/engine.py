"""The calibration engine (seed section 3.2, note section 5): one :class:`~raycam.calib.starts.Start`
in, one :class:`~raycam.calib.calibration.Calibration` out, with no recursion.

From a linear start (``Start.extend``):

1. a ray-point bundle adjustment of the initial image set;
2. alternate, until no image is left: (a) the pose of the image with the most already
   calibrated pixels, by LO-RANSAC over the generalized 3-point pose
   (:func:`raycam.pose.estimate_absolute_pose`; a pose with too few inliers, or optionally a
   large RMS, is rejected and the image tried again after the next added image); (b) rays for
   the pixels that are now seen in enough posed images (non-central: a line fit to >= 2
   points, oriented as a half-ray from the camera; central: a line through the optical centre
   from >= 1 point), re-fitting the rays that gained observations; (c) a bundle adjustment
   over everything posed so far (without it the note measured a 15 degree drift on a 9-image
   non-central chain).

Every start then ends the same way (:func:`_finish`): a final bundle adjustment (optionally
robust), images whose pose the rays do not determine dropped (and the adjustment repeated),
the seed's Table 3 statistics, warnings. A start derived from a central calibration or a rig
(no extension: its images are posed) keeps the start's rays where a free line is not
determined, and is checked against the central start it came from.

All geometry is expressed in the frame of the start's reference image (the gauge).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..geometry import Pose, Rays
from ._common import LinearCalibration
from .bundle import RayPointOptions, RayPointResult, anchor_origins, pose_uncertainty, refine_ray_point
from .calibration import Calibration, CalibrationOptions, failed_calibration, log
from .checks import refinement_kept
from .ray_sums import RaySums
from .report import bundle_statistics
from .starts import Start

__all__ = ["run", "centre_plane_distances"]

#: observations a pixel needs before it gets a ray, per model (note section 5.3)
MIN_RAY_OBSERVATIONS = {"central": 1, "noncentral": 2}
#: an image takes part in a bundle adjustment only if it sees this many points of rays that
#: are determined by the other images too
MIN_BUNDLE_POINTS = 6
#: a posed image is dropped when the final adjustment leaves its pose far more uncertain than
#: the others': first-order standard deviation (rotation or translation) above this many times
#: the median over the images, and above an absolute floor (rad; fraction of the scene size).
#: Measured at 0.2 px on the nearly central devices: the non-central model fits images whose
#: pixels are seen by only one other image exactly at almost any pose; those had rotation sigma
#: 26-400x the median (5.7-101 deg; their errors 11-139 deg), all other images at most 9.5x
POSE_SIGMA_OUTLIER = 15.0
#: warn ``LOW_OVERLAP`` when fewer calibrated pixels than this share are seen in >= 3 posed
#: images: measured (docs/reproduction.md, "The non-central model needs overlap") with 7-11 %
#: in sessions whose non-central calibrations ended 16-122 deg off (one central one too, the
#: spherical mirror's), against 40-56 % in sessions that calibrated well
MIN_SEEN3_SHARE = 0.2
#: a central calibration of planar grids fails (``CENTRE_ON_BOARD_PLANE``) when the optical
#: centre lies within this fraction of the scene size of the grid planes of at least half the
#: posed images: the collapse of issue 10 (a ray-point bundle adjustment can lower its cost by
#: moving the centre onto the common plane of the boards, where every ray meets its points)
MIN_CENTRE_PLANE_DISTANCE = 0.02
MIN_OUTLIER_SIGMA_RAD = np.deg2rad(1.0)
MIN_OUTLIER_SIGMA_SCENE = 0.01
#: non-central refinement of a central start: a ray seen in only 2 images keeps its free line
#: only within this angle of the central model's ray (a 2-point line fits any pose error exactly)
MAX_TWO_POINT_DEVIATION_RAD = 0.05
#: a non-central refinement of a central start is flagged when the central model's RMS is
#: this many times the final RMS and above this percentage of the scene size (a central start
#: that is merely imperfect, e.g. on noise-free data of a slightly non-central camera, is fine)
CENTRAL_START_MAX_RMS_RATIO = 5.0
CENTRAL_START_MAX_RMS_PERCENT = 0.5


def run(start: Start, P: NDArray[np.float64], V: NDArray[np.bool_], opts: CalibrationOptions) -> Calibration:
    """The calibration from ``start`` on the dense observations ``P`` (n_images, n_pixels, 3),
    ``V`` (n_images, n_pixels) (:meth:`raycam.capture.Correspondences.dense`): a failed start
    gives a failed calibration with its status; otherwise the incremental posing (linear starts),
    the final adjustment and its checks (:func:`_finish`)."""
    n_img, n_pix = V.shape
    if not start.ok:
        return failed_calibration(start.model, n_img, n_pix, start.status, start.diagnosis)
    st = _State(start.model, P, V if start.pixels is None else V & start.pixels[None], opts)
    st.R, st.t = start.ref_from_object.R.copy(), start.ref_from_object.t.copy()
    st.posed = start.posed.copy()
    st.order = list(start.order)
    st.centre = None if start.centre is None else start.centre.copy()
    st.history = list(start.history)
    st.rejected = set(start.rejected)
    st.fallback = start.fallback
    if start.extend:
        ba = st.adjust(opts.bundle_iterations)[0]
        log(opts, f"bundle adjustment of the initial set: RMS {ba.rms:.4g}, {ba.status}")
        st.extend()
    result = _finish(st, start.linear, start.diagnosis)
    if start.central is not None:
        result = _checked_refinement(start.central, result)
    if start.rig is not None:
        result = replace(result, rig=start.rig)
    return result


def _anchor_lines(o, d, ok, sum_x, count):
    """Free lines as rays that start near the device and point at the scene.

    A fitted line's direction has an arbitrary sign and its origin is any point of it (the
    bundle adjustment and :func:`fit_lines` only fix the line). Each origin is moved to the
    line's point closest to the point nearest all lines (the device's approximate centre), and
    each direction is flipped so that the line's observed points lie ahead (positive lambda),
    as a ray consumer (e.g. the pose solver, which rejects points behind a ray) expects.
    ``sum_x`` (N,3) and ``count`` (N,) are the sum and number of each pixel's points: the sum of
    their lambdas is ``sum_x . d - count (o . d)``.
    """
    if ok.sum() < 2:
        return o, d
    o, d = o.copy(), d.copy()
    o[ok] = anchor_origins(o[ok], d[ok])
    dz = np.nan_to_num(d)
    lam = np.einsum("na,na->n", sum_x, dz) - count * np.einsum("na,na->n", np.nan_to_num(o), dz)
    flip = ok & (lam < 0)
    d[flip] *= -1.0
    return o, d


class _State:
    """The mutable state of one engine run: poses of the posed images, centre, order, history."""

    def __init__(self, model: str, P: NDArray[np.float64], V: NDArray[np.bool_], opts: CalibrationOptions):
        self.model, self.P, self.V, self.opts = model, P, V, opts
        n_img = V.shape[0]
        self.R = np.full((n_img, 3, 3), np.nan)
        self.t = np.full((n_img, 3), np.nan)
        self.posed = np.zeros(n_img, bool)
        self.order: list[int] = []
        self.centre: NDArray[np.float64] | None = None
        self.history: list[dict] = []
        self.rejected: set[int] = set()
        #: images dropped at the end: (rotation sigma rad, translation sigma) of their pose
        self.dropped: dict[int, tuple[float, float]] = {}
        # non-central refinement of a central start: pixels whose free line is not determined
        # (one observation, or points too close together) keep the central model's ray
        self.fallback: tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.bool_]] | None = None
        self._sums: RaySums | None = None
        fin = P[V]
        self.min_extent = opts.min_ray_extent * float(np.linalg.norm(np.ptp(fin, axis=0))) if fin.size else 0.0

    def sums(self) -> RaySums:
        """The moment sums of the posed images' points at the current poses: kept while the
        poses (and centre) of the images already summed are unchanged, so that an added image
        costs O(its observations) and refits only the rays it sees; rebuilt otherwise."""
        s = self._sums
        if s is None or not s.holds(self.order, self.R, self.t, self.centre):
            s = self._sums = RaySums(self.model, self.P, self.V, self.centre, self.min_extent,
                                     MIN_RAY_OBSERVATIONS["noncentral"], threads=self.opts.threads)
        summed = set(s.images)
        for j in self.order:
            if j not in summed:
                s.add(j, self.R[j], self.t[j])
        return s

    def rays(self):
        """Every pixel's ray fitted to its points in the posed images (from the running moment sums,
        :class:`raycam.calib.ray_sums.RaySums`)."""
        s = self.sums()
        o, d, ok = s.fit()
        if self.model != "central":
            o, d = _anchor_lines(o, d, ok, s.sum_points(), s.n)
        if self.fallback is not None:
            fo, fd, fok = self.fallback
            cos = np.abs(np.einsum("na,na->n", np.nan_to_num(d), np.nan_to_num(fd)))
            two = (s.n == 2) & ~(cos >= np.cos(MAX_TWO_POINT_DEVIATION_RAD))
            weak = (~ok | two) & fok
            o[weak], d[weak], ok[weak] = fo[weak], fd[weak], True
        return o, d, ok

    def adjust(self, iterations: int, loss: str = "squared") -> tuple[RayPointResult, NDArray, NDArray, NDArray]:
        """Bundle adjustment over the posed images; returns it with the rays' pixel ids and the
        observations (image position in ``order``, pixel id).

        An image (other than the reference) that sees fewer than ``MIN_BUNDLE_POINTS`` points of
        rays that are determined without it cannot have its pose refined: it is held out of the
        adjustment (its pose stays; its observations still fit rays afterwards).
        """
        o, d, ok = self.rays()
        Vp = self.V[self.order]
        need = 3 if self.model == "noncentral" else 2
        use_img = np.ones(len(self.order), bool)
        while True:
            Vu = Vp & use_img[:, None]
            strong = Vu.sum(axis=0) >= need
            per_img = (Vu & strong[None]).sum(axis=1)
            drop = use_img & (per_img < MIN_BUNDLE_POINTS)
            drop[0] = False
            if not drop.any():
                break
            use_img &= ~drop
        Vu = Vp & use_img[:, None] & ok[None]
        obs_img, obs_pix = np.nonzero(Vu)
        rays_idx = np.flatnonzero(Vu.any(axis=0))
        renum = np.full(self.V.shape[1], -1)
        renum[rays_idx] = np.arange(rays_idx.size)
        rays = Rays.__new__(Rays)
        rays.origins, rays.directions = o[rays_idx], d[rays_idx]
        ba_opts = RayPointOptions(model=self.model, loss=loss, loss_scale=self.opts.loss_scale,
                                  max_iterations=iterations, threads=self.opts.threads)
        order = np.array(self.order)
        kept = np.flatnonzero(use_img)  # positions in order; kept[0] == 0 (the reference)
        remap = np.full(len(order), -1)
        remap[kept] = np.arange(kept.size)
        res = refine_ray_point(rays, Pose(self.R[order[kept]], self.t[order[kept]], check=False), renum[obs_pix],
                               remap[obs_img], self.P[order[obs_img], obs_pix],
                               centre=self.centre if self.model == "central" else None, options=ba_opts)
        self.R[order[kept]], self.t[order[kept]] = res.poses.R, res.poses.t
        if self.model == "central":
            self.centre = res.centre.copy()
        return res, rays_idx, remap[obs_img], obs_pix, order[kept]

    def extend(self) -> None:
        """Alternate pose estimation and ray fitting until no image can be added."""
        from ..pose import AbsolutePoseOptions, estimate_absolute_pose

        opts = self.opts
        fitted = None  # the rays of the current state (a rejection does not change it)
        while True:
            remaining = [j for j in range(len(self.posed)) if not self.posed[j] and j not in self.rejected]
            if not remaining:
                return
            o, d, ok = self.rays() if fitted is None else fitted
            fitted = (o, d, ok)
            counts = np.array([np.count_nonzero(self.V[j] & ok) for j in remaining])
            best = int(np.argmax(counts))
            j = remaining[best]
            if counts[best] < opts.min_pose_pixels:
                log(opts, f"stop: the best remaining image {j} has {counts[best]} calibrated pixels "
                           f"(< {opts.min_pose_pixels})")
                return
            sel = self.V[j] & ok
            pose = estimate_absolute_pose(o[sel], d[sel], self.P[j, sel],
                                          AbsolutePoseOptions(max_angle_rad=opts.max_pose_angle_rad, seed=j))
            pose_rms = float("nan")
            if pose.success:  # RMS ray-point distance of the inliers (object units)
                inl = np.flatnonzero(sel)[pose.inliers]
                X = self.P[j, inl] @ pose.cam_from_world.R.T + pose.cam_from_world.t
                pose_rms = float(np.sqrt(np.mean(np.sum(np.cross(X - o[inl], d[inl]) ** 2, axis=1))))
            if (not pose.success or pose.n_inliers < max(opts.min_pose_pixels, opts.min_pose_inlier_ratio * sel.sum())
                    or (opts.max_pose_rms is not None and not pose_rms <= opts.max_pose_rms)):
                self.rejected.add(j)
                self.history.append(dict(step="rejected", image=j, calibrated_pixels=int(sel.sum()),
                                         inliers=int(pose.n_inliers), pose_rms=pose_rms))
                log(opts, f"image {j}: pose rejected ({pose.n_inliers} inliers of {int(sel.sum())}, "
                           f"RMS {pose_rms:.4g}); tried again after the next added image")
                continue
            self.rejected.clear()  # more rays once this image is in: rejected images get another chance
            self.R[j], self.t[j] = pose.cam_from_world.R, pose.cam_from_world.t
            self.posed[j] = True
            self.order.append(j)
            rms = float("nan")
            if opts.bundle_each_image:
                rms = self.adjust(opts.bundle_iterations)[0].rms
            fitted = self.rays()
            n_ok = int(fitted[2].sum())
            self.history.append(dict(step="added", image=j, calibrated_pixels=int(sel.sum()),
                                     inliers=int(pose.n_inliers), pose_rms=pose_rms, rays=n_ok, rms=rms,
                                     rotation=self.R[j].copy(), translation=self.t[j].copy()))
            log(opts, f"image {j}: posed from {int(sel.sum())} calibrated pixels ({pose.n_inliers} inliers, "
                       f"RMS {pose_rms:.4g}); {n_ok} rays; RMS {rms:.4g}")


def centre_plane_distances(centre: NDArray[np.float64], R: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance of a point (the optical centre, reference frame) from the z = 0 grid plane of each
    posed image: |n_j . (c - t_j)| with n_j = R_j e_z, for poses ``ref_from_object`` (R (n,3,3), t (n,3))."""
    return np.abs(np.einsum("ja,ja->j", R[:, :, 2], np.asarray(centre, float)[None] - t))


def _final_adjustment(st: _State):
    """The final bundle adjustment (robust if asked), repeated after dropping the images whose
    pose the rays do not determine (infinite first-order sigma, or far above the median:
    :data:`POSE_SIGMA_OUTLIER`) until none is left to drop.

    Returns:
        (adjustment, every ray (Rays), valid, statistics, uncertainty, the adjusted images)
    """
    opts = st.opts
    while True:
        ba, rays_idx, obs_img, obs_pix, ba_images = st.adjust(4 * opts.bundle_iterations, loss=opts.loss)
        o, d, ok = st.rays()  # every ray, fitted with the final poses
        # the adjusted rays as the adjustment left them
        adj = rays_idx[ba.in_bundle]
        o[adj], d[adj] = ba.rays.origins[ba.in_bundle], ba.rays.directions[ba.in_bundle]
        if st.model == "noncentral":
            s = st.sums()
            o, d = _anchor_lines(o, d, ok, s.sum_points(), s.n)
        out = Rays.__new__(Rays)
        out.origins, out.directions = o, d
        X = st.P[ba_images[obs_img], obs_pix]
        stats = bundle_statistics(ba, X, obs_img)
        unc = pose_uncertainty(ba, np.searchsorted(rays_idx, obs_pix), obs_img, X, threads=opts.threads)
        # an undetermined pose (infinite sigma) always goes; otherwise one far more uncertain than
        # the median of the determined ones
        weak = np.isinf(unc.rotation_sigma_rad) | np.isinf(unc.translation_sigma)
        fin = ~weak[1:]
        if fin.sum() > 1:
            med_r, med_t = np.median(unc.rotation_sigma_rad[1:][fin]), np.median(unc.translation_sigma[1:][fin])
            weak[1:] |= (((unc.rotation_sigma_rad[1:] > POSE_SIGMA_OUTLIER * med_r)
                          & (unc.rotation_sigma_rad[1:] > MIN_OUTLIER_SIGMA_RAD))
                         | ((unc.translation_sigma[1:] > POSE_SIGMA_OUTLIER * med_t)
                            & (unc.translation_sigma[1:] > MIN_OUTLIER_SIGMA_SCENE * stats.scene_size)))
        weak[0] = False  # the reference is the gauge
        if not weak.any():
            return ba, out, ok, stats, unc, ba_images
        # the rays do not determine these poses (their pixels are seen too few times): drop
        # the images rather than return poses that may be arbitrarily wrong, and adjust again
        for k in np.flatnonzero(weak):
            j = int(ba_images[k])
            st.dropped[j] = (float(unc.rotation_sigma_rad[k]), float(unc.translation_sigma[k]))
            st.posed[j] = False
            st.R[j], st.t[j] = np.nan, np.nan
            st.order.remove(j)
            st.history.append(dict(step="dropped", image=j, rotation_sigma_deg=float(np.degrees(unc.rotation_sigma_rad[k])),
                                   translation_sigma=float(unc.translation_sigma[k])))
            log(opts, f"image {j}: dropped, its pose is not determined by the rays (rotation sigma "
                      f"{np.degrees(unc.rotation_sigma_rad[k]):.3g} deg)")


def _finish(st: _State, lin: LinearCalibration | None, diagnosis: str) -> Calibration:
    """The final adjustment (:func:`_final_adjustment`), then the calibration with its warnings
    (``IMAGES_DROPPED``, ``LOW_OVERLAP``) and the collapse test (``CENTRE_ON_BOARD_PLANE``)."""
    opts = st.opts
    ba, out, ok, stats, unc, ba_images = _final_adjustment(st)
    sigma_rot = np.full(len(st.posed), np.nan)
    sigma_t = np.full(len(st.posed), np.nan)
    sigma_rot[ba_images], sigma_t[ba_images] = np.degrees(unc.rotation_sigma_rad), unc.translation_sigma
    held = sorted(set(st.order) - set(ba_images.tolist()))
    if held:
        diagnosis += f"; image(s) {held} held out of the bundle adjustment (too few shared rays)"
    log(opts, f"final {st.model} bundle adjustment: RMS {ba.rms:.4g} ({stats.rms_percent:.3f} % of the "
              f"scene), {ba.status}")
    if st.rejected:
        diagnosis += f"; image(s) {sorted(st.rejected)} rejected (pose not found)"
    warnings: tuple[str, ...] = ()
    collapsed = None
    if st.model == "central" and st.centre is not None and np.all(st.P[st.V][:, 2] == 0):
        d = centre_plane_distances(st.centre, st.R[st.order], st.t[st.order])
        if np.mean(d < MIN_CENTRE_PLANE_DISTANCE * stats.scene_size) >= 0.5:
            collapsed = (f"the optical centre lies on the grid planes of {int(np.sum(d < MIN_CENTRE_PLANE_DISTANCE * stats.scene_size))} "
                         f"of {len(d)} posed images (median distance {np.median(d):.3g}, scene size "
                         f"{stats.scene_size:.3g}): the bundle adjustment collapsed onto a degenerate minimum "
                         f"(rays in the boards' plane meet their points), not a calibration")
    if st.dropped:
        warnings = ("IMAGES_DROPPED",)
        diagnosis += "; image(s) {} dropped: their poses are not determined by the rays (rotation sigma {} deg)".format(
            sorted(st.dropped), ", ".join(f"{np.degrees(st.dropped[j][0]):.3g}" for j in sorted(st.dropped)))
    n_obs = st.V[st.order].sum(axis=0).astype(np.int64)
    seen3 = float(np.mean(n_obs[ok] >= 3)) if ok.any() else 0.0
    if seen3 < MIN_SEEN3_SHARE:
        warnings += ("LOW_OVERLAP",)
        diagnosis += (f"; WARNING: only {100 * seen3:.0f} % of the calibrated pixels are seen in >= 3 posed images "
                      f"(sessions with < {100 * MIN_SEEN3_SHARE:.0f} % were measured to end in poses tens of degrees "
                      f"off, which the pose uncertainty does not show); add images that overlap more")
    if collapsed is not None:
        diagnosis = collapsed + "; " + diagnosis
    return Calibration(st.model, collapsed is None, "OK" if collapsed is None else "CENTRE_ON_BOARD_PLANE",
                       diagnosis, int(st.order[0]), out, ok, n_obs, st.centre,
                       Pose(st.R, st.t, check=False), st.posed.copy(), tuple(st.order), lin, ba,
                       stats, tuple(st.history), warnings, sigma_rot, sigma_t)


def _checked_refinement(central: Calibration, result: Calibration) -> Calibration:
    """A non-central refinement of the central calibration ``central``: flagged
    ``CENTRAL_START_POOR`` when the central model fits far worse, failed ``REFINEMENT_DRIFTED``
    when it turned the poses far from the start (:func:`raycam.calib.checks.refinement_kept`)."""
    ratio = central.statistics.rms / max(result.statistics.rms, 1e-300)
    if ratio > CENTRAL_START_MAX_RMS_RATIO and central.statistics.rms_percent > CENTRAL_START_MAX_RMS_PERCENT:
        # the central model explains the data far worse than the final one: the camera
        # is far from central, and a refinement started there may end in a wrong minimum
        result = replace(result, warnings=result.warnings + ("CENTRAL_START_POOR",), diagnosis=(
            result.diagnosis + f"; WARNING: the central start fits {ratio:.0f}x worse (RMS "
            f"{central.statistics.rms:.3g}) than the result ({result.statistics.rms:.3g}): the camera is far "
            f"from central and the poses may be a wrong local minimum; prefer a 3D calibration object, "
            f"or per-camera starts for a rig (raycam.calib.calibrate_rig)"))
    return refinement_kept(central, result)
