"""Corners at scale: raycam calibrate_corners / the CLI on up to 1e6 corners, beside OpenCV.

A pinhole with Brown distortion (1280 x 960, f = 1000 px) sees a 40 x 25 board (1000 corners
per view) in ``--views`` views at 0.2 px noise. raycam fits ``--model`` (default opencv5) on the
corners; cv2.calibrateCamera fits its default 5-coefficient model on the same corners in the same
process (one thread for both). Reports the wall time of each raycam stage (the progress lines
calibrate_corners prints), the totals side by side and the RMS reprojection error of each fit.

``--write FILE`` only writes the simulated set as a raycam-corners file (for the CLI:
``raycam calibrate --corners FILE --model opencv5 --out DIR``).

    PYTHONPATH=src python benchmarks/bench_corners_scale.py --views 1000 --model opencv5
    PYTHONPATH=src python benchmarks/bench_corners_scale.py --views 100 --model auto --no-opencv
    PYTHONPATH=src python benchmarks/bench_corners_scale.py --views 1000 --write /tmp/c1e6.json
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread  # noqa: E402


def simulated_set(n_views: int, seed: int = 0):
    """(CornerSet, truth camera): ``n_views`` views of a 40 x 25 board, every corner inside."""
    from raycam.models import PinholeBrown
    from raycam.sim.corner_views import board_points, simulate_corner_views

    truth = PinholeBrown(1280, 960, 1000.0, 1002.0, 641.0, 478.0, dist=(-0.25, 0.08, 0.0005, -0.0008, 0.0))
    cs, _ = simulate_corner_views(truth, n_views, np.random.default_rng(seed), board=board_points(40, 25, 10.0),
                                  noise_px=0.2, min_corners=1000, distance=600.0, max_angle_rad=0.3, tilt_rad=0.4,
                                  max_tries=100 * n_views)
    return cs, truth


def opencv_calibrate(cs) -> tuple[float, float, float]:
    """(wall s, CPU s, rms px) of cv2.calibrateCamera (k1 k2 p1 p2 k3, one thread) on the set's
    corners, from its default start (no initial camera matrix)."""
    import cv2

    cv2.setNumThreads(1)
    obj = [v.points.astype(np.float32) for v in cs.views]
    img = [v.pixels.astype(np.float32) for v in cs.views]
    t0, c0 = time.perf_counter(), time.process_time()
    rms, *_ = cv2.calibrateCamera(obj, img, tuple(cs.image_size), None, None)
    return time.perf_counter() - t0, time.process_time() - c0, float(rms)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--views", type=int, default=1000)
    ap.add_argument("--model", default="opencv5")
    ap.add_argument("--write", metavar="FILE", help="write the simulated corners file and stop")
    ap.add_argument("--no-opencv", action="store_true")
    a = ap.parse_args()
    single_thread()
    t0 = time.perf_counter()
    cs, truth = simulated_set(a.views)
    print(f"simulated {len(cs)} views, {cs.n_corners} corners in {time.perf_counter() - t0:.1f} s", flush=True)
    if a.write:
        from raycam.io.corners import save_corners

        save_corners(a.write, cs)
        print(f"wrote {a.write}")
        return 0
    import raycam

    meta = run_metadata()
    print(f"commit {meta['commit']}, {meta['cpu']}, load average {os.getloadavg()[0]:.2f} (shared machine: "
          "absolute times are disturbed by other jobs; compare the ratio)")
    lines = []
    t0, c0 = time.perf_counter(), time.process_time()

    def note(msg):
        lines.append((time.perf_counter() - t0, time.process_time() - c0, msg))
    try:
        cal = raycam.calibrate_corners(cs, model=a.model, progress=note)
    except TypeError:  # a raycam without progress lines (before w-polish)
        cal = raycam.calibrate_corners(cs, model=a.model)
    t_rc, c_rc = time.perf_counter() - t0, time.process_time() - c0
    print("  wall s    CPU s  stage (the line is printed as the stage starts)")
    for t, c, msg in lines:
        print(f"  {t:7.2f}  {c:7.2f}  {msg}")
    print(f"raycam {a.model}: wall {t_rc:.2f} s, CPU {c_rc:.2f} s, status {cal.status}, RMS {cal.rms_px:.4f} px")
    if not a.no_opencv:
        t_cv, c_cv, rms_cv = opencv_calibrate(cs)
        print(f"cv2.calibrateCamera: wall {t_cv:.2f} s, CPU {c_cv:.2f} s, RMS {rms_cv:.4f} px; raycam / OpenCV: "
              f"wall {t_rc / t_cv:.2f}x, CPU {c_rc / c_cv:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
