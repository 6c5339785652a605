"""Accuracy of the linear calibration methods and of the sparse-target interpolation.

Prints the tables of docs/calibration_linear.md (markdown). Seeded, single-threaded BLAS.

    PYTHONPATH=src python benchmarks/calib_linear_accuracy.py [--trials 10]

The test-data generators live in tests/calib (_calib_sim.py: central / axial / non-central
ray sets with planar grids, 3D point clouds and polyhedral corners; _fisheye_sim.py: an
equidistant fisheye and a checkerboard); the simulator package is not used.
"""

from __future__ import annotations

import argparse
import collections
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "calib"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from common import run_metadata, single_thread, time_call  # noqa: E402

single_thread()

from _calib_sim import cloud_data, corner_data, overlapping_poses, planar_data, pose_errors, ray_errors  # noqa: E402
from _fisheye_sim import Fisheye, board, board_poses, detect, sample_pixels, true_points  # noqa: E402

import raycam.sim as sim  # noqa: E402
from raycam.calib import (  # noqa: E402
    calibrate_axial_3d,
    calibrate_axial_planar,
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_linear,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
    correspondences_from_corners,
    interpolate_corners,
)

CASES = [
    ("non-central 3D", calibrate_noncentral_3d, lambda r, s: cloud_data(r, "rig3", 300, sigma=s)),
    ("non-central 3D (corner object)", calibrate_noncentral_3d, lambda r, s: corner_data(r, "noncentral", 400, sigma=s)),
    ("central 3D", calibrate_central_3d, lambda r, s: cloud_data(r, "central", 300, 2, sigma=s)),
    ("non-central planar", calibrate_noncentral_planar, lambda r, s: planar_data(r, "rig3", 300, sigma=s)),
    ("central planar (4 grids)", calibrate_central_planar, lambda r, s: planar_data(r, "central", 300, 4, sigma=s)),
    ("axial 3D, 2-camera rig", calibrate_axial_3d, lambda r, s: cloud_data(r, "rig2", 300, sigma=s)),
    ("axial 3D, axial rays", calibrate_axial_3d, lambda r, s: cloud_data(r, "axial", 300, sigma=s)),
    ("axial 3D on a central camera", calibrate_axial_3d, lambda r, s: cloud_data(r, "central", 300, sigma=s)),
    ("axial planar, 2-camera rig", calibrate_axial_planar, lambda r, s: planar_data(r, "rig2", 300, sigma=s)),
    ("axial planar, axial rays", calibrate_axial_planar, lambda r, s: planar_data(r, "axial", 300, sigma=s)),
]


def accuracy(trials: int) -> None:
    print("## Accuracy (scene ~5 units deep; sigma = noise on the object points, same units)\n")
    print("| method | sigma | ok | rotation (deg) | translation | ray angle (deg) | ray distance | gap s_N/s_N-1 |")
    print("|---|---|---|---|---|---|---|---|")
    for name, fn, make in CASES:
        for sigma in ((0.0, 1e-5, 1e-4, 1e-3) if fn is calibrate_axial_planar else (0.0, 1e-4, 1e-3)):
            rng = np.random.default_rng(1)
            errs, gaps, n_ok = [], [], 0
            for _ in range(trials):
                d = make(rng, sigma)
                res = fn(list(d.points), d.valid)
                if not res.ok:
                    continue
                n_ok += 1
                errs.append([np.degrees(pose_errors(res, d)[0]), pose_errors(res, d)[1],
                             np.degrees(ray_errors(res, d)[0]), ray_errors(res, d)[1]])
                gaps.append(res.gap_ratio)
            if not errs:
                print(f"| {name} | {sigma:g} | 0/{trials} | - | - | - | - | - |")
                continue
            e = np.array(errs)
            agg = e.max(axis=0) if sigma == 0 else np.median(e, axis=0)
            label = "max" if sigma == 0 else "median"
            print(f"| {name} | {sigma:g} ({label}) | {n_ok}/{trials} | {agg[0]:.2g} | {agg[1]:.2g} | {agg[2]:.2g} | "
                  f"{agg[3]:.2g} | {np.median(gaps):.2g} |")
    print()


DEGEN = [
    ("central camera -> non-central 3D", calibrate_noncentral_3d, lambda r: cloud_data(r, "central")),
    ("2-camera rig (axial) -> non-central 3D", calibrate_noncentral_3d, lambda r: cloud_data(r, "rig2")),
    ("axial rays -> non-central 3D", calibrate_noncentral_3d, lambda r: cloud_data(r, "axial")),
    ("axial rays, sigma 1e-3 -> non-central 3D", calibrate_noncentral_3d, lambda r: cloud_data(r, "axial", sigma=1e-3)),
    ("central camera -> non-central planar", calibrate_noncentral_planar, lambda r: planar_data(r, "central")),
    ("axial rays -> non-central planar", calibrate_noncentral_planar, lambda r: planar_data(r, "axial")),
    ("two-plane object -> non-central 3D", calibrate_noncentral_3d, lambda r: corner_data(r, "noncentral", faces=2)),
    ("two-plane object -> axial 3D", calibrate_axial_3d, lambda r: corner_data(r, "noncentral", faces=2)),
    ("grid 1 parallel to grid 0 -> central planar", calibrate_central_planar,
     lambda r: planar_data(r, "central", parallel=((1, 0),))),
    ("grids 1, 2 parallel -> central planar", calibrate_central_planar, lambda r: planar_data(r, "central", parallel=((2, 1),))),
    ("grid 1 parallel to grid 0 -> non-central planar", calibrate_noncentral_planar,
     lambda r: planar_data(r, "noncentral", parallel=((1, 0),))),
    ("grids 1, 2 parallel -> non-central planar", calibrate_noncentral_planar,
     lambda r: planar_data(r, "noncentral", parallel=((2, 1),))),
    ("22 pixels -> non-central 3D", calibrate_noncentral_3d, lambda r: cloud_data(r, "noncentral", 22)),
]


def degeneracies(trials: int) -> None:
    print("## Degeneracies: statuses over seeded trials\n")
    print("| input | statuses (count) | nullity |")
    print("|---|---|---|")
    for name, fn, make in DEGEN:
        rng = np.random.default_rng(2)
        st, nul = collections.Counter(), collections.Counter()
        for _ in range(trials):
            d = make(rng)
            res = fn(list(d.points), d.valid)
            st[res.status] += 1
            nul[res.nullity] += 1
        print(f"| {name} | {', '.join(f'{k} {v}' for k, v in st.most_common())} | "
              f"{', '.join(f'{k}: {v}' for k, v in sorted(nul.items()))} |")
    print()


def sparse(trials: int) -> None:
    cam = Fisheye()
    gi, op = board()
    print("## Sparse targets on an equidistant fisheye (f = 300 px, 1000 x 1000, 190 deg; 11 x 8 corners, "
          "30 mm squares, board at 0.2-0.3 m)\n")
    print("Per-pixel object-point error against the exact ray/board intersection, pixels every 5 px.\n")
    print("| method | corner noise (px) | median (mm) | RMS (mm) | max (mm) | median / square |")
    print("|---|---|---|---|---|---|")
    pix = sample_pixels(cam, 5)
    for sigma_px in (0.0, 0.1):
        for method in ("homography", "poly"):
            rng = np.random.default_rng(3)
            e = []
            for pose in board_poses(rng, trials):
                X, on = true_points(cam, pose, pix)
                Y, ok = interpolate_corners(*detect(cam, pose, gi, op, sigma_px, rng), pix, method=method)
                both = ok & on
                e.append(np.linalg.norm(Y[both] - X[both], axis=1))
            e = np.concatenate(e) * 1e3
            print(f"| {method} | {sigma_px:g} | {np.median(e):.3g} | {np.sqrt(np.mean(e**2)):.3g} | {e.max():.3g} | "
                  f"{np.median(e) / 30:.2g} |")
    print()
    print("Effect on the linear central-planar calibration (4 boards, sample pixels every 10 px; median over trials):\n")
    print("| object points | corner noise (px) | centre error (mm) | rotation error (deg) | translation error (mm) |")
    print("|---|---|---|---|---|")
    pix = sample_pixels(cam, 10)
    for label, method, sigma_px in (("exact per pixel", None, 0.0), ("homography", "homography", 0.0), ("poly", "poly", 0.0),
                                     ("homography", "homography", 0.1), ("poly", "poly", 0.1)):
        rng = np.random.default_rng(4)
        ce, re, te = [], [], []
        for _ in range(trials):
            poses = board_poses(rng, 4)
            if method is None:
                pts, val = zip(*[true_points(cam, p, pix) for p in poses])
                res = calibrate_central_planar(list(np.array(pts)), np.array(val))
            else:
                corr = correspondences_from_corners([detect(cam, p, gi, op, sigma_px, rng) for p in poses], pix, method=method)
                res = calibrate_linear(corr, model="central")
            if not res.ok:
                continue
            truth = [poses[0].inverse() @ poses[j] for j in range(4)]
            ce.append(np.linalg.norm(res.center - poses[0].inverse().t) * 1e3)
            rr = [np.degrees(res.ref_from_object[j].distance_to(truth[j])[0]) for j in range(1, 4)]
            tt = [res.ref_from_object[j].distance_to(truth[j])[1] * 1e3 for j in range(1, 4)]
            re.append(max(rr)), te.append(max(tt))
        print(f"| {label} | {sigma_px:g} | {np.median(ce):.3g} | {np.median(re):.3g} | {np.median(te):.3g} |")
    print()


DEVICE_RUNS = [
    ("pinhole", "central", "screen", 3), ("pinhole", "central", "3 planes", 2),
    ("fisheye", "central", "screen", 3), ("fisheye", "central", "3 planes", 2),
    ("hyperbolic-mirror", "central", "screen", 3), ("parabolic-mirror", "central", "screen", 3),
    ("hyperbolic-mirror-misaligned", "noncentral", "3 planes", 3), ("hyperbolic-mirror-misaligned", "noncentral", "screen", 3),
    ("three-camera-rig", "noncentral", "3 planes", 3),
    ("stereo-rig", "noncentral", "3 planes", 3), ("stereo-rig", "noncentral", "screen", 3), ("stereo-rig", "axial", "3 planes", 3),
    ("stereo-rig", "axial", "screen", 3),
    ("spherical-mirror", "noncentral", "3 planes", 3), ("spherical-mirror", "noncentral", "screen", 3),
    ("spherical-mirror", "axial", "3 planes", 3), ("spherical-mirror", "axial", "screen", 3),
    ("fisheye-noncentral", "noncentral", "3 planes", 3), ("fisheye-noncentral", "axial", "3 planes", 3),
    ("fisheye-noncentral", "axial", "screen", 3),
    ("x-slit", "noncentral", "3 planes", 3), ("x-slit", "noncentral", "screen", 3), ("x-slit", "axial", "3 planes", 3),
    ("pushbroom", "noncentral", "3 planes", 3), ("pushbroom", "axial", "3 planes", 3),
]


def devices(trials: int) -> None:
    from raycam.capture import correspondences_from_observations

    print("## The simulator's devices (raycam.sim), noise-free, dense observations every 4 px\n")
    print("Poses around one viewing ray so that the images overlap (`overlapping_poses` in tests/calib/_calib_sim.py); "
          "screen 0.4 x 0.3 m, 3-plane object 6 x 6 x 0.03 m, at 2-3.5 target radii.\n")
    print("| device (class) | model | target | statuses | max rotation error (rad) | max translation error (m) |")
    print("|---|---|---|---|---|---|")
    for name, model, tname, n in DEVICE_RUNS:
        rng = np.random.default_rng(5)
        dev = sim.device(name)
        st, rot, tr = collections.Counter(), [], []
        for _ in range(max(1, trials // 4)):
            target = sim.Screen() if tname == "screen" else sim.Object3D.three_planes()
            poses = overlapping_poses(dev, target, n, rng)
            obs = sim.observe(dev, target, poses, rng, dense=True, step=4)
            corr = correspondences_from_observations(obs, dev.width, planar=tname == "screen")
            res = calibrate_linear(corr, model=model, images=list(range(n)))
            st[res.status] += 1
            if res.ok:
                ref_from_cam = poses[0].inverse()
                for j, p in enumerate(poses):
                    r, t = res.ref_from_object[j].distance_to(ref_from_cam @ p)
                    rot.append(r), tr.append(t)
        fmt = (lambda v: f"{max(v):.1e}") if rot else (lambda v: "-")
        print(f"| {name} ({dev.true_class}) | {model} | {tname} | {', '.join(f'{k} {v}' for k, v in st.most_common())} | "
              f"{fmt(rot)} | {fmt(tr)} |")
    print()


def sim_fisheye_observations(rng, n, *, pixel_noise_px=0.0, step=3):
    """The simulator's fisheye (raycam.sim, 640 x 480, 190 deg) and a 10 x 8 corner grid (30 mm):
    per image (detections, sample pixels, exact object point per sample pixel or NaN)."""
    dev = sim.device("fisheye")
    grid = sim.PlanarGrid(10, 8, 0.03)
    poses = sim.random_target_poses(dev, grid, n, rng, distance_range=(1.5, 3.0))
    pix = dev.pixels(step).astype(float)
    sparse_obs = sim.observe(dev, grid, poses, rng, dense=False, pixel_noise_px=pixel_noise_px)
    dense_obs = sim.observe(dev, grid, poses, rng, dense=True, pixels=pix)
    row = {tuple(p): k for k, p in enumerate(pix.astype(int))}
    out = []
    for sp, de in zip(sparse_obs, dense_obs):
        gi = np.stack([sp.point_ids // grid.nx, sp.point_ids % grid.nx], 1)  # (row, col) of corner j*nx + i
        truth = np.full((len(pix), 3), np.nan)
        truth[[row[tuple(p)] for p in de.pixels.astype(int)]] = de.points_target
        out.append(((sp.pixels, gi, sp.points_target), pix, truth))
    return out


def sparse_sim(trials: int) -> None:
    print("## Sparse targets on the simulator's fisheye (raycam.sim `fisheye`, 640 x 480, 190 deg; 10 x 8 corners, "
          "30 mm squares, at 1.5-3 target radii; sample pixels every 3 px)\n")
    print("| method | corner noise (px) | median (mm) | RMS (mm) | max (mm) | median / square |")
    print("|---|---|---|---|---|---|")
    for sigma_px in (0.0, 0.1):
        for method in ("homography", "poly"):
            rng = np.random.default_rng(7)
            e = []
            for det, pix, truth in sim_fisheye_observations(rng, trials, pixel_noise_px=sigma_px):
                Y, ok = interpolate_corners(*det, pix, method=method)
                both = ok & np.isfinite(truth[:, 0])
                e.append(np.linalg.norm(Y[both] - truth[both], axis=1))
            e = np.concatenate(e) * 1e3
            print(f"| {method} | {sigma_px:g} | {np.median(e):.3g} | {np.sqrt(np.mean(e**2)):.3g} | {e.max():.3g} | "
                  f"{np.median(e) / 30:.2g} |")
    print()


def timing() -> None:
    print("## Run time (single-threaded BLAS, median of 3 after a warm-up; the machine is shared)\n")
    print("| method | pixels | images | median (s) | IQR (s) |")
    print("|---|---|---|---|---|")
    rng = np.random.default_rng(6)
    for N in (10_000, 100_000):
        for name, fn, make in (("non-central 3D", calibrate_noncentral_3d, lambda: cloud_data(rng, "noncentral", N)),
                               ("central 3D", calibrate_central_3d, lambda: cloud_data(rng, "central", N, 2)),
                               ("non-central planar", calibrate_noncentral_planar, lambda: planar_data(rng, "noncentral", N)),
                               ("central planar", calibrate_central_planar, lambda: planar_data(rng, "central", N, 4)),
                               ("axial 3D", calibrate_axial_3d, lambda: cloud_data(rng, "axial", N))):
            d = make()
            pts = list(d.points)
            t = time_call(lambda: fn(pts, d.valid), repeats=3)
            print(f"| {name} | {N} | {len(pts)} | {t['median_s']:.3g} | {t['iqr_s']:.2g} |")
    print()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=10)
    ap.add_argument("--timing", action="store_true", help="only the run-time table")
    args = ap.parse_args()
    meta = run_metadata()
    print(f"<!-- generated by benchmarks/calib_linear_accuracy.py --trials {args.trials}; "
          f"commit {meta.get('commit', '?')} -->\n")
    if args.timing:
        timing()
        return
    accuracy(args.trials)
    degeneracies(args.trials)
    devices(args.trials)
    sparse(args.trials)
    sparse_sim(args.trials)


if __name__ == "__main__":
    main()
