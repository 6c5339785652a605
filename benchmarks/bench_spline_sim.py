"""Simulated devices calibrated from sparse checkerboard corners: spline vs per-pixel vs the floor.

Usage: PYTHONPATH=src python benchmarks/bench_spline_sim.py [--devices a,b] [--seeds 3]
       [--views 20] [--json PATH] [--no-perpixel] [--knots 6]
       [--nc-knots 8] [--nc-start central|refit] [--nc-smoothness 0.1] [--nc-smoothness-grid 0,0.01,0.1,1]
       [--distance 0.5] [--distances 0.3,0.5,0.8] [--mirror-radius 0.05] [--auto]
       PYTHONPATH=src python benchmarks/bench_spline_sim.py --where --devices fisheye [--seeds 3]
       PYTHONPATH=src python benchmarks/bench_spline_sim.py --table A.json [B.json ...]

``--knots`` replaces the corner route's knot counts (``raycam.calib.corners.SPLINE_KNOTS``) in
this process only.

Issue 10's "done means" for simulated devices, measured. For each device a spline can
represent, ``--views`` views of a 10 x 8 board (3 cm squares, 0.5 m away, the board's corners
only) are made by :func:`raycam.sim.corner_views.simulate_corner_views`, and

- noise-free: the device's own parametric model (``own``: OpenCV's 8-coefficient model for the
  pinholes, Kannala-Brandt for the equidistant fisheye, the unified model for the central
  mirrors) and the spline, each through ``raycam.calibrate_corners(model=...)``; their ray
  error against the device must be ~1e-9 rad for ``own`` and small for the spline (its
  representation error at the chosen knots);
- 0.2 px noise, ``--seeds`` seeds: the ray error of the spline (``calibrate_corners(model=
  "spline")``, candidates ``own`` and spline: the spline starts from ``own`` with the
  coefficients the corners do not determine held at 0, ``calib.corners._spline_reference``), of the
  per-pixel model (``raycam.calibrate(model="central")`` on correspondences interpolated from
  the same corners every 8 px, :func:`raycam.capture.real.dataset_correspondences`; it covers
  only pixels seen by several boards) and the Monte-Carlo floor: ``own`` refitted by the same
  bundle adjustment to the same noisy corners (the error a model of the true class reaches
  with these data).

Ray error of a central camera: the angle between its ray and the device's, RMS over the pixels
of an 8 px grid, after the orthogonal map that best aligns the two ray sets (a calibrated
camera's frame is known up to a rotation; a mirror's calibration from planar boards up to a
reflection too). The spline and the floor are compared on the pixels the
spline covers (``in_domain``), the per-pixel model on the pixels it calibrated (the spline
and the floor evaluated there too).

Non-central (spherical mirror, axial about its axis; corners within RIM of the silhouette's
radius): :func:`raycam.calib.corners_noncentral.calibrate_corners_noncentral` (a
:class:`raycam.models.SplineAxial`, ``--nc-knots`` intervals, prior weight ``--nc-smoothness``
in pixels, started from the central spline calibration and adjusted with the poses on the
pixel error of all corners; ``--nc-smoothness-grid``: the weight chosen from these by
cross-validation over views instead). ``--distance`` moves the boards (every device's; the
non-central position errors are then measured at that depth); ``--distances`` puts them at
several distances instead, the views split over them in turn (:func:`board_views`; the
position errors still at ``--distance``'s depth); ``--auto`` adds, per run, what
``calibrate_corners(model="auto")`` (its default options) chooses and the held-out RMS of
its candidates; ``--mirror-radius`` grows
the sphere: the non-centrality the corners see grows as the boards come closer (the noise-free
rows record the central candidates' best fit, ``central_candidates_train_rms_px``). The
floor: the device's own model (a pinhole f, cx, cy on the axis of a mirror sphere of free radius and distance, :class:`SphereFloor`) adjusted from the
truth on the same corners. Ray errors: after the rigid motion that best maps the calibrated
board corners (the estimated poses) onto the true ones, the angle between rays and the
distance of the true ray's point at 0.5 m from the calibrated line, in radial bands.

Rigs (``stereo-rig``, ``three-camera-rig``; views from
:func:`raycam.sim.corner_views.simulate_rig_corner_views`, every image of every corner):
:func:`raycam.calib.corners_rig.calibrate_rig_corners` (one central spline per camera, started
from ``opencv5``, plus ``cam_from_rig``), against the floor: a pinhole (fx fy cx cy) per camera
and ``cam_from_rig`` adjusted from the truth on the same corners; errors in the rig frame as
above, on the pixels the spline rig covers.

Times are not the point here (the machine is shared by six engineers); every calibration
uses ``CornerOptions(folds=FOLDS)``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread  # noqa: E402

single_thread()

import raycam  # noqa: E402
import raycam.sim as sim  # noqa: E402
from raycam.calib.corner_bundle import CornerTable, adjust  # noqa: E402
from raycam.calib import corners as _corners  # noqa: E402
from raycam.calib.corners import CornerOptions, _Truncated  # noqa: E402
from raycam.models import PinholeBrown, SplineAxial  # noqa: E402
from raycam.sim.corner_views import board_points, simulate_corner_views  # noqa: E402

NOISE_PX = 0.2
EVAL_STEP = 8
FOLDS = 3
BOARD = board_points(10, 8, 0.03)
DISTANCE = 0.5
#: boards at several distances (``--distances``; None: every board at DISTANCE)
DISTANCES = None
#: scene depth at which a non-central ray's position error is measured (m)
DEPTH = 0.5


def _pinhole_brown():
    return PinholeBrown(640, 480, 500.0, 505.0, 320.5, 240.2, dist=(-0.25, 0.08, 0.001, -0.002, -0.01))


#: device -> (builder, own parametric model, max angle of the board centres from the axis)
CENTRAL = {
    "pinhole": (lambda: sim.device("pinhole"), "opencv8", 0.45),
    "pinhole-brown": (_pinhole_brown, "opencv8", 0.45),
    "fisheye": (lambda: sim.device("fisheye"), "kannala-brandt", 1.5),
    "hyperbolic-mirror": (lambda: sim.device("hyperbolic-mirror"), "unified", 1.4),
    "parabolic-mirror": (lambda: sim.device("parabolic-mirror"), "unified", 1.4),
}
#: the spherical mirror's sphere radius (m; ``--mirror-radius``; the device's default 0.05, its centre 0.15 m ahead)
MIRROR_RADIUS = 0.05
NONCENTRAL = {"spherical-mirror": (lambda: sim.device("spherical-mirror", radius=MIRROR_RADIUS), 2.6)}


# ------------------------------------------------------------------------------ truth

def true_rays(dev, pixels):
    """Origins, unit directions and valid of the device's rays at pixels."""
    if hasattr(dev, "rays"):
        r, ok = dev.rays(pixels)
        return r.origins, r.directions, ok
    d, ok = dev.unproject(pixels)
    return np.zeros_like(d), d, ok


def eval_pixels(dev) -> np.ndarray:
    us = np.arange(0.0, dev.width, EVAL_STEP)
    vs = np.arange(0.0, dev.height, EVAL_STEP)
    return np.stack(np.meshgrid(us, vs), -1).reshape(-1, 2)


def rotation_aligned(d_est: np.ndarray, d_true: np.ndarray) -> np.ndarray:
    """The estimated directions after the orthogonal map that best aligns them with the true
    ones: a rotation or, when it fits better, a reflection (a mirror reflects the image once, and
    a calibration from planar boards cannot tell the device from its mirror image)."""
    U, _, Vt = np.linalg.svd(d_true.T @ d_est)
    best = None
    for sign in (1.0, -1.0):
        e = d_est @ (U @ np.diag([1.0, 1.0, sign * np.linalg.det(U @ Vt)]) @ Vt).T
        cost = np.sum((e - d_true) ** 2)
        if best is None or cost < best[0]:
            best = (cost, e)
    return best[1]


def rotation_aligned_angles(d_est: np.ndarray, d_true: np.ndarray) -> np.ndarray:
    """Angles (rad) between true directions and the estimated ones after :func:`rotation_aligned`."""
    e = rotation_aligned(d_est, d_true)
    return np.arctan2(np.linalg.norm(np.cross(e, d_true), axis=1), np.sum(e * d_true, axis=1))


def _rms(x) -> float:
    x = np.asarray(x, float)
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def board_views(simulate, camera, views: int, rng, **kwargs):
    """``simulate(camera, views, rng, board=BOARD, distance=DISTANCE, **kwargs)`` (a simulator of
    :mod:`raycam.sim.corner_views`); with DISTANCES (``--distances``) the views split as evenly
    as possible over those distances in their order, each part drawn in turn from ``rng``, and
    concatenated: (CornerSet, Pose batch cam_from_target)."""
    if not DISTANCES:
        return simulate(camera, views, rng, board=BOARD, distance=DISTANCE, **kwargs)
    from raycam.capture.observations import CornerSet

    counts = np.diff(np.round(np.linspace(0, views, len(DISTANCES) + 1)).astype(int))
    parts = [simulate(camera, int(n), rng, board=BOARD, distance=d, **kwargs) for d, n in zip(DISTANCES, counts) if n]
    views_ = [v for cs, _ in parts for v in cs.views]
    cs = CornerSet.from_arrays([v.pixels for v in views_], [v.points for v in views_], parts[0][0].image_size)
    return cs, raycam.Pose(np.concatenate([p.R for _, p in parts]), np.concatenate([p.t for _, p in parts]),
                           check=False)


# ------------------------------------------------------------------------------ central

def central_directions(camera, pixels):
    d, ok = camera.unproject(pixels)
    if hasattr(camera, "in_domain"):
        ok = ok & camera.in_domain(pixels)
    return d, ok


def true_class(camera, own: str, device: str):
    """The device's true model class, started from ``camera`` (the ``own`` corner fit): the
    parameters the device does not have are set to 0 and held."""
    if device == "pinhole":  # fx fy cx cy of OpenCV's model
        n_free = 4
    elif device == "pinhole-brown":  # fx fy cx cy k1 k2 p1 p2 k3 (OpenCV's 5 coefficients)
        n_free = 9
    elif own == "kannala-brandt":  # the equidistant fisheye: k = 0
        n_free = 4
    else:  # the central mirrors: unified without distortion
        n_free = 5
    return _Truncated(camera, n_free)


def floor_calibration(cal_own, cs, own: str, device: str):
    """The true class refitted by the bundle adjustment to the same corners, started from the
    own model's corner calibration (its camera and poses)."""
    posed = np.flatnonzero(cal_own.posed)
    table = CornerTable.from_views([cs.views[j].pixels for j in posed], [cs.views[j].points for j in posed])
    res = adjust(true_class(cal_own.camera, own, device), table, cal_own.cam_from_target.R[posed],
                 cal_own.cam_from_target.t[posed], loss="squared", max_iterations=200, tolerance=1e-12)
    return res.model


def corner_calibration(cs, model: str, own: str):
    opts = CornerOptions(candidates=(own, "spline") if model == "spline" else (own,), folds=FOLDS)
    return raycam.calibrate_corners(cs, model=model, options=opts)


def per_pixel(cs, dev):
    """The per-pixel central calibration from the corners: (pixels (K,2), directions (K,3))."""
    from raycam.calib.pipeline import calibrate
    from raycam.capture.datasets import TargetDataset, TargetView
    from raycam.capture.real import dataset_correspondences

    views = []
    for j, v in enumerate(cs.views):
        pid = np.argmin(np.linalg.norm(v.points[:, None] - BOARD[None], axis=2), axis=1)
        views.append(TargetView(f"view{j}", v.pixels, v.points, pid))
    ds = TargetDataset("sim", dev.width, dev.height, views, BOARD, "m", "(0,0) centre", Path("."))
    corr = dataset_correspondences(ds, step=EVAL_STEP, side="-z")
    cal = calibrate(corr, model="central")
    if not cal.success:
        return np.zeros((0, 2)), np.zeros((0, 3)), cal.status
    return corr.pixel_positions[cal.valid], cal.rays.directions[cal.valid], cal.status


def errors_on(camera, dev, pixels):
    """Ray angles (rad) of a central camera on the pixels it and the device cover."""
    _, dt, okt = true_rays(dev, pixels)
    de, oke = central_directions(camera, pixels)
    ok = okt & oke
    return rotation_aligned_angles(de[ok], dt[ok]), ok


def run_central(name: str, seeds: int, views: int, perpixel: bool = True) -> dict:
    build, own, max_angle = CENTRAL[name]
    dev = build()
    px = eval_pixels(dev)
    _, _, ok_dev = true_rays(dev, px)
    out = {"device": name, "own": own, "kind": "central", "views": views, "eval_pixels": int(ok_dev.sum())}
    cs, _ = board_views(simulate_corner_views, dev, views, np.random.default_rng(100), max_angle_rad=max_angle)
    out["corners"] = int(sum(len(v.pixels) for v in cs.views))
    for model in (own, "spline"):
        t0 = time.process_time()
        cal = corner_calibration(cs, model, own)
        e, ok = errors_on(cal.camera, dev, px)
        out[f"noise_free_{'own' if model == own else 'spline'}"] = {
            "status": cal.status, "rms_rad": _rms(e), "max_rad": float(e.max()) if e.size else float("nan"),
            "covered": float(ok.sum() / ok_dev.sum()), "train_rms_px": cal.rms_px,
            "setting": next(c.setting for c in cal.candidates if c.chosen), "cpu_s": time.process_time() - t0}
    runs = []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        cs, _ = board_views(simulate_corner_views, dev, views, rng, max_angle_rad=max_angle, noise_px=NOISE_PX)
        r = {"seed": seed}
        cal_s = corner_calibration(cs, "spline", own)
        cal_o = corner_calibration(cs, own, own)
        e_s, ok_s = errors_on(cal_s.camera, dev, px)
        # the floor on the spline's pixels
        sel = px[ok_s]
        floor = floor_calibration(cal_o, cs, own, name)
        e_o, ok_o = errors_on(floor, dev, sel)
        e_w, _ = errors_on(cal_o.camera, dev, sel)
        r.update(spline_rms_rad=_rms(e_s), spline_covered=float(ok_s.sum() / ok_dev.sum()),
                 floor_rms_rad=_rms(e_o), floor_covered_of_spline=float(ok_o.mean()), own_rms_rad=_rms(e_w),
                 spline_setting=next(c.setting for c in cal_s.candidates if c.chosen),
                 spline_status=cal_s.status, floor_status=cal_o.status)
        try:
            if not perpixel:
                raise RuntimeError("not run (--no-perpixel)")
            pp_px, pp_d, pp_status = per_pixel(cs, dev)
        except Exception as exc:  # the per-pixel route raising is a result to report
            pp_px, pp_d, pp_status = np.zeros((0, 2)), np.zeros((0, 3)), f"error: {exc}"
        r["perpixel_status"] = pp_status
        if len(pp_px):
            _, dt, okt = true_rays(dev, pp_px)
            _, oks = central_directions(cal_s.camera, pp_px)
            both = okt & oks
            e_p = rotation_aligned_angles(pp_d[both], dt[both])
            e_s2, _ = errors_on(cal_s.camera, dev, pp_px[both])
            e_o2, _ = errors_on(floor, dev, pp_px[both])
            r.update(perpixel_rms_rad=_rms(e_p), perpixel_covered=float(both.sum() / ok_dev.sum()),
                     spline_on_perpixel_rms_rad=_rms(e_s2), floor_on_perpixel_rms_rad=_rms(e_o2))
        runs.append(r)
        print(f"  {name} seed {seed}: {json.dumps(r)}", flush=True)
    out["noisy"] = runs
    return out


#: field-angle bands (deg) of ``--where``
ANGLE_BANDS = (0, 30, 60, 80, 90, 180)


def where_central(name: str, seeds: int, views: int) -> None:
    """Where the error of the spline, ``own`` and the floor is (``--where``): RMS (mrad) per
    band of the true ray's angle from the axis, on the pixels the spline covers; then bias
    against variance: the RMS over seeds and pixels of the error vectors (after alignment) and
    the RMS of their mean over the seeds (with n seeds: bias^2 + variance / n)."""
    build, own, max_angle = CENTRAL[name]
    dev = build()
    px = eval_pixels(dev)
    _, dt, ok_dev = true_rays(dev, px)
    angle = np.degrees(np.arccos(np.clip(dt[:, 2], -1.0, 1.0)))
    vectors = {k: [] for k in ("spline", "own", "floor")}
    for seed in range(seeds):
        cs, _ = board_views(simulate_corner_views, dev, views, np.random.default_rng(seed), max_angle_rad=max_angle,
                            noise_px=NOISE_PX)
        cal_s, cal_o = corner_calibration(cs, "spline", own), corner_calibration(cs, own, own)
        cams = {"spline": cal_s.camera, "own": cal_o.camera, "floor": floor_calibration(cal_o, cs, own, name)}
        covered = ok_dev & central_directions(cal_s.camera, px)[1]
        bands = []
        for k, cam in cams.items():
            d, ok = central_directions(cam, px)
            v = np.full((len(px), 3), np.nan)
            ok &= covered
            v[ok] = rotation_aligned(d[ok], dt[ok]) - dt[ok]
            vectors[k].append(v)
            e = np.linalg.norm(v, axis=1)
            bands.append(f"{k} " + " ".join(f"{1e3 * _rms(e[ok & (angle >= a) & (angle < b)]):.2f}"
                                            for a, b in zip(ANGLE_BANDS[:-1], ANGLE_BANDS[1:])))
        chosen = next(c.label for c in cal_s.candidates if c.chosen)
        notes = [n for n in cal_s.diagnosis.split("; ") if n.startswith("spline:")]
        print(f"{name} seed {seed} (mrad by field angle {ANGLE_BANDS} deg): " + " | ".join(bands)
              + f" | chosen {chosen}; {'; '.join(notes)}", flush=True)
    for k, vs in vectors.items():
        V = np.stack(vs)
        ok = np.all(np.isfinite(V), axis=(0, 2))
        total = float(np.sqrt(np.mean(np.sum(V[:, ok] ** 2, axis=2))))
        mean = float(np.sqrt(np.mean(np.sum(V[:, ok].mean(axis=0) ** 2, axis=1))))
        print(f"{name} {k}: RMS {1e3 * total:.3f} mrad, RMS of the mean over {seeds} seeds {1e3 * mean:.3f} mrad")


# ------------------------------------------------------------------------------ non-central

def rigid_or_mirror(Pa, Pb):
    """(A, b) with Pb ~ A Pa + b, A orthogonal (a rotation or, when it fits better, a
    reflection): one mirror reflection (the spherical mirror) makes a calibration from planar
    boards the mirror image of the device, which planar data cannot tell apart."""
    ma, mb = Pa.mean(0), Pb.mean(0)
    U, _, Vt = np.linalg.svd((Pb - mb).T @ (Pa - ma))
    best = None
    for sign in (1.0, -1.0):
        A = U @ np.diag([1.0, 1.0, sign * np.linalg.det(U @ Vt)]) @ Vt
        b = mb - A @ ma
        e = np.sum((Pa @ A.T + b - Pb) ** 2)
        if best is None or e < best[0]:
            best = (e, A, b)
    return best[1], best[2]


def noncentral_errors(camera, dev, pixels, R_est, t_est, R_true, t_true):
    """Angles (rad) and distances (m) at DEPTH between the device's rays and the camera's,
    after the rigid motion mapping the estimated board corners onto the true ones."""
    Pe = np.concatenate([BOARD @ R.T + t for R, t in zip(R_est, t_est)])
    Pt = np.concatenate([BOARD @ R.T + t for R, t in zip(R_true, t_true)])
    A, b = rigid_or_mirror(Pe, Pt)
    ot, dt, okt = true_rays(dev, pixels)
    r, oke = camera.rays(pixels)
    ok = okt & oke & camera.in_domain(pixels)
    oe = r.origins[ok] @ A.T + b
    de = r.directions[ok] @ A.T
    return _line_errors(oe, de, ot[ok], dt[ok]) + (ok,)


def _line_errors(oe, de, ot, dt):
    """Angles (rad) between directions and distances of the true rays' points at DEPTH from
    the estimated lines."""
    ang = np.arccos(np.clip(np.sum(de * dt, axis=1), -1.0, 1.0))
    v = ot + DEPTH * dt - oe
    return ang, np.linalg.norm(v - np.sum(v * de, axis=1, keepdims=True) * de, axis=1)


#: radial bands (fraction of the mirror's image radius) the spherical mirror's errors are given in
BANDS = (0.8, 0.9, 1.01)


def banded(values: dict, pixels, ok, dev) -> dict:
    """RMS of each array of ``values`` (over the pixels ``ok``) inside each radial band."""
    c = np.array([(dev.width - 1) / 2.0, (dev.height - 1) / 2.0])
    rr = np.linalg.norm(pixels[ok] - c, axis=1) / dev.image_radius
    return {f"{k}_r<{b:g}": _rms(v[rr < b]) for k, v in values.items() for b in BANDS}


#: a pixel is "near the corners" (``*_near`` rows: inside 80 % of the radius, at least
#: NEAR_CORNERS training corners within NEAR_PX pixels), where the data themselves hold the rays
NEAR_PX, NEAR_CORNERS = 16.0, 3


def near_corners(values: dict, pixels, ok, dev, cs) -> dict:
    """RMS of each array of ``values`` (over the pixels ``ok``) on the pixels near the corners of ``cs``
    inside 80 % of the radius, and the share of those pixels (``near_share``)."""
    c = np.array([(dev.width - 1) / 2.0, (dev.height - 1) / 2.0])
    q = pixels[ok]
    corners = np.concatenate([v.pixels for v in cs.views])
    count = np.array([np.count_nonzero(np.sum((corners - p) ** 2, axis=1) < NEAR_PX ** 2) for p in q])
    inner = np.linalg.norm(q - c, axis=1) < 0.8 * dev.image_radius
    near = inner & (count >= NEAR_CORNERS)
    return {"near_share": float(near.sum() / max(inner.sum(), 1)), **{f"{k}_near": _rms(v[near]) for k, v in values.items()}}


#: the non-central spline's knots and prior weight (``--nc-knots``, ``--nc-smoothness``):
#: :func:`raycam.calib.corners_noncentral.calibrate_corners_noncentral`
NC_KNOTS = 8
NC_SMOOTHNESS = 0.1
#: the non-central start (``--nc-start``: NoncentralOptions.start, "central" or "refit")
NC_START = "central"
#: prior weights chosen from by cross-validation over views (``--nc-smoothness-grid``; None: NC_SMOOTHNESS)
NC_SMOOTHNESS_GRID = None


#: the non-central model fitted (``--nc-model``: spline-axial or spline-noncentral)
NC_MODEL = "spline-axial"


def noncentral_calibration(cs, model: str | None = None):
    """The library's non-central corner route, central start as the central devices' spline; a
    parametric axial model (``--nc-model kannala-brandt-axial``): ``calibrate_corners`` forced
    to it (started from its Kannala-Brandt fit)."""
    from raycam.calib.corners import AXIAL_PARAMETRIC_MODELS
    from raycam.calib.corners_noncentral import NoncentralOptions, calibrate_corners_noncentral

    if (model or NC_MODEL) in AXIAL_PARAMETRIC_MODELS:
        return raycam.calibrate_corners(cs, model=model or NC_MODEL,
                                        options=CornerOptions(candidates=("kannala-brandt",), folds=FOLDS))
    opts = NoncentralOptions(knots=NC_KNOTS, start=NC_START, smoothness=NC_SMOOTHNESS, heldout=False,
                             smoothness_grid=NC_SMOOTHNESS_GRID,
                             central=CornerOptions(candidates=("unified", "spline"), folds=FOLDS))
    return calibrate_corners_noncentral(cs, model=model or NC_MODEL, options=opts)


def sphere_device(f, cx, cy, radius, distance, width=480, height=480):
    """The spherical mirror of ``raycam.sim.device("spherical-mirror")`` with free intrinsics."""
    from raycam.sim.cameras import Catadioptric

    Q = np.diag([1.0, 1.0, 1.0, distance * distance - radius * radius])
    Q[2, 3] = Q[3, 2] = -distance
    K = np.array([[f, 0.0, cx], [0.0, f, cy], [0.0, 0.0, 1.0]])
    r_img = f * np.tan(np.arcsin(radius / distance))
    every = lambda P: np.ones(len(P), bool)  # noqa: E731
    return Catadioptric("spherical-mirror", "", width, height, Q, every, every, "axial",
                        {"points": np.zeros((0, 3)), "lines": np.zeros((0, 6))}, K=K, radial=True,
                        image_radius=r_img)


class SphereFloor:
    """The spherical mirror's own model (the true class): a pinhole (f, cx, cy) on the axis of a
    mirror sphere (radius, distance), 5 parameters, for :func:`adjust`. Projection is the
    device's; its Jacobians follow from the implicit function theorem on the offset of the
    point from the traced ray, with the ray's derivatives by central differences."""

    def __init__(self, params, width=480, height=480):
        self.params = np.asarray(params, float)
        self.width, self.height = width, height
        self.dev = sphere_device(*self.params, width, height)

    def with_params(self, params):
        if not (params[0] > 0 and params[3] > 0 and params[4] > params[3]):
            raise ValueError("SphereFloor: out of the model's domain")
        return SphereFloor(params, self.width, self.height)

    def rays(self, pixels):
        return self.dev.rays(pixels)

    def in_domain(self, pixels):
        return self.dev.rays(pixels)[1]

    def _offset(self, dev, p, X):
        o, d, ok = dev._trace(p)
        v = X - o
        return v - np.sum(v * d, axis=1, keepdims=True) * d, d, ok

    def project(self, X, *, return_jacobian=False):
        p, ok = self.dev.project(X)
        if not return_jacobian:
            return p, ok
        pp = np.where(ok[:, None], p, 0.5 * np.array([self.width, self.height]))
        _, d, _ = self._offset(self.dev, pp, X)
        h = 1e-4
        Jp = np.stack([(self._offset(self.dev, pp + h * e, X)[0] - self._offset(self.dev, pp - h * e, X)[0]) / (2 * h)
                       for e in np.eye(2)], axis=2)
        Jk = []
        for i in range(5):
            s = 1e-6 * max(abs(self.params[i]), 1e-3)
            hi, lo = self.params.copy(), self.params.copy()
            hi[i] += s
            lo[i] -= s
            Jk.append((self._offset(sphere_device(*hi), pp, X)[0] - self._offset(sphere_device(*lo), pp, X)[0]) / (2 * s))
        Jk = np.stack(Jk, axis=2)
        JtJ = np.swapaxes(Jp, 1, 2) @ Jp
        ok &= np.all(np.isfinite(Jp), axis=(1, 2)) & np.all(np.isfinite(Jk), axis=(1, 2)) & \
            (np.abs(np.linalg.det(np.where(ok[:, None, None], JtJ, np.eye(2)))) > 0)
        G = np.zeros((len(X), 2, 3))
        G[ok] = -np.linalg.solve(JtJ[ok], np.swapaxes(Jp[ok], 1, 2))
        Pd = np.eye(3)[None] - d[:, :, None] * d[:, None, :]
        return p, ok, np.where(ok[:, None, None], G @ Pd, 0.0), np.where(ok[:, None, None], G @ Jk, 0.0)


def sphere_floor(cs, cal, poses, dev):
    """The true class adjusted on the same corners, started from the truth (parameters, poses)."""
    posed = np.flatnonzero(cal.posed)
    table = CornerTable.from_views([cs.views[j].pixels for j in posed], [cs.views[j].points for j in posed])
    f, cx, cy = dev.K[0, 0], dev.K[0, 2], dev.K[1, 2]
    D = -dev.Q[2, 3]
    start = SphereFloor([f, cx, cy, np.sqrt(D * D - dev.Q[3, 3]), D], dev.width, dev.height)
    return adjust(start, table, poses.R[posed], poses.t[posed], loss="squared", max_iterations=50, tolerance=1e-10), posed


#: the spherical mirror's corners are used within this share of its silhouette's radius: beyond
#: it the reflected direction changes without bound and no spline over pixels represents it
#: (measured: the rays' RMS error beyond 95 % of the radius is 0.025 rad with 8 knots); fitted
#: with those corners, the adjustment bent the whole field (0.015 rad RMS inside 80 % from the
#: true poses and the exact spline, against 0.001 rad without them)
RIM = 0.85


def inside_rim(cs, poses, dev, min_corners: int = 20):
    """The corner views restricted to the mirror's image inside RIM of its radius."""
    from raycam.capture.observations import CornerSet

    c = np.array([(dev.width - 1) / 2.0, (dev.height - 1) / 2.0])
    px, pts, keep = [], [], []
    for j, v in enumerate(cs.views):
        ok = np.linalg.norm(v.pixels - c, axis=1) < RIM * dev.image_radius
        if ok.sum() >= min_corners:
            px.append(v.pixels[ok])
            pts.append(v.points[ok])
            keep.append(j)
    return CornerSet.from_arrays(px, pts, cs.image_size), poses[np.array(keep)]


def kb_axial_representation(dev, q, rays, depths=(0.3, 0.8)) -> dict:
    """How well the Kannala-Brandt axial family holds the device: the model adjusted (pixel
    error, one pose) to points at ``depths`` (m) on the device's true rays of the pixels ``q``
    (noise-free, every corner known). The mirror's image is a reflection of a camera's, so the
    points enter in the frame (x, y, -z), its origin at the mirror's paraxial virtual pupil
    (the sphere's centre distance less half its radius); errors as :func:`_line_errors`."""
    from raycam.models import KannalaBrandtAxial

    flip = np.array([1.0, 1.0, -1.0])
    D, r = -dev.Q[2, 3], np.sqrt(dev.Q[2, 3] ** 2 - dev.Q[3, 3])
    X = np.concatenate([(rays.origins + z * rays.directions) * flip for z in depths])
    table = CornerTable.from_views([np.concatenate([q] * len(depths))], [X])
    R0, t0 = np.eye(3)[None], np.array([[0.0, 0.0, D - r / 2]])
    c = np.array([(dev.width - 1) / 2.0, (dev.height - 1) / 2.0])
    near = np.argmin(np.linalg.norm(q - c - [10.0, 0.0], axis=1))  # about 10 px off the centre
    f = np.linalg.norm(q[near] - c) / np.arccos(-rays.directions[near, 2])
    start = adjust(KannalaBrandtAxial(dev.width, dev.height, f, f, *c), table, R0, t0, free_poses=False,
                   loss="squared", max_iterations=50)
    res = adjust(start.model, table, R0, t0, loss="squared", max_iterations=500, tolerance=1e-14)
    o, ok = res.model.rays(q)
    Rt, tt = res.R[0], res.t[0]
    oe, de = ((o.origins - tt) @ Rt) * flip, (o.directions @ Rt) * flip
    ang, dist = _line_errors(oe[ok], de[ok], rays.origins[ok], rays.directions[ok])
    return {"train_rms_px": _rms(res.errors_px), "params": res.model.params.tolist(),
            **banded({"rad": ang, "m": dist}, q, ok, dev)}


def run_noncentral(name: str, seeds: int, views: int) -> dict:
    build, max_angle = NONCENTRAL[name]
    dev = build()
    px = eval_pixels(dev)
    _, _, ok_dev = true_rays(dev, px)
    out = {"device": name, "kind": "axial", "views": views, "eval_pixels": int(ok_dev.sum()),
           "knots": NC_KNOTS, "start": NC_START, "smoothness": NC_SMOOTHNESS, "smoothness_grid": NC_SMOOTHNESS_GRID,
           "model": NC_MODEL, "distance": DISTANCE, "distances": DISTANCES, "mirror_radius": MIRROR_RADIUS}
    # the spline's representation of the device (fitted inside RIM, the corners' region)
    q = np.stack(np.meshgrid(np.arange(0.0, dev.width, 2.0), np.arange(0.0, dev.height, 2.0)), -1).reshape(-1, 2)
    c = np.array([(dev.width - 1) / 2.0, (dev.height - 1) / 2.0])
    r, okq = dev.rays(q)
    sel = np.flatnonzero(okq & (np.linalg.norm(q - c, axis=1) < RIM * dev.image_radius))
    if NC_MODEL == "kannala-brandt-axial":  # the parametric family's own representation, inside RIM too
        out["representation_kb_axial"] = kb_axial_representation(dev, q[sel], r[sel])
        print(f"  {name}: Kannala-Brandt axial representation {json.dumps(out['representation_kb_axial'])}")
    rep = SplineAxial.fit(q[sel], r[sel], dev.width, dev.height, np.zeros(3), np.array([0.0, 0.0, 1.0]),
                          grid=NC_KNOTS)
    ot, dt, okt = true_rays(dev, px)
    r, oke = rep.rays(px)
    ok = okt & oke
    ang, dist = _line_errors(r.origins[ok], r.directions[ok], ot[ok], dt[ok])
    out["representation"] = banded({"rad": ang, "m": dist}, px, ok, dev)
    runs = []
    for seed in range(-1, seeds):
        rng = np.random.default_rng(100 if seed < 0 else seed)
        cs, poses = board_views(simulate_corner_views, dev, views, rng, max_angle_rad=max_angle,
                                noise_px=0.0 if seed < 0 else NOISE_PX)
        cs, poses = inside_rim(cs, poses, dev)
        t0 = time.process_time()
        cal = noncentral_calibration(cs)
        cpu = time.process_time() - t0
        posed = np.flatnonzero(cal.posed)
        cam = cal.camera if hasattr(cal.camera, "in_domain") else _CentralAsRays(cal.camera)
        ang, dist, ok = noncentral_errors(cam, dev, px, cal.cam_from_target.R[posed],
                                          cal.cam_from_target.t[posed], poses.R[posed], poses.t[posed])
        # the central spline, scored the same way (its rays all start at its centre)
        cen = corner_calibration(cs, "spline", "unified")
        pc = np.flatnonzero(cen.posed)
        ang_c, dist_c, ok_c = noncentral_errors(_CentralAsRays(cen.camera), dev, px, cen.cam_from_target.R[pc],
                                                cen.cam_from_target.t[pc], poses.R[pc], poses.t[pc])
        # the floor: the true class on the same corners, scored on the spline's pixels
        fl, fposed = sphere_floor(cs, cal, poses, dev)
        ang_f, dist_f, ok_f = noncentral_errors(fl.model, dev, px[ok], fl.R, fl.t, poses.R[fposed], poses.t[fposed])
        row = {"seed": "noise-free" if seed < 0 else seed, "status": cal.status, "cpu_s": cpu,
               "axial_covered": float(ok.sum() / ok_dev.sum()), "axial_train_rms_px": cal.rms_px,
               "central_train_rms_px": cen.rms_px, "floor_train_rms_px": _rms(fl.errors_px),
               "central_candidates_train_rms_px": {c.model: c.train_rms_px for c in cen.candidates},
               "nc_setting": next((c.setting for c in cal.candidates if c.chosen), ""),
               "floor_params": fl.model.params.tolist(), "posed": int(len(posed)),
               **banded({"axial_rad": ang, "axial_m": dist}, px, ok, dev),
               **banded({"central_rad": ang_c, "central_m": dist_c}, px, ok_c, dev),
               **banded({"floor_rad": ang_f, "floor_m": dist_f}, px[ok], ok_f, dev)}
        ok_both = ok.copy()
        ok_both[ok] = ok_f  # the axial pixels the floor covers too (all, in practice)
        row.update(near_corners({"axial_rad": ang[ok_f], "axial_m": dist[ok_f], "floor_rad": ang_f, "floor_m": dist_f},
                                px, ok_both, dev, cs))
        row.update({k: v for k, v in near_corners({"central_rad": ang_c, "central_m": dist_c}, px, ok_c, dev, cs).items()
                    if k != "near_share"})
        if AUTO:
            row["auto"] = auto_row(cs, dev, px, poses)
        runs.append(row)
        print(f"  {name} seed {row['seed']}: {json.dumps(row)}", flush=True)
    out["runs"] = runs
    return out


#: the multi-camera rigs: one central spline per camera plus cam_from_rig
RIGS = ("stereo-rig", "three-camera-rig")


def run_rig(name: str, seeds: int, views: int) -> dict:
    """A rig from corners (:func:`raycam.calib.corners_rig.calibrate_rig_corners`) against the
    floor: its true class (a pinhole fx fy cx cy per camera and cam_from_rig) adjusted from the
    truth on the same corners; ray errors in the rig frame after the rigid motion of the board
    corners, on the pixels the spline rig covers."""
    from raycam.calib.corners_rig import SplineRig, _RigModel, calibrate_rig_corners, rig_table
    from raycam.sim.corner_views import simulate_rig_corner_views

    dev = sim.device(name)
    sub = list(zip(dev.x0, [c.width for c in dev.cams]))
    px = eval_pixels(dev)
    _, _, ok_dev = true_rays(dev, px)
    out = {"device": name, "kind": "rig", "views": views, "eval_pixels": int(ok_dev.sum())}
    runs = []
    for seed in range(-1, seeds):
        rng = np.random.default_rng(100 if seed < 0 else seed)
        cs, poses = board_views(simulate_rig_corner_views, dev, views, rng, max_angle_rad=0.5,
                                noise_px=0.0 if seed < 0 else NOISE_PX)
        t0 = time.process_time()
        cal = calibrate_rig_corners(cs, sub_images=sub, options=CornerOptions(candidates=("opencv5", "spline"),
                                                                              folds=FOLDS))
        cpu = time.process_time() - t0
        posed = np.flatnonzero(cal.posed)
        ang, dist, ok = noncentral_errors(cal.camera, dev, px, cal.rig_from_target.R[posed],
                                          cal.rig_from_target.t[posed], poses.R[posed], poses.t[posed])
        # the floor
        table, cam = rig_table([cs.views[j].pixels for j in posed], [cs.views[j].points for j in posed], sub)
        pins = [_Truncated(PinholeBrown(c.width, c.height, c.K[0, 0], c.K[1, 1], c.K[0, 2], c.K[1, 2],
                                    dist=(0.0,) * 5), 4) for c in dev.cams]
        cfr = [p.inverse() for p in dev.rig_from_cams]
        fl = adjust(_RigModel(pins, np.array([p.R for p in cfr]), np.array([p.t for p in cfr]), cam), table,
                    poses.R[posed], poses.t[posed], loss="squared", max_iterations=50, tolerance=1e-12)
        frig = SplineRig(tuple(fl.model.cameras), raycam.Pose(fl.model.R, fl.model.t, check=False),
                         np.array([x0 for x0, _ in sub], float), dev.width, dev.height)
        ang_f, dist_f, ok_f = noncentral_errors(frig, dev, px[ok], fl.R, fl.t, poses.R[posed], poses.t[posed])
        row = {"seed": "noise-free" if seed < 0 else seed, "status": cal.status, "cpu_s": cpu,
               "covered": float(ok.sum() / ok_dev.sum()), "train_rms_px": cal.rms_px,
               "floor_train_rms_px": _rms(fl.errors_px), "posed": int(len(posed)),
               "rig_rad": _rms(ang), "rig_m": _rms(dist), "floor_rad": _rms(ang_f), "floor_m": _rms(dist_f)}
        runs.append(row)
        print(f"  {name} seed {row['seed']}: {json.dumps(row)}", flush=True)
    out["runs"] = runs
    return out


#: also run ``calibrate_corners(model="auto")`` on the non-central device's corners (``--auto``)
AUTO = False


def auto_row(cs, dev, px, poses) -> dict:
    """What ``auto`` (default options) chooses on these corners, every candidate's held-out
    RMS (px; its state where not scored) and the chosen camera's ray errors as the others'."""
    from raycam.calib.corners import NONCENTRAL_CORNER_MODELS

    c0 = time.process_time()
    cal = raycam.calibrate_corners(cs)
    cpu = time.process_time() - c0
    posed = np.flatnonzero(cal.posed)
    cam = cal.camera if cal.model in NONCENTRAL_CORNER_MODELS else _CentralAsRays(cal.camera)
    ang, dist, ok = noncentral_errors(cam, dev, px, cal.cam_from_target.R[posed], cal.cam_from_target.t[posed],
                                      poses.R[posed], poses.t[posed])
    return {"model": cal.model, "chosen": next((c.label for c in cal.candidates if c.chosen), ""), "status": cal.status, "posed": f"{len(posed)}/{len(cal.posed)}", "cpu_s": cpu,
            "rejected": int(sum(int(r.sum()) for r in cal.rejected)), "warnings": list(cal.warnings),
            # the rejected corners' distance from the image centre, in image radii (the edge: 1)
            "rejected_r": [round(float(np.linalg.norm(v.pixels[r] - [(dev.width - 1) / 2, (dev.height - 1) / 2], axis=1)
                                       .max(initial=0.0)) / dev.image_radius, 3) for v, r in zip(cs.views, cal.rejected)
                           if r.any()],
            "heldout_px": {c.label: (c.heldout_rms_px if c.state == "scored" else c.state) for c in cal.candidates},
            **banded({"rad": ang, "m": dist}, px, ok, dev)}


class _CentralAsRays:
    """A central camera seen through rays / in_domain (origins at its centre); a parametric
    axial one (no ``in_domain``) through its own rays."""

    def __init__(self, cam):
        self.cam = cam

    def rays(self, pixels):
        if not getattr(self.cam, "central", True):
            return self.cam.rays(pixels)
        d, ok = self.cam.unproject(pixels)
        r = raycam.Rays.__new__(raycam.Rays)
        r.origins, r.directions = np.where(ok[:, None], 0.0, np.nan) * np.ones_like(d), d
        return r, ok

    def in_domain(self, pixels):
        if hasattr(self.cam, "in_domain"):
            return self.cam.in_domain(pixels)
        return self.cam.unproject(pixels)[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", default=",".join([*CENTRAL, *NONCENTRAL, *RIGS]))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-perpixel", action="store_true", help="skip the per-pixel calibrations")
    ap.add_argument("--knots", help="the spline's knot counts compared (default the corner route's)")
    ap.add_argument("--nc-knots", type=int, default=NC_KNOTS)
    ap.add_argument("--nc-smoothness", type=float, default=NC_SMOOTHNESS)
    ap.add_argument("--nc-model", default=NC_MODEL, choices=("spline-axial", "spline-noncentral", "kannala-brandt-axial"),
                    help="the spherical mirror's non-central model (its rows keep the names axial_*)")
    ap.add_argument("--nc-start", default=NC_START, help="the non-central start: central (its grid) or refit")
    ap.add_argument("--nc-smoothness-grid", help="comma-separated prior weights chosen from by cross-validation")
    ap.add_argument("--distance", type=float, default=DISTANCE,
                    help="the boards' distance from the camera (m); the non-central position errors at this depth too")
    ap.add_argument("--distances", help="comma-separated board distances (m), the views split over them "
                    "(instead of --distance; the non-central position errors still at --distance's depth)")
    ap.add_argument("--auto", action="store_true",
                    help="also run calibrate_corners(model='auto') on the non-central device's corners")
    ap.add_argument("--mirror-radius", type=float, default=MIRROR_RADIUS,
                    help="the spherical mirror's radius (m; its centre 0.15 m ahead of the pinhole)")
    ap.add_argument("--table", nargs="+", type=Path, help="only print the table of saved --json files")
    ap.add_argument("--where", action="store_true",
                    help="only the central devices' spline, own and floor errors by field angle, and their bias")
    args = ap.parse_args(argv)
    if args.table:
        print_tables(args.table)
        return 0
    if args.where:
        for name in args.devices.split(","):
            if name in CENTRAL:
                where_central(name, args.seeds, args.views)
        return 0
    globals()["NC_KNOTS"], globals()["NC_SMOOTHNESS"] = args.nc_knots, args.nc_smoothness
    globals()["NC_START"] = args.nc_start
    globals()["DISTANCE"] = globals()["DEPTH"] = args.distance
    globals()["MIRROR_RADIUS"] = args.mirror_radius
    globals()["AUTO"], globals()["NC_MODEL"] = args.auto, args.nc_model
    if args.distances:
        globals()["DISTANCES"] = tuple(float(d) for d in args.distances.split(","))
    if args.nc_smoothness_grid:
        globals()["NC_SMOOTHNESS_GRID"] = tuple(float(w) for w in args.nc_smoothness_grid.split(","))
    if args.knots:
        _corners.SPLINE_KNOTS = tuple(int(k) for k in args.knots.split(","))
        # the grid of settings the route fits and orders (built from SPLINE_KNOTS at import)
        _corners._SPLINE_GRID = tuple(f"knots={k} smoothness={s:g}" for k in _corners.SPLINE_KNOTS
                                      for s in _corners.SPLINE_SMOOTHNESS)
    meta = run_metadata()
    print(f"machine: {meta['cpu']}, commit {meta['commit']}, one thread; shared with other jobs")
    results = []
    for name in args.devices.split(","):
        t0 = time.time()
        if name in CENTRAL:
            res = run_central(name, args.seeds, args.views, not args.no_perpixel)
        elif name in RIGS:
            res = run_rig(name, args.seeds, args.views)
        else:
            res = run_noncentral(name, args.seeds, args.views)
        res["wall_s"] = time.time() - t0
        results.append(res)
        if args.json:
            tmp = args.json.with_suffix(".tmp")
            tmp.write_text(json.dumps({"meta": meta, "results": results}, indent=1))
            tmp.replace(args.json)
    print_summary(results)
    print_noncentral(results)
    print_near(results)
    print_auto(results)
    return 0


def _mc(rows, key):
    """Monte-Carlo RMS over the seeds that have ``key``."""
    v = [r[key] for r in rows if key in r and np.isfinite(r[key])]
    return float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")


def print_summary(results) -> None:
    """The central table: ray errors in mrad, RMS over seeds (Monte Carlo)."""
    print("\n| device | own model | noise-free own (rad) | noise-free spline (rad) | spline (mrad) | floor (mrad) | "
          "own (mrad) | spline / floor | per-pixel ok | per-pixel covers | spline / per-pixel on its pixels |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for r in results:
        if r["kind"] != "central":
            continue
        n = r["noisy"]
        pp = [x for x in n if "perpixel_rms_rad" in x]
        s, f = _mc(n, "spline_rms_rad"), _mc(n, "floor_rms_rad")
        nf = r.get("noise_free_own", {}).get("rms_rad", float("nan"))
        ns = r.get("noise_free_spline", {}).get("rms_rad", float("nan"))
        ratio_pp = (f"{_mc(pp, 'spline_on_perpixel_rms_rad') / _mc(pp, 'perpixel_rms_rad'):.2f} "
                    f"({1e3 * _mc(pp, 'spline_on_perpixel_rms_rad'):.3g} / {1e3 * _mc(pp, 'perpixel_rms_rad'):.3g})"
                    if pp else "-")
        print(f"| {r['device']} | {r['own']} | {nf:.1e} | {ns:.1e} | {1e3 * s:.3g} | {1e3 * f:.3g} | "
              f"{1e3 * _mc(n, 'own_rms_rad'):.3g} | {s / f:.2f} | {len(pp)}/{len(n)} | "
              f"{np.mean([x.get('perpixel_covered', 0.0) for x in n]):.2f} | {ratio_pp} |")


def print_noncentral(results) -> None:
    """The non-central and rig table: ray errors in mrad and mm (RMS over the seeds; the
    spherical mirror inside 80 % of its radius), the ratio to the floor."""
    print("\n| device | run | status | spline (mrad / mm) | floor (mrad / mm) | spline / floor | central spline (mrad / mm) | "
          "train RMS px spline / floor |")
    print("|---|---|---|---|---|---|---|---|")
    for r in results:
        if r["kind"] not in ("axial", "rig"):
            continue
        name = r["device"]
        if r.get("distances"):
            name += f" ({r.get('model', 'spline-axial')}, boards at {', '.join(f'{d:g}' for d in r['distances'])} m)"
        sfx = "_r<0.8" if r["kind"] == "axial" else ""
        pre = "axial_" if r["kind"] == "axial" else "rig_"
        for label, rows in (("noise-free", [x for x in r["runs"] if x["seed"] == "noise-free"]),
                            ("0.2 px (MC)", [x for x in r["runs"] if x["seed"] != "noise-free"])):
            if not rows:
                continue
            a, am = _mc(rows, f"{pre}rad{sfx}"), _mc(rows, f"{pre}m{sfx}")
            f, fm = _mc(rows, f"floor_rad{sfx}"), _mc(rows, f"floor_m{sfx}")
            c, cm = _mc(rows, f"central_rad{sfx}"), _mc(rows, f"central_m{sfx}")
            tr = _mc(rows, "axial_train_rms_px" if r["kind"] == "axial" else "train_rms_px")
            print(f"| {name} | {label} ({len(rows)}) | {','.join(sorted({x['status'] for x in rows}))} | "
                  f"{1e3 * a:.3g} / {1e3 * am:.3g} | {1e3 * f:.3g} / {1e3 * fm:.3g} | {a / f if f > 0 else float('nan'):.2f} | "
                  f"{1e3 * c:.3g} / {1e3 * cm:.3g} | {tr:.3g} / {_mc(rows, 'floor_train_rms_px'):.3g} |")


def _boards(r) -> str:
    """The device with its views and board distances."""
    return f"{r['device']} ({r['views']} views at {', '.join(f'{d:g}' for d in r.get('distances') or [r['distance']])} m)"


def print_near(results) -> None:
    """The spherical mirror's errors near its corners (``*_near``: RMS over the seeds)."""
    rows = [r for r in results if r["kind"] == "axial" and any("axial_rad_near" in x for x in r["runs"])]
    if not rows:
        return
    print(f"\n| device | run | pixels near corners (>= {NEAR_CORNERS} within {NEAR_PX:g} px, of r < 0.8) | "
          "spline near (mrad / mm) | floor near (mrad / mm) | spline / floor near | central spline near (mrad / mm) |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        for label, runs in (("noise-free", [x for x in r["runs"] if x["seed"] == "noise-free"]),
                            ("0.2 px (MC)", [x for x in r["runs"] if x["seed"] != "noise-free"])):
            if not runs:
                continue
            a, f = _mc(runs, "axial_rad_near"), _mc(runs, "floor_rad_near")
            print(f"| {_boards(r)} | {label} ({len(runs)}) | {np.mean([x['near_share'] for x in runs]):.2f} | "
                  f"{1e3 * a:.3g} / {1e3 * _mc(runs, 'axial_m_near'):.3g} | {1e3 * f:.3g} / {1e3 * _mc(runs, 'floor_m_near'):.3g} | "
                  f"{a / f if f > 0 else float('nan'):.2f} | {1e3 * _mc(runs, 'central_rad_near'):.3g} / "
                  f"{1e3 * _mc(runs, 'central_m_near'):.3g} |")


def print_auto(results) -> None:
    """``--auto``'s rows: the model ``auto`` chose, its rays (mrad / mm inside 80 % of the
    mirror's radius) and the held-out RMS (px) of the chosen and the central spline candidates."""
    rows = [(r, x) for r in results if r["kind"] == "axial" for x in r["runs"] if "auto" in x]
    if not rows:
        return
    print("\n| device | seed | auto chose (status, posed) | its rays (mrad / mm) | held-out px: chosen / spline / "
          "spline-axial / spline-noncentral | CPU s |")
    print("|---|---|---|---|---|---|")
    for r, x in rows:
        a = x["auto"]
        held = a["heldout_px"]
        spline = min((v for k, v in held.items() if (k == "spline" or k.startswith("spline (")) and isinstance(v, float)),
                     default=float("nan"))
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in (held.get(a["chosen"], "-"), spline,
                           *(next((v for k, v in held.items() if k.split(" (")[0] == m), "-")
                             for m in ("spline-axial", "spline-noncentral")))]
        print(f"| {_boards(r)} | {x['seed']} | {a['chosen']} ({a['status']}, {a['posed']}) | "
              f"{1e3 * a['rad_r<0.8']:.3g} / {1e3 * a['m_r<0.8']:.3g} | {' / '.join(cells)} | {a['cpu_s']:.1f} |")


def print_tables(paths) -> None:
    results = []
    for p in paths:
        results += json.loads(Path(p).read_text())["results"]
    print_summary(results)
    print_noncentral(results)
    print_near(results)
    print_auto(results)


if __name__ == "__main__":
    sys.exit(main())
