"""Absolute pose: raycam vs poselib vs pycolmap, side by side on the same data, one thread.

Sections:
  gp3p      10,000 noise-free generalized 3-point problems (origins spread like the scene):
            rotation error of the solution closest to the truth, failures at 1e-6 deg, time per
            problem (raycam batched and per call; poselib.gp3p per call).
  absolute  LO-RANSAC + refinement on 1000 correspondences from a 4-camera rig, 30 % outliers,
            1 px noise (raycam, poselib.estimate_generalized_absolute_pose,
            pycolmap.estimate_and_refine_generalized_absolute_pose), and on generic rays (one
            random origin per ray: each ray becomes its own unit-focal virtual camera for the
            peers). Accuracy beside the oracle: a refinement started at the ground truth on the
            true inliers.
  (relative pose: benchmarks/bench_relative_pose.py)

Usage: PYTHONPATH=src python benchmarks/bench_pose.py [--section gp3p|absolute|all] [--json PATH]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, write_json  # noqa: E402

single_thread()

from raycam.geometry import Pose  # noqa: E402
from raycam.pose import AbsolutePoseOptions, estimate_absolute_pose, gp3p, gp3p_batch, refine_absolute_pose  # noqa: E402

try:
    import poselib
except ImportError:  # pragma: no cover
    poselib = None
try:
    import pycolmap
except ImportError:  # pragma: no cover
    pycolmap = None


def timed(fn, repeats):
    """(median, min) wall time in seconds of fn() over `repeats` runs after one warm-up. On a
    shared, loaded machine the minimum is the least disturbed estimate (as timeit advises)."""
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), float(np.min(times))


def rot_err_deg(Ra, Rb):
    """Angle between rotations in degrees, accurate for tiny angles (chordal formula)."""
    c = np.linalg.norm(np.asarray(Ra) - np.asarray(Rb), axis=(-2, -1)) / (2 * np.sqrt(2))
    return np.degrees(2 * np.arcsin(np.minimum(c, 1.0)))


# ------------------------------------------------------------------------------------- gp3p
def gp3p_problems(rng, n, spread=1.0):
    """n triples; origins spread `spread` (the scene has unit spread); 0 = central."""
    gt = Pose.random(rng, n)
    X = rng.normal(size=(n, 3, 3))
    Y = np.einsum("nij,nkj->nki", gt.R, X) + gt.t[:, None, :]
    o = rng.normal(size=(n, 3, 3)) * spread
    d = Y - o
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    return o, d, X, gt


def gp3p_stats(best_err_deg, seconds, n):
    e = np.asarray(best_err_deg)
    return {
        "us_median": seconds[0] / n * 1e6,
        "us_min": seconds[1] / n * 1e6,
        "median_deg": float(np.median(e)),
        "p99_deg": float(np.percentile(e, 99)),
        "max_deg": float(np.max(e)),
        "fail_1e-6deg": int(np.sum(e > 1e-6)),
    }


def bench_gp3p(n=10000, seed=0):
    rows = {}
    for spread, kind in ((1.0, "generic"), (1e-6, "near-central 1e-6"), (0.0, "central")):
        rng = np.random.default_rng(seed)
        o, d, X, gt = gp3p_problems(rng, n, spread)
        t = timed(lambda: gp3p_batch(o, d, X), 15)
        R, _, count = gp3p_batch(o, d, X)
        err = np.where(np.isnan(R[..., 0, 0]), np.inf, rot_err_deg(R, gt.R[:, None])).min(1)
        mine = rows[f"{kind}: raycam gp3p_batch"] = gp3p_stats(err, t, n)
        mine["mean_solutions"] = float(count.mean())
        if spread == 1.0:
            t = timed(lambda: [gp3p(o[i], d[i], X[i]) for i in range(n)], 3)
            rows[f"{kind}: raycam gp3p (per call)"] = gp3p_stats(err, t, n)
        if poselib is None:
            continue
        t = timed(lambda: [poselib.gp3p(o[i], d[i], X[i]) for i in range(n)], 7)
        perr = []
        n_sol = 0
        for i in range(n):
            sols = poselib.gp3p(o[i], d[i], X[i])
            n_sol += len(sols)
            perr.append(min((float(rot_err_deg(s.R, gt.R[i])) for s in sols), default=np.inf))
        theirs = rows[f"{kind}: poselib gp3p (per call)"] = gp3p_stats(perr, t, n)
        theirs["mean_solutions"] = n_sol / n
        for key in ("us_median", "us_min"):
            mine[f"ratio_{key[3:]}_vs_poselib"] = mine[key] / theirs[key]
    return rows


# --------------------------------------------------------------------------------- absolute
FOCAL, W, H = 500.0, 640, 480
THRESH_PX = 3.0


def rig_cams(n_cams=4, radius=0.3):
    cams = []
    for k in range(n_cams):
        a = 2 * np.pi * k / n_cams
        centre = radius * np.array([np.cos(a), np.sin(a), 0.0])
        R = Pose.from_rotvec([0.0, 0.15 * a, 0.0]).R
        cams.append(Pose(R, -R @ centre, check=False))
    return cams


def rig_problem(rng, n=1000, outliers=0.3, noise_px=1.0, generic=False):
    """Pixels in 4 pinholes of a rig (cam_from_rig), or generic rays with random origins."""
    cams = rig_cams()
    rig_from_world = Pose.from_rotvec(rng.normal(size=3) * 0.5, rng.normal(size=3))
    cam = rng.integers(0, len(cams), size=n)
    px = np.stack([rng.uniform(0, W - 1, n), rng.uniform(0, H - 1, n)], 1)
    depth = rng.uniform(2.0, 10.0, n)
    Rc = np.stack([c.R for c in cams])[cam]
    tc = np.stack([c.t for c in cams])[cam]
    centre = -np.einsum("nji,nj->ni", Rc, tc)
    if generic:
        centre = centre + rng.normal(size=(n, 3)) * 0.3
    bearing = lambda q: np.concatenate([(q - [W / 2, H / 2]) / FOCAL, np.ones((len(q), 1))], 1)  # noqa: E731
    Y = centre + depth[:, None] * np.einsum("nji,nj->ni", Rc, bearing(px))
    X = rig_from_world.inverse().apply(Y)
    inlier = rng.uniform(size=n) >= outliers
    obs = px + rng.normal(size=(n, 2)) * noise_px
    obs[~inlier] = np.stack([rng.uniform(0, W - 1, n), rng.uniform(0, H - 1, n)], 1)[~inlier]
    d = np.einsum("nji,nj->ni", Rc, bearing(obs))
    return dict(o=centre, d=d, X=X, gt=rig_from_world, inlier=inlier, cam=cam, px=obs, cams=cams)


def ray_cameras(o, d):
    """One virtual camera per ray: centre o, optical axis d; the ray is pixel (0, 0) at f = 1."""
    dn = d / np.linalg.norm(d, axis=1, keepdims=True)
    h = np.where(np.abs(dn[:, :1]) < 0.6, [[1.0, 0, 0]], [[0, 1.0, 0]])
    e1 = np.cross(dn, h)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(dn, e1)
    R = np.stack([e1, e2, dn], 1)  # cam_from_rig rotation, rows = camera axes in the rig
    t = -np.einsum("nij,nj->ni", R, o)
    return R, t


def run_raycam(p, generic):
    thresh = THRESH_PX / FOCAL
    res = estimate_absolute_pose(p["o"], p["d"], p["X"], AbsolutePoseOptions(max_angle_rad=thresh))
    return res.cam_from_world, res.inliers


def poselib_inputs(p, generic):
    if generic:
        R, t = ray_cameras(p["o"], p["d"])
        pts2d = [np.zeros((1, 2)) for _ in range(len(R))]
        pts3d = [p["X"][i : i + 1] for i in range(len(R))]
        ext = [poselib.CameraPose() for _ in range(len(R))]
        for e, Ri, ti in zip(ext, R, t):
            e.R = Ri
            e.t = ti
        cams = [{"model": "PINHOLE", "width": 2, "height": 2, "params": [1.0, 1.0, 0.0, 0.0]}] * len(R)
        thresh = THRESH_PX / FOCAL
    else:
        pts2d, pts3d, ext, cams = [], [], [], []
        for k, c in enumerate(p["cams"]):
            sel = p["cam"] == k
            pts2d.append(p["px"][sel])
            pts3d.append(p["X"][sel])
            e = poselib.CameraPose()
            e.R = c.R
            e.t = c.t
            ext.append(e)
            cams.append({"model": "PINHOLE", "width": W, "height": H, "params": [FOCAL, FOCAL, W / 2, H / 2]})
        thresh = THRESH_PX
    return pts2d, pts3d, ext, cams, thresh


def run_poselib(p, generic, min_iterations=None):
    pts2d, pts3d, ext, cams, thresh = poselib_inputs(p, generic)
    ransac = {"max_reproj_error": thresh}
    if min_iterations is not None:
        ransac["min_iterations"] = min_iterations
    pose, info = poselib.estimate_generalized_absolute_pose(pts2d, pts3d, ext, cams, ransac, {})
    return Pose(pose.R, pose.t, check=False), None


def pycolmap_inputs(p, generic):
    if generic:
        R, t = ray_cameras(p["o"], p["d"])
        pts2d = np.zeros((len(R), 2))
        idx = list(range(len(R)))
        rigs = [pycolmap.Rigid3d(np.concatenate([Ri, ti[:, None]], 1)) for Ri, ti in zip(R, t)]
        cams = [pycolmap.Camera(model="PINHOLE", width=2, height=2, params=[1.0, 1.0, 0.0, 0.0]) for _ in idx]
        thresh = THRESH_PX / FOCAL
    else:
        pts2d = p["px"]
        idx = [int(c) for c in p["cam"]]
        rigs = [pycolmap.Rigid3d(c.matrix()) for c in p["cams"]]
        cams = [pycolmap.Camera(model="PINHOLE", width=W, height=H, params=[FOCAL, FOCAL, W / 2, H / 2]) for _ in p["cams"]]
        thresh = THRESH_PX
    return pts2d, idx, rigs, cams, thresh


def run_pycolmap(p, generic):
    pts2d, idx, rigs, cams, thresh = pycolmap_inputs(p, generic)
    opts = pycolmap.RANSACOptions()
    opts.max_error = thresh
    opts.random_seed = 0
    out = pycolmap.estimate_and_refine_generalized_absolute_pose(pts2d, p["X"], idx, rigs, cams, opts)
    if out is None:
        return None, None
    M = out["rig_from_world"].matrix()
    return Pose(M[:, :3], M[:, 3], check=False), None


def bench_absolute(n_problems=10, seed=1):
    rows = {}
    for generic in (False, True):
        kind = "generic rays" if generic else "4-camera rig"
        rng = np.random.default_rng(seed)
        problems = [rig_problem(rng, generic=generic) for _ in range(n_problems)]
        methods = {"raycam": lambda p: run_raycam(p, generic)}
        if poselib is not None:
            methods["poselib (defaults: min 1000 iterations)"] = lambda p: run_poselib(p, generic)
            methods["poselib (min_iterations=20)"] = lambda p: run_poselib(p, generic, 20)
        if pycolmap is not None:
            methods["pycolmap (defaults: min 1000 trials)"] = lambda p: run_pycolmap(p, generic)
        oracle = []
        for p in problems:
            inl = p["inlier"]
            oracle.append(refine_absolute_pose(p["o"][inl], p["d"][inl], p["X"][inl], p["gt"]).distance_to(p["gt"]))
        oracle = np.array(oracle)
        rows[f"{kind}: oracle (refined from truth on true inliers)"] = {
            "median_rot_deg": float(np.degrees(np.median(oracle[:, 0]))),
            "median_t": float(np.median(oracle[:, 1])),
        }
        for name, fn in methods.items():
            times, tmins, errs, fails = [], [], [], 0
            for p in problems:
                t = timed(lambda: fn(p), 5)
                times.append(t[0])
                tmins.append(t[1])
                pose, _ = fn(p)
                if pose is None:
                    fails += 1
                    errs.append((np.inf, np.inf))
                else:
                    er, et = pose.distance_to(p["gt"])
                    errs.append((er, et))
            errs = np.array(errs)
            rows[f"{kind}: {name}"] = {
                "median_ms": float(np.median(times) * 1e3),
                "min_ms": float(np.median(tmins) * 1e3),
                "median_rot_deg": float(np.degrees(np.median(errs[:, 0]))),
                "median_t": float(np.median(errs[:, 1])),
                "rot_vs_oracle": float(np.median(errs[:, 0] / oracle[:, 0])),
                "failures": fails,
            }
    return rows


def table(rows: dict, cols: list[str]) -> str:
    out = ["| method | " + " | ".join(cols) + " |", "|---|" + "---|" * len(cols)]
    for name, r in rows.items():
        cells = []
        for c in cols:
            v = r.get(c, "")
            cells.append(f"{v:.3g}" if isinstance(v, float) else str(v))
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--section", choices=["gp3p", "absolute", "all", "gp3p-loop"], default="all",
                    help="gp3p-loop: solve 20,000 problems once with --solver and exit (for instruction "
                         "counts: valgrind --tool=callgrind python bench_pose.py --section gp3p-loop ...)")
    ap.add_argument("--solver", choices=["raycam", "poselib", "none"], default="raycam")
    ap.add_argument("--n-problems", type=int, default=10, help="RANSAC problems per setting")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    if args.section == "gp3p-loop":
        o, d, X, _ = gp3p_problems(np.random.default_rng(0), 20000)
        if args.solver == "raycam":
            gp3p_batch(o, d, X)
        elif args.solver == "poselib":
            for i in range(len(o)):
                poselib.gp3p(o[i], d[i], X[i])
        return
    meta = run_metadata()
    payload = {"meta": meta}
    print(f"machine: {meta['cpu']} ({meta['cores']} cores), commit {meta['commit']}, {meta['date']}")
    print(f"versions: {meta['versions']}\n")
    if args.section in ("gp3p", "all"):
        rows = bench_gp3p()
        payload["gp3p"] = rows
        print("### gp3p, 10,000 noise-free problems\n")
        print(table(rows, ["us_median", "us_min", "ratio_median_vs_poselib", "ratio_min_vs_poselib", "median_deg", "p99_deg",
                           "max_deg", "fail_1e-6deg", "mean_solutions"]))
        print()
    if args.section in ("absolute", "all"):
        rows = bench_absolute(args.n_problems)
        payload["absolute"] = rows
        print(f"### absolute pose RANSAC, 1000 correspondences, 30 % outliers, 1 px noise, {THRESH_PX} px threshold, "
              f"median over {args.n_problems} problems\n")
        print("(median_ms: median over problems of the median of 5 runs; min_ms: of the fastest run)\n")
        print(table(rows, ["median_ms", "min_ms", "median_rot_deg", "median_t", "rot_vs_oracle", "failures"]))
    write_json(args.json, payload)


if __name__ == "__main__":
    main()
