"""Accuracy of the generic calibration on the simulators (issue 4, section 7).

For each device a calibration fits, one session of images is simulated once and observed
noise-free and with realistic pixel noise; both are calibrated with the central and the
non-central model. The errors are against the simulator's ground truth
(:func:`raycam.experiments.evaluation.calibration_errors`): the angle between recovered and
true rays, the distance of the recovered rays from the truly observed object points, and the
rotation and translation errors of the object poses relative to the reference image.
"""

from __future__ import annotations

import numpy as np

from .common import decimal_log_axis, failed_label, markdown_table, pyplot, save_figure, simulate_calibration, text_table
from .table3 import run_device

__all__ = ["DEVICES", "run", "format_table", "to_markdown", "plot"]

#: (device, images): every calibratable device with a 12 x 9 grid session
DEVICES = (("pinhole", 6), ("fisheye", 24), ("fisheye-noncentral", 24), ("spherical-mirror", 24),
           ("hyperbolic-mirror", 24), ("hyperbolic-mirror-misaligned", 24), ("parabolic-mirror", 24),
           ("stereo-rig", 6), ("three-camera-rig", 3))
QUICK_DEVICES = (("pinhole", 4),)
NOISES_PX = (0.0, 0.2)


def run(*, quick: bool = False, seed: int = 0, noises_px=NOISES_PX, progress=None) -> list[dict]:
    """Rows of :func:`raycam.experiments.table3.run_device` for every device, noise and model
    (``progress``: called with one line per device, or None)."""
    from .. import sim
    from .common import GRID, REACH
    from .sessions import calibration_session
    from .table5 import RIGS, rig_poses

    rows = []
    for name, n in (QUICK_DEVICES if quick else DEVICES):
        if progress:
            progress(f"accuracy: {name} ({n} images)")
        rng = np.random.default_rng(seed)
        try:
            if name in RIGS:
                poses = rig_poses(n, rng, sim.PlanarGrid(**GRID))
            else:
                poses = calibration_session(sim.device(name), sim.PlanarGrid(**GRID), n, rng, reach=REACH,
                                            n_initial=min(4, n))
        except ValueError as exc:  # no session for this device
            rows.append(dict(camera=name, device=name, model="-", noise_px=None, success=False,
                             status=f"no session: {exc}"))
            continue
        for noise in noises_px:
            sim_run = simulate_calibration(name, n, noise, rng, poses=poses, step=8 if quick else 4)
            models = ("central", "noncentral") + (("noncentral-rig",) if name in RIGS else ())
            rows += run_device(name, name, n, models, noise, seed, sim_run=sim_run)
    return rows


def _header():
    return ["device", "noise (px)", "model", "images posed", "calibrated pixels", "BA RMS (%)",
            "ray angle median / p90 (deg)", "ray-point distance median (mm)", "pose rot. median / max (deg)",
            "pose trans. median (mm)"]


def _cells(r: dict) -> list:
    if not r["success"]:
        return [r["device"], r.get("noise_px"), r["model"], f"failed: {r['status']}"] + [None] * 6
    return [r["device"], r["noise_px"], r["model"], r["posed"], r["calibrated"], f"{r['rms_percent']:.3g}",
            f"{r['ray_angle_deg']:.3g} / {r['ray_angle_p90_deg']:.3g}", f"{1e3 * r['ray_distance']:.3g}",
            f"{r['rotation_deg']:.3g} / {r['rotation_max_deg']:.3g}", f"{1e3 * r['translation']:.3g}"]


def format_table(rows: list[dict]) -> str:
    return text_table(_header(), [_cells(r) for r in rows], [30, 7, 11, 7, 8, 9, 20, 12, 20, 10])


def to_markdown(rows: list[dict]) -> str:
    return markdown_table(_header(), [_cells(r) for r in rows])


#: the noise-free errors that are 0 or below it are drawn at this floor, as "exact"
EXACT_DEG = 1e-6


def plot(rows: list[dict], path) -> None:
    """Median ray angle error per device and model (central, non-central, and the rig model where
    one was run), one panel per noise level, on a log scale. Errors below :data:`EXACT_DEG` (0 to
    rounding noise-free) are drawn on the "exact" line, not as bars down to an invented 1e-12;
    failed calibrations are named in their slot (they were empty)."""
    from matplotlib.lines import Line2D

    plt = pyplot()
    devices = list(dict.fromkeys(r["device"] for r in rows))
    noises = sorted({r["noise_px"] for r in rows})
    styles = {"central": ("tab:blue", "o"), "noncentral": ("tab:orange", "s"), "noncentral-rig": ("tab:green", "D")}
    models = [m for m in styles if any(r["model"] == m for r in rows)]
    width = 0.8 / max(len(models), 1)
    fig, axes = plt.subplots(1, len(noises), figsize=(6 * len(noises), 4.6), squeeze=False)
    for ax, noise in zip(axes[0], noises):
        exact = False
        for k, model in enumerate(models):
            c, marker = styles[model]
            for i, d in enumerate(devices):
                r = next((r for r in rows if r["device"] == d and r["model"] == model and r["noise_px"] == noise), None)
                if r is None:
                    continue
                xi = i + width * (k - (len(models) - 1) / 2)
                if not r["success"]:
                    failed_label(ax, xi, r["status"], color=c, fontsize=6.5)
                    continue
                err = float(r["ray_angle_deg"])
                exact |= err < EXACT_DEG
                ax.plot(xi, max(err, EXACT_DEG), marker, color=c, ms=6, mfc=c if err >= EXACT_DEG else "white")
        ax.set_yscale("log")
        if exact:
            ax.axhline(EXACT_DEG, color="0.5", lw=0.8, ls=":")
            ax.set_ylim(EXACT_DEG / 3, None)
        lo, hi = ax.get_ylim()
        decimal_log_axis(ax.yaxis, subs=(1.0, 2.0, 5.0) if hi / lo < 300 else (1.0,))
        ax.set_ylabel("median ray angle error vs truth (deg)")
        ax.set_xticks(range(len(devices)), devices, rotation=55, ha="right", rotation_mode="anchor", fontsize=8)
        ax.set_xlim(-0.6, len(devices) - 0.4)
        ax.grid(axis="y", alpha=0.3)
        ax.set_title(f"pixel noise {noise:g} px", fontsize=9)
    key = [Line2D([], [], ls="", marker=styles[m][1], color=styles[m][0], label=m) for m in models]
    key.append(Line2D([], [], ls="", marker="o", color="0.4", mfc="white",
                      label=f"exact (below {EXACT_DEG:g} deg)"))
    fig.suptitle("Calibration accuracy per device against the simulator's truth", fontsize=10, y=0.99)
    fig.legend(handles=key, loc="upper center", bbox_to_anchor=(0.5, 0.95), ncol=len(key), fontsize=8,
               frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 0.9))
    save_figure(fig, path)
