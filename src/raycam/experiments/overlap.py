"""Why the non-central model fails on sessions with little overlap (a measured limitation).

A non-central ray is a free line (4 DOF): two object points fit it exactly, so only pixels
seen in >= 3 images constrain it, and the points must spread along the ray. raycam's
non-central calibration of a (nearly) central device starts from the central model and keeps
the central ray where a pixel is seen in fewer than 3 posed images. When few pixels are seen
3+ times, the non-central bundle adjustment is nearly free: its residual drops below the
central one while poses drift by tens of degrees (overfitting in the strongest sense).

This study calibrates the same devices from sessions of three overlaps
(:func:`raycam.experiments.sessions.calibration_session` ``reach``: 0.8, its former default;
0.4, its current default used by ``raycam calibrate``; 0.3 with more images,
:data:`raycam.experiments.common.REACH`) and reports the share of pixels seen >= 3 times next
to the errors against the truth.
"""

from __future__ import annotations

import numpy as np

from .common import decimal_log_axis, failed_label, markdown_table, pyplot, save_figure, simulate_calibration, text_table
from .table3 import run_device

__all__ = ["SESSIONS", "DEVICES", "run", "format_table", "to_markdown", "plot"]

#: (reach, images): the former and the current default session, and the experiments' one
SESSIONS = ((0.8, 16), (0.4, 16), (0.3, 24))
DEVICES = ("fisheye", "spherical-mirror", "hyperbolic-mirror-misaligned")


def run(*, quick: bool = False, seed: int = 0, noise_px: float = 0.2, progress=None) -> list[dict]:
    rows = []
    for name in DEVICES[:1] if quick else DEVICES:
        for reach, n in SESSIONS:
            if progress:
                progress(f"overlap: {name}, reach {reach}")
            n = min(n, 12) if quick else n
            sim_run = simulate_calibration(name, n, noise_px, np.random.default_rng(seed), reach=reach,
                                           step=6 if quick else 4)
            seen = sim_run.corr.dense()[1].sum(axis=0)
            for r in run_device(name, name, n, ("central", "noncentral"), noise_px, seed, sim_run=sim_run):
                r.update(reach=reach, seen3=float(np.mean(seen >= 3)), seen_mean=float(seen.mean()))
                rows.append(r)
    return rows


def _header():
    return ["device", "reach", "images", "pixels seen >= 3 times", "model", "BA RMS (%)",
            "ray angle median / p90 (deg)", "pose rot. median / max (deg)"]


def _cells(r):
    head = [r["device"], r["reach"], r["images"] if r["success"] else None, f"{100 * r['seen3']:.0f} %", r["model"]]
    if not r["success"]:
        return head + [f"failed: {r['status']}", None, None]
    return head + [f"{r['rms_percent']:.3g}", f"{r['ray_angle_deg']:.3g} / {r['ray_angle_p90_deg']:.3g}",
                   f"{r['rotation_deg']:.3g} / {r['rotation_max_deg']:.3g}"]


def format_table(rows: list[dict]) -> str:
    return text_table(_header(), [_cells(r) for r in rows], [30, 7, 8, 12, 12, 12, 22, 20])


def to_markdown(rows: list[dict]) -> str:
    return markdown_table(_header(), [_cells(r) for r in rows])


def plot(rows: list[dict], path) -> None:
    """Median pose rotation error, C beside NC, per device and overlap (reach). Each bar sits in
    its own (device, reach) slot, a failed calibration named there: the non-central bars were
    drawn in the order of the successful rows, so one failure shifted every later one a slot
    left, under another device's label."""
    from matplotlib.patches import Patch

    plt = pyplot()
    slots = list(dict.fromkeys((r["device"], r["reach"]) for r in rows))
    fig, ax = plt.subplots(figsize=(max(7.0, 0.9 * len(slots) + 1.5), 4.4))
    styles = (("central", "tab:blue"), ("noncentral", "tab:orange"))
    for k, (model, c) in enumerate(styles):
        for i, slot in enumerate(slots):
            r = next((r for r in rows if (r["device"], r["reach"]) == slot and r["model"] == model), None)
            if r is None:
                continue
            xi = i + 0.4 * k - 0.2
            if r["success"]:
                ax.bar(xi, max(r["rotation_deg"], 1e-12), width=0.4, color=c)
            else:
                failed_label(ax, xi, r["status"], color=c)
    ax.set_xticks(range(len(slots)), [f"{d}\nreach {reach}" for d, reach in slots], fontsize=7, rotation=45,
                  ha="right", rotation_mode="anchor")
    ax.set_yscale("log")
    decimal_log_axis(ax.yaxis)
    ax.grid(axis="y", alpha=0.3)
    ax.set_ylabel("median pose rotation error (deg)")
    ax.legend(handles=[Patch(color=c, label=m) for m, c in styles], fontsize=7, loc="lower right",
              bbox_to_anchor=(1.0, 1.0), ncol=2, frameon=False)
    ax.set_title("session overlap and the non-central model (noise 0.2 px;\nreach: how far a new grid may "
                 "be from the used ones, in image radii)", fontsize=9, loc="left")
    fig.tight_layout()
    save_figure(fig, path)
