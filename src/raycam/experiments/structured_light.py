"""The seed's footnote 1 as one experiment: a flat screen showing coded patterns, against grid corners.

The seed obtains dense pixel -> object correspondences "by using a flat screen as calibration
grid and taking images of several black & white patterns that together uniquely encode the
position of pixels on the screen". This experiment runs that chain end to end on a simulated
device: for every pose of a calibration session the screen shows the Gray-code + phase-shift
sequence (:class:`raycam.capture.structured_light.ScreenPatterns`), the camera images are
rendered through the device's true rays with intensity noise
(:func:`~raycam.capture.structured_light.render_screen_patterns`), decoded
(:func:`~raycam.capture.structured_light.decode_screen_patterns`) and calibrated. The sparse
route sees the same poses as a 12 x 9 grid of corners (0.2 px detection noise) interpolated to
the same pixels (:func:`raycam.calib.correspondences_from_corners`). Both are compared against
the truth (:func:`raycam.experiments.evaluation.calibration_errors`).
"""

from __future__ import annotations

import numpy as np

from .common import GRID, markdown_table, text_table

__all__ = ["DEVICES", "run", "format_table", "to_markdown", "plot"]

#: (device, images): a central and a nearly central device
DEVICES = (("pinhole", 6), ("seed-fisheye", 16))
QUICK_DEVICES = (("pinhole", 4),)
#: screen pixel pitch (m) and the intensity noise of the captures (of a [0, 1] range)
PITCH = 0.0005
INTENSITY_NOISE = 0.02
CORNER_NOISE_PX = 0.2


def _dense_route(dev, grid, poses, rng, step: int):
    """Render, decode and collect the screen correspondences at the pixels of ``dev.pixels(step)``."""
    from ..capture import Correspondences, ImageCorrespondences
    from ..capture.structured_light import ScreenPatterns, decode_screen_patterns, render_screen_patterns
    from ..geometry import Pose

    s = grid.spacing
    size = ((grid.nx + 1) * s, (grid.ny + 1) * s)  # the board: its corner (-s, -s) is the screen origin
    patterns = ScreenPatterns(screen_width_px=int(round(size[0] / PITCH)), screen_height_px=int(round(size[1] / PITCH)))
    pp = dev.pixels(step)
    w, h = -(-dev.width // step), -(-dev.height // step)
    index = np.full((h, w), -1)
    index[(pp[:, 1] // step).astype(int), (pp[:, 0] // step).astype(int)] = np.arange(len(pp))
    grid_from_screen = Pose(np.eye(3), [-s, -s, 0.0])
    images, decoded = [], 0
    for pose in poses:
        with np.errstate(invalid="ignore"):  # pixels outside the mask have NaN rays
            caps, _ = render_screen_patterns(lambda q: dev.rays(q * step), w, h, pose @ grid_from_screen, patterns,
                                             PITCH, noise=INTENSITY_NOISE, rng=rng)
        code = decode_screen_patterns(caps, patterns)
        uv, X = code.correspondences(PITCH)
        ids = index[uv[:, 1].astype(int), uv[:, 0].astype(int)]
        keep = ids >= 0
        decoded += int(keep.sum())
        images.append(ImageCorrespondences(ids[keep], grid_from_screen.apply(X[keep])))
    corr = Correspondences(tuple(images), len(pp), planar=True, pixel_positions=pp,
                           metadata={"width": dev.width, "height": dev.height, "step": step, "route": "screen",
                                     "board_side": "-z"})  # the screen is seen from its front
    return corr, dict(patterns=len(patterns), decoded=decoded)


def _sparse_route(dev, grid, poses, rng, step: int):
    """Grid corners (pixel noise) interpolated to the same pixels."""
    from .. import sim
    from ..calib import correspondences_from_corners

    obs = sim.observe(dev, grid, poses, rng, dense=False, pixel_noise_px=CORNER_NOISE_PX)
    dets = []
    for ob in obs:
        ij = np.c_[ob.point_ids % grid.nx, ob.point_ids // grid.nx]
        dets.append((ob.pixels, ij, ob.points_target[:, :2]))
    corr = correspondences_from_corners(dets, dev.pixels(step),
                                        metadata={"width": dev.width, "height": dev.height, "step": step,
                                                  "route": "corners"})
    return corr, dict(corners=int(sum(len(o) for o in obs)))


def run(*, quick: bool = False, seed: int = 0, progress=None) -> list[dict]:
    """One row per device and route (screen patterns, grid corners): central calibration and its
    errors against the truth."""
    from .. import sim
    from ..calib.pipeline import calibrate
    from .evaluation import calibration_errors
    from .sessions import calibration_session

    rows = []
    step = 8 if quick else 4
    for name, n in (QUICK_DEVICES if quick else DEVICES):
        if progress:
            progress(f"structured light: {name} ({n} screen poses)")
        rng = np.random.default_rng(seed)
        dev, grid = sim.device(name), sim.PlanarGrid(**GRID)
        poses = calibration_session(dev, grid, n, rng, n_initial=min(4, n), distance_radii=(1.0, 2.5))
        for route, fn in (("screen patterns", _dense_route), ("grid corners", _sparse_route)):
            corr, info = fn(dev, grid, poses, np.random.default_rng([seed, 7]), step)
            cal = calibrate(corr, model="central")
            row = dict(device=name, route=route, images=n, success=cal.success, status=cal.status, **info)
            if cal.success:
                e = calibration_errors(cal, corr, dev, poses)
                row.update(calibrated=e["rays"], posed=e["images_posed"], rms_percent=cal.statistics.rms_percent,
                           ray_angle_deg=e["ray_angle_deg"]["median"], ray_angle_p90_deg=e["ray_angle_deg"]["p90"],
                           rotation_deg=e["rotation_deg"]["median"], ray_distance=e["ray_distance"]["median"])
            rows.append(row)
    return rows


def _header():
    return ["device", "route", "images posed", "calibrated pixels", "BA RMS (%)", "ray angle median / p90 (deg)",
            "ray-point distance median (mm)", "pose rot. median (deg)"]


def _cells(r):
    if not r["success"]:
        return [r["device"], r["route"], f"failed: {r['status']}"] + [None] * 5
    return [r["device"], r["route"], r["posed"], r["calibrated"], f"{r['rms_percent']:.3g}",
            f"{r['ray_angle_deg']:.3g} / {r['ray_angle_p90_deg']:.3g}", f"{1e3 * r['ray_distance']:.3g}",
            f"{r['rotation_deg']:.3g}"]


def format_table(rows: list[dict]) -> str:
    return text_table(_header(), [_cells(r) for r in rows], [14, 17, 8, 10, 10, 22, 12, 10])


def to_markdown(rows: list[dict]) -> str:
    return markdown_table(_header(), [_cells(r) for r in rows])


def plot(rows: list[dict], path) -> None:
    """Median and p90 ray angle error per device, screen patterns beside grid corners."""
    from .common import decimal_log_axis, pyplot, save_figure

    plt = pyplot()
    ok = [r for r in rows if r["success"]]
    devs = list(dict.fromkeys(r["device"] for r in ok))
    fig, ax = plt.subplots(figsize=(5, 3.4))
    for k, (route, c) in enumerate((("screen patterns", "tab:green"), ("grid corners", "tab:gray"))):
        med = [next((r["ray_angle_deg"] for r in ok if r["device"] == d and r["route"] == route), np.nan) for d in devs]
        p90 = [next((r["ray_angle_p90_deg"] for r in ok if r["device"] == d and r["route"] == route), np.nan)
               for d in devs]
        x = np.arange(len(devs)) + 0.38 * k - 0.19
        ax.bar(x, med, width=0.36, color=c, label=f"{route} (median; tick: p90)")
        ax.scatter(x, p90, marker="_", s=200, color="k")
    ax.set_xticks(range(len(devs)), devs)
    ax.set_yscale("log")
    decimal_log_axis(ax.yaxis)
    ax.grid(axis="y", alpha=0.3)
    ax.set_ylabel("ray angle error vs truth (deg)")
    ax.set_title("Footnote 1: structured-light screen vs grid corners", fontsize=9)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0), frameon=False)  # inside, it hid a p90 tick
    fig.tight_layout()
    save_figure(fig, path)
