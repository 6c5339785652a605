"""Seed Table 3: bundle adjustment statistics, central (C) against non-central (NC) calibration,
plus what the seed could not show: the errors against the simulator's ground truth.

The fisheye, spherical and hyperbolic catadioptric cameras are the seed-regime devices
(``raycam.sim.SEED_DEVICES``), each calibrated from one session that covers most of its image
(:data:`raycam.experiments.seed_regime.SESSIONS`, dense structured-light correspondences with
pixel noise) with the central model and with the non-central model started from the central
solution; the seed's columns (images, rays, points, RMS) are then measured on the same
observations for both (:func:`raycam.experiments.seed_regime.common_residual`). The pinhole,
the three-camera rig (one non-central camera, the seed's "Multi-Cam") and the Eye+Pinhole
stand-in (a pinhole viewing a cornea-sized mirror sphere) use 3 images, as in the seed.
"""

from __future__ import annotations

import numpy as np

from .common import GRID, decimal_log_axis, failed_label, markdown_table, pyplot, save_figure, simulate_calibration

__all__ = ["DEVICES", "SEED", "run_device", "run_pair", "run", "findings", "format_table", "to_markdown", "plot"]

#: (label, raycam.sim device, images, models) as in the seed's Table 3; "pair": the central
#: calibration and the non-central one started from it (raycam.experiments.seed_regime)
DEVICES = (
    ("Pinhole", "pinhole", 3, ("central",)),
    ("Fisheye", "seed-fisheye", 23, "pair"),
    ("Sphere", "seed-spherical-mirror", 24, "pair"),
    ("Hyperbolic", "seed-hyperbolic-mirror", 24, "pair"),
    ("Multi-Cam", "three-camera-rig", 3, ("noncentral",)),  # the grid poses of Table 5
    ("Eye+Pinhole", "seed-eye-pinhole", 3, ("central",)),
    ("Omnivergent", "omnivergent", 16, "pair"),  # the seed's Fig. 1d; not in its Table 3
)
QUICK_DEVICES = (("Pinhole", "pinhole", 3, ("central", "noncentral")),
                 ("Sphere", "seed-spherical-mirror", 10, "pair"))
#: the seed's Table 3: (camera, model) -> (images, rays, points, RMS %)
SEED = {("Pinhole", "central"): (3, 217, 651, 0.04), ("Fisheye", "central"): (23, 508, 2314, 0.12),
        ("Fisheye", "noncentral"): (23, 342, 1712, 0.10), ("Sphere", "central"): (24, 380, 1441, 2.94),
        ("Sphere", "noncentral"): (24, 447, 1726, 0.37), ("Hyperbolic", "central"): (24, 293, 1020, 0.40),
        ("Hyperbolic", "noncentral"): (24, 190, 821, 0.34), ("Multi-Cam", "noncentral"): (3, 1156, 3468, 0.69),
        ("Eye+Pinhole", "central"): (3, 29, 57, 0.98)}


def _row(label: str, name: str, model: str, noise_px: float, seed: int, cal, sim_run) -> dict:
    """One Table 3 row: the seed's columns and the errors against the truth (None on failure)."""
    from .evaluation import calibration_errors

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
    return row


def run_device(label: str, name: str, n_images: int, models, noise_px: float, seed: int, *, step: int = 4,
               sim_run=None) -> list[dict]:
    """Calibrate one simulated session of ``name`` with each model; one row dict per model.

    Row keys: camera, device, model, noise_px, success, status, images, rays, points,
    rms_percent (the seed's columns), and the ground-truth errors of
    :func:`raycam.experiments.evaluation.calibration_errors` (ray angle in degrees, ray-point
    distance and pose errors), ``None`` where the calibration failed.
    """
    from ..calib.pipeline import calibrate

    if sim_run is None:
        sim_run = simulate_calibration(name, n_images, noise_px, np.random.default_rng(seed), step=step)
    rows = []
    for model in models:
        if model == "noncentral-rig":  # the rig start: each sub-camera's pixels labelled
            cal = calibrate(sim_run.corr, model="noncentral", rig_cameras=sim_run.dev.camera_of(sim_run.corr.pixel_positions))
        else:
            cal = calibrate(sim_run.corr, model=model)
        rows.append(_row(label, name, model, noise_px, seed, cal, sim_run))
    return rows


def run_pair(label: str, sim_run, seed: int, *, cals=None) -> list[dict]:
    """The central row and the non-central row (started from the central solution) of one
    session, both with the residual on the same observations (``common_*`` keys, the seed's
    columns) and the session's coverage (``coverage``). ``cals``: (central, noncentral) already
    computed by :func:`raycam.experiments.seed_regime.calibrate_pair`."""
    from .seed_regime import calibrate_pair, common_residual, coverage

    central, nc = calibrate_pair(sim_run.corr) if cals is None else cals
    common = common_residual(central, nc, sim_run.corr)
    cov = coverage(sim_run, (central, nc))
    rows = []
    for model, cal in (("central", central), ("noncentral", nc)):
        row = _row(label, sim_run.name, model, sim_run.noise_px, seed, cal, sim_run)
        row.update(coverage=cov, common_images=common["images"], common_rays=common["rays"],
                   common_points=common["points"], common_ratio=common["ratio"],
                   common_rms_percent=common[f"rms_percent_{model}"])
        rows.append(row)
    return rows


def run(*, quick: bool = False, seed: int = 0, noise_px: float = 0.2, devices=None, progress=None,
        cache: dict | None = None) -> list[dict]:
    """Table 3 for ``devices`` (default :data:`DEVICES`; ``quick``: 2 small ones) at ``noise_px``.

    Args:
        progress: called with one line per device (e.g. ``print``), or None.
        cache: a dict shared with :func:`raycam.experiments.table4.run`: the seed-regime
            sessions and calibrations are stored under the device name and reused there.
    """
    from .. import sim
    from .seed_regime import SESSIONS, calibrate_pair, simulate
    from .table5 import RIGS, rig_poses

    rows = []
    step = 6 if quick else 4
    for label, name, n, models in devices or (QUICK_DEVICES if quick else DEVICES):
        if progress:
            progress(f"table3: {label} ({name}, {n} images)")
        sim_run = None
        if name in RIGS:  # a session that sweeps the field of view does not suit a rig: Table 5's poses
            rng = np.random.default_rng(seed)
            poses = rig_poses(n, rng, sim.PlanarGrid(**GRID))
            sim_run = simulate_calibration(name, n, noise_px, rng, poses=poses, step=step)
        elif name in SESSIONS:
            key = (name, n, seed, noise_px, step)
            if cache is not None and key in cache:
                sim_run, cals = cache[key]
            else:
                sim_run = simulate(name, np.random.default_rng(seed), noise_px=noise_px, step=step, images=n)
                cals = calibrate_pair(sim_run.corr) if models == "pair" else None
                if cache is not None and cals is not None:
                    cache[key] = (sim_run, cals)
            if models == "pair":
                rows += run_pair(label, sim_run, seed, cals=cals)
                continue
        rows += run_device(label, name, n, models, noise_px, seed, step=step, sim_run=sim_run)
    return rows


def findings(rows: list[dict]) -> list[dict]:
    """The seed's Table 3 findings checked on ``rows``: one dict per finding with ``finding``,
    ``seed``, ``raycam`` (what was measured) and ``reproduced`` (bool)."""
    pairs = {}
    for r in rows:
        if "common_rms_percent" in r:
            pairs.setdefault(r["camera"], {})[r["model"]] = r
    out = []
    claims = {"Sphere": ("the non-central residual is significantly lower (C/NC >= 3)", lambda q: q >= 3.0),
              "Fisheye": ("C and NC residuals close (NC lower, C/NC < 1.5)", lambda q: 1.0 <= q < 1.5),
              "Hyperbolic": ("C and NC residuals close (NC lower, C/NC < 1.5)", lambda q: 1.0 <= q < 1.5)}
    if "Omnivergent" in pairs and pairs["Omnivergent"]["central"]["success"]:
        c, nc = pairs["Omnivergent"]["central"], pairs["Omnivergent"]["noncentral"]
        q = c["common_ratio"]
        out.append(dict(finding="(Fig. 1d, beyond Table 3) omnivergent: clearly non-central (C/NC >= 3)",
                        seed="not calibrated in the seed",
                        raycam=(f"C {c['common_rms_percent']:.3g} / NC {nc['common_rms_percent']:.3g} % (ratio {q:.2g}); "
                                f"on the same {c['common_images']} posed images; pose rot. median C "
                                f"{c['rotation_deg']:.3g}, NC {nc['rotation_deg']:.3g} deg"),
                        reproduced=bool(q >= 3.0), beyond=True))
    for cam, (text, ok) in claims.items():
        if cam not in pairs or "noncentral" not in pairs[cam]:
            continue
        c, nc = pairs[cam]["central"], pairs[cam]["noncentral"]
        sc, snc = SEED[(cam, "central")][3], SEED[(cam, "noncentral")][3]
        if not (c["success"] and nc["success"]):
            out.append(dict(finding=f"{cam}: {text}", seed=f"{sc} / {snc} %", raycam="calibration failed",
                            reproduced=False))
            continue
        q = c["common_ratio"]
        out.append(dict(finding=f"{cam}: {text}", seed=f"C {sc} / NC {snc} % (ratio {sc / snc:.2g})",
                        raycam=(f"C {c['common_rms_percent']:.3g} / NC {nc['common_rms_percent']:.3g} % "
                                f"(ratio {q:.2g}) on the same {c['common_images']} images, {c['common_rays']} rays"),
                        reproduced=bool(ok(q))))
    return out


def _tag(model: str) -> str:
    return "C" if model == "central" else "NC"


def _seed_cols(r: dict) -> list:
    seed = SEED.get((r["camera"], r["model"]))
    return list(seed) if seed else [None] * 4


def _ours(r: dict) -> list:
    """The seed's columns measured by raycam: on the common observations for C / NC pairs."""
    if "common_rms_percent" in r:
        return [r["common_images"], r["common_rays"], r["common_points"], r["common_rms_percent"]]
    return [r["images"], r["rays"], r["points"], r["rms_percent"]]


def _coverage(r: dict) -> str | None:
    cov = r.get("coverage")
    if not cov:
        return None
    return f"{100 * cov['observed']:.0f} % / {100 * cov.get('calibrated_' + r['model'], 0.0):.0f} %"


def format_table(rows: list[dict]) -> str:
    """The seed's layout (camera, images, rays, points, RMS %) beside the seed's RMS, with the truth errors."""
    out = [f"{'Camera':<20}{'Images':>7}{'Rays':>7}{'Points':>8}{'RMS':>8}{'seed':>7}   |{'ray angle':>10}{'pose rot':>10}"
           f"{'rot max':>9}  coverage",
           f"{'':<20}{'':>7}{'':>7}{'':>8}{'(%)':>8}{'(%)':>7}   |{'(deg)':>10}{'(deg)':>10}{'(deg)':>9}  obs./calib."]
    for r in rows:
        name = f"{r['camera']} ({_tag(r['model'])})"
        if not r["success"]:
            out.append(f"{name:<20}  failed: {r['status']}")
            continue
        im, ra, pt, rms = _ours(r)
        seed = _seed_cols(r)[3]
        out.append(f"{name:<20}{im:>7d}{ra:>7d}{pt:>8d}{rms:>8.3f}{'' if seed is None else seed:>7}   |"
                   f"{r['ray_angle_deg']:>10.3f}{r['rotation_deg']:>10.3f}{r['rotation_max_deg']:>9.2f}  "
                   f"{_coverage(r) or ''}")
    return "\n".join(out)


def to_markdown(rows: list[dict]) -> str:
    header = ["Camera", "seed Images", "seed Rays", "seed Points", "seed RMS (%)", "Images", "Rays", "Points",
              "RMS (%)", "own BA RMS (%)", "image observed / calibrated", "ray angle median (deg)",
              "pose rot. median / max (deg)"]
    body = []
    for r in rows:
        name = f"{r['camera']} ({_tag(r['model'])})"
        if not r["success"]:
            body.append([name] + _seed_cols(r) + [f"failed: {r['status']}"] + [None] * 7)
            continue
        body.append([name] + _seed_cols(r) + _ours(r) + [r["rms_percent"], _coverage(r), r["ray_angle_deg"],
                     f"{r['rotation_deg']:.3g} / {r['rotation_max_deg']:.3g}"])
    return markdown_table(header, body)


def plot(rows: list[dict], path) -> None:
    """Bars: the bundle adjustment's RMS (% of scene; the table's RMS column, with the seed's value
    as a black tick) and the median ray angle error against the truth, C beside NC; failed
    calibrations named in their slot (they were left out, unnoticed)."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    plt = pyplot()
    labels = [f"{r['camera']} ({_tag(r['model'])})" for r in rows]
    colors = ["tab:blue" if r["model"] == "central" else "tab:orange" for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.6))
    x = np.arange(len(rows))
    ok = np.array([bool(r["success"]) for r in rows], bool)
    ours = [_ours(r)[3] if r["success"] else np.nan for r in rows]
    ax[0].bar(x[ok], np.asarray(ours)[ok], color=np.asarray(colors)[ok])
    for i, r in enumerate(rows):
        seed = SEED.get((r["camera"], r["model"]))
        if seed is not None:
            ax[0].plot([i - 0.4, i + 0.4], [seed[3]] * 2, color="k", lw=2)
    ax[0].set_ylabel("BA RMS ray-point distance (% of scene)")
    ax[0].set_title("residual: what the seed measured (C / NC pairs on their common rays)", fontsize=9)
    ax[1].bar(x[ok], [max(r["ray_angle_deg"], 1e-12) for r in rows if r["success"]], color=np.asarray(colors)[ok])
    ax[1].set_ylabel("median ray angle error vs truth (deg)")
    ax[1].set_title("error against the simulator's truth (the seed could not measure it)", fontsize=9)
    for a in ax:
        a.set_yscale("log")
        decimal_log_axis(a.yaxis)
        a.set_xticks(x, labels, fontsize=8, rotation=55, ha="right", rotation_mode="anchor")
        a.grid(axis="y", alpha=0.3)
        for i in np.flatnonzero(~ok):
            failed_label(a, i, rows[i]["status"], color="0.3")
    key = [Patch(color="tab:blue", label="central (C)"), Patch(color="tab:orange", label="non-central (NC)"),
           Line2D([], [], color="k", lw=2, label="the seed's Table 3")]
    fig.suptitle("Table 3: bundle adjustment of the seed's cameras, central vs non-central", fontsize=10, y=0.99)
    fig.legend(handles=key, loc="upper center", bbox_to_anchor=(0.5, 0.95), ncol=3, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    save_figure(fig, path)
