"""The cost and the values of the line uncertainty of a non-central corner calibration (issue 10
section 2, branch w-ncunc), against the central spline's ray uncertainty in the same process.

For a corners file (``raycam convert-corners`` output, e.g. BabelCalib plane or cube,
docs/real_data.md): the central spline calibration (``model="spline"``) and the non-central one
(``--model``, default ``spline-noncentral``), then, for each, report.json's ``ray_uncertainty``
entry as raycam calibrate computes it (``raycam.cli.cmd_calibrate._ray_uncertainty``: the
covariance, the 40-column grid), timed (wall and process CPU), with the medians and maxima of its
grids over the cells the corners were seen in.

    PYTHONPATH=src python benchmarks/bench_line_uncertainty.py CORNERS.json [--model spline-axial]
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


def main() -> None:
    import raycam
    from raycam.cli.cmd_calibrate import _ray_uncertainty
    from raycam.io.corners import load_corners

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("corners")
    ap.add_argument("--model", default="spline-noncentral", choices=("spline-noncentral", "spline-axial"))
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


if __name__ == "__main__":
    main()
