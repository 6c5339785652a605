"""Per-point time of the parametric models' C++ projection (cpp/include/raycam/parametric.h,
with d pixel / d point and d pixel / d params, as the corner bundle adjustment uses it) beside
their NumPy route (``model.project(return_jacobian=True)``) and OpenCV's projectPoints of the
same model on the same points (issue 14 section 2 asks for the ratios).

OpenCV always computes its Jacobian (by rvec, tvec, f, c and the distortion: 2N x (10 + nd)),
so its rows are the with-Jacobian work; raycam's are given with and without. Points: N in
front of the camera within each model's field of view, one pose (identity). Pixels of the C++
projection against OpenCV's (max |difference|) check that the same model is timed.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_parametric_native.py [--n 100000] [--repeats 7]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report, single_thread, time_call  # noqa: E402


def _models():
    from raycam.models import KannalaBrandt, PinholeBrown, UnifiedOmni

    return {
        "opencv5": PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.01)),
        "opencv8 (rational)": PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0,
                                           dist=(0.1, -0.05, 0.001, -0.001, 0.01, 0.3, -0.02, 0.01)),
        "kannala-brandt": KannalaBrandt(640, 480, 250.0, 252.0, 321.0, 239.0, k=(0.02, -0.01, 0.003, -0.001)),
        "unified": UnifiedOmni(640, 480, 0.8, 450.0, 452.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.001, -0.001)),
    }


def _points(rng, n: int, half_angle: float) -> np.ndarray:
    """(n,3) points at angles up to ``half_angle`` off the axis, distances 1-5."""
    theta = half_angle * np.sqrt(rng.uniform(size=n))
    phi = rng.uniform(0, 2 * np.pi, size=n)
    d = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi), np.cos(theta)], axis=1)
    return d * rng.uniform(1.0, 5.0, size=(n, 1))


def _opencv(name: str, m, P: np.ndarray):
    """A function projecting P with OpenCV's implementation of model m, and its pixels."""
    import cv2

    z = np.zeros(3)
    if name.startswith("opencv"):
        K, D = m.camera_matrix(), np.array(m.dist)
        return lambda: cv2.projectPoints(P, z, z, K, D)[0].reshape(-1, 2)
    if name == "kannala-brandt":
        K = np.array([[m.fx, 0, m.cx], [0, m.fy, m.cy], [0, 0, 1.0]])
        D, P3 = np.array(m.k), P[:, None]
        return lambda: cv2.fisheye.projectPoints(P3, z, z, K, D)[0].reshape(-1, 2)
    K = np.array([[m.fx, 0, m.cx], [0, m.fy, m.cy], [0, 0, 1.0]])
    D, P3 = np.array(m.dist)[None], P[:, None]
    return lambda: cv2.omnidir.projectPoints(P3, z, z, K, m.xi, D)[0].reshape(-1, 2)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100_000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    single_thread()
    from raycam import _core

    rng = np.random.default_rng(0)
    rows = []
    for name, m in _models().items():
        P = _points(rng, a.n, 1.2 if name in ("kannala-brandt", "unified") else 0.6)
        n, p = len(P), len(m.params)
        pix, valid = np.empty((n, 2)), np.empty(n, bool)
        dp, dk = np.empty(6 * n), np.empty(2 * p * n)
        native = m._native()
        t_cj = time_call(lambda: _core.parametric_project(*native, P, pix, valid, dp, dk), repeats=a.repeats)
        t_c = time_call(lambda: _core.parametric_project(*native, P, pix, valid, np.zeros(0), np.zeros(0)),
                        repeats=a.repeats)
        t_np = time_call(lambda: m.project(P, return_jacobian=True), repeats=max(3, a.repeats // 2))
        cv = _opencv(name, m, P)
        t_cv = time_call(cv, repeats=a.repeats)
        us = 1e6 / n
        rows.append({"model": name, "points": n, "valid": int(valid.sum()),
                     "raycam C++ +jac us/pt": t_cj["median_s"] * us, "raycam C++ us/pt": t_c["median_s"] * us,
                     "raycam NumPy +jac us/pt": t_np["median_s"] * us, "cv2 us/pt": t_cv["median_s"] * us,
                     "C++ +jac / cv2": t_cj["median_s"] / t_cv["median_s"],
                     "C++ / cv2": t_c["median_s"] / t_cv["median_s"],
                     "NumPy / C++ +jac": t_np["median_s"] / t_cj["median_s"],
                     "max |pix - cv2| px": float(np.abs(pix[valid] - cv()[valid]).max())})
    report("parametric projection, C++ vs NumPy vs OpenCV (one thread)", rows, a.json)
    return 0


if __name__ == "__main__":
    sys.exit(main())
