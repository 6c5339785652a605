"""Undistortion maps: raycam.maps.remap vs cv2.initUndistortRectifyMap, 1 MP, same process.

Also board detection: raycam.capture.boards.detect_corners on Bouguet's 25 VGA images (when
../shared/data/real or $RAYCAM_REAL_DATA is present).

    python benchmarks/bench_maps.py [--json out.json]

OpenCV is timed with one thread (cv2.setNumThreads(1)) and with its default threads; raycam's
kernel is single-threaded. Ratios are raycam time / OpenCV time (lower is better).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import ROOT, run_metadata, single_thread, time_call, write_json  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    args = ap.parse_args()
    single_thread()
    import cv2

    from raycam.maps import remap
    from raycam.models import KannalaBrandt, PinholeBrown

    w, h = 1280, 800  # 1.02 MP
    pb = PinholeBrown(w, h, 1000.0, 1001.0, 639.5, 399.5, dist=(-0.25, 0.1, 0.001, -0.0005, -0.02, 0.01, 0.002, 0.001))
    kb = KannalaBrandt(w, h, 400.0, 401.0, 641.0, 398.0, k=(0.05, -0.01, 0.002, -0.0003))
    newK = np.array([[700.0, 0, 639.5], [0, 700.0, 399.5], [0, 0, 1]])
    rows = []
    default_threads = cv2.getNumThreads()
    for name, cam, peer in [
        ("pinhole rational8", pb, lambda: cv2.initUndistortRectifyMap(pb.camera_matrix(), np.asarray(pb.dist), None, newK,
                                                                       (w, h), cv2.CV_32FC1)),
        ("fisheye KB", kb, lambda: cv2.fisheye.initUndistortRectifyMap(
            np.array([[kb.fx, 0, kb.cx], [0, kb.fy, kb.cy], [0, 0, 1]]), np.asarray(kb.k), np.eye(3), newK, (w, h),
            cv2.CV_32FC1)),
    ]:
        t_rc = time_call(lambda: remap(cam, "pinhole", camera_matrix=newK), repeats=9)
        cv2.setNumThreads(1)
        t_cv1 = time_call(peer, repeats=9)
        cv2.setNumThreads(default_threads)
        t_cvn = time_call(peer, repeats=9)
        mx, my = remap(cam, "pinhole", camera_matrix=newK)
        cx, cy = peer()
        ok = np.isfinite(mx)
        diff = float(max(np.abs(mx[ok] - cx[ok]).max(), np.abs(my[ok] - cy[ok]).max()))
        rows.append({"model": name, "raycam_ms": 1e3 * t_rc["median_s"], "opencv_1thread_ms": 1e3 * t_cv1["median_s"],
                     f"opencv_{default_threads}threads_ms": 1e3 * t_cvn["median_s"],
                     "ratio_vs_1thread": t_rc["median_s"] / t_cv1["median_s"],
                     "ratio_vs_default": t_rc["median_s"] / t_cvn["median_s"], "max_diff_px": diff})
    for r in rows:
        print(f"{r['model']:18s} raycam {r['raycam_ms']:7.1f} ms  OpenCV 1 thread {r['opencv_1thread_ms']:7.1f} ms "
              f"({r['ratio_vs_1thread']:.2f}x)  OpenCV {default_threads} threads "
              f"{r[f'opencv_{default_threads}threads_ms']:7.1f} ms ({r['ratio_vs_default']:.2f}x)  max diff {r['max_diff_px']:.1e} px")
    detect = None
    import os

    real = Path(os.environ.get("RAYCAM_REAL_DATA") or ROOT.parent / "shared" / "data" / "real")
    folder = real / "bouguet_calib_example_mono"
    if folder.is_dir():
        from raycam.capture.boards import detect_corners

        files = sorted(folder.glob("Image*.tif"))
        t = time_call(lambda: detect_corners(files, "chessboard:12x13:30mm", progress=False), repeats=3, warmup=0)
        detect = {"images": len(files), "seconds": t["median_s"]}
        print(f"detect_corners on {len(files)} Bouguet images (640x480): {t['median_s']:.2f} s")
    write_json(args.json, {"meta": run_metadata(), "maps": rows, "detect": detect})


if __name__ == "__main__":
    main()
