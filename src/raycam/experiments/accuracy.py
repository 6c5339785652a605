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

from .common import markdown_table, pyplot, simulate_calibration, text_table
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


def plot(rows: list[dict], path) -> None:
    """Median ray angle error per device, central and non-central, at each noise level."""
    plt = pyplot()

    ok = [r for r in rows if r["success"]]
    devices = list(dict.fromkeys(r["device"] for r in ok))
    noises = sorted({r["noise_px"] for r in ok})
    fig, axes = plt.subplots(1, len(noises), figsize=(5 * len(noises), 3.8), squeeze=False)
    for ax, noise in zip(axes[0], noises):
        for k, (model, c) in enumerate((("central", "tab:blue"), ("noncentral", "tab:orange"))):
            vals = [next((max(r["ray_angle_deg"], 1e-12) for r in ok if r["device"] == d and r["model"] == model
                          and r["noise_px"] == noise), np.nan) for d in devices]
            ax.bar(np.arange(len(devices)) + 0.4 * k - 0.2, vals, width=0.4, color=c, label=model)
        ax.set_yscale("log")
        ax.set_xticks(range(len(devices)), devices, rotation=60, ha="right", fontsize=7)
        ax.set_title(f"pixel noise {noise:g} px", fontsize=9)
        ax.set_ylabel("median ray angle error (deg)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
