"""Seed Table 3: bundle adjustment statistics, central (C) against non-central (NC) calibration,
plus what the seed could not show: the errors against the simulator's ground truth.

Each device is calibrated from one simulated session (a 12 x 9 grid swept across the field of
view, dense structured-light correspondences with pixel noise) with both models, as the seed
did for its fisheye, spherical and hyperbolic catadioptric cameras; the pinhole and the
three-camera rig (one non-central camera, seed's "Multi-Cam") with 3 images as in the seed.
"""

from __future__ import annotations

import numpy as np

from .common import GRID, markdown_table, pyplot, simulate_calibration

__all__ = ["DEVICES", "run_device", "run", "format_table", "to_markdown", "plot"]

#: (label, raycam.sim device, images, models) as in the seed's Table 3
DEVICES = (
    ("Pinhole", "pinhole", 3, ("central",)),
    ("Fisheye", "fisheye", 23, ("central", "noncentral")),
    ("Sphere", "spherical-mirror", 24, ("central", "noncentral")),
    ("Hyperbolic (misaligned)", "hyperbolic-mirror-misaligned", 24, ("central", "noncentral")),
    ("Multi-Cam", "three-camera-rig", 3, ("noncentral",)),  # the grid poses of Table 5
)
QUICK_DEVICES = (("Pinhole", "pinhole", 3, ("central", "noncentral")),
                 ("Sphere", "spherical-mirror", 10, ("central", "noncentral")))


def run_device(label: str, name: str, n_images: int, models, noise_px: float, seed: int, *, step: int = 4,
               sim_run=None) -> list[dict]:
    """Calibrate one simulated session of ``name`` with each model; one row dict per model.

    Row keys: camera, device, model, noise_px, success, status, images, rays, points,
    rms_percent (the seed's columns), and the ground-truth errors of
    :func:`raycam.experiments.evaluation.calibration_errors` (ray angle in degrees, ray-point
    distance and pose errors), ``None`` where the calibration failed.
    """
    from ..calib.pipeline import calibrate
    from .evaluation import calibration_errors

    if sim_run is None:
        sim_run = simulate_calibration(name, n_images, noise_px, np.random.default_rng(seed), step=step)
    rows = []
    for model in models:
        if model == "noncentral-rig":  # the rig start: each sub-camera's pixels labelled
            cal = calibrate(sim_run.corr, model="noncentral", rig_cameras=sim_run.dev.camera_of(sim_run.corr.pixel_positions))
        else:
            cal = calibrate(sim_run.corr, model=model)
        row = dict(camera=label, device=name, model=model, noise_px=noise_px, seed=seed, success=cal.success,
                   status=cal.status, diagnosis=cal.diagnosis, images=None, rays=None, points=None,
                   rms_percent=None, calibrated=None, posed=None, ray_angle_deg=None, ray_angle_p90_deg=None,
                   ray_distance=None, rotation_deg=None, rotation_max_deg=None, translation=None, scene_size=None)
        if cal.success:
            s = cal.statistics
            e = calibration_errors(cal, sim_run.corr, sim_run.dev, sim_run.poses)
            row.update(images=s.images, rays=s.rays, points=s.points, rms_percent=s.rms_percent,
                       scene_size=s.scene_size, calibrated=e["rays"], posed=e["images_posed"],
                       ray_angle_deg=e["ray_angle_deg"]["median"], ray_angle_p90_deg=e["ray_angle_deg"]["p90"],
                       ray_distance=e["ray_distance"]["median"], rotation_deg=e["rotation_deg"]["median"],
                       rotation_max_deg=e["rotation_deg"]["max"], translation=e["translation"]["median"])
        rows.append(row)
    return rows


def run(*, quick: bool = False, seed: int = 0, noise_px: float = 0.2, devices=None) -> list[dict]:
    """Table 3 for ``devices`` (default :data:`DEVICES`; ``quick``: 2 small ones) at ``noise_px``."""
    from .. import sim
    from .table5 import RIGS, rig_poses

    rows = []
    for label, name, n, models in devices or (QUICK_DEVICES if quick else DEVICES):
        step = 6 if quick else 4
        sim_run = None
        if name in RIGS:  # a session that sweeps the field of view does not suit a rig: Table 5's poses
            rng = np.random.default_rng(seed)
            poses = rig_poses(n, rng, sim.PlanarGrid(**GRID))
            sim_run = simulate_calibration(name, n, noise_px, rng, poses=poses, step=step)
        rows += run_device(label, name, n, models, noise_px, seed, step=step, sim_run=sim_run)
    return rows


def _tag(model: str) -> str:
    return "C" if model == "central" else "NC"


def format_table(rows: list[dict]) -> str:
    """The seed's layout (camera, images, rays, points, RMS %) with the truth errors beside it."""
    out = [f"{'Camera':<30}{'Images':>7}{'Rays':>7}{'Points':>8}{'RMS':>8}   |{'ray angle':>10}{'pose rot':>10}"
           f"{'rot max':>9}",
           f"{'':<30}{'':>7}{'':>7}{'':>8}{'(%)':>8}   |{'(deg)':>10}{'(deg)':>10}{'(deg)':>9}"]
    for r in rows:
        name = f"{r['camera']} ({_tag(r['model'])})"
        if not r["success"]:
            out.append(f"{name:<30}  failed: {r['status']}")
            continue
        out.append(f"{name:<30}{r['images']:>7d}{r['rays']:>7d}{r['points']:>8d}{r['rms_percent']:>8.3f}   |"
                   f"{r['ray_angle_deg']:>10.3f}{r['rotation_deg']:>10.3f}{r['rotation_max_deg']:>9.2f}")
    return "\n".join(out)


def to_markdown(rows: list[dict]) -> str:
    header = ["Camera", "Images", "Rays", "Points", "RMS (%)", "ray angle median (deg)", "pose rot. median (deg)",
              "pose rot. max (deg)", "posed / calibrated pixels"]
    body = []
    for r in rows:
        name = f"{r['camera']} ({_tag(r['model'])})"
        if not r["success"]:
            body.append([name, f"failed: {r['status']}"] + [None] * 7)
            continue
        body.append([name, r["images"], r["rays"], r["points"], r["rms_percent"], r["ray_angle_deg"],
                     r["rotation_deg"], r["rotation_max_deg"], f"{r['posed']} / {r['calibrated']}"])
    return markdown_table(header, body)


def plot(rows: list[dict], path) -> None:
    """Bars: bundle-adjustment RMS (% of scene) and median ray angle error, C beside NC."""
    plt = pyplot()

    ok = [r for r in rows if r["success"]]
    labels = [f"{r['camera']}\n({_tag(r['model'])})" for r in ok]
    colors = ["tab:blue" if r["model"] == "central" else "tab:orange" for r in ok]
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].bar(range(len(ok)), [r["rms_percent"] for r in ok], color=colors)
    ax[0].set_ylabel("BA RMS ray-point distance (% of scene)")
    ax[1].bar(range(len(ok)), [max(r["ray_angle_deg"], 1e-12) for r in ok], color=colors)
    ax[1].set_ylabel("median ray angle error vs truth (deg)")
    ax[1].set_yscale("log")
    for a in ax:
        a.set_xticks(range(len(ok)), labels, fontsize=7)
    fig.suptitle("Table 3: residual (left, what the seed saw) and error against the truth (right); blue C, orange NC",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
