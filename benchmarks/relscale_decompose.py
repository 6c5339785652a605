"""Why raycam's median scale error is above PoseLib's in some cells of issue 14's relative pose grid.

On the problems of ``bench_relative_pose.py --suite surround`` (the same generator and seed, so
each cell has the bench's problems), every problem is solved by raycam and PoseLib, and then
refitted from fixed inlier sets with fixed costs, so that the estimators differ in one thing at
a time:

- ``raycam``, ``poselib``: the estimators as the bench runs them;
- ``rc@true`` / ``rc@pl``: raycam's final fit (``relpose_refine_mixture``: EM on the mixture,
  Cauchy at tau, angular error) on the true inliers from the truth / on PoseLib's inliers from
  PoseLib's pose;
- ``pl@true`` / ``pl@rc``: PoseLib's final refinement (``refine_generalized_relative_pose``:
  Sampson error per camera pair in normalised coordinates, Cauchy at half the threshold, as
  PoseLib 2.0.5's ``estimate_generalized_relative_pose`` sets it) on the true inliers
  from the truth / on raycam's inliers from raycam's pose; ``plLS@true``: the same cost without
  the loss (least squares);
- ``ml@true``: the maximum-likelihood estimate of the bench's noise model on the true inliers
  (two-view bundle adjustment: the pose and one 3D point per match, pixel reprojection errors
  in the camera of each side; :func:`two_view_ml`), the estimate no method that knows the
  inliers beats on average.

Reported per cell: the median |scale error| of each (%), the paired median difference raycam -
PoseLib with a bootstrap 90 % interval (problems resampled, 2000 draws), the share of problems
where raycam's scale error is the smaller, the medians over the problems whose scale raycam
claims (both methods on that population), and the signed median (bias). Both bench medians are
over every problem of the cell (a failure counts as infinite), claimed or not.

Usage: OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/relscale_decompose.py
       [--cells 3px/30%,4px/30%,3px/70%,4px/70%,2px/10%] [--problems 100]
       [--set grid|A|B|C] [--seed 12345] [--known-inliers | --no-refits] [--json out.json]
Set ``grid``: the problem sets of the full grid (``--problems 1 --grid-outliers
0.1,0.3,0.5,0.7``); ``A`` / ``B``: the sets of branches w-relfail and w-relwin (``--problems 100
--grid-outliers 0.7`` / ``--problems 1 --grid-outliers 0.5,0.3,0.1``); ``C``: w-relfail's held-out
set (``--problems 1 --grid-outliers 0.3,0.7``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, write_json  # noqa: E402

single_thread()

import numpy as np  # noqa: E402

import bench_relative_pose as bench  # noqa: E402
from raycam import _core  # noqa: E402
from raycam.geometry import Pose, rotation_angle, so3_exp  # noqa: E402
from raycam.pose.relative import RelativePoseOptions, _pair_squared_errors  # noqa: E402

#: the bench's problem sets: (issue problems drawn first, the outlier ratios in the bench's order)
SETS = {"grid": (1, (0.1, 0.3, 0.5, 0.7)), "A": (100, (0.7,)), "B": (1, (0.5, 0.3, 0.1)), "C": (1, (0.3, 0.7))}


def problem_sets(which: str, n: int, seed: int = 12345) -> dict[float, list]:
    """The bench's problems: its issue problems (30 %), then n per outlier ratio, in its order."""
    rng = np.random.default_rng(seed)
    issue, ratios = SETS[which]
    for _ in range(issue):
        bench.surround_problem(rng, outliers=0.3)
    return {r: [bench.surround_problem(rng, outliers=r) for _ in range(n)] for r in ratios}


def _project(A, c, X):
    """Pixels (N,2) of rig-frame points X (N,3) in pinholes with cam_from_rig rotations A (N,3,3)
    (rows: the camera axes in the rig frame) and centres c (N,3), and d pixel / d X (N,2,3)."""
    Xc = np.einsum("nij,nj->ni", A, X - c)
    x, y, z = Xc.T
    P = np.zeros((len(X), 2, 3))
    P[:, 0, 0] = P[:, 1, 1] = bench.SF / z
    P[:, 0, 2], P[:, 1, 2] = -bench.SF * x / z**2, -bench.SF * y / z**2
    px = np.column_stack([bench.SF * x / z + bench.CX, bench.SF * y / z + bench.CY])
    return px, P @ A


def _skew(v):
    S = np.zeros(v.shape[:-1] + (3, 3))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    return S - np.swapaxes(S, -1, -2)


def two_view_ml(data, R, t, iterations: int = 30, pose_fixed: bool = False):
    """Maximum-likelihood rig2_from_rig1 (x2 = R x1 + t) of isotropic Gaussian pixel noise:
    Levenberg-Marquardt on the pose and one rig-frame-1 point per match, minimising the squared
    pixel reprojection errors in the matched camera at each time (the points eliminated by the
    Schur complement), started at (R, t) with the points triangulated there (mid-point).

    Args:
        data: the bench's matches (k1 (N,), px1 (N,2), k2 (N,), px2 (N,2)) of true inliers.
        R, t: (3,3), (3,) the start.
        pose_fixed: keep (R, t) and adjust the points only (the reprojection cost of that pose).
    Returns:
        (R, t, rms px) at the minimum.
    """
    k1, p1, k2, p2 = data
    A1, c1 = bench.R_RIG_CAM[k1].transpose(0, 2, 1), bench.C_RIG[k1]
    A2, c2 = bench.R_RIG_CAM[k2].transpose(0, 2, 1), bench.C_RIG[k2]
    o1, d1 = bench.surround_rays(k1, p1)
    o2, d2 = bench.surround_rays(k2, p2)
    o2, d2 = (o2 - t) @ R, d2 @ R  # side 2 in frame 1
    # mid-point of the two rays: depths along d1, d2 from the 2x2 normal equations
    b, w = np.einsum("ni,ni->n", d1, d2), o2 - o1
    den = 1.0 - b * b
    s1 = (np.einsum("ni,ni->n", w, d1) - b * np.einsum("ni,ni->n", w, d2)) / den
    s2 = (b * np.einsum("ni,ni->n", w, d1) - np.einsum("ni,ni->n", w, d2)) / den
    X = 0.5 * (o1 + s1[:, None] * d1 + o2 + s2[:, None] * d2)

    def residuals(R, t, X):
        q1, J1 = _project(A1, c1, X)
        Y = X @ R.T + t
        q2, J2 = _project(A2, c2, Y)
        return np.concatenate([q1 - p1, q2 - p2], axis=1), J1, J2, Y

    r, J1, J2, Y = residuals(R, t, X)
    cost, lam = float(np.sum(r * r)), 1e-3
    for _ in range(iterations):
        n = len(X)
        JX = np.concatenate([J1, J2 @ R], axis=1)  # (N,4,3)
        Jp = np.zeros((n, 4, 6))
        Jp[:, 2:, :3] = -J2 @ _skew(Y - t)  # R <- exp(w) R: d(R X)/dw = -[R X]_x
        Jp[:, 2:, 3:] = J2
        HXX = np.einsum("nki,nkj->nij", JX, JX)
        HXp = np.einsum("nki,nkj->nij", JX, Jp)
        gX, gp = np.einsum("nki,nk->ni", JX, r), np.einsum("nki,nk->i", Jp, r)
        Hpp = np.einsum("nki,nkj->ij", Jp, Jp)
        while True:
            inv = np.linalg.inv(HXX + lam * np.eye(3) * np.trace(HXX, axis1=1, axis2=2)[:, None, None] / 3)
            HpX_inv = np.einsum("nki,nkj->nij", HXp, inv)  # H_pX H_XX^-1 (H_XX symmetric)
            S = Hpp + lam * np.diag(np.diag(Hpp)) - np.einsum("nik,nkj->ij", HpX_inv, HXp)
            dp = np.zeros(6) if pose_fixed else np.linalg.solve(S, -(gp - np.einsum("nik,nk->i", HpX_inv, gX)))
            dX = -np.einsum("nij,nj->ni", inv, gX + np.einsum("nij,j->ni", HXp, dp))
            Rn, tn, Xn = so3_exp(dp[:3]) @ R, t + dp[3:], X + dX
            rn, J1n, J2n, Yn = residuals(Rn, tn, Xn)
            cn = float(np.sum(rn * rn))
            if cn <= cost:
                break
            lam *= 10.0
            if lam > 1e8:
                return R, t, float(np.sqrt(cost / r.size))
        done = cost - cn < 1e-12 * cost
        R, t, X, r, J1, J2, Y, cost, lam = Rn, tn, Xn, rn, J1n, J2n, Yn, cn, max(lam / 10.0, 1e-9)
        if done:
            break
    return R, t, float(np.sqrt(cost / r.size))


def _poselib_setup(data, subset):
    """PoseLib's matches of the pairs in subset (bool (N,)), grouped per (camera 1, camera 2),
    with each group's pair indices, and the rig's extrinsics and cameras (as the bench's)."""
    import poselib

    k1, p1, k2, p2 = data
    idx = [np.flatnonzero(subset & (k1 == a) & (k2 == b)) for a in range(4) for b in range(4)]
    idx = [i for i in idx if len(i)]
    matches = bench.poselib_matches(k1[subset], p1[subset], k2[subset], p2[subset])
    ext = []
    for c in range(4):
        e = poselib.CameraPose()
        e.R, e.t = bench.R_RIG_CAM[c].T, -bench.R_RIG_CAM[c].T @ bench.C_RIG[c]
        ext.append(e)
    cams = [{"model": "PINHOLE", "width": bench.W, "height": bench.H, "params": [bench.SF, bench.SF, bench.CX, bench.CY]}] * 4
    return matches, idx, ext, cams


def poselib_estimate(data, thr_px):
    """PoseLib's estimate as the bench runs it, with its inliers as a bool (N,) mask."""
    import poselib

    matches, idx, ext, cams = _poselib_setup(data, np.ones(len(data[0]), dtype=bool))
    pose, info = poselib.estimate_generalized_relative_pose(matches, ext, cams, ext, cams, {"max_epipolar_error": thr_px}, {})
    inl = np.zeros(len(data[0]), dtype=bool)
    for i, m in zip(idx, info["inliers"]):
        inl[i] = np.asarray(m, dtype=bool)
    return pose.R, pose.t, inl


def poselib_refine(data, subset, R, t, loss_px=None):
    """PoseLib's final refinement on the subset: Sampson error per camera pair, Cauchy loss of
    scale loss_px (PoseLib 2.0.5's estimate_generalized_relative_pose uses half its
    max_epipolar_error), least squares where None."""
    import poselib

    matches, _, ext, cams = _poselib_setup(data, subset)
    start = poselib.CameraPose()
    start.R, start.t = R, t
    opt = {"loss_type": "TRIVIAL"} if loss_px is None else {"loss_type": "CAUCHY", "loss_scale": float(loss_px)}
    pose, _ = poselib.refine_generalized_relative_pose(matches, start, ext, cams, ext, cams, opt)
    return pose.R, pose.t


def scipy_fit(data, subset, R, t, loss_px=None, sampson=False):
    """raycam's pair error (angular, or with the pinholes' 1 px covariances the Sampson error of
    the generalized epipolar constraint) minimised by scipy on the subset: least squares, or
    Cauchy of scale loss_px; the cost decomposition's fits."""
    from scipy.optimize import least_squares

    k1, p1, k2, p2 = (a[subset] for a in data)
    o1, d1 = bench.surround_rays(k1, p1)
    o2, d2 = bench.surround_rays(k2, p2)
    cov = {"c1": bench.pixel_ray_covariances(k1, d1), "c2": bench.pixel_ray_covariances(k2, d2)} if sampson else {}

    def pose(x):
        return so3_exp(x[:3]) @ R, t + x[3:]

    def residuals(x):
        Rx, tx = pose(x)
        e2 = _pair_squared_errors(Pose(Rx, tx, check=False), o1, d1, o2, d2, **cov)
        g = np.einsum("ij,ij->i", o1 @ Rx.T + tx - o2, np.cross(d1 @ Rx.T, d2))  # the gap's sign
        return np.sign(g) * np.sqrt(np.minimum(e2, 1.0)) * bench.SF  # in px at the image centre

    r = least_squares(residuals, np.zeros(6), x_scale=np.r_[1e-3 * np.ones(3), 1e-2 * np.ones(3)],
                      loss="linear" if loss_px is None else "cauchy", f_scale=1.0 if loss_px is None else loss_px)
    return pose(r.x)


def raycam_refine(data, subset, R, t, thr_px):
    """raycam's final fit (relpose_refine_mixture at tau) on the pairs of subset."""
    k1, p1, k2, p2 = data
    o1, d1 = bench.surround_rays(k1[subset], p1[subset])
    o2, d2 = bench.surround_rays(k2[subset], p2[subset])
    r = _core._relpose_refine_mixture(o1, d1, o2, d2, np.ascontiguousarray(R, dtype=float), np.asarray(t, dtype=float),
                                      thr_px / bench.SF, RelativePoseOptions().refine_iterations)
    return np.asarray(r["R"]).reshape(3, 3), np.asarray(r["t"])


def evaluate(probs, thr_px, refits=True):
    """Per problem: signed scale errors (|t| / |t_gt| - 1) of every estimate (the two estimators
    alone where not refits), rotation errors, raycam's claim and both inlier sets' sizes."""
    rows = []
    for data, (Rg, tg), true_inl in probs:
        (Rr, tr), info = bench.surround_raycam(data, thr_px)
        row = {"claimed": bool(info["scale_observable"]), "true_inliers": int(true_inl.sum())}
        est = {}
        if Rr is not None:
            est["raycam"] = (Rr, tr)
            k1, p1, k2, p2 = data
            o1, d1 = bench.surround_rays(k1, p1)
            o2, d2 = bench.surround_rays(k2, p2)
            rc_inl = _pair_squared_errors(Pose(Rr, tr, check=False), o1, d1, o2, d2) < (thr_px / bench.SF) ** 2
            if refits:
                est["pl@rc"] = poselib_refine(data, rc_inl, Rr, tr, 0.5 * thr_px)
        Rp, tp, pl_inl = poselib_estimate(data, thr_px)
        est["poselib"] = (Rp, tp)
        row["pl_inliers"], row["pl_true_share"] = int(pl_inl.sum()), float(true_inl[pl_inl].mean())
        if Rr is not None:
            row["rc_inliers"], row["rc_true_share"] = int(rc_inl.sum()), float(true_inl[rc_inl].mean())
        if refits:
            est["rc@pl"] = raycam_refine(data, pl_inl, Rp, tp, thr_px)
            est["rc@true"] = raycam_refine(data, true_inl, Rg, tg, thr_px)
            est["pl@true"] = poselib_refine(data, true_inl, Rg, tg, 0.5 * thr_px)
            est["plLS@true"] = poselib_refine(data, true_inl, Rg, tg)
            Rm, tm, row["ml_rms_px"] = two_view_ml(tuple(a[true_inl] for a in data), Rg, tg)
            est["ml@true"] = (Rm, tm)
        row["scale"] = {k: float(np.linalg.norm(t) / np.linalg.norm(tg) - 1.0) for k, (_, t) in est.items()}
        row["rot_deg"] = {k: float(np.rad2deg(rotation_angle(R @ Rg.T))) for k, (R, _) in est.items()}
        rows.append(row)
    return rows


def known_inlier_fits(probs, thresholds):
    """The costs alone, on the true inliers from the truth (no search, no inlier selection):
    signed scale errors of the ML estimate; PoseLib's Sampson refinement by least squares
    (``plLS``) and with its Cauchy at half each threshold (``pl{thr}px``); raycam's final fit at
    each threshold (``rc{thr}px``); raycam's angular error by least squares (``angLS``) and
    Cauchy at half the threshold (``ang{thr}px/2``), its Sampson error by least squares
    (``rcSampLS``)."""
    rows = []
    for data, (Rg, tg), true_inl in probs:
        est = {"ml": two_view_ml(tuple(a[true_inl] for a in data), Rg, tg)[:2],
               "plLS": poselib_refine(data, true_inl, Rg, tg), "angLS": scipy_fit(data, true_inl, Rg, tg),
               "rcSampLS": scipy_fit(data, true_inl, Rg, tg, sampson=True)}
        for thr in thresholds:
            est[f"rc{thr:g}px"] = raycam_refine(data, true_inl, Rg, tg, thr)
            est[f"pl{thr:g}px"] = poselib_refine(data, true_inl, Rg, tg, 0.5 * thr)
            est[f"ang{thr:g}px/2"] = scipy_fit(data, true_inl, Rg, tg, 0.5 * thr)
        rows.append({k: float(np.linalg.norm(t) / np.linalg.norm(tg) - 1.0) for k, (_, t) in est.items()})
    return rows


def summarise_known(rows, rng):
    """Median |scale error| (%) of each fit, and each against the ML estimate paired per
    problem: the median of |e| / |e_ml| and a bootstrap 90 % interval of the medians' ratio."""
    keys = list(rows[0])
    a = {k: np.abs([r[k] for r in rows]) for k in keys}
    boot = rng.integers(0, len(rows), (2000, len(rows)))
    out = {}
    for k in keys:
        ratio = np.median(a[k][boot], axis=1) / np.median(a["ml"][boot], axis=1)
        out[k] = {"median_pct": 100 * float(np.median(a[k])), "rms_pct": 100 * float(np.sqrt(np.mean(a[k] ** 2))),
                  "median_ratio_to_ml": float(np.median(a[k]) / np.median(a["ml"])),
                  "median_ratio_to_ml_90ci": [float(v) for v in np.quantile(ratio, [0.05, 0.95])],
                  "smaller_than_ml_share": float(np.mean(a[k] < a["ml"]))}
    return out


def _abs(rows, key):
    return np.array([abs(r["scale"].get(key, np.inf)) for r in rows])


def summarise(rows, rng):
    keys = [k for k in ("raycam", "poselib", "rc@true", "pl@true", "plLS@true", "ml@true", "rc@pl", "pl@rc")
            if any(k in r["scale"] for r in rows)]
    out = {f"median_{k}": 100 * float(np.median(_abs(rows, k))) for k in keys}
    a, b = _abs(rows, "raycam"), _abs(rows, "poselib")
    boot = rng.integers(0, len(rows), (2000, len(rows)))
    diff = np.median(a[boot], axis=1) - np.median(b[boot], axis=1)
    out["median_diff"] = 100 * float(np.median(a) - np.median(b))
    out["median_diff_90ci"] = [100 * float(v) for v in np.quantile(diff, [0.05, 0.95])]
    both = np.isfinite(a) & np.isfinite(b) & (a < 0.2) & (b < 0.2)
    out["raycam_smaller_share"] = float(np.mean(a[both] < b[both]))
    out["rms_within_20pct"] = {k: 100 * float(np.sqrt(np.mean(_abs(rows, k)[both] ** 2))) for k in keys}
    claimed = np.array([r["claimed"] for r in rows])
    out["claimed"] = int(claimed.sum())
    out["median_claimed_only"] = {k: 100 * float(np.median(_abs(rows, k)[claimed])) for k in ("raycam", "poselib")}
    cb = [np.flatnonzero(claimed)[rng.integers(0, claimed.sum(), claimed.sum())] for _ in range(2000)]
    out["median_diff_claimed_only_90ci"] = [100 * float(v) for v in np.quantile(
        [np.median(a[i]) - np.median(b[i]) for i in cb], [0.05, 0.95])]
    out["median_refused_only"] = {k: 100 * float(np.median(_abs(rows, k)[~claimed])) for k in ("raycam", "poselib")}
    rot = {k: np.array([r["rot_deg"].get(k, np.inf) for r in rows]) for k in ("raycam", "poselib", "ml@true") if k in keys}
    out["median_rot_deg"] = {k: float(np.median(v)) for k, v in rot.items()}
    out["raycam_rot_smaller_share"] = float(np.mean(rot["raycam"][both] < rot["poselib"][both]))
    out["signed_median"] = {k: 100 * float(np.median([r["scale"].get(k, np.nan) for r in rows])) for k in keys}
    if "ml@true" in keys:
        out["ml_vs_poselib_smaller_share"] = float(np.mean(_abs(rows, "ml@true") < b))
        out["ml_rms_px"] = float(np.median([r["ml_rms_px"] for r in rows]))
    for side in ("rc", "pl"):
        out[f"{side}_true_share"] = float(np.median([r[f"{side}_true_share"] for r in rows if f"{side}_true_share" in r]))
        out[f"{side}_inliers"] = float(np.median([r[f"{side}_inliers"] for r in rows if f"{side}_inliers" in r]))
    out["true_inliers"] = float(np.median([r["true_inliers"] for r in rows]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cells", default="3px/30%,4px/30%,3px/70%,4px/70%,2px/10%")
    ap.add_argument("--problems", type=int, default=100)
    ap.add_argument("--set", choices=sorted(SETS), default="grid")
    ap.add_argument("--seed", type=int, default=12345, help="the bench's seed (another: problems beyond the grid)")
    ap.add_argument("--known-inliers", action="store_true",
                    help="the costs alone on the true inliers (known_inlier_fits), every threshold of --cells per ratio")
    ap.add_argument("--no-refits", action="store_true", help="raycam and PoseLib alone (paired records, fast)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    sets = problem_sets(args.set, args.problems, args.seed)
    rng = np.random.default_rng(0)
    results = {}
    if args.known_inliers:
        cells = [c.split("/") for c in args.cells.split(",")]
        for ratio in sorted({float(r.rstrip("%")) / 100 for _, r in cells}):
            thresholds = sorted({float(t.rstrip("px")) for t, r in cells if float(r.rstrip("%")) / 100 == ratio})
            rows = known_inlier_fits(sets[ratio], thresholds)
            results[f"known/{ratio:.0%}"] = s = summarise_known(rows, rng)
            print(f"known inliers, {ratio:.0%} outliers", s, flush=True)
            s["rows"] = rows
            write_json(args.json, {"meta": run_metadata(), "results": results})
        return
    for cell in args.cells.split(","):
        thr, ratio = cell.split("/")
        rows = evaluate(sets[float(ratio.rstrip("%")) / 100], float(thr.rstrip("px")), refits=not args.no_refits)
        results[cell] = s = summarise(rows, rng)
        s["rows"] = rows
        print(cell, {k: v for k, v in s.items() if k != "rows"}, flush=True)
        write_json(args.json, {"meta": run_metadata(), "results": results})


if __name__ == "__main__":
    main()
