"""Calibrate a multi-camera rig whose images sit side by side in one image, from corners.

Representation: a non-central camera made of central pieces, one central spline
(:class:`~raycam.models.SplineCentral`, any central corner model) per sub-camera plus its pose
``cam_from_rig`` (:class:`SplineRig`). A single spline across the sub-images cannot represent a
rig (the rays jump at the gap between the images: 0.08 rad RMS measured, RESULTS.md), and each
piece is exactly the class of its camera, so the pieces keep the central route's exactness.

:func:`calibrate_rig_corners`:

1. Each sub-camera is calibrated from its own corners by
   :func:`raycam.calib.corners.calibrate_corners` (pixels relative to its sub-image).
2. ``cam_from_rig``: the rig frame is camera 0's. Every camera posed in a view that camera 0
   (or an already placed camera) also posed gives ``cam_k_from_cam_0 = cam_k_from_target
   (cam_0_from_target)^-1``; the chordal mean over those views (rotations by SVD) places it,
   cameras linked only through others by a breadth-first walk over shared views.
3. Jointly adjusted (:func:`~raycam.calib.corner_bundle.adjust`, Huber then plain least
   squares, pixel error of every corner through its camera's own projection, plus each
   camera's own smoothness prior): every camera's parameters, ``cam_from_rig`` of cameras
   1.., and one ``rig_from_target`` per view. Gauge: camera 0's ``cam_from_rig`` is the
   identity; the rotation of each central spline's frame against its ``cam_from_rig`` is left
   to the splines' priors (a rotation of a piece's frame changes none of the rig's rays).

Lengths are divided by the target's size inside, and returned in the input's unit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._validate import as_float_array
from ..geometry import Pose, project_to_so3, so3_exp
from ..geometry.rays import Rays
from ..models.camera import in_image
from .corner_bundle import CornerTable, adjust
from .corners import CornerOptions, _length_scale, _rms, calibrate_corners, corner_views

__all__ = ["SplineRig", "RigCornerCalibration", "calibrate_rig_corners", "rig_table", "RIG_STATUSES"]

#: statuses of a rig calibration; only "OK" is a success
RIG_STATUSES = ("OK", "CAMERA_FAILED", "RIG_DISCONNECTED")


@dataclass(frozen=True, eq=False)
class SplineRig:
    """A non-central camera made of central pieces side by side in one image.

    Attributes:
        cameras: (K,) central cameras (``project``, ``unproject``, ``in_domain`` if any), each
            in its own frame, over pixels relative to its sub-image.
        cam_from_rig: (K,) poses, x_cam = R x_rig + t (camera 0's is the identity).
        x0: (K,) the first column of each sub-image in the rig image.
        width, height: the rig image.
    """

    cameras: tuple
    cam_from_rig: Pose
    x0: NDArray[np.float64]
    width: int
    height: int
    central = False
    axial = False

    def camera_of(self, pixels) -> NDArray[np.int64]:
        """(N,) the sub-camera of each pixel, -1 outside every sub-image."""
        q = np.atleast_2d(as_float_array("SplineRig.camera_of", "pixels", pixels, [(None, 2), (2,)]))
        out = np.full(len(q), -1, np.int64)
        for k, cam in enumerate(self.cameras):
            out[in_image(q - [self.x0[k], 0.0], cam.width, np.inf)] = k
        return out

    def rays(self, pixels) -> tuple[Rays, NDArray[np.bool_]]:
        """Rays in the rig frame: each pixel's camera's ray mapped by ``rig_from_cam``."""
        q = np.atleast_2d(as_float_array("SplineRig.rays", "pixels", pixels, [(None, 2), (2,)]))
        o, d = np.full((len(q), 3), np.nan), np.full((len(q), 3), np.nan)
        valid = np.zeros(len(q), bool)
        cams = self.camera_of(q)
        for k, cam in enumerate(self.cameras):
            sel = np.flatnonzero(cams == k)
            if not sel.size:
                continue
            local = q[sel] - [self.x0[k], 0.0]
            dk, ok = cam.unproject(local)
            if hasattr(cam, "in_domain"):
                ok = ok & cam.in_domain(local)
            R, t = self.cam_from_rig.R[k], self.cam_from_rig.t[k]
            d[sel[ok]] = dk[ok] @ R
            o[sel[ok]] = -R.T @ t
            valid[sel[ok]] = True
        r = Rays.__new__(Rays)
        r.origins, r.directions = o, d
        return r, valid

    def in_domain(self, pixels) -> NDArray[np.bool_]:
        return self.rays(pixels)[1]

    def project(self, points_rig):
        """Pixels of points (rig frame) in the lowest-index camera whose image holds them."""
        X = np.atleast_2d(as_float_array("SplineRig.project", "points_rig", points_rig, [(None, 3), (3,)]))
        uv = np.full((len(X), 2), np.nan)
        valid = np.zeros(len(X), bool)
        for k in reversed(range(len(self.cameras))):
            cam = self.cameras[k]
            q, ok = cam.project(X @ self.cam_from_rig.R[k].T + self.cam_from_rig.t[k])
            ok &= in_image(q, cam.width, cam.height)
            if hasattr(cam, "in_domain"):
                ok[ok] = cam.in_domain(q[ok])
            uv[ok], valid = q[ok] + [self.x0[k], 0.0], valid | ok
        return uv, valid


@dataclass(frozen=True, eq=False)
class RigCornerCalibration:
    """The outcome of :func:`calibrate_rig_corners`.

    Attributes:
        camera: the :class:`SplineRig` (None on failure).
        status: ``"OK"`` or a code of :data:`RIG_STATUSES`; ``success`` is ``status == "OK"``.
        diagnosis: a sentence on what happened.
        rig_from_target: (V,) poses (input unit), NaN where not posed.
        posed: (V,) bool.
        rms_px: RMS over all corners of the posed views.
        cameras: (K,) the per-camera :class:`~raycam.calib.corners.CornerCalibration` starts.
    """

    camera: SplineRig | None
    status: str
    diagnosis: str
    rig_from_target: Pose
    posed: NDArray[np.bool_]
    rms_px: float
    cameras: tuple

    @property
    def success(self) -> bool:
        return self.status == "OK"


class _RigModel:
    """The rig as one model of :func:`adjust`, bound to a table: row m is seen by camera
    ``cam[m]``; ``params`` = every camera's parameters, then per camera 1.. a local pose
    increment (rotation vector, translation) of ``cam_from_rig`` about ``base``."""

    def __init__(self, cameras, R, t, cam, p_base=None):
        self.cameras, self.R, self.t, self.cam = list(cameras), np.asarray(R, float), np.asarray(t, float), cam
        self.sizes = [len(c.params) for c in self.cameras]
        self.offsets = np.r_[0, np.cumsum(self.sizes)]
        self.width, self.height = 1, 1
        n = self.offsets[-1] + 6 * (len(self.cameras) - 1)
        self.p_base = np.r_[np.concatenate([c.params for c in self.cameras]), np.zeros(n - self.offsets[-1])] \
            if p_base is None else p_base

    @property
    def params(self):
        return self.p_base.copy()

    def with_params(self, p):
        from .corner_bundle import with_params

        p = np.asarray(p, float)
        cams = [with_params(c, p[a:b]) for c, a, b in zip(self.cameras, self.offsets[:-1], self.offsets[1:])]
        d = (p[self.offsets[-1]:] - self.p_base[self.offsets[-1]:]).reshape(-1, 6)
        R, t = self.R.copy(), self.t.copy()
        R[1:] = so3_exp(d[:, :3]) @ R[1:]
        t[1:] = t[1:] + d[:, 3:]
        return _RigModel(cams, R, t, self.cam, p.copy())

    def project(self, X, *, return_jacobian: bool = False):
        M, P = len(X), len(self.p_base)
        uv, valid = np.full((M, 2), np.nan), np.zeros(M, bool)
        dX, dk = np.zeros((M, 2, 3)), np.zeros((M, 2, P)) if return_jacobian else None
        for k, c in enumerate(self.cameras):
            rows = np.flatnonzero(self.cam == k)
            RX = X[rows] @ self.R[k].T
            out = c.project(RX + self.t[k], return_jacobian=return_jacobian)
            uv[rows], valid[rows] = out[0], out[1]
            if return_jacobian:
                J = np.nan_to_num(out[2])
                dX[rows] = J @ self.R[k]
                dk[rows, :, self.offsets[k]:self.offsets[k + 1]] = np.nan_to_num(out[3])
                if k:
                    col = self.offsets[-1] + 6 * (k - 1)
                    dk[rows, :, col:col + 3] = np.cross(RX[:, None, :], J)
                    dk[rows, :, col + 3:col + 6] = J
        return (uv, valid, dX, dk) if return_jacobian else (uv, valid)

    def regularisation(self, *, sparse: bool = False):
        """The cameras' smoothness rows side by side (dense whatever ``sparse`` asks)."""
        rs, Js = [], []
        for c, a, b in zip(self.cameras, self.offsets[:-1], self.offsets[1:]):
            reg = getattr(c, "regularisation", None)
            out = reg() if reg is not None else None
            if out is None:
                continue
            J = np.zeros((len(out[0]), len(self.p_base)))
            J[:, a:b] = out[1].toarray() if hasattr(out[1], "toarray") else out[1]
            rs.append(out[0])
            Js.append(J)
        if not rs:
            return None
        return np.concatenate(rs), np.vstack(Js)


def rig_table(pixels, points, sub_images):
    """The corners of rig shots as one :class:`CornerTable` (a row per corner image, grouped
    by view, pixels relative to their sub-image) and (M,) the camera of each row."""
    q, X, cam, view = [], [], [], []
    for j, (pj, Xj) in enumerate(zip(pixels, points)):
        for k, (x0, w) in enumerate(sub_images):
            r = in_image(pj - [x0, 0.0], w, np.inf)
            q.append(pj[r] - [x0, 0.0])
            X.append(Xj[r])
            cam.append(np.full(int(r.sum()), k))
            view.append(np.full(int(r.sum()), j))
    table = CornerTable(np.concatenate(q), np.concatenate(X), np.concatenate(view), len(pixels))
    return table, np.concatenate(cam)


def _chordal_mean(Rs, ts):
    return project_to_so3(np.sum(Rs, axis=0)), np.mean(ts, axis=0)


def _sub_images(fn: str, sub_images, H: int) -> list[tuple[float, int, int]]:
    """``(x0, width, height)`` per camera from ``(x0, width)`` (the rig image's height) or ``(x0, width, height)``."""
    sub = []
    for k, s in enumerate(sub_images):
        s = tuple(s)
        if len(s) not in (2, 3):
            raise ValueError(f"{fn}: sub_images[{k}] must be (x0, width) or (x0, width, height), got {s!r}")
        sub.append((float(s[0]), int(s[1]), int(s[2]) if len(s) == 3 else H))
    if not sub:
        raise ValueError(f"{fn}: sub_images must name at least one camera")
    return sub


def calibrate_rig_corners(corners, image_size=None, *, sub_images, model: str = "spline",
                          options: CornerOptions | None = None, max_iterations: int = 100,
                          camera_names=None) -> RigCornerCalibration:
    """Calibrate a rig of central cameras side by side in one image (module docstring).

    Args:
        corners, image_size: as :func:`raycam.calib.corners.calibrate_corners`; a view is one
            rig shot, its corners in any sub-images (a corner seen twice appears twice).
        sub_images: (K,) ``(x0, width)`` per camera: its sub-image's first column and width
            (e.g. ``raycam.sim`` rigs: ``zip(rig.x0, [c.width for c in rig.cams])``), or
            ``(x0, width, height)`` for cameras of different heights
            (:attr:`raycam.io.corners.RigCorners.sub_images`).
        model: the central model of every camera (``calibrate_corners``' ``model``).
        options: :class:`~raycam.calib.corners.CornerOptions` of the per-camera calibrations.
        max_iterations: of each pass of the joint adjustment.
        camera_names: (K,) names the diagnoses give the cameras (default ``camera 0``, ...);
            the views are named by ``corners``' names (a rig file's frames).

    Returns:
        A :class:`RigCornerCalibration`; a camera that fails (``CAMERA_FAILED``) or is linked
        to camera 0 by no shared view (``RIG_DISCONNECTED``) is a failed status.
    """
    fn = "calibrate_rig_corners"
    names, pixels, points, (W, H), _, _ = corner_views(corners, image_size, func=fn)
    sub3 = _sub_images(fn, sub_images, H)
    sub = [(x0, w) for x0, w, _ in sub3]
    V, K = len(names), len(sub)
    label = [f"camera {k}" for k in range(K)] if camera_names is None else \
        [f"camera {k} ({str(n)!r})" for k, n in enumerate(camera_names)]
    if len(label) != K:
        raise ValueError(f"{fn}: camera_names must name the {K} cameras of sub_images, got {len(label)}")
    nan_pose = Pose(np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan), check=False)

    def failed(status, why, cals=()):
        return RigCornerCalibration(None, status, why, nan_pose, np.zeros(V, bool), float("nan"), tuple(cals))

    # 1. every camera alone, on its own corners
    rows = [[in_image(q - [x0, 0.0], w, np.inf) for q in pixels] for x0, w in sub]
    for k, (x0, w, h) in enumerate(sub3):  # a camera shorter than the composite image: its corners in its own rows
        for j in range(V):
            low = pixels[j][rows[k][j], 1] > h - 0.5
            if low.any():
                raise ValueError(f"{fn}: {label[k]}: view {names[j]!r} has a corner at v = {pixels[j][rows[k][j]][low][0, 1]:.6g}, "
                                 f"below the camera's {w}x{h} image")
    cals = []
    for k, (x0, w, h) in enumerate(sub3):
        # each view by its name (a rig file's frame), not "view3": the camera's diagnosis names its unposed views
        views = [{"name": names[j], "pixels": pixels[j][rows[k][j]] - [x0, 0.0], "points": points[j][rows[k][j]]}
                 for j in range(V)]
        cal = calibrate_corners(views, (w, h), model=model, options=options)
        cals.append(cal)
        if not cal.success:
            return failed("CAMERA_FAILED", f"{label[k]}: {cal.status}: {cal.diagnosis}", cals)
    scale = _length_scale([X for X in points if len(X) >= 2])
    # 2. cam_from_rig by a walk over the views two cameras share
    Rc, tc = np.full((K, 3, 3), np.nan), np.full((K, 3), np.nan)
    Rc[0], tc[0] = np.eye(3), np.zeros(3)
    placed = {0}
    while len(placed) < K:
        grew = False
        for k in set(range(K)) - placed:
            Rs, ts = [], []
            for i in placed:
                for j in np.flatnonzero(cals[k].posed & cals[i].posed):
                    Rk, tk = cals[k].cam_from_target.R[j], cals[k].cam_from_target.t[j] / scale
                    Ri, ti = cals[i].cam_from_target.R[j], cals[i].cam_from_target.t[j] / scale
                    Rki = Rk @ Ri.T  # cam_k_from_cam_i, then cam_k_from_rig = (cam_k_from_cam_i) (cam_i_from_rig)
                    Rs.append(Rki @ Rc[i])
                    ts.append(Rki @ tc[i] + tk - Rki @ ti)
            if Rs:
                Rc[k], tc[k] = _chordal_mean(np.array(Rs), np.array(ts))
                placed.add(k)
                grew = True
        if not grew:
            alone = ", ".join(label[k] for k in sorted(set(range(K)) - placed))
            return failed("RIG_DISCONNECTED", f"{alone} share(s) no posed view with {label[0]} (or a camera "
                                              "linked to it)", cals)
    # 3. one rig_from_target per view (the mean over the cameras that posed it), then jointly adjusted
    posed = np.zeros(V, bool)
    Rv, tv = np.full((V, 3, 3), np.nan), np.full((V, 3), np.nan)
    for j in range(V):
        Rs, ts = [], []
        for k in range(K):
            if cals[k].posed[j]:
                Rk, tk = cals[k].cam_from_target.R[j], cals[k].cam_from_target.t[j] / scale
                Rs.append(Rc[k].T @ Rk)
                ts.append(Rc[k].T @ (tk - tc[k]))
        if Rs:
            posed[j] = True
            Rv[j], tv[j] = _chordal_mean(np.array(Rs), np.array(ts))
    have = np.flatnonzero(posed)
    table, cam = rig_table([pixels[j] for j in have], [points[j] / scale for j in have], sub)
    rig = _RigModel([c.camera for c in cals], Rc, tc, cam)
    res = adjust(rig, table, Rv[have], tv[have], loss="huber", max_iterations=max_iterations, tolerance=1e-7)
    res = adjust(res.model, table, res.R, res.t, loss="squared", max_iterations=max_iterations, tolerance=1e-10)
    m = res.model
    camera = SplineRig(tuple(m.cameras), Pose(m.R, m.t * scale, check=False),
                       np.array([x0 for x0, _ in sub]), W, H)
    Rv[have], tv[have] = res.R, res.t * scale
    return RigCornerCalibration(camera, "OK", f"{K} cameras of {model} and cam_from_rig adjusted jointly with "
                                f"{len(have)} rig poses", Pose(Rv, tv, check=False), posed, _rms(res.errors_px),
                                tuple(cals))

