"""The seed's Figs. 5 and 6: structure from motion with hybrid camera setups, on calibrated cameras.

"Each camera was first calibrated individually using our approach of section 3. We then
estimated the relative pose of two cameras ... and manually defined matches. Then, 3D
structure was computed." Here every camera is first calibrated by raycam from its own
simulated session (the pinhole and the fisheye with the central model, the stereo rig as one
non-central camera), and the reconstruction uses only the calibrated rays
(:meth:`raycam.calib.Calibration.to_camera`), never the devices' true rays:

* Fig. 5: a pinhole and a fisheye;
* Fig. 6: a stereo system (one non-central camera: the motion has metric scale, and a scene
  point seen by both its cameras gives three rays) and a fisheye.

Matches are the true projections of a scene (two walls and a floor, 3-8 m away) with 0.3 px
noise; :func:`raycam.sfm.reconstruct_two_view` estimates the motion and the points. Errors are
against the truth expressed in the calibrated cameras' frames (each calibration's reference
grid): rotation, translation direction (and scale for Fig. 6), and the points after the
similarity (Fig. 5, scale unobservable) or rigid (Fig. 6) alignment, in % of the scene size.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Pose, so3_exp
from .common import markdown_table, pyplot, save_figure, text_table

__all__ = ["SETUPS", "run", "format_table", "to_markdown", "plot"]

#: (figure, camera 1, camera 2): the seed's two hybrid setups
SETUPS = (("Fig. 5", "pinhole", "seed-fisheye"), ("Fig. 6", "stereo-rig", "seed-fisheye"))
MATCH_NOISE_PX = 0.3
def _dev2_from_dev1() -> Pose:
    """Camera 2 0.6 m to the right of camera 1, turned 20 degrees towards camera 1's axis."""
    R = so3_exp([0.0, np.radians(-20.0), 0.0])
    return Pose(R, -R @ np.array([0.6, 0.0, 0.0]))


def _calibrated(name: str, rng: np.random.Generator, step: int, cache: dict | None):
    """(device, true poses, Calibration, GenericCamera) of ``name`` calibrated from its session."""
    from .. import sim
    from ..calib.pipeline import calibrate
    from .common import GRID, simulate_calibration
    from .seed_regime import SESSIONS, simulate
    from .table5 import rig_poses

    if name in SESSIONS:
        run = simulate(name, rng, step=step, images=12 if step > 4 else None)
        cal = calibrate(run.corr, model="central")
    elif name == "stereo-rig":
        run = simulate_calibration(name, 6, 0.2, rng, poses=rig_poses(6, rng, sim.PlanarGrid(**GRID)), step=step)
        cal = calibrate(run.corr, model="noncentral", rig_cameras=run.dev.camera_of(run.corr.pixel_positions))
    else:
        run = simulate_calibration(name, 6, 0.2, rng, step=step)
        cal = calibrate(run.corr, model="central")
    cam = cal.to_camera(run.corr, run.dev.width, run.dev.height) if cal.success else None
    return run, cal, cam


def _align(X: np.ndarray, Y: np.ndarray, scale: bool) -> np.ndarray:
    """X mapped onto Y by the least-squares similarity (``scale``) or rigid motion (Umeyama)."""
    mx, my = X.mean(0), Y.mean(0)
    A, B = X - mx, Y - my
    U, S, Vt = np.linalg.svd(B.T @ A)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / np.sum(A * A)) if scale else 1.0
    return s * A @ R.T + my


def run(*, quick: bool = False, seed: int = 0, progress=None, cache: dict | None = None) -> list[dict]:
    """One row per setup: calibrations, motion and structure errors against the truth."""
    from ..sfm import reconstruct_two_view
    from ..sim.two_view import hybrid_scene
    from ..sim.two_view import observe as observe_points

    step = 8 if quick else 4
    rows = []
    dev2_from_dev1 = _dev2_from_dev1()
    for fig, name1, name2 in SETUPS[:1] if quick else SETUPS:
        if progress:
            progress(f"hybrid SfM {fig}: calibrating {name1} and {name2}, then two-view reconstruction")
        rng = np.random.default_rng([seed, 56])
        run1, cal1, cam1 = _calibrated(name1, rng, step, cache)
        run2, cal2, cam2 = _calibrated(name2, rng, step, cache)
        row = dict(figure=fig, camera1=name1, camera2=name2, success=False, calibrated=(cal1.success, cal2.success))
        rows.append(row)
        if cam1 is None or cam2 is None:
            row["status"] = "calibration failed"
            continue
        X1 = hybrid_scene(rng, 300)  # device frame of camera 1
        q1, id1 = observe_points(run1.dev, X1, rng, MATCH_NOISE_PX)
        q2, id2 = observe_points(run2.dev, dev2_from_dev1.apply(X1), rng, MATCH_NOISE_PX)
        rec = reconstruct_two_view(cam1, cam2, q1, id1, q2, id2)
        row.update(success=rec.success, status=rec.degeneracy, scale_observable=rec.scale_observable,
                   scale_sigma=float(rec.relative_pose.scale_sigma),
                   matches=int(np.intersect1d(id1, id2).size), rms_angle_deg=float(np.degrees(rec.rms_angle_rad)))
        if not rec.success:
            continue
        # the truth in the calibrated frames (each calibration's reference grid)
        c1_from_dev1 = run1.poses[cal1.reference_image].inverse()
        c2_from_dev2 = run2.poses[cal2.reference_image].inverse()
        true = c2_from_dev2 @ dev2_from_dev1 @ c1_from_dev1.inverse()
        est = rec.cam2_from_cam1
        rot, _ = est.distance_to(true)
        # translation direction: of the centre of camera 2 in frame 1
        c_true, c_est = true.inverse().t, est.inverse().t
        cosang = c_true @ c_est / (np.linalg.norm(c_true) * np.linalg.norm(c_est))
        Xt = c1_from_dev1.apply(X1)
        ok = rec.valid
        Xa = _align(rec.points[ok], Xt[ok], scale=not rec.scale_observable)
        size = float(np.max(np.ptp(Xt[ok], axis=0)))
        row.update(points=int(ok.sum()), rotation_deg=float(np.degrees(rot)),
                   translation_dir_deg=float(np.degrees(np.arccos(np.clip(cosang, -1, 1)))),
                   baseline_ratio=float(np.linalg.norm(c_est) / np.linalg.norm(c_true)),
                   point_rms_percent=float(100 * np.sqrt(np.mean(np.sum((Xa - Xt[ok]) ** 2, axis=1))) / size),
                   # for the figure: camera 1's device frame (x right, z ahead)
                   _plot=dict(X=c1_from_dev1.inverse().apply(Xa), Xt=X1[ok], c1=np.zeros(3),
                              c2=dev2_from_dev1.inverse().t))
    return rows


def _header():
    return ["figure", "camera 1 + camera 2", "matches", "points", "scale", "rotation error (deg)",
            "translation direction error (deg)", "baseline ratio (est./true)", "point RMS after alignment (%)"]


def _cells(r):
    head = [r["figure"], f"{r['camera1']} + {r['camera2']}"]
    if not r["success"]:
        return head + [r.get("matches"), f"failed: {r.get('status')}"] + [None] * 5
    return head + [r["matches"], r["points"], _scale_cell(r),
                   f"{r['rotation_deg']:.3g}", f"{r['translation_dir_deg']:.3g}",
                   f"{r['baseline_ratio']:.4g}" if r["scale_observable"] else "-", f"{r['point_rms_percent']:.3g}"]


def _scale_cell(r) -> str:
    """"metric", or "up to scale" with the scale's relative standard deviation where the rays
    carry one (a non-central camera) but too little of it to claim (``max_scale_sigma``)."""
    if r["scale_observable"]:
        return "metric"
    sigma = r.get("scale_sigma", float("nan"))
    return f"up to scale (sigma {sigma:.2g})" if np.isfinite(sigma) else "up to scale"


def format_table(rows: list[dict]) -> str:
    return text_table(_header(), [_cells(r) for r in rows], [8, 28, 8, 7, 24, 10, 12, 12, 10])


def to_markdown(rows: list[dict]) -> str:
    return markdown_table(_header(), [_cells(r) for r in rows])


def plot(rows: list[dict], path) -> None:
    """Top views (x, z) of the reconstructed points (aligned) over the true ones, and the cameras."""
    plt = pyplot()
    ok = [r for r in rows if r["success"]]
    fig, axes = plt.subplots(1, max(len(ok), 1), figsize=(5 * max(len(ok), 1), 4.2), squeeze=False)
    for ax, r in zip(axes[0], ok):
        p = r["_plot"]
        ax.scatter(p["Xt"][:, 0], p["Xt"][:, 2], s=14, facecolors="none", edgecolors="0.6", label="true points")
        ax.scatter(p["X"][:, 0], p["X"][:, 2], s=4, color="tab:blue", label="reconstructed (aligned to the truth)")
        ax.scatter(*p["c1"][[0, 2]], marker="^", s=60, color="tab:red", label=f"camera 1 ({r['camera1']})")
        ax.scatter(*p["c2"][[0, 2]], marker="^", s=60, color="tab:green", label=f"camera 2 ({r['camera2']})")
        ax.set_aspect("equal")
        ax.set_xlabel("x (m, camera 1 frame)")
        ax.set_ylabel("z (m)")
        ax.set_title(f"{r['figure']}: {r['camera1']} + {r['camera2']}, point RMS {r['point_rms_percent']:.2g} %",
                     fontsize=9)
        ax.legend(fontsize=7, loc="lower center", bbox_to_anchor=(0.5, 0.1))  # between the cameras and the scene
    fig.tight_layout()
    save_figure(fig, path)
