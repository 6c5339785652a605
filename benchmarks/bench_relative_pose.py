"""Generalized relative pose: raycam vs poselib vs pycolmap on the same rig data, one thread.

Data: a 4-camera non-axial rig (raycam.sfm._toy, kind "rig"), 1000 matches between any two of
its cameras at the two times, 30 % outliers, direction noise 1e-3 rad per axis (about 0.5 px
at f = 500). The same problems are given to poselib (PairwiseMatches per camera pair) and
pycolmap (camera indices per match), as pixels of f = 500 pinholes; raycam gets the rays.
A second data set of fully generic rays (one random origin per ray) runs raycam only: the
rig-based estimators of poselib and pycolmap cannot express it. raycam runs with both RANSAC
samplers (the near-minimal solver, default, and the linear 17-point one). Reported per method:
median, mean and max rotation error, median |t - t_gt|, median RANSAC samples (pycolmap does
not report them) and median time.

Usage: PYTHONPATH=src python benchmarks/bench_relative_pose.py [--problems 20] [--seed 12345]
       [--outliers 0.3] [--methods raycam,raycam-17pt,poselib,poselib-min20,pycolmap] [--json out.json]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, time_call, write_json  # noqa: E402

single_thread()

import numpy as np  # noqa: E402

from raycam.geometry import rotation_angle  # noqa: E402
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose  # noqa: E402
from raycam.sfm._toy import relpose_problem  # noqa: E402

F = 500.0
RIG = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.25, 0.1], [0.0, -0.2, -0.15]])  # _toy's rig4


def errors(R, t, gt):
    return float(np.rad2deg(rotation_angle(R @ gt.R.T))), float(np.linalg.norm(t - gt.t))


def run_raycam(p, thr_rad, sampler="minimal"):
    o1, d1, o2, d2 = p[:4]
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=thr_rad, success_prob=0.9999, sampler=sampler))
    return (r.pose.R, r.pose.t, r.iterations) if r.success else (None, None, r.iterations)


def cam_index(o):
    return np.argmin(np.linalg.norm(o[:, None, :] - RIG[None], axis=2), axis=1)


def run_poselib(p, thr_px, min_iterations=None):
    import poselib

    o1, d1, o2, d2 = p[:4]
    k1, k2 = cam_index(o1), cam_index(o2)
    x1, x2 = F * d1[:, :2] / d1[:, 2:], F * d2[:, :2] / d2[:, 2:]
    matches = []
    for a in range(4):
        for b in range(4):
            sel = (k1 == a) & (k2 == b)
            if sel.any():
                m = poselib.PairwiseMatches()
                m.cam_id1, m.cam_id2, m.x1, m.x2 = a, b, x1[sel], x2[sel]
                matches.append(m)
    ext = [poselib.CameraPose() for _ in range(4)]
    for e, c in zip(ext, RIG):
        e.t = -c  # cam_from_rig with identity rotation
    cams = [{"model": "SIMPLE_PINHOLE", "width": 2000, "height": 2000, "params": [F, 0.0, 0.0]}] * 4
    ransac = {"max_epipolar_error": thr_px}
    if min_iterations is not None:  # poselib's default minimum is 1000 samples
        ransac["min_iterations"] = min_iterations
    pose, info = poselib.estimate_generalized_relative_pose(matches, ext, cams, ext, cams, ransac, {})
    return pose.R, pose.t, info.get("iterations", -1)


def run_pycolmap(p, thr_px):
    import pycolmap

    o1, d1, o2, d2 = p[:4]
    k1, k2 = cam_index(o1), cam_index(o2)
    x1, x2 = F * d1[:, :2] / d1[:, 2:], F * d2[:, :2] / d2[:, 2:]
    cams = [pycolmap.Camera(model="SIMPLE_PINHOLE", width=2000, height=2000, params=[F, 0.0, 0.0]) for _ in range(4)]
    rigs = [pycolmap.Rigid3d(pycolmap.Rotation3d(), -c) for c in RIG]
    opt = pycolmap.RANSACOptions()
    opt.max_error = thr_px
    r = pycolmap.estimate_generalized_relative_pose(x1, x2, list(k1), list(k2), rigs, cams, opt)
    if r is None:
        return None, None, -1
    T = r["rig2_from_rig1"]
    return T.rotation.matrix(), np.asarray(T.translation), -1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--problems", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--seed", type=int, default=12345, help="seed of the problem generator")
    ap.add_argument("--outliers", type=float, default=0.3, help="outlier ratio")
    ap.add_argument("--methods", default="raycam,raycam-17pt,poselib,poselib-min20,pycolmap", help="comma-separated subset to run")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    thr_rad, thr_px = 4e-3, 2.0
    rows = {}
    sets = {kind: [relpose_problem(rng, 1000, kind, noise_rad=1e-3, outlier_ratio=args.outliers) for _ in range(args.problems)]
            for kind in ("rig", "generic")}
    runners = {"raycam": lambda p: run_raycam(p, thr_rad), "raycam-17pt": lambda p: run_raycam(p, thr_rad, "17pt"),
               "poselib": lambda p: run_poselib(p, thr_px), "poselib-min20": lambda p: run_poselib(p, thr_px, 20),
               "pycolmap": lambda p: run_pycolmap(p, thr_px)}
    for data, probs in sets.items():
        for name, fn in runners.items():
            if name not in args.methods.split(",") or (data == "generic" and not name.startswith("raycam")):
                continue
            try:
                __import__(name.split("-")[0])
            except ImportError:
                continue
            eR, et, times, its = [], [], [], []
            for p in probs:
                R, t, k = fn(p)
                its.append(k)
                if R is None:
                    eR.append(np.inf); et.append(np.inf)
                else:
                    a, b = errors(R, t, p[4]); eR.append(a); et.append(b)
                times.append(time_call(lambda: fn(p), repeats=args.repeats, warmup=0)["median_s"])
            rows[(data, name)] = {"median_rot_err_deg": float(np.median(eR)), "mean_rot_err_deg": float(np.mean(eR)),
                                  "max_rot_err_deg": float(np.max(eR)), "median_t_err": float(np.median(et)),
                                  "median_samples": float(np.median(its)), "median_time_ms": 1e3 * float(np.median(times))}
            print(f"{data:8s} {name:12s} rot med {np.median(eR):.4f} mean {np.mean(eR):.4f} max {np.max(eR):.4f} deg  "
                  f"t {np.median(et):.4f}  samples {np.median(its):6.0f}  time {1e3 * np.median(times):8.1f} ms", flush=True)
    base = rows.get(("rig", "poselib"))
    if base:
        for k, v in rows.items():
            v["time_vs_poselib"] = v["median_time_ms"] / base["median_time_ms"]
    write_json(args.json, {"meta": run_metadata(), "results": {f"{a}/{b}": v for (a, b), v in rows.items()}})


if __name__ == "__main__":
    main()
