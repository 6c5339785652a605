"""The non-central and axial splines' projection and ray lookup: C++ against NumPy and OpenCV.

Usage: PYTHONPATH=src python benchmarks/bench_spline_noncentral.py [--n 20000] [--e2e] [--json PATH]

Models (issue 14 section 2): a :class:`raycam.models.SplineNoncentral` fitted (8 knot intervals)
to the simulated non-central fisheye (``fisheye_noncentral(640, 480, fov 160 deg)``), a
:class:`raycam.models.SplineAxial` fitted to the spherical mirror (480 x 480) and, for
reference, a :class:`raycam.models.SplineCentral` fitted to a Kannala-Brandt fisheye. Points:
``n`` points 0.5-5 along the lines of random supported pixels. Per model, this process's CPU
time per point (``time.process_time``; wall time on the shared machine is disturbed more):

- ``rays``: ray lookup (C++) and its NumPy reference (``_rays_numpy``; the central spline's
  ``_pixels_to_q_numpy``, its inverse warp, which is most of its ``rays``);
- ``project``: from the table of lines (no start), from a start 1 px off the answer (as the
  corner bundle adjustment does: the observed pixel), with the dense Jacobian (N,2,P) and the
  compact one (``project_compact``); the NumPy reference (``_project_numpy``) on a subset;
- the same points through ``cv2.fisheye.projectPoints`` and ``cv2.projectPoints`` (a
  Kannala-Brandt / pinhole + Brown camera, both return their Jacobians; the mirror's points,
  behind the camera, mirrored in front; those within 78 deg of the axis): the speed of a
  parametric projection, not the same camera;
- accuracy: the largest pixel error of points on calibrated lines, and the largest C++ - NumPy
  difference on the subset.

``--e2e``: ``raycam.calibrate_corners(model="spline-noncentral")`` end to end on the corners of
the spherical mirror (20 views, bench_spline_sim's board and distance, 0.2 px noise) and of the
stereo rig (its rig image treated as one non-central camera), in one process three times:
``blocks``: the C++ projection and the corner bundle's pass in C++ (PixelPrior given
``native_corner_blocks``, patched here: calib/corners_noncentral.py is not this branch's);
``cpp``: this branch as it is (C++ projection and ray lookup, the bundle's NumPy pass);
``numpy``: the NumPy references patched in (the code before the port). CPU seconds, status, rms.
"""

from __future__ import annotations

import argparse
import contextlib
import time

import numpy as np

from common import report, single_thread, time_call

single_thread()

import raycam  # noqa: E402
from raycam.models import KannalaBrandt, SplineAxial, SplineCentral, SplineNoncentral  # noqa: E402


def _cpu(fn, repeats=5) -> float:
    return time_call(fn, repeats=repeats, clock=time.process_time)["median_s"]


def _models():
    from raycam.sim.registry import fisheye_noncentral, spherical_mirror

    nc = SplineNoncentral.from_camera(fisheye_noncentral(640, 480, fov_deg=160.0), grid=8)
    ax = SplineAxial.from_camera(spherical_mirror(480, 480), [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], grid=8)
    kb = KannalaBrandt(640, 480, 250.0, 250.0, 319.5, 239.5, k=(0.02, -0.005, 0.001, -0.0002))
    return {"spline-noncentral (fisheye 160 deg)": nc, "spline-axial (spherical mirror)": ax,
            "spline-central (KB fisheye)": SplineCentral.from_camera(kb, grid=8), "_kb": kb}


def _points(cam, rng, n):
    q = np.c_[rng.uniform(0, cam.width - 1, 4 * n), rng.uniform(0, cam.height - 1, 4 * n)]
    if cam.central:
        d, ok = cam.unproject(q)
        q, d = q[ok][:n], d[ok][:n]
        return q, d * rng.uniform(0.5, 5.0, (len(q), 1))
    if cam.axial:  # the mirror's grazing rim: within 0.6 of its image radius
        c = np.array([(cam.width - 1) / 2.0, (cam.height - 1) / 2.0])
        q = q[np.linalg.norm(q - c, axis=1) < 0.6 * 0.49 * cam.width]
    q = q[cam.in_domain(q) & cam.rays(q)[1]][:n]
    rays, _ = cam.rays(q)
    return q, rays.points_at(rng.uniform(0.5, 5.0, len(q)))


def _cv2_rows(P, kb):
    try:
        import cv2
    except ImportError:  # pragma: no cover
        return {}
    K = np.array([[kb.fx, 0, kb.cx], [0, kb.fy, kb.cy], [0, 0, 1.0]])
    P = P * np.where(P[:, 2:] < 0, [1.0, 1.0, -1.0], 1.0)  # the mirror's points, mirrored in front
    front = P[P[:, 2] > 0.2 * np.linalg.norm(P, axis=1)]  # OpenCV works on X/Z
    t_f = _cpu(lambda: cv2.fisheye.projectPoints(front[:, None], np.zeros(3), np.zeros(3), K, np.array(kb.k)))
    t_p = _cpu(lambda: cv2.projectPoints(front, np.zeros(3), np.zeros(3), K, np.array([-0.25, 0.08, 0.001, 0.0, 0.0])))
    return {"cv2_fisheye_us_pt": 1e6 * t_f / len(front), "cv2_pinhole_us_pt": 1e6 * t_p / len(front)}


def _rows(n: int) -> list[dict]:
    rng = np.random.default_rng(0)
    models = _models()
    kb = models.pop("_kb")
    rows = []
    for name, cam in models.items():
        q, X = _points(cam, rng, n)
        m = len(X)
        row = {"model": name, "n": m, "P": len(cam.params)}
        cam.project(X[:4])  # the start table, once
        if cam.central:
            row["project_us_pt"] = 1e6 * _cpu(lambda: cam.project(X)) / m
            row["project_jac_dense_us_pt"] = 1e6 * _cpu(lambda: cam.project(X, return_jacobian=True), 3) / m
            row["project_compact_us_pt"] = 1e6 * _cpu(lambda: cam.project_compact(X)) / m
            row["rays_us_pt"] = 1e6 * _cpu(lambda: cam.rays(q)) / m
            k = min(m, 2000)
            row["numpy_rays_us_pt"] = 1e6 * _cpu(lambda: cam._pixels_to_q_numpy(q[:k]), 3) / k
            row["rays_numpy_over_cpp"] = row["numpy_rays_us_pt"] / row["rays_us_pt"]
            px, ok = cam.project(X)
        else:
            start = q + rng.normal(0.0, 1.0, q.shape)
            row["rays_us_pt"] = 1e6 * _cpu(lambda: cam.rays(q)) / m
            k = min(m, 2000)
            row["numpy_rays_us_pt"] = 1e6 * _cpu(lambda: cam._rays_numpy(q[:k]), 3) / k
            row["rays_numpy_over_cpp"] = row["numpy_rays_us_pt"] / row["rays_us_pt"]
            row["project_us_pt"] = 1e6 * _cpu(lambda: cam.project(X)) / m
            row["project_start_us_pt"] = 1e6 * _cpu(lambda: cam.project(X, start=start)) / m
            row["project_jac_dense_us_pt"] = 1e6 * _cpu(lambda: cam.project(X, return_jacobian=True, start=start),
                                                         3) / m
            row["project_compact_us_pt"] = 1e6 * _cpu(lambda: cam.project_compact(X, start=start)) / m
            k = min(m, 1000)
            row["numpy_project_us_pt"] = 1e6 * _cpu(lambda: cam._project_numpy(X[:k]), 1) / k
            row["numpy_project_start_us_pt"] = 1e6 * _cpu(lambda: cam._project_numpy(X[:k], start=start[:k]), 1) / k
            row["project_numpy_over_cpp"] = row["numpy_project_us_pt"] / row["project_us_pt"]
            row["project_start_numpy_over_cpp"] = row["numpy_project_start_us_pt"] / row["project_start_us_pt"]
            px, ok = cam.project(X)
            p_np, ok_np = cam._project_numpy(X[:k])
            row["valid_flags_equal"] = bool((ok[:k] == ok_np).all())
            row["cpp_minus_numpy_px"] = float(np.abs(px[:k][ok_np] - p_np[ok_np]).max())
        row["valid"] = float(ok.mean())
        if cam.central:
            row["on_line_err_px"] = float(np.abs(px[ok] - q[ok]).max())
        else:  # from the table a point may reach another pixel whose line crosses it
            err = np.abs(px - q).max(axis=1)
            row["on_line_same_pixel"] = float(np.mean(err < 1e-9))
            r, okr = cam.rays(px[ok])
            row["on_line_offset_rel"] = float((r.distance_to_points(X[ok]) / np.linalg.norm(X[ok], axis=1)).max())
            p_s, ok_s = cam.project(X, start=start)
            row["on_line_err_start_px"] = float(np.abs(p_s[ok_s] - q[ok_s]).max())
        row.update(_cv2_rows(X, kb))
        if "cv2_fisheye_us_pt" in row:
            row["project_over_cv2_fisheye"] = row["project_us_pt"] / row["cv2_fisheye_us_pt"]
            key = "project_start_us_pt" if "project_start_us_pt" in row else "project_us_pt"
            row["project_start_over_cv2_fisheye"] = row[key] / row["cv2_fisheye_us_pt"]
        rows.append(row)
    return rows


# ------------------------------------------------------------------------------ end to end

@contextlib.contextmanager
def _numpy_patched():
    """SplineNoncentral / SplineAxial project and rays, and SplineCentral's inverse warp (its
    rays, unproject, in_domain), replaced by their NumPy references: the code before the port."""
    saved = SplineNoncentral.project, SplineNoncentral.rays, SplineCentral._pixels_to_q

    def project(self, points_cam, *, return_jacobian=False, start=None):
        from raycam._validate import as_float_array

        P = as_float_array("SplineNoncentral.project", "points_cam", points_cam, [(None, 3), (3,)])
        return self._project_numpy(P, return_jacobian=return_jacobian, start=start)

    def rays(self, pixels):
        from raycam._validate import as_float_array

        return self._rays_numpy(as_float_array("SplineNoncentral.rays", "pixels", pixels, [(None, 2), (2,)]))

    SplineNoncentral.project, SplineNoncentral.rays = project, rays
    SplineCentral._pixels_to_q = SplineCentral._pixels_to_q_numpy
    try:
        yield
    finally:
        SplineNoncentral.project, SplineNoncentral.rays, SplineCentral._pixels_to_q = saved


@contextlib.contextmanager
def _native_blocks_patched():
    """calib.corners_noncentral.PixelPrior given ``native_corner_blocks`` (the spline's, started
    from the observed pixels as its ``project``), so corner_bundle.adjust takes the C++ pass."""
    from raycam.calib.corners_noncentral import PixelPrior

    def native_corner_blocks(self, points, pixels, view, R, t, loss, loss_scale, jacobian, intrinsics):
        obs = self.observed
        start = obs if obs is not None and len(obs) == len(points) else None
        return self.model.native_corner_blocks(points, pixels, view, R, t, loss, loss_scale, jacobian, intrinsics,
                                               start=start)

    PixelPrior.native_corner_blocks = native_corner_blocks
    try:
        yield
    finally:
        del PixelPrior.native_corner_blocks


def _e2e_rows(views: int) -> list[dict]:
    from bench_spline_sim import BOARD, DISTANCE, NONCENTRAL, NOISE_PX, inside_rim

    from raycam import sim
    from raycam.sim.corner_views import simulate_corner_views, simulate_rig_corner_views

    rows = []
    for name in ("spherical-mirror", "stereo-rig"):
        rng = np.random.default_rng(0)
        if name == "stereo-rig":
            dev = sim.device(name)
            cs, _ = simulate_rig_corner_views(dev, views, rng, board=BOARD, distance=DISTANCE, max_angle_rad=0.5,
                                              noise_px=NOISE_PX)
        else:
            build, max_angle = NONCENTRAL[name]
            dev = build()
            cs, poses = simulate_corner_views(dev, views, rng, board=BOARD, distance=DISTANCE,
                                              max_angle_rad=max_angle, noise_px=NOISE_PX)
            cs, _ = inside_rim(cs, poses, dev)
        row = {"device": name, "corners": int(sum(len(v.pixels) for v in cs.views))}
        for route, ctx in (("blocks", _native_blocks_patched), ("cpp", contextlib.nullcontext),
                           ("numpy", _numpy_patched)):
            t0, w0 = time.process_time(), time.perf_counter()
            with ctx():
                cal = raycam.calibrate_corners(cs, model="spline-noncentral")
            row.update({f"{route}_cpu_s": time.process_time() - t0, f"{route}_wall_s": time.perf_counter() - w0,
                        f"{route}_status": str(cal.status), f"{route}_rms_px": float(cal.rms_px)})
            print(route, row, flush=True)
        row["numpy_over_cpp"] = row["numpy_cpu_s"] / row["cpp_cpu_s"]
        row["numpy_over_blocks"] = row["numpy_cpu_s"] / row["blocks_cpu_s"]
        rows.append(row)
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--e2e", action="store_true", help="also calibrate_corners(model='spline-noncentral') end to end")
    ap.add_argument("--views", type=int, default=20)
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = _rows(args.n)
    if args.e2e:
        rows += _e2e_rows(args.views)
    report("bench_spline_noncentral", rows, args.json)


if __name__ == "__main__":
    main()
