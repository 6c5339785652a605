"""Speed and accuracy of raycam.calibrate_corners on simulated checkerboards, beside OpenCV.

20 views x 100 corners (a 10 x 10 board) of a pinhole with Brown distortion at 0.2 px noise:
raycam with model="auto" (its default candidates, raycam.calib.corners.CORNER_MODELS: the
parametric models and the spline's grid, each 5-fold cross-validated) and with one model
(opencv8), and cv2.calibrateCamera (rational model) on the same corners in the same process.
Reports wall time (median of 3 after a warm-up), the process CPU time per call (less disturbed
by other jobs on a shared machine) and the ray error against the truth.

``--real bouguet``: Bouguet's mono set instead (25 views x 156 corners, the user scale of issue
10/14; /work/shared/data/real, skipped when absent), no truth: no ray error. ``--blas-threads
default`` leaves BLAS at its own thread count (as a user runs it) instead of pinning one thread
for the whole process (the library pins one inside its adjustments itself).

    PYTHONPATH=src python benchmarks/bench_corners.py [--views 20] [--repeats 3]
    PYTHONPATH=src python benchmarks/bench_corners.py --real bouguet --repeats 1 --warmup 0 --blas-threads default
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, time_call  # noqa: E402

#: ../shared/data/real beside the checkout (main) or beside the worktree folder (/work/wt/NAME),
#: or where RAYCAM_REAL_DATA points
_ROOT = Path(__file__).resolve().parents[1]
REAL = Path(os.environ.get("RAYCAM_REAL_DATA") or next(
    (p / "shared" / "data" / "real" for p in _ROOT.parents[:2] if (p / "shared" / "data" / "real").is_dir()),
    _ROOT.parent / "shared" / "data" / "real"))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--real", choices=("bouguet",), default=None, help="a real set instead of the simulated one")
    ap.add_argument("--blas-threads", choices=("1", "default"), default="1")
    a = ap.parse_args()
    if a.blas_threads == "1":
        single_thread()

    import raycam
    from raycam.models import PinholeBrown
    from raycam.sim.corner_views import board_points, simulate_corner_views

    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    rng = np.random.default_rng(0)
    cs, _ = simulate_corner_views(truth, a.views, rng, board=board_points(10, 10, 20.0), noise_px=0.2,
                                  min_corners=100, distance=450.0, max_angle_rad=0.35)
    title = "0.2 px noise"
    if a.real == "bouguet":
        from raycam.io.corner_formats import load_matlab_corners

        mat = REAL / "bouguet_calib_example_mono" / "calib_data.mat"
        if not mat.is_file():
            print(f"skipped: {mat} not present")
            return 0
        cs, title = load_matlab_corners(mat, (640, 480)), "Bouguet's mono set (real, no truth)"
    q = rng.uniform([0, 0], [639, 479], size=(5000, 2))
    d_true = truth.unproject(q)[0]

    def ray_err(cam_unproject):
        d = cam_unproject(q)
        ok = np.all(np.isfinite(d), axis=1)
        c = np.clip(np.sum(d[ok] * d_true[ok], axis=1), -1, 1)
        if a.real:
            return float("nan")
        return float(np.degrees(np.median(np.arctan2(np.linalg.norm(np.cross(d[ok], d_true[ok]), axis=1), c))))

    rows = []
    for label, kw in (("raycam auto", {}), ("raycam opencv8", {"model": "opencv8"})):
        res = {}

        def run():
            res["cal"] = raycam.calibrate_corners(cs, **kw)

        c0 = time.process_time()
        t = time_call(run, repeats=a.repeats, warmup=a.warmup)
        cpu = (time.process_time() - c0) / (a.repeats + a.warmup)
        cal = res["cal"]
        rows.append((label, t["median_s"], cpu, cal.model, cal.rms_px, ray_err(lambda x: cal.camera.unproject(x)[0])))
    try:
        import cv2

        cv2.setNumThreads(1)
        obj = [v.points.astype(np.float32).reshape(-1, 1, 3) for v in cs.views]
        img = [v.pixels.astype(np.float32).reshape(-1, 1, 2) for v in cs.views]
        out = {}

        def run_cv():
            out["r"] = cv2.calibrateCamera(obj, img, cs.image_size, None, None, flags=cv2.CALIB_RATIONAL_MODEL)

        c0 = time.process_time()
        t = time_call(run_cv, repeats=a.repeats, warmup=a.warmup)
        cpu = (time.process_time() - c0) / (a.repeats + a.warmup)
        rms, K, D = out["r"][:3]

        def cv_unproject(x):
            u = cv2.undistortPoints(x.reshape(-1, 1, 2), K, D).reshape(-1, 2)
            d = np.c_[u, np.ones(len(u))]
            return d / np.linalg.norm(d, axis=1, keepdims=True)

        rows.append(("cv2.calibrateCamera rational", t["median_s"], cpu, "rational8", rms, ray_err(cv_unproject)))
    except ImportError:
        pass
    meta = run_metadata()
    n_views = len(cs.views)
    print(f"{n_views} views x {cs.n_corners // n_views} corners, {title}; BLAS threads {a.blas_threads}; load "
          f"average {os.getloadavg()[0]:.1f}; commit {meta.get('commit', '?')}")
    print("| method | median wall s | CPU s (mean) | wall ratio vs cv2 | CPU ratio vs cv2 | model | train RMS px | "
          "median ray error deg |")
    print("|---|---|---|---|---|---|---|---|")
    t_cv, c_cv = rows[-1][1:3] if rows[-1][0].startswith("cv2") else (float("nan"), float("nan"))
    for label, t, cpu, m, r, e in rows:
        print(f"| {label} | {t:.2f} | {cpu:.2f} | {t / t_cv:.1f}x | {cpu / c_cv:.1f}x | {m} | {r:.4f} | {e:.2e} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
