"""Seed Table 4: circle fits to grid points on a turntable, central against non-central model.

A grid on a turntable is imaged at several turntable positions: its poses are rotations
about one fixed (vertical) axis, so each grid point moves on a circle in 3D. The device is
calibrated from a separate session (both models); then the pose of every turntable grid is
estimated from the calibrated rays alone (:func:`raycam.pose.estimate_absolute_pose`, a
prediction, not a fit), one grid point is mapped by the estimated poses, and a least-squares
circle is fitted to its positions (:func:`raycam.experiments.common.fit_circle_3d`). The RMS
of the fit is given relative to the scene size (largest distance between calibration-grid
points), in percent, as in the seed.

The turntable: its axis is the device axis most perpendicular to the viewing direction of the
grid (camera y for the fisheye, the mirror axis z for the catadioptric devices), through a
point one grid radius behind the grid's centre; the grid starts at the pose of the first
calibration image and turns over +-35 degrees.
"""

from __future__ import annotations

import numpy as np

from ..geometry import Pose, so3_exp
from .common import fit_circle_3d, markdown_table, percent, pyplot, save_figure, simulate_calibration

__all__ = ["DEVICES", "SEED", "turntable_poses", "turntable_errors", "run", "findings", "format_table", "to_markdown", "plot"]

#: (label, device, calibration images, turntable grids) as in the seed's Table 4 (seed-regime devices)
DEVICES = (("Fisheye", "seed-fisheye", 23, 14), ("Spherical", "seed-spherical-mirror", 24, 19),
           ("Hyperbolic", "seed-hyperbolic-mirror", 24, 12))
QUICK_DEVICES = (("Spherical", "seed-spherical-mirror", 10, 7),)
#: the seed's Table 4: camera -> (grids, central circle RMS %, non-central circle RMS %)
SEED = {"Fisheye": (14, 0.64, 0.49), "Spherical": (19, 2.40, 1.60), "Hyperbolic": (12, 0.81, 1.17)}
#: the seed's conclusion per camera: the model that reconstructs better
SEED_WINNER = {"Fisheye": "noncentral", "Spherical": "noncentral", "Hyperbolic": "central"}
MAX_TURN_RAD = np.radians(35.0)
#: grid points per pose in the seed's data (Table 3: 60-100 points per image): the turntable
#: poses are also estimated from this many pixels per grid, to measure why the circle RMS of
#: dense correspondences is far below the seed's
SPARSE_POSE_POINTS = 80


def turntable_poses(cam_from_target0: Pose, target, n: int, *, max_turn_rad: float = MAX_TURN_RAD,
                    radius: float | None = None) -> tuple[list[Pose], np.ndarray, np.ndarray]:
    """``n`` poses ``cam_from_target`` of the grid on a turntable, and the axis (point, direction).

    Pose k is ``Rot(axis, theta_k) o cam_from_target0`` with ``theta_k`` evenly spread over
    ``[-max_turn_rad, max_turn_rad]``; the axis passes ``radius`` (default: the grid radius)
    behind the grid centre along the viewing direction, along the camera axis most
    perpendicular to it.
    """
    c0 = cam_from_target0.apply(target.center)
    view = c0 / np.linalg.norm(c0)
    e = np.eye(3)[int(np.argmin(np.abs(view)))]
    axis = e - (e @ view) * view
    axis /= np.linalg.norm(axis)
    point = c0 + (target.radius if radius is None else radius) * view
    poses = []
    for th in np.linspace(-max_turn_rad, max_turn_rad, n):
        Ra = so3_exp(th * axis)
        poses.append(Pose(Ra @ cam_from_target0.R, Ra @ (cam_from_target0.t - point) + point, check=False))
    return poses, point, axis


def turntable_errors(cal, corr, tt_obs, target, point_index: int, *, max_angle_rad: float = 0.01,
                     min_pixels: int = 20, pose_points: int | None = None) -> dict:
    """Poses of the turntable grids from the calibrated rays, and the circle fit of one point.

    Args:
        cal: a :class:`raycam.calib.pipeline.Calibration`; corr: its correspondences.
        tt_obs: dense :class:`raycam.sim.Observation` of the turntable grids (same pixel grid).
        target: the grid; point_index: the grid point whose circle is fitted.
        pose_points: pose each grid from at most this many of its calibrated pixels (a random
            subset, seeded by the grid's index), as from a grid's corners; None: all.

    Returns:
        dict: ``ref_from_grid`` (list of Pose or None per grid), ``positions`` ((k,3) of the
        point for the posed grids), ``circle`` (:class:`CircleFit` or None), ``grids`` (posed),
        ``rms_all_points``: RMS over every grid point of its circle fit's RMS (object units).
    """
    from ..pose import AbsolutePoseOptions, estimate_absolute_pose

    width = int(corr.metadata["width"])
    index = {int(v * width + u): i for i, (u, v) in enumerate(corr.pixel_positions.astype(np.int64))}
    o, d, ok = cal.rays.origins, cal.rays.directions, cal.valid
    poses = []
    for ob in tt_obs:
        idx = np.array([index.get(int(p), -1) for p in ob.pixel_ids], dtype=np.int64)
        sel = idx >= 0
        sel[sel] = ok[idx[sel]]
        if sel.sum() < min_pixels:
            poses.append(None)
            continue
        if pose_points is not None and sel.sum() > pose_points:
            keep = np.random.default_rng(ob.image_index).choice(np.flatnonzero(sel), pose_points, replace=False)
            sel = np.zeros_like(sel)
            sel[keep] = True
        res = estimate_absolute_pose(o[idx[sel]], d[idx[sel]], ob.points_target[sel],
                                     AbsolutePoseOptions(max_angle_rad=max_angle_rad, seed=ob.image_index))
        poses.append(res.cam_from_world if res.success else None)
    X = np.array([p.apply(target.points[point_index]) for p in poses if p is not None]).reshape(-1, 3)
    circle = fit_circle_3d(X) if len(X) >= 3 else None
    # every grid point's circle (the seed's "circle fits to grid points"): RMS over all of them
    posed = [p for p in poses if p is not None]
    rms_all = None
    if len(posed) >= 3:
        tracks = np.stack([p.apply(target.points) for p in posed], axis=1)  # (points, grids, 3)
        rms_all = float(np.sqrt(np.mean([fit_circle_3d(t).rms ** 2 for t in tracks])))
    return dict(ref_from_grid=poses, positions=X, circle=circle, grids=len(X), rms_all_points=rms_all)


def run(*, quick: bool = False, seed: int = 0, noise_px: float = 0.2, devices=None, progress=None,
        cache: dict | None = None) -> list[dict]:
    """One row per device and model: grids posed, circle RMS (% of scene), pose errors vs truth.

    Each device is calibrated from its seed-regime session
    (:func:`raycam.experiments.seed_regime.simulate`; other devices: the default session of
    :func:`~raycam.experiments.common.simulate_calibration`) with the central model and the
    non-central one started from it (:func:`~raycam.experiments.seed_regime.calibrate_pair`);
    the grid on the turntable starts at the pose of the session's first image.

    Args:
        devices: (label, device, calibration images, turntable grids) tuples, default
            :data:`DEVICES` (``quick``: :data:`QUICK_DEVICES`, every 6th pixel).
        progress: called with one line per device, or None.
        cache: shared with :func:`raycam.experiments.table3.run` (same sessions, same calibrations).
    """
    from .. import sim
    from .seed_regime import SESSIONS, calibrate_pair, simulate

    rows = []
    step = 6 if quick else 4
    for label, name, n_cal, n_tt in devices or (QUICK_DEVICES if quick else DEVICES):
        if progress:
            progress(f"table4: {label} ({name}, {n_cal} calibration images, {n_tt} turntable grids)")
        key = (name, n_cal, seed, noise_px, step)
        if cache is not None and key in cache:
            run_, cals = cache[key]
        else:
            rng = np.random.default_rng(seed)
            run_ = (simulate(name, rng, noise_px=noise_px, step=step, images=n_cal) if name in SESSIONS
                    else simulate_calibration(name, n_cal, noise_px, rng, step=step))
            cals = calibrate_pair(run_.corr)
            if cache is not None:
                cache[key] = (run_, cals)
        rng = np.random.default_rng([seed, 4])
        tt, _, _ = turntable_poses(run_.poses[0], run_.target, n_tt)
        tt_obs = sim.observe(run_.dev, run_.target, tt, rng, dense=True, step=step, pixel_noise_px=noise_px)
        point = int(np.argmax(np.linalg.norm(run_.target.points - run_.target.center, axis=1)))  # a corner
        for model, cal in zip(("central", "noncentral"), cals):
            row = dict(camera=label, device=name, model=model, noise_px=noise_px, success=cal.success,
                       status=cal.status, grids=0, circle_rms_percent=None, corner_rms_percent=None,
                       rotation_deg=None, rotation_max_deg=None, positions=None, circle=None, ba_rms_percent=None,
                       sparse_circle_rms_percent=None)
            if cal.success:
                e = turntable_errors(cal, run_.corr, tt_obs, run_.target, point)
                ref = run_.poses[cal.reference_image]
                rot = [np.degrees((ref.inverse() @ t).distance_to(p)[0]) for t, p in zip(tt, e["ref_from_grid"])
                       if p is not None]
                size = cal.statistics.scene_size
                row.update(grids=e["grids"], positions=e["positions"], circle=e["circle"],
                           ba_rms_percent=cal.statistics.rms_percent,
                           circle_rms_percent=None if e["rms_all_points"] is None else percent(e["rms_all_points"], size),
                           corner_rms_percent=None if e["circle"] is None else percent(e["circle"].rms, size),
                           rotation_deg=float(np.median(rot)) if rot else None,
                           rotation_max_deg=float(np.max(rot)) if rot else None)
                sparse = turntable_errors(cal, run_.corr, tt_obs, run_.target, point, pose_points=SPARSE_POSE_POINTS)
                row["sparse_circle_rms_percent"] = (None if sparse["rms_all_points"] is None
                                                    else percent(sparse["rms_all_points"], size))
            rows.append(row)
    return rows


def findings(rows: list[dict]) -> list[dict]:
    """The seed's Table 4 conclusions checked on ``rows`` (which model gives the lower circle RMS)."""
    out = []
    for cam, m in _by_device(rows).items():
        if cam not in SEED:
            continue
        c, nc = m.get("central"), m.get("noncentral")
        _, sc, snc = SEED[cam]
        want = SEED_WINNER[cam]
        if not (c and nc and c["circle_rms_percent"] is not None and nc["circle_rms_percent"] is not None):
            out.append(dict(finding=f"{cam}: {want} reconstructs better", seed=f"C {sc} / NC {snc} %",
                            raycam="no circle fit (a calibration failed or too few grids posed)", reproduced=False))
            continue
        got = "noncentral" if nc["circle_rms_percent"] < c["circle_rms_percent"] else "central"
        out.append(dict(finding=f"{cam}: the {want} model reconstructs better", seed=f"C {sc} / NC {snc} %",
                        raycam=(f"C {c['circle_rms_percent']:.3g} / NC {nc['circle_rms_percent']:.3g} % "
                                f"({c['grids']} / {nc['grids']} grids posed; pose rot. median C "
                                f"{c['rotation_deg']:.3g}, NC {nc['rotation_deg']:.3g} deg vs truth)"),
                        reproduced=got == want, winner=got))
    return out


def _by_device(rows):
    out = {}
    for r in rows:
        out.setdefault(r["camera"], {})[r["model"]] = r
    return out


def format_table(rows: list[dict]) -> str:
    lines = [f"{'Camera':<26}{'Grids':>6}{'Central':>10}{'Non-Central':>13}   | pose rot. median / max vs truth (deg): C, NC"]
    for cam, m in _by_device(rows).items():
        c, nc = m.get("central"), m.get("noncentral")
        f = (lambda r: "failed" if r is None or r["circle_rms_percent"] is None else f"{r['circle_rms_percent']:.3f}")
        g = (lambda r: "-" if r is None or r["rotation_deg"] is None else
             f"{r['rotation_deg']:.3f} / {r['rotation_max_deg']:.2f}")
        lines.append(f"{cam:<26}{max(c['grids'], nc['grids']):>6d}{f(c):>10}{f(nc):>13}   | {g(c)}, {g(nc)}"
                     f"  (grids posed C {c['grids']}, NC {nc['grids']})")
    return "\n".join(lines)


def to_markdown(rows: list[dict]) -> str:
    """The seed's Table 4 columns beside raycam's, with the pose errors against the truth."""
    body = []
    for cam, m in _by_device(rows).items():
        c, nc = m["central"], m["noncentral"]
        sg, sc, snc = SEED.get(cam, (None, None, None))
        body.append([cam, sg, sc, snc, f"{c['grids']} / {nc['grids']}", c["circle_rms_percent"],
                     nc["circle_rms_percent"], c["sparse_circle_rms_percent"], nc["sparse_circle_rms_percent"],
                     c["corner_rms_percent"], nc["corner_rms_percent"],
                     None if c["rotation_deg"] is None else f"{c['rotation_deg']:.3g} / {c['rotation_max_deg']:.3g}",
                     None if nc["rotation_deg"] is None else f"{nc['rotation_deg']:.3g} / {nc['rotation_max_deg']:.3g}"])
    return markdown_table(["Camera", "seed Grids", "seed Central (%)", "seed Non-Central (%)", "Grids posed (C / NC)",
                           "Central (%)", "Non-Central (%)", f"C, {SPARSE_POSE_POINTS} points per pose (%)",
                           f"NC, {SPARSE_POSE_POINTS} points per pose (%)", "corner C (%)", "corner NC (%)",
                           "C pose rot. median / max (deg)", "NC pose rot. median / max (deg)"], body)


def plot(rows: list[dict], path) -> None:
    """Per device, in the plane of the fitted circle (true proportions): the grid point's
    positions from the estimated poses and the fitted circles, central and non-central (seed
    Fig. 3, bottom right). In 3D with unequal axes the circles were drawn as ellipses or, seen
    edge-on, as lines; the two models' markers hid each other."""
    plt = pyplot()

    devs = _by_device(rows)
    fig, axes = plt.subplots(1, max(len(devs), 1), figsize=(max(5.0, 4.4 * len(devs)), 5.2), squeeze=False)
    styles = {"central": ("tab:blue", "o"), "noncentral": ("tab:orange", "x")}
    for ax, (cam, m) in zip(axes[0], devs.items()):
        fitted = [m[k] for k in ("noncentral", "central") if m.get(k) is not None and m[k]["circle"] is not None]
        if not fitted:
            ax.text(0.5, 0.5, "no circle fitted", ha="center", va="center", transform=ax.transAxes)
            ax.set_title(cam, fontsize=9)
            continue
        ref = fitted[0]["circle"]  # one plane for both models, so that they overlay
        e1 = np.cross(ref.normal, [1.0, 0, 0] if abs(ref.normal[0]) < 0.9 else [0, 1.0, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(ref.normal, e1)
        for model, (c, marker) in styles.items():
            r = m.get(model)
            if r is None or r["circle"] is None:
                continue
            X, cf = r["positions"], r["circle"]
            rel = X - ref.centre
            look = dict(facecolors="none", edgecolors=c) if marker == "o" else dict(color=c)
            ax.scatter(rel @ e1, rel @ e2, s=22, marker=marker, lw=0.9, **look,
                       label=f"{model}: this point's circle RMS {r['corner_rms_percent']:.3g} %"
                       + ("" if r["circle_rms_percent"] is None else f"\n  (all points {r['circle_rms_percent']:.3g} %)"))
            t = np.linspace(0, 2 * np.pi, 361)
            C = cf.centre + cf.radius * (np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2)
            ax.plot((C - ref.centre) @ e1, (C - ref.centre) @ e2, color=c, lw=0.8)
        ax.plot([0], [0], "+", color="0.4", ms=8)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_xlabel("in the circle's plane, e1 (m)", fontsize=8)
        ax.set_ylabel("e2 (m)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
        ax.set_title(cam, fontsize=9)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), frameon=False)
    # two lines: the title fits above a single device's panel
    fig.suptitle("Table 4: a grid corner on a turntable, its positions from the estimated poses\n"
                 "and the fitted circle, in its plane (+: the centre; RMS in % of the scene size)", fontsize=9)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
