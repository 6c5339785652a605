"""Simulate a non-central camera (a rig of three pinholes, treated as ONE camera) at two known
positions looking at a random scene, triangulate every scene point from all the rays that see
it (up to six: three per position) with the n-ray mid-point method, and print the errors.

SYNOPSIS
    $ raycam demo
    $ raycam demo --points 5000 --noise-px 0.5 --seed 1
"""

from __future__ import annotations

import argparse

import numpy as np

NAME = "demo"
HELP = "triangulate a simulated scene seen by a non-central camera and print the errors"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--points", type=int, default=2000, help="number of scene points (default 2000)")
    p.add_argument("--noise-px", type=float, default=0.5, help="pixel noise sigma (default 0.5)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")


def _rig():
    """Three 640x480 pinholes (f = 500 px) on a triangle of 0.3 m, looking roughly forward."""
    from ..geometry import Pose

    centres = np.array([[-0.15, 0.0, 0.0], [0.15, 0.0, 0.0], [0.0, -0.26, 0.0]])
    yaws = [0.25, -0.25, 0.0]
    cams = [Pose.from_rotvec([0.0, yaw, 0.0]).inverse() @ Pose(t=-c) for c, yaw in zip(centres, yaws)]
    K = np.array([[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])
    return cams, K


def _observe(rig_from_world, cams, K, X, noise_px, rng):
    """Rays (in the world frame) of every rig camera that sees X, with pixel noise."""
    origins, directions, track = [], [], []
    Xr = rig_from_world.apply(X)
    for cam_from_rig in cams:
        Xc = cam_from_rig.apply(Xr)
        px = (Xc @ K.T)[:, :2] / Xc[:, 2:]
        seen = (Xc[:, 2] > 0.1) & np.all((px >= 0) & (px <= [639, 479]), axis=1)
        px = px[seen] + noise_px * rng.normal(size=(seen.sum(), 2))
        d_cam = np.c_[px, np.ones(len(px))] @ np.linalg.inv(K).T
        world_from_cam = (cam_from_rig @ rig_from_world).inverse()
        origins.append(np.broadcast_to(world_from_cam.t, d_cam.shape))
        directions.append(world_from_cam.apply_rotation(d_cam))
        track.append(np.flatnonzero(seen))
    return np.concatenate(origins), np.concatenate(directions), np.concatenate(track)


def run(args: argparse.Namespace) -> int:
    from .. import triangulate_midpoint
    from ..geometry import Pose

    if args.points < 1:
        raise ValueError(f"--points must be positive, got {args.points}")
    if not args.noise_px >= 0:
        raise ValueError(f"--noise-px must be non-negative, got {args.noise_px}")
    rng = np.random.default_rng(args.seed)
    cams, K = _rig()
    X = rng.uniform([-2.0, -1.5, 3.0], [2.0, 1.5, 8.0], size=(args.points, 3))
    positions = [Pose(), Pose.from_rotvec([0.0, 0.05, 0.0], [-0.4, 0.0, 0.1])]
    parts = [_observe(p, cams, K, X, args.noise_px, rng) for p in positions]
    o = np.concatenate([p[0] for p in parts])
    d = np.concatenate([p[1] for p in parts])
    tr = np.concatenate([p[2] for p in parts])
    P, valid, rms = triangulate_midpoint(o, d, track=tr, n_points=len(X), return_rms=True)
    counts = np.bincount(tr, minlength=len(X))
    err = np.linalg.norm(P - X, axis=1)[valid]
    print("raycam demo: a non-central camera (3 pinholes as one camera) at 2 known positions")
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
