"""Generalized relative pose: raycam vs poselib vs pycolmap on the same rig data, one thread.

Data: a 4-camera non-axial rig (raycam.sim.two_view, kind "rig"), 1000 matches between any two of
its cameras at the two times, 30 % outliers, direction noise 1e-3 rad per axis (about 0.5 px
at f = 500). The same problems are given to poselib (PairwiseMatches per camera pair) and
pycolmap (camera indices per match), as pixels of f = 500 pinholes; raycam gets the rays.
A second data set of fully generic rays (one random origin per ray) runs raycam only: the
rig-based estimators of poselib and pycolmap cannot express it. raycam runs with both RANSAC
samplers (the near-minimal solver, default, and the linear 17-point one). Reported per method:
median, mean and max rotation error, median |t - t_gt|, median RANSAC samples (pycolmap does
not report them) and median time.

Suite "surround" (issue 14's problem, ``--suite surround``): a moving 4-camera surround rig
(cameras 0.5 m from the rig centre looking outwards at yaw 0, 90, 180, 270 deg, 77 deg
horizontal FOV, f = 800 px, 1280 x 960 pinholes), 1000 matches of points 2-20 m away (the
camera that sees the point at time 1 and the one that sees it at time 2), 1 px Gaussian pixel
noise, outliers (the pixel at time 2 replaced by a uniform one in the same camera). Motion:
rotation up to 20 deg about a random axis, translation 0.5-1.5 m. raycam gets the rays in the
rig frame and ``max_error_rad = thr_px / 800``; poselib ``estimate_generalized_relative_pose``
per-camera-pair pixel matches and ``max_epipolar_error = thr_px``. Errors: rotation (deg) and
scale ``| |t| / |t_gt| - 1 |``; a failure is > 1 deg or > 20 % scale (or no result). First the
issue's setting (3 px, 30 %), then the grid thresholds 1-4 px x outliers 10-70 %. The methods take
turns on each problem. Each cell also reports why it takes its time: the median RANSAC
iterations (and how many problems stopped at the 100000 cap), time per iteration, local
optimisations, the inlier ratio found; for raycam the hypotheses scored and the time of
sampling + minimal solving and of scoring per iteration, of local optimisation, of the final
refinement and of the significance test (``RelativePoseResult.ransac_stats``); and at the true
pose the share of the matches, and of the true inliers, inside the threshold.
Method ``raycam-px`` (surround suite, ``--methods raycam,raycam-px,poselib``): raycam with
per-ray error scales that weight the pairs as a pixel error does (``pixel_ray_scales``:
``cos(theta)^1.5``, the square root of a pixel's solid angle times f); ``raycam-pxref``: the same
scales in the final refinement only (``ray_scales_in="refinement"``). Method ``raycam-thr``:
raycam whose adaptive iteration count uses the share of the pairs inside the threshold
(``noise_corrected_ratio=False``, the rule before branch w-relpose3) instead of the estimated
true inliers' share (``termination_ratio`` in the report). Method ``raycam-sampson``: raycam
with per-ray direction covariances of 1 px image noise (``ray_covariances1/2``, from the rig's
pinholes' analytic ``d pixel / d point`` through ``raycam.pose.relative_noise``), the Sampson
error of the generalized epipolar constraint under image-plane noise, in scoring, local
optimisation and the final stage; ``raycam-sampsonfin``: the search on the plain angle, the final
stage (its selections of pairs, refinement, inliers, scale and significance tests) with them
(``ray_scales_in="final"``); ``raycam-sampsonref``: in the final refinement's LM only
(``ray_scales_in="refinement"``).

Usage: PYTHONPATH=src python benchmarks/bench_relative_pose.py [--problems 20] [--seed 12345]
       [--outliers 0.3] [--methods raycam,raycam-17pt,poselib,poselib-min20,pycolmap] [--json out.json]
       PYTHONPATH=src python benchmarks/bench_relative_pose.py --suite surround [--problems 20]
       [--grid-problems 10] [--no-grid] [--grid-outliers 0.1,0.3,0.5,0.7] [--grid-thresholds 1,2,3,4]
       [--max-iterations N] [--json out.json]
       PYTHONPATH=src python benchmarks/bench_relative_pose.py --suite batch17 --problems 500
       (gen_relpose_17pt_batch vs a loop of gen_relpose_17pt, 40 generic pairs per problem)
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, time_call, write_json  # noqa: E402

single_thread()

import numpy as np  # noqa: E402

from raycam.geometry import rotation_angle, so3_exp  # noqa: E402
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose  # noqa: E402
from raycam.sim.two_view import relpose_problem  # noqa: E402

F = 500.0
RIG = np.array([[0.3, 0.0, 0.0], [-0.3, 0.0, 0.0], [0.0, 0.25, 0.1], [0.0, -0.2, -0.15]])  # raycam.sim.two_view's rig4


def errors(R, t, gt):
    return float(np.rad2deg(rotation_angle(R @ gt.R.T))), float(np.linalg.norm(t - gt.t))


def run_raycam(p, thr_rad, sampler="minimal"):
    o1, d1, o2, d2 = p[:4]
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=thr_rad, success_prob=0.9999, sampler=sampler))
    return (r.pose.R, r.pose.t, r.iterations) if r.success else (None, None, r.iterations)


def cam_index(o):
    return np.argmin(np.linalg.norm(o[:, None, :] - RIG[None], axis=2), axis=1)


def poselib_matches(k1, x1, k2, x2):
    """poselib.PairwiseMatches per (camera at time 1, camera at time 2) of a 4-camera rig."""
    import poselib

    matches = []
    for a in range(4):
        for b in range(4):
            sel = (k1 == a) & (k2 == b)
            if sel.any():
                m = poselib.PairwiseMatches()
                m.cam_id1, m.cam_id2, m.x1, m.x2 = a, b, x1[sel], x2[sel]
                matches.append(m)
    return matches


def run_poselib(p, thr_px, min_iterations=None):
    import poselib

    o1, d1, o2, d2 = p[:4]
    k1, k2 = cam_index(o1), cam_index(o2)
    x1, x2 = F * d1[:, :2] / d1[:, 2:], F * d2[:, :2] / d2[:, 2:]
    matches = poselib_matches(k1, x1, k2, x2)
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


SF, W, H = 800.0, 1280, 960
CX, CY = (W - 1) / 2, (H - 1) / 2
YAWS = np.deg2rad([0.0, 90.0, 180.0, 270.0])
R_RIG_CAM = np.array([[[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]] for a in YAWS])
C_RIG = 0.5 * R_RIG_CAM[:, :, 2]  # centres 0.5 m out along each optical axis


def _see(X_rig):
    """Camera index seeing each rig-frame point (-1: none) and its pixel."""
    k = np.full(len(X_rig), -1)
    px = np.full((len(X_rig), 2), np.nan)
    for c in range(4):
        Xc = (X_rig - C_RIG[c]) @ R_RIG_CAM[c]  # cam_from_rig: R^T (X - c)
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = SF * Xc[:, 0] / Xc[:, 2] + CX, SF * Xc[:, 1] / Xc[:, 2] + CY
        ok = (Xc[:, 2] > 0.1) & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1) & (k < 0)
        k[ok], px[ok] = c, np.column_stack([u, v])[ok]
    return k, px


def surround_rays(k, px):
    d = np.column_stack([(px[:, 0] - CX) / SF, (px[:, 1] - CY) / SF, np.ones(len(px))])
    d = np.einsum("nij,nj->ni", R_RIG_CAM[k], d)
    return C_RIG[k].copy(), d / np.linalg.norm(d, axis=1, keepdims=True)


def surround_problem(rng, n=1000, outliers=0.3, noise_px=1.0):
    """Matches (k1, px1, k2, px2), the truth rig2_from_rig1 (R, t) and the inlier mask."""
    axis = rng.normal(size=3)
    R = so3_exp(axis / np.linalg.norm(axis) * np.deg2rad(rng.uniform(0, 20)))
    t = rng.normal(size=3)
    t *= rng.uniform(0.5, 1.5) / np.linalg.norm(t)
    K1, P1, K2, P2 = [], [], [], []
    while sum(map(len, K1)) < n:
        m = 4 * n
        az, el = rng.uniform(0, 2 * np.pi, m), rng.uniform(-0.45, 0.45, m)
        X = rng.uniform(2, 20, m)[:, None] * np.column_stack([np.sin(az) * np.cos(el), np.sin(el), np.cos(az) * np.cos(el)])
        k1, p1 = _see(X)
        k2, p2 = _see(X @ R.T + t)
        ok = (k1 >= 0) & (k2 >= 0)
        K1.append(k1[ok]); P1.append(p1[ok]); K2.append(k2[ok]); P2.append(p2[ok])
    k1, p1, k2, p2 = (np.concatenate(a)[:n] for a in (K1, P1, K2, P2))
    p1 = p1 + rng.normal(0, noise_px, p1.shape)
    p2 = p2 + rng.normal(0, noise_px, p2.shape)
    inl = np.ones(n, dtype=bool)
    bad = rng.choice(n, int(round(outliers * n)), replace=False)
    p2[bad] = rng.uniform([0, 0], [W - 1, H - 1], (len(bad), 2))
    inl[bad] = False
    return (k1, p1, k2, p2), (R, t), inl


def pixel_ray_scales(px):
    """Per-ray error scales that weight the pairs as a pixel error does (estimate_relative_pose's
    ray_scales): the square root of a pixel's solid angle at that ray, times f (1 at the image
    centre): cos(theta)^1.5 for a pinhole pixel theta off the axis."""
    x, y = (px[:, 0] - CX) / SF, (px[:, 1] - CY) / SF
    return (1.0 + x * x + y * y) ** -0.75


def pixel_ray_covariances(k, d_rig):
    """Direction covariances (rig frame, units of (1 / f)^2) of 1 px noise at the rays d_rig of
    cameras k: the pinhole's d pixel / d point at the unit point, f / z [[1, 0, -x/z], [0, 1, -y/z]]
    in the camera frame, times d x_cam / d x_rig = R_rig_cam^T."""
    from raycam.pose.relative_noise import ray_covariances_from_jacobians

    x = np.einsum("nji,nj->ni", R_RIG_CAM[k], d_rig)  # R^T d: the camera frame
    z = x[:, 2]
    J = np.zeros((len(x), 2, 3))
    J[:, 0, 0] = J[:, 1, 1] = SF / z
    J[:, 0, 2], J[:, 1, 2] = -SF * x[:, 0] / z**2, -SF * x[:, 1] / z**2
    return ray_covariances_from_jacobians(J @ R_RIG_CAM[k].transpose(0, 2, 1), d_rig, pixel_rad=1.0 / SF)


def surround_raycam(data, thr_px, pixel_weights=False, scales_in="all", sampson=False, **options):
    k1, p1, k2, p2 = data
    o1, d1 = surround_rays(k1, p1)
    o2, d2 = surround_rays(k2, p2)
    scales = ({"ray_scales1": pixel_ray_scales(p1), "ray_scales2": pixel_ray_scales(p2), "ray_scales_in": scales_in}
              if pixel_weights else {})
    if sampson:
        scales = {"ray_covariances1": pixel_ray_covariances(k1, d1), "ray_covariances2": pixel_ray_covariances(k2, d2),
                  "ray_scales_in": scales_in}
    r = estimate_relative_pose(o1, d1, o2, d2, RelativePoseOptions(max_error_rad=thr_px / SF, **RAYCAM_OPTIONS, **options),
                               **scales)
    info = {"iterations": r.iterations, "inlier_ratio": float(r.inliers.mean()), **r.ransac_stats,
            "scale_observable": r.scale_observable, "scale_refused_by": r.scale_refused_by}
    return ((r.pose.R, r.pose.t) if r.success else (None, None)), info


RAYCAM_OPTIONS = {}  # surround suite: --max-iterations


def surround_poselib(data, thr_px):
    import poselib

    k1, p1, k2, p2 = data
    matches = poselib_matches(k1, p1, k2, p2)
    ext = []
    for c in range(4):
        e = poselib.CameraPose()
        e.R = R_RIG_CAM[c].T
        e.t = -R_RIG_CAM[c].T @ C_RIG[c]
        ext.append(e)
    cams = [{"model": "PINHOLE", "width": W, "height": H, "params": [SF, SF, CX, CY]}] * 4
    pose, info = poselib.estimate_generalized_relative_pose(matches, ext, cams, ext, cams, {"max_epipolar_error": thr_px}, {})
    return (pose.R, pose.t), {k: info[k] for k in ("iterations", "refinements", "inlier_ratio") if k in info}


def inlier_share_at_truth(data, truth, inl, thr_px):
    """Share of all matches, and of the true inliers, whose angular error (raycam's, at the true
    pose) is inside the threshold: with 1 px noise and a 1 px threshold part of the true inliers
    fall outside it, which lowers the inlier ratio both libraries' termination rules see."""
    from raycam.geometry import Pose
    from raycam.pose.relative import _pair_squared_errors

    k1, p1, k2, p2 = data
    o1, d1 = surround_rays(k1, p1)
    o2, d2 = surround_rays(k2, p2)
    inside = _pair_squared_errors(Pose(*truth, check=False), o1, d1, o2, d2) < (thr_px / SF) ** 2
    return float(inside.mean()), float(inside[inl].mean())


SURROUND_RUNNERS = {"raycam": surround_raycam, "raycam-px": lambda d, thr: surround_raycam(d, thr, pixel_weights=True),
                    "raycam-pxref": lambda d, thr: surround_raycam(d, thr, pixel_weights=True, scales_in="refinement"),
                    "raycam-thr": lambda d, thr: surround_raycam(d, thr, noise_corrected_ratio=False),
                    "raycam-sampson": lambda d, thr: surround_raycam(d, thr, sampson=True),
                    "raycam-sampsonfin": lambda d, thr: surround_raycam(d, thr, sampson=True, scales_in="final"),
                    "raycam-sampsonref": lambda d, thr: surround_raycam(d, thr, sampson=True, scales_in="refinement"),
                    "poselib": surround_poselib}


def surround_evaluate(probs, thr_px, methods):
    # the methods take turns on each problem, so that a change of the machine's load during
    # the cell (other jobs) weighs on all of them alike
    runs = {name: ([], [], [], []) for name in methods}  # rotation errors, scale errors, times, infos
    for data, (R, t), _ in probs:
        for name in methods:
            eR, es, times, infos = runs[name]
            t0 = time.perf_counter()
            (Re, te), info = SURROUND_RUNNERS[name](data, thr_px)
            times.append(time.perf_counter() - t0)
            infos.append(info)
            if Re is None:
                eR.append(np.inf); es.append(np.inf)
            else:
                eR.append(float(np.rad2deg(rotation_angle(Re @ R.T))))
                es.append(abs(np.linalg.norm(te) / np.linalg.norm(t) - 1.0))
    out = {}
    for name in methods:
        eR, es, times, infos = runs[name]
        eR, es = np.array(eR), np.array(es)
        failed = np.flatnonzero((eR > 1.0) | (es > 0.2))
        out[name] = v = {"median_time_ms": 1e3 * float(np.median(times)), "median_rot_err_deg": float(np.median(eR)),
                         "median_scale_err_pct": 100 * float(np.median(es)),
                         "failures": len(failed), "problems": len(probs), "failed_problems": failed.tolist()}
        # a failure on the scale alone where the result said its scale is not determined
        # (raycam's scale_observable, from the scale's standard deviation; PoseLib claims every
        # scale) is flagged, not confident: the failures that remain claimed a wrong answer
        claimed = np.array([i.get("scale_observable", True) for i in infos], dtype=bool)
        v["failures_claimed"] = int(np.sum(((eR > 1.0) | ((es > 0.2) & claimed))))
        v["scale_not_claimed"] = int(np.sum(~claimed & np.isfinite(es)))
        # which of raycam's scale tests refused (RelativePoseResult.scale_refused_by), over the problems
        refusals = [name for i in infos for name in i.get("scale_refused_by", ())]
        if refusals:
            v["scale_refused_by"] = {name: refusals.count(name) for name in sorted(set(refusals))}
        # why: the counts of the same runs (medians over the problems)
        its = np.array([max(i.get("iterations", 0), 1) for i in infos], dtype=float)
        v["median_iterations"] = float(np.median(its))
        v["at_cap"] = int(np.sum(its >= 100000))
        v["median_us_per_iteration"] = 1e6 * float(np.median(np.array(times) / its))
        for key in ("refinements", "inlier_ratio", "termination_ratio", "models"):
            if all(key in i for i in infos):
                v[f"median_{key}"] = float(np.median([i[key] for i in infos]))
        for key in ("solve_s", "score_s", "lo_s", "final_s", "significance_s"):
            if all(key in i for i in infos):  # per iteration (us) for the loop, per call (ms) otherwise
                vals = np.array([i[key] for i in infos])
                v[f"median_{key[:-2]}_" + ("us_per_iteration" if key in ("solve_s", "score_s") else "ms")] = (
                    1e6 * float(np.median(vals / its)) if key in ("solve_s", "score_s") else 1e3 * float(np.median(vals)))
    # why problems fail: the scale of a rig whose cameras each match with themselves is
    # observable through the rotation only (a pure translation moves every camera alike), so
    # the failures' true rotation angles, against the cell's
    angles = np.array([float(np.rad2deg(rotation_angle(R))) for _, (R, _), _ in probs])
    for name in methods:
        out[name]["failed_rotation_deg"] = [round(float(a), 2) for a in angles[out[name]["failed_problems"]]]
    if "poselib" in methods:
        for name in (m for m in methods if m != "poselib"):
            out[name]["failures_shared_with_poselib"] = len(set(out[name]["failed_problems"]) & set(out["poselib"]["failed_problems"]))
    out["motion"] = {"median_rotation_deg": float(np.median(angles)),
                     "problems_below_5deg": int(np.sum(angles < 5.0))}
    shares = np.array([inlier_share_at_truth(d, truth, inl, thr_px) for d, truth, inl in probs])
    out["truth"] = {"inlier_ratio_inside_threshold": float(np.median(shares[:, 0])),
                    "true_inliers_inside_threshold": float(np.median(shares[:, 1]))}
    for name in ("raycam", "raycam-px", "raycam-pxref", "raycam-thr", "raycam-sampson", "raycam-sampsonfin",
                 "raycam-sampsonref"):
        if name in out and "poselib" in out:
            out[name]["time_vs_poselib"] = out[name]["median_time_ms"] / out["poselib"]["median_time_ms"]
    return out


def surround_fmt(tag, res):
    lines = []
    for name, v in res.items():
        if name == "motion":
            lines.append(f"{tag} motion   true rotation median {v['median_rotation_deg']:.1f} deg, "
                         f"{v['problems_below_5deg']} problems below 5 deg")
            continue
        if name == "truth":
            lines.append(f"{tag} truth    inlier ratio inside the threshold {v['inlier_ratio_inside_threshold']:.3f}, "
                         f"true inliers inside {v['true_inliers_inside_threshold']:.3f}")
            continue
        line = (f"{tag} {name:8s} time {v['median_time_ms']:7.1f} ms  rot {v['median_rot_err_deg']:.4f} deg  "
                f"scale {v['median_scale_err_pct']:.3f} %  failures {v['failures']}/{v['problems']}"
                f" (claimed {v['failures_claimed']}; scale not claimed in {v['scale_not_claimed']})"
                + (f"  ratio {v['time_vs_poselib']:.2f}" if "time_vs_poselib" in v else "")
                + (f" (shared with poselib {v['failures_shared_with_poselib']})" if "failures_shared_with_poselib" in v else "")
                + (f"  refused by {v['scale_refused_by']}" if "scale_refused_by" in v else "")
                + (f"  failed at rotation {v['failed_rotation_deg']} deg" if v["failed_rotation_deg"] else ""))
        extra = [f"iterations {v['median_iterations']:.0f} (at cap {v['at_cap']})", f"{v['median_us_per_iteration']:.1f} us/iteration"]
        extra += [f"{k[7:]} {v[k]:.3g}" for k in v if k.startswith("median_") and k not in (
            "median_time_ms", "median_rot_err_deg", "median_scale_err_pct", "median_iterations", "median_us_per_iteration")]
        lines.append(line + "\n" + " " * (len(tag) + 1) + "  ".join(extra))
    return "\n".join(lines)


def surround_main(args) -> None:
    methods = [m for m in args.methods.split(",") if m in SURROUND_RUNNERS]
    if args.max_iterations is not None:
        RAYCAM_OPTIONS["max_iterations"] = args.max_iterations
    rng = np.random.default_rng(args.seed)
    results = {}
    # --cells: only these cells are evaluated; every problem set is still drawn, so the cells
    # keep the problems of the full run
    cells = None if args.cells is None else set(args.cells.split(","))
    probs = [surround_problem(rng, outliers=args.outliers) for _ in range(args.problems)]
    if cells is None or "issue" in cells:
        results[f"issue/3px/{args.outliers:.0%}"] = r = surround_evaluate(probs, 3.0, methods)
        print(surround_fmt(f"issue 3px {args.outliers:.0%}", r), flush=True)
    if not args.no_grid:
        for out_ratio in (float(v) for v in args.grid_outliers.split(",")):
            probs = [surround_problem(rng, outliers=out_ratio) for _ in range(args.grid_problems)]
            for thr in (float(v) for v in args.grid_thresholds.split(",")):
                if cells is not None and f"{thr:g}px/{out_ratio:.0%}" not in cells:
                    continue
                results[f"grid/{thr:g}px/{out_ratio:.0%}"] = r = surround_evaluate(probs, thr, methods)
                print(surround_fmt(f"grid {thr:g}px {out_ratio:.0%}", r), flush=True)
                write_json(args.json, {"meta": run_metadata(), "results": results})  # a long run stopped early keeps its cells
    write_json(args.json, {"meta": run_metadata(), "results": results})


def batch17_main(args) -> None:
    """gen_relpose_17pt_batch against a Python loop of gen_relpose_17pt on the same problems."""
    from raycam.pose.relative import gen_relpose_17pt, gen_relpose_17pt_batch

    rng = np.random.default_rng(args.seed)
    probs = [relpose_problem(rng, 40, "generic", noise_rad=1e-4) for _ in range(args.problems)]
    o1, d1, o2, d2 = (np.stack([p[i] for p in probs]) for i in range(4))
    tb = time_call(lambda: gen_relpose_17pt_batch(o1, d1, o2, d2), repeats=args.repeats)["median_s"]
    tl = time_call(lambda: [gen_relpose_17pt(*p[:4]) for p in probs], repeats=args.repeats)["median_s"]
    R = gen_relpose_17pt_batch(o1, d1, o2, d2)[0]
    diff = max(float(np.abs(R[i] - gen_relpose_17pt(*p[:4]).pose.R).max()) for i, p in enumerate(probs))
    n = len(probs)
    print(f"batch {1e6 * tb / n:.1f} us/problem, loop {1e6 * tl / n:.1f} us/problem, loop / batch {tl / tb:.2f}, "
          f"max |R_batch - R_single| {diff:.1e}")
    write_json(args.json, {"meta": run_metadata(), "batch_us": 1e6 * tb / n, "loop_us": 1e6 * tl / n})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--problems", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", default=None)
    ap.add_argument("--seed", type=int, default=12345, help="seed of the problem generator")
    ap.add_argument("--outliers", type=float, default=0.3, help="outlier ratio")
    ap.add_argument("--methods", default="raycam,raycam-17pt,poselib,poselib-min20,pycolmap", help="comma-separated subset to run")
    ap.add_argument("--suite", choices=("rig", "surround", "batch17"), default="rig")
    ap.add_argument("--grid-problems", type=int, default=10, help="surround suite: problems per grid cell")
    ap.add_argument("--no-grid", action="store_true", help="surround suite: the issue's setting only")
    ap.add_argument("--grid-outliers", default="0.1,0.3,0.5,0.7", help="surround suite: outlier ratios of the grid")
    ap.add_argument("--grid-thresholds", default="1,2,3,4", help="surround suite: thresholds (px) of the grid")
    ap.add_argument("--cells", default=None,
                    help="surround suite: evaluate only these cells, e.g. 'issue,3px/30%%,1px/70%%' (all problems are "
                         "still drawn, so each cell has the problems of the full run)")
    ap.add_argument("--max-iterations", type=int, default=None,
                    help="surround suite: raycam's max_iterations (default: RelativePoseOptions')")
    args = ap.parse_args()
    if args.suite == "surround":
        surround_main(args)
        return
    if args.suite == "batch17":
        batch17_main(args)
        return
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
