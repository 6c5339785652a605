"""SplineCentral: fit accuracy against parametric models, and throughput beside them.

Usage: PYTHONPATH=src python benchmarks/bench_spline.py [--n 20000] [--json PATH]

For each parametric camera (Kannala-Brandt fisheye, unified with distortion, pinhole + Brown)
and knot count: the time of ``SplineCentral.from_camera`` (every 4th pixel), the spline's
pixel error against the camera on ``n`` random pixels (max and RMS), and the time of
project (plain, with the dense Jacobian, compact Jacobian) and unproject (safeguarded
Newton) with its round-trip error. The parametric model's own project / unproject are timed
in the same process on the same points (``*_ratio`` = spline time / parametric time), and so is
OpenCV's projection of the same parametric model (``cv2.projectPoints``, ``cv2.fisheye`` /
``cv2.omnidir.projectPoints``): ``project_us_pt`` is the spline's projection per point (C++,
raycam._core), ``cv2_us_pt`` OpenCV's, ``cv2_px`` the largest pixel difference between OpenCV and
the parametric model (a check that both project the same camera). Times are this process's CPU
time (``time.process_time``): on the shared 2-core machine the wall time of calls longer than a
scheduler slice was 3-4x the CPU time.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from common import report, single_thread
from common import time_call as _time_call

single_thread()

from raycam.models import KannalaBrandt, PinholeBrown, SplineCentral, UnifiedOmni  # noqa: E402

W, H = 640, 480
CAMERAS = {
    "kannala-brandt": KannalaBrandt(W, H, 250.0, 255.0, 319.0, 241.0, k=(0.05, -0.01, 0.002, -0.0005)),
    "unified+dist": UnifiedOmni(W, H, 0.9, 300.0, 305.0, 320.0, 240.0, dist=(-0.1, 0.01, 0.001, 0.001)),
    "pinhole+brown5": PinholeBrown(W, H, 500.0, 510.0, 320.5, 240.2, dist=(-0.2, 0.05, 0.001, -0.002, 0.01)),
}


def time_call(fn, **kw):
    return _time_call(fn, clock=time.process_time, **kw)


def _cv2_project(name: str, cam, P):
    """OpenCV's projection of the parametric camera ``name`` (None without cv2), as a callable."""
    try:
        import cv2
    except ImportError:
        return None
    cv2.setNumThreads(1)
    K = np.array([[cam.fx, 0.0, cam.cx], [0.0, cam.fy, cam.cy], [0.0, 0.0, 1.0]])
    z = np.zeros(3)
    if name == "kannala-brandt":
        X = P.reshape(-1, 1, 3)
        return lambda: cv2.fisheye.projectPoints(X, z, z, K, np.asarray(cam.k, float))[0].reshape(-1, 2)
    if name.startswith("unified"):
        X = P.reshape(1, -1, 3)
        D = np.asarray(cam.dist, float).reshape(1, 4)
        return lambda: cv2.omnidir.projectPoints(X, z, z, K, float(cam.xi), D)[0].reshape(-1, 2)
    X = P.reshape(-1, 1, 3)
    return lambda: cv2.projectPoints(X, z, z, K, np.asarray(cam.dist, float))[0].reshape(-1, 2)


def _rows(n: int, counts: tuple[int, ...]) -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    for name, cam in CAMERAS.items():
        d, ok = cam.unproject(np.c_[rng.uniform(0, W - 1, 2 * n), rng.uniform(0, H - 1, 2 * n)])
        P = (d[ok] * rng.uniform(1, 10, (ok.sum(), 1)))[:n]
        truth = cam.project(P)[0]
        t_pp = time_call(lambda: cam.project(P), repeats=5)["median_s"]
        t_pu = time_call(lambda: cam.unproject(truth), repeats=3)["median_s"]
        cv = _cv2_project(name, cam, P)
        t_cv = time_call(cv, repeats=5)["median_s"] if cv is not None else float("nan")
        cv_px = float(np.abs(cv() - truth).max()) if cv is not None else float("nan")
        for count in counts:
            t_fit = time_call(lambda: SplineCentral.from_camera(cam, grid=count), repeats=3, warmup=0)["median_s"]
            s = SplineCentral.from_camera(cam, grid=count)
            px, valid = s.project(P)
            err = np.linalg.norm(px - truth, axis=1)
            t_p = time_call(lambda: s.project(P), repeats=5)["median_s"]
            m = min(n, 2000)  # the dense Jacobian is (m, 2, P)
            t_pj = time_call(lambda: s.project(P[:m], return_jacobian=True), repeats=3)["median_s"]
            t_pc = time_call(lambda: s.project_compact(P[:m]), repeats=5)["median_s"]
            t_u = time_call(lambda: s.unproject(px), repeats=3)["median_s"]
            back = s.project(s.unproject(px)[0])[0]
            rows.append({
                "camera": name, "count": count, "P": len(s.params), "n": len(P), "valid": float(valid.mean()),
                "fit_s": t_fit, "max_err_px": float(err.max()), "rms_err_px": float(np.sqrt(np.mean(err**2))),
                "project_ms": 1e3 * t_p, "project_ratio": t_p / t_pp,
                "project_us_pt": 1e6 * t_p / len(P), "cv2_us_pt": 1e6 * t_cv / len(P), "project_vs_cv2": t_p / t_cv,
                "cv2_px": cv_px,
                f"project_dense_jac_ms_{m}": 1e3 * t_pj, f"project_compact_ms_{m}": 1e3 * t_pc,
                "unproject_ms": 1e3 * t_u, "unproject_ratio": t_u / t_pu,
                "roundtrip_px": float(np.nanmax(np.abs(back - px))),
            })
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--counts", default="6,12,24", help="knot counts along the longer side, comma separated")
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = _rows(args.n, tuple(int(c) for c in args.counts.split(",")))
    report("bench_spline", rows, args.json)


if __name__ == "__main__":
    main()
