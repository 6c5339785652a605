"""The per-pixel model from a parametric start (issue 10 sections 1 and 2, branch w-perpixel).

1. ``ring``: 8 boards around the axis of a Kannala-Brandt camera, neighbours sharing 25-39
   sample pixels, noise-free: ``raycam.calibrate(model="central")`` from the linear start
   against ``start="parametric"`` (images posed, rays, largest ray angle error, time).
2. ``candidate``: the per-pixel candidate of ``calibrate_corners(model="auto")`` on a dense
   capture where its coverage screen passes (a static camera shooting each of 6 board poses 3
   times, noise-free), against Kannala-Brandt: held-out RMS, corners scored, time.

    PYTHONPATH=src python benchmarks/bench_perpixel_start.py [--only ring|candidate]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata  # noqa: E402


def ring():
    from raycam.calib.pipeline import calibrate
    from raycam.models import KannalaBrandt
    from raycam.sim.board_ring import board_correspondences, ring_poses

    cam = KannalaBrandt(320, 240, 120.0, 121.0, 161.0, 118.0, k=(0.05, -0.01, 0.002, 0.0))
    poses = ring_poses(np.random.default_rng(0), 8)
    corr = board_correspondences(cam, poses, 0.25)
    print("| start | images posed | rays | max ray error (rad) | wall s | CPU s |\n|---|---|---|---|---|---|")
    for start in ("linear", "parametric"):
        w, c = time.perf_counter(), time.process_time()
        cal = calibrate(corr, model="central", start=start)
        w, c = time.perf_counter() - w, time.process_time() - c
        ref = cal.reference_image
        d_true = cam.rays(cal.pixel_positions)[0].directions @ poses.R[ref]
        v = cal.valid
        err = np.linalg.norm(np.cross(cal.rays.directions[v], d_true[v]), axis=1).max()
        print(f"| {start} | {cal.posed.sum()}/{len(cal.posed)} | {v.sum()} | {err:.2e} | {w:.2f} | {c:.2f} |")


def candidate():
    import raycam.sim as sim
    from raycam.calib.corners import CornerOptions, calibrate_corners
    from raycam.capture.observations import CornerSet
    from raycam.models import SplineAxial
    from raycam.sim.corner_views import board_points, simulate_corner_views

    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.0)
    dev = SplineAxial.from_camera(dev, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=4).with_support(None)
    cs0, _ = simulate_corner_views(dev, 6, np.random.default_rng(5), board=board_points(20, 15, 0.03), distance=0.25,
                                   max_angle_rad=0.6, tilt_rad=0.6, noise_px=0.0, min_corners=20)
    hi = np.array([dev.width - 1.0, dev.height - 1.0]) - 10.0
    keep = [np.all((v.pixels >= 10.0) & (v.pixels <= hi), axis=1) for v in cs0.views]
    views = [(v.pixels[k], v.points[k]) for v, k in zip(cs0.views, keep)] * 3
    cs = CornerSet.from_arrays([p for p, _ in views], [x for _, x in views], image_size=cs0.image_size, units="m")
    w, c = time.perf_counter(), time.process_time()
    cal = calibrate_corners(cs, options=CornerOptions(candidates=("kannala-brandt", "per-pixel")))
    w, c = time.perf_counter() - w, time.process_time() - c
    print(f"{cs.n_corners} corners in {len(cs.views)} views; calibrate_corners {w:.1f} s wall, {c:.1f} s CPU; "
          f"chosen {cal.model}")
    print("| candidate | held-out RMS (all) | RMS over scored | scored / all | time s |\n|---|---|---|---|---|")
    for sc in cal.candidates:
        if sc.state == "scored":
            print(f"| {sc.label} | {sc.heldout_rms_px:.4g} | {sc.heldout_scored_rms_px:.4g} +- {sc.heldout_se_px:.2g} | "
                  f"{sc.heldout_scored}/{sc.heldout_total} | {sc.time_s:.1f} |")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", choices=("ring", "candidate"))
    a = ap.parse_args()
    print(run_metadata())
    if a.only in (None, "ring"):
        ring()
    if a.only in (None, "candidate"):
        candidate()
