"""The unified model's flat xi-focal valley on bouguet_stereo_right (issue 10 follow-up).

Does raycam's bundle adjustment stop early? It fits ``model="unified"`` with the default
stopping rule and with a far tighter one, then runs OpenCV's omnidir on the same training
corners (``opencv_methods.run``) and restarts raycam's adjustment from OpenCV's intrinsics.
Prints the training RMS, the held-out RMS (shared protocol) and the intrinsics of each.

    PYTHONPATH=src python benchmarks/bench_unified_valley.py [--set bouguet_stereo_right]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

import bench_realdata as B
from common import single_thread


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", default="bouguet_stereo_right")
    a = ap.parse_args()
    if not B.SHARED_BENCH.is_dir():
        print(f"no shared real-data bench at {B.SHARED_BENCH}: nothing to do")
        return 0
    single_thread()
    import raycam
    import raycam.calib.corners as C
    from raycam.calib.corner_bundle import CornerTable, adjust
    from raycam.models import UnifiedOmni

    sys.path.append(str(B.SHARED_BENCH))
    datasets = B._shared("datasets")
    sys.modules.setdefault("datasets", datasets)
    ds = datasets.load(a.set)
    holdout = B._shared("common").holdout
    views = B.raycam_views(ds, ds.train)

    def show(label, cam, train_rms):
        test = holdout(B.ProtocolCamera(cam), ds)["test"]["rms_px"]
        print(f"{label}: train {train_rms:.7f} px, held-out {test:.5f} px, xi {cam.xi:.4f}, "
              f"f ({cam.fx:.2f}, {cam.fy:.2f}), dist {np.round(cam.dist, 5).tolist()}", flush=True)

    for tol, iters in ((C.FIT_TOLERANCE, 200), (1e-12, 2000)):
        saved, C.FIT_TOLERANCE = C.FIT_TOLERANCE, tol
        try:
            cal = raycam.calibrate_corners(views, tuple(ds.image_size), model="unified",
                                           options=C.CornerOptions(candidates=("unified",), max_iterations=iters))
        finally:
            C.FIT_TOLERANCE = saved
        show(f"raycam unified, tolerance {tol:g}, {iters} iterations", cal.camera, cal.rms_px)
    r = B.opencv_result(ds, "cv_omnidir")
    K, xi, D = r["intrinsics"]["K"], r["intrinsics"]["xi"], r["intrinsics"]["D"]
    w, h = ds.image_size
    cv = UnifiedOmni(w, h, xi, K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist=tuple(np.ravel(D)[:4]))
    show("OpenCV omnidir (its own poses)", cv, r["train"]["rms_px"])
    scale = C._length_scale([v["points"] for v in views])
    table = CornerTable.from_views([v["pixels"] for v in views], [v["points"] / scale for v in views])
    R, t, _ = C._pose_views(cv, table, iterations=100)
    res = adjust(cv, table, R, t, max_iterations=2000, tolerance=1e-14)
    show(f"raycam's LM started from OpenCV's intrinsics ({res.iterations} steps)", res.model,
         float(np.sqrt(np.mean(res.errors_px ** 2))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
