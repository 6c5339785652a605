"""The cost and the values of the line uncertainty of a non-central or axial corner calibration
(issue 10 section 2; branches w-ncunc, w-kbunc), against the central spline's ray uncertainty in
the same process, and optionally a parametric bootstrap of the prediction.

For a corners file (``raycam convert-corners`` output, e.g. BabelCalib plane or cube,
docs/real_data.md): the central spline calibration (``model="spline"``) and the non-central or
axial one (``--model``, default ``spline-noncentral``), then, for each, report.json's
``ray_uncertainty`` entry as raycam calibrate computes it (``raycam.cli.cmd_calibrate._ray_uncertainty``:
the covariance, the 40-column grid), timed (wall and process CPU), with the medians and maxima of
its grids over the cells the corners were seen in.

``--monte-carlo N`` (a model without a prior: ``kannala-brandt-axial``): the calibration's own
camera and poses re-project the corners it kept, N seeded sets of Gaussian noise of its
``sigma_px`` are added and each is refitted by the corner bundle adjustment from that camera;
the RMS change of each grid pixel's line with the frame's rigid motion removed
(``raycam.calib.ray_uncertainty.line_difference``) against the predicted sigma of the first
refit, as predicted / sampled over the seen cells.

    PYTHONPATH=src python benchmarks/bench_line_uncertainty.py CORNERS.json [--model spline-axial]
    PYTHONPATH=src python benchmarks/bench_line_uncertainty.py CORNERS.json --model kannala-brandt-axial --monte-carlo 40
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def _seen_cells(entry, pixels):
    u, v = np.asarray(entry["u"]), np.asarray(entry["v"])
    iu = np.clip(np.rint(pixels[:, 0] / u[-1] * (len(u) - 1)).astype(int), 0, len(u) - 1)
    iv = np.clip(np.rint(pixels[:, 1] / v[-1] * (len(v) - 1)).astype(int), 0, len(v) - 1)
    cells = np.zeros((len(v), len(u)), bool)
    cells[iv, iu] = True
    return cells


def _bootstrap(cal, corners, entry, seen, n: int) -> None:
    """--monte-carlo: the parametric bootstrap of the module docstring, printed."""
    from raycam.calib.corner_bundle import CornerTable, adjust
    from raycam.calib.corners import corner_views
    from raycam.calib.ray_uncertainty import intrinsics_covariance, line_difference, line_sigma

    cam, pose = cal.camera, cal.cam_from_target
    if getattr(cam, "regularisation", None) is not None:
        raise SystemExit(f"--monte-carlo: {cal.model} has a prior; its refits need the route's (tests do that)")
    _, pixels, points, *_ = corner_views(corners)
    keep = [~r for r in cal.rejected] if cal.rejected else [np.ones(len(x), bool) for x in points]
    views = [j for j in range(len(points)) if cal.posed[j]]
    X = [points[j][keep[j]] for j in views]
    R, t = pose.R[views], pose.t[views]
    clean = [cam.project(x @ Rj.T + tj)[0] for x, Rj, tj in zip(X, R, t)]
    ok = [np.isfinite(q).all(axis=1) for q in clean]
    X, clean = [x[m] for x, m in zip(X, ok)], [q[m] for q, m in zip(clean, ok)]
    U, V = np.meshgrid(entry["u"], entry["v"])
    q = np.c_[U.ravel(), V.ravel()][seen.ravel()]
    rng = np.random.default_rng(0)
    changes, pred = [], None
    t0 = time.perf_counter()
    for i in range(n):
        noisy = [c + rng.normal(0, entry["sigma_px"], c.shape) for c in clean]
        res = adjust(cam, CornerTable.from_views(noisy, X), R, t, loss="squared", max_iterations=100, tolerance=1e-12)
        if i == 0:
            cov = intrinsics_covariance(res.model, noisy, X, res.R, res.t)
            pred = line_sigma(res.model, q, cov.covariance, cov.depth, align=np.ones(len(q), bool))
        changes.append(line_difference(cam, res.model, q, cov.depth, align=np.ones(len(q), bool))[0])
    ch = np.array(changes)
    print(f"\nparametric bootstrap, {n} refits of {sum(len(x) for x in X)} corners at {entry['sigma_px']:.4g} px "
          f"({time.perf_counter() - t0:.1f} s), {len(q)} seen cells, predicted / sampled (frame's motion removed; "
          f"the prediction from the first refit, its noise estimate {cov.sigma_px:.4g} px):")
    print("| line | median | 5 % | 95 % | min | max |\n|---|---|---|---|---|---|")
    for name, p, part in (("direction", pred[0], ch[:, :, :3]), ("position", pred[1], ch[:, :, 3:])):
        ratio = p / np.sqrt(np.mean(np.sum(part**2, axis=2), axis=0))
        print(f"| {name} | {np.median(ratio):.3f} | {np.percentile(ratio, 5):.3f} | {np.percentile(ratio, 95):.3f} | "
              f"{ratio.min():.3f} | {ratio.max():.3f} |")


def main() -> None:
    import raycam
    from raycam.cli.cmd_calibrate import _ray_uncertainty
    from raycam.io.corners import load_corners

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corners")
    ap.add_argument("--model", default="spline-noncentral",
                    choices=("spline-noncentral", "spline-axial", "kannala-brandt-axial"))
    ap.add_argument("--monte-carlo", type=int, default=0, metavar="N", help="refits of a parametric bootstrap")
    args = ap.parse_args()
    corners = load_corners(args.corners)
    pixels = np.concatenate([np.asarray(v.pixels, float) for v in corners.views])
    print(f"{args.corners}: {len(corners)} views, {corners.n_corners} corners")
    print("| model | calibrate wall s | uncertainty wall s | CPU s | sigma_px | depth | direction deg median / max "
          "(seen cells) | camera frame deg median | position median / max | position camera frame median |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for model in ("spline", args.model):
        t0 = time.perf_counter()
        cal = raycam.calibrate_corners(corners, model=model)
        t1, c1 = time.perf_counter(), time.process_time()
        e = _ray_uncertainty(cal, corners)
        t2, c2 = time.perf_counter(), time.process_time()
        if not e["available"]:
            print(f"| {model} | {t1 - t0:.1f} | not available: {e['reason']} |")
            continue
        seen = _seen_cells(e, pixels)
        stat = {key: np.array(e[key], float)[seen] for key in e if key.startswith(("sigma_deg", "sigma_camera",
                                                                                    "position_sigma"))}
        stat = {key: a[np.isfinite(a)] for key, a in stat.items()}
        pos = (f"{np.median(stat['position_sigma']):.3g} / {np.max(stat['position_sigma']):.3g} {cal.units}",
               f"{np.median(stat['position_sigma_camera_frame']):.3g}") if "position_sigma" in e else ("-", "-")
        depth = f"{e['reference_depth']:.4g} {cal.units}" if "reference_depth" in e else "-"
        print(f"| {model} | {t1 - t0:.1f} | {t2 - t1:.2f} | {c2 - c1:.2f} | {e['sigma_px']:.4g} | {depth} | "
              f"{np.median(stat['sigma_deg']):.3g} / {np.max(stat['sigma_deg']):.3g} | "
              f"{np.median(stat['sigma_camera_frame_deg']):.3g} | {pos[0]} | {pos[1]} |")
    if args.monte_carlo:
        _bootstrap(cal, corners, e, seen & np.isfinite(np.array(e["sigma_deg"], float)), args.monte_carlo)


if __name__ == "__main__":
    main()
