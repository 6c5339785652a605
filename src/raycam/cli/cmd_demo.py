"""Simulate a non-central camera (the simulated three-camera rig, treated as ONE camera) at two
known positions looking at a random scene, triangulate every scene point from all the rays that see
it (up to six: three per position) with the n-ray mid-point method, and print the errors.

SYNOPSIS
    $ raycam demo
    $ raycam demo --points 5000 --noise-px 0.5 --seed 1
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ._args import seed

NAME = "demo"
HELP = "triangulate a simulated scene seen by a non-central camera and print the errors"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--points", type=int, default=2000, help="number of scene points (default 2000)")
    p.add_argument("--noise-px", type=float, default=0.5, help="pixel noise sigma (default 0.5)")
    p.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")


def _observe(device, device_from_world, X, noise_px, rng):
    """World-frame rays of every image of every scene point X (N,3) in ``device``.

    A rig sees a point once per sub-camera; each image gives one ray.
    """
    world_from_device = device_from_world.inverse()
    origins, directions, track = [], [], []
    for px, seen in device.project_all(device_from_world.apply(X)):
        noisy = px[seen] + noise_px * rng.normal(size=(int(seen.sum()), 2))
        rays, ok = device.rays(noisy)
        rays = rays[ok].transform(world_from_device)
        origins.append(rays.origins)
        directions.append(rays.directions)
        track.append(np.flatnonzero(seen)[ok])
    return np.concatenate(origins), np.concatenate(directions), np.concatenate(track)


#: the demo's largest scene (a few seconds)
MAX_POINTS = 1_000_000


def run(args: argparse.Namespace) -> int:
    from .. import sim, triangulate_midpoint
    from ..geometry import Pose

    if not 1 <= args.points <= MAX_POINTS:  # 1e8 points ran for minutes before running out of memory
        raise ValueError(f"--points must be positive and at most {MAX_POINTS}, got {args.points}")
    if not 0 <= args.noise_px < float("inf"):
        raise ValueError(f"--noise-px must be non-negative and finite, got {args.noise_px}")
    rng = np.random.default_rng(args.seed)
    device = sim.device("three-camera-rig")
    X = rng.uniform([-2.0, -1.5, 3.0], [2.0, 1.5, 8.0], size=(args.points, 3))
    positions = [Pose(), Pose.from_rotvec([0.0, 0.05, 0.0], [-0.4, 0.0, 0.1])]
    parts = [_observe(device, p, X, args.noise_px, rng) for p in positions]
    o = np.concatenate([p[0] for p in parts])
    d = np.concatenate([p[1] for p in parts])
    tr = np.concatenate([p[2] for p in parts])
    P, valid, rms = triangulate_midpoint(o, d, track=tr, n_points=len(X), return_rms=True)
    counts = np.bincount(tr, minlength=len(X))
    err = np.linalg.norm(P - X, axis=1)[valid]
    print(f"raycam demo: a non-central camera at 2 known positions: {device}")
    print(f"  scene points        {len(X)}  (depth 3-8 m)")
    print(f"  rays                {len(tr)}  (pixel noise {args.noise_px} px, {counts.max()} rays at most per point)")
    print(f"  triangulated        {valid.sum()}  (points seen by >= 2 rays)")
    if valid.any():
        print(f"  3D error  median    {np.median(err) * 1000:.2f} mm")
        print(f"            90 %      {np.percentile(err, 90) * 1000:.2f} mm")
        print(f"  ray-point RMS       {np.median(rms[valid]) * 1000:.2f} mm (median over points)")
        for k in range(2, counts.max() + 1):
            sel = valid & (counts == k)
            if sel.any():
                print(f"    {k} rays: {sel.sum():5d} points, median error {np.median(np.linalg.norm(P[sel] - X[sel], axis=1)) * 1000:.2f} mm")
        return 0
    # e.g. --noise-px 1e9 moves every pixel off the image: exit 0 said the demo had worked
    print("raycam demo: no point was triangulated (no point seen by two rays); nothing to measure", file=sys.stderr)
    return 1
