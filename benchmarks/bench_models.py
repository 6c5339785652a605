"""Camera models: raycam's parametric models against OpenCV, and GenericCamera throughput.

Usage: PYTHONPATH=src python benchmarks/bench_models.py [--n 100000] [--json PATH]

Rows: project (raycam vs cv2.projectPoints / cv2.fisheye.projectPoints), unproject (raycam's
Newton vs cv2.undistortPoints / cv2.fisheye.undistortPoints, with their round-trip error in
pixels: OpenCV's default iteration counts are not exact), (OpenCV's fisheye rows are limited to 80 degrees off axis, since it works on X/Z), and
GenericCamera.rays / project on a 640x480 grid (step 1 and step 8) for central and non-central cameras,
and project with d pixel / d point (return_jacobian=True, native) beside cv2.projectPoints, which
always returns its Jacobian too ((2N, 10 + k): d pixel / d (rvec, tvec, f, c, distortion)).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from common import report, single_thread, time_call

single_thread()

from raycam.models import GenericCamera, KannalaBrandt, PinholeBrown  # noqa: E402

W, H = 640, 480


def _rows(n: int) -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    pin = PinholeBrown(W, H, 500.0, 505.0, 320.5, 240.5, dist=(-0.25, 0.08, 0.001, -0.0005, -0.01))
    kb = KannalaBrandt(W, H, 250.0, 250.0, 320.0, 240.0, k=(0.02, -0.005, 0.001, -0.0002))
    try:
        import cv2
    except ImportError:  # pragma: no cover
        cv2 = None
    for name, m in (("pinhole+brown5", pin), ("kannala-brandt", kb)):
        q = np.c_[rng.uniform(0, W - 1, 2 * n), rng.uniform(0, H - 1, 2 * n)]
        d, ok = m.unproject(q)
        if m is kb:  # OpenCV's fisheye works on X/Z: keep it within 80 degrees of the axis
            ok &= d[:, 2] > np.cos(np.deg2rad(80.0))
        P = (d[ok] * rng.uniform(1, 10, (ok.sum(), 1)))[:n]
        q = m.project(P)[0]
        K = np.array([[m.fx, 0, m.cx], [0, m.fy, m.cy], [0, 0, 1.0]])
        t_rc = time_call(lambda: m.project(P))["median_s"]
        t_rcj = time_call(lambda: m.project(P, return_jacobian=True))["median_s"]
        t_ru = time_call(lambda: m.unproject(q))["median_s"]
        d_rc = m.unproject(q)[0]
        err_rc = np.abs(m.project(d_rc)[0] - q).max()
        row = {"model": name, "n": len(P), "raycam_project_ms": 1e3 * t_rc, "raycam_project_jac_ms": 1e3 * t_rcj,
               "raycam_unproject_ms": 1e3 * t_ru, "raycam_roundtrip_px": err_rc}
        if cv2 is not None:
            if m is pin:
                D = np.array(m.dist)
                proj = lambda: cv2.projectPoints(P, np.zeros(3), np.zeros(3), K, D)  # noqa: E731
                und = lambda: cv2.undistortPoints(q[:, None], K, D)  # noqa: E731
            else:
                D = np.array(m.k)
                proj = lambda: cv2.fisheye.projectPoints(P[:, None], np.zeros(3), np.zeros(3), K, D)  # noqa: E731
                und = lambda: cv2.fisheye.undistortPoints(q[:, None], K, D)  # noqa: E731
            row["cv2_project_ms"] = 1e3 * time_call(proj)["median_s"]
            row["cv2_unproject_ms"] = 1e3 * time_call(und)["median_s"]
            xy = und()[:, 0]
            row["cv2_roundtrip_px"] = float(np.abs(m.project(np.c_[xy, np.ones(len(xy))])[0] - q).max())
            row["cv2_project_agree_px"] = float(np.abs(proj()[0][:, 0] - m.project(P)[0]).max())
        rows.append(row)
    # GenericCamera (a sampled copy of `pin`): native ray lookup and projection, the NumPy
    # reference path on a subset, and cv2.projectPoints of the parametric model on the same points
    for step in (1, 8):
        g = pin.to_generic(step=step)
        px = g.grid.pixels()
        pts = np.stack([1e-3 * px[..., 0], 0.0 * px[..., 1], np.zeros(px.shape[:2])], axis=-1)
        gn = GenericCamera.noncentral(pts, g.directions, width=W, height=H, grid=g.grid)
        m = min(n, 100000)
        q = np.c_[rng.uniform(1, W - 2, m), rng.uniform(1, H - 2, m)]
        for kind, cam in (("central", g), ("noncentral", gn)):
            rays, _ = cam.rays(q)
            X = rays.points_at(rng.uniform(1, 10, m))
            t_r = time_call(lambda: cam.rays(q), repeats=5)["median_s"]
            cam.project(X[:10])  # build the start table once
            t_p = time_call(lambda: cam.project(X), repeats=5)["median_s"]
            t_pj = time_call(lambda: cam.project(X, return_jacobian=True), repeats=5)["median_s"]
            # this process's CPU time too, which the other jobs on a shared machine disturb less
            c_p = time_call(lambda: cam.project(X), repeats=5, clock=time.process_time)["median_s"]
            c_pj = time_call(lambda: cam.project(X, return_jacobian=True), repeats=5, clock=time.process_time)["median_s"]
            p, ok, J = cam.project(X, return_jacobian=True)
            k = 2000
            cam._project_numpy(X[:10], None)  # build the KD-tree once
            t_np = time_call(lambda: cam._project_numpy(X[:k], None), repeats=3)["median_s"] / k * m
            p_np, ok_np, _ = cam._project_numpy(X[:k], None)
            row = {"model": f"generic-{kind} step {step}", "n": m, "rays_us_per_pt": 1e6 * t_r / m,
                   "project_us_per_pt": 1e6 * t_p / m, "numpy_project_us_per_pt": 1e6 * t_np / m,
                   "native_vs_numpy": t_np / t_p, "project_valid": float(ok.mean()),
                   "project_of_rays_err_px": float(np.abs(p[ok] - q[ok]).max()),
                   "native_minus_numpy_px": float(np.abs(p[:k][ok_np] - p_np[ok_np]).max()),
                   "project_jac_us_per_pt": 1e6 * t_pj / m, "jac_over_project": t_pj / t_p,
                   "project_cpu_us_per_pt": 1e6 * c_p / m, "project_jac_cpu_us_per_pt": 1e6 * c_pj / m,
                   "jac_over_project_cpu": c_pj / c_p,
                   "jac_native_vs_numpy_rel": float(np.abs(J[:k][ok[:k]] - cam._pixel_jacobian(
                       X[:k][ok[:k]], p[:k][ok[:k]])).max() / np.abs(J[:k][ok[:k]]).max())}
            far = cam.project(rays.points_at(np.full(m, 1e200))[:k])
            row["far_1e200_valid"] = float(far[1].mean())
            row["far_1e200_err_px"] = float(np.abs(far[0][far[1]] - q[:k][far[1]]).max())
            if cv2 is not None:
                K = np.array([[pin.fx, 0, pin.cx], [0, pin.fy, pin.cy], [0, 0, 1.0]])
                Xc = X - (cam.center if kind == "central" else 0.0)
                t_cv = time_call(lambda: cv2.projectPoints(Xc, np.zeros(3), np.zeros(3), K, np.array(pin.dist)),
                                 repeats=5)["median_s"]
                row["cv2_project_us_per_pt"] = 1e6 * t_cv / m  # with its Jacobian (always computed)
                row["native_vs_cv2"] = t_p / t_cv
                row["native_jac_vs_cv2_jac"] = t_pj / t_cv
                c_cv = time_call(lambda: cv2.projectPoints(Xc, np.zeros(3), np.zeros(3), K, np.array(pin.dist)),
                                 repeats=5, clock=time.process_time)["median_s"]
                row["cv2_project_cpu_us_per_pt"] = 1e6 * c_cv / m
                row["native_jac_vs_cv2_cpu"] = c_pj / c_cv
            rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100000)
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = _rows(args.n)
    report("bench_models", rows, args.json)


if __name__ == "__main__":
    main()
