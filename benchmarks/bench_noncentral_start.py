"""Where a non-central spline fit starts, and where it ends (issue 10, branch w-nc).

``start`` (a real set, default BabelCalib plane; ../shared/bench/realdata as bench_realdata.py):
the central spline corner calibration (``model="spline"``, the non-central route's start), then
for each non-central model the reprojection RMS of its start at the central poses, before any
iteration: the base-mode start (``NoncentralOptions.start="central"``, the line field on the
central spline's grid) and the pixel-grid refits (``start="refit"``) at several knot counts,
with the RMS angle between the refit's rays and the central ones at the corners; then the full
``calibrate_corners_noncentral`` of each start (training RMS, status, wall and CPU time).

``null`` (``--null``, branch w-ncexact): the data Jacobian's null space at the truth of four
devices (axial / non-central, base mode / pixel grid) against the derived exact gauges
(docs/noncentral_gauge.md).

``exact`` (``--exact``): a device the base mode holds exactly (a SplineAxial or SplineNoncentral
on a Kannala-Brandt central spline's grid, its lines moved off that spline), noise-free corners
(10 views per board distance), adjusted by the route's passes from near the truth and from zero
controls on that same central spline (its best poses): training RMS and ray errors where the
data determine the lines, for boards at 0.25 m or at 0.15 / 0.25 / 0.5 m.

``valley`` (``--valley``): the axial test device of tests/calib/test_corners_noncentral.py (a
4-knot pixel-grid SplineAxial, noise-free corners): the "refit" fit's training RMS and ray error
after 100 / 300 / 1000 iterations per pass, and with other per-control gauge weights.

    PYTHONPATH=src RAYCAM_REAL_DATA=/work/shared/data/real python benchmarks/bench_noncentral_start.py [--set babel_ov_plane] [--knots 8,10,12,16,24] [--valley | --valley-only | --exact | --null]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import run_metadata, single_thread  # noqa: E402

MODELS = ("spline-noncentral", "spline-axial")


def _rms(e):
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e)))


def start_rows(name: str, knots: list[int]) -> list[dict]:
    import bench_realdata as br
    from raycam.calib import corners_noncentral as nc
    from raycam.calib.corner_bundle import CornerTable
    from raycam.calib.corners import CornerOptions, _length_scale, calibrate_corners, corner_views

    ds = br._shared("datasets").load(name)
    views, size = br.raycam_views(ds, ds.train), tuple(ds.image_size)
    t0 = time.perf_counter()
    cen = calibrate_corners(views, size, model="spline", options=replace(CornerOptions(), spline_rule="lowest"))
    print(f"{name}: central spline {cen.rms_px:.4f} px ({time.perf_counter() - t0:.1f} s wall)", flush=True)
    _, pixels, points, _, _, _ = corner_views(views, size, func="bench")
    posed = np.flatnonzero(cen.posed)
    scale = _length_scale([points[j] for j in posed])
    table = CornerTable.from_views([pixels[j] for j in posed], [points[j] / scale for j in posed])
    R0, t0_ = cen.cam_from_target.R[posed], cen.cam_from_target.t[posed] / scale
    Xc = np.einsum("mab,mb->ma", R0[table.view], table.points) + t0_[table.view]
    f_px, depth = nc._pixels_per_radian(cen.camera, table, R0, t0_)
    d_cen, ok_cen = cen.camera.unproject(table.pixels)
    rows = []
    for model in MODELS:
        for start, k in [("central", None)] + [("refit", k) for k in knots]:
            s0 = nc.with_corner_support(nc.spline_start(cen.camera, model, k or 8, None, start), table.pixels)
            pix, ok = nc.PixelPrior(s0, f_px, depth, 0.1, observed=table.pixels).project(Xc)[:2]
            r, okr = s0.rays(table.pixels)
            good = okr & ok_cen
            ang = np.linalg.norm(np.cross(r.directions[good], d_cen[good]), axis=1)
            row = {"model": model, "start": start, "knots": k, "params": int(s0.params.size),
                   "start_rms_px": _rms(np.linalg.norm(pix - table.pixels, axis=1)[ok]), "projected": int(ok.sum()),
                   "corners": len(ok), "ray_rms_rad": float(np.sqrt(np.mean(ang ** 2))), "central_rms_px": cen.rms_px}
            if start == "central" or k == 8:  # the full route of the two starts (the default knots)
                w0, c0 = time.perf_counter(), time.process_time()
                cal = nc.calibrate_corners_noncentral(views, size, model=model, central_calibration=cen,
                                                      options=nc.NoncentralOptions(start=start, knots=k or 8))
                row.update(fit_status=cal.status, fit_rms_px=cal.candidates[-1].train_rms_px,
                           fit_wall_s=time.perf_counter() - w0, fit_cpu_s=time.process_time() - c0)
            rows.append(row)
            fit = (f"; fit {row['fit_status']} {row['fit_rms_px']:.4f} px in {row['fit_wall_s']:.1f} s wall "
                   f"({row['fit_cpu_s']:.1f} s CPU)" if "fit_status" in row else "")
            print(f"  {model} start={start}{'' if k is None else f' knots={k}'} P={row['params']}: start "
                  f"{row['start_rms_px']:.4f} px ({row['projected']}/{row['corners']}), rays "
                  f"{row['ray_rms_rad']:.2e} rad from the central ones{fit}", flush=True)
    return rows


def null_rows() -> list[dict]:
    """The data Jacobian's null space at the truth (docs/noncentral_gauge.md): four devices
    (axial / non-central, base mode / pixel grid), noise-free corners at one or three board
    distances, boards tilted 0.6 or 0.2 rad: singular values of the column-scaled Jacobian
    (controls and poses, no prior), the derived gauges' |J g|, the null dimension and the first
    singular value above it, the rank left with the gauge rows appended."""
    import raycam.sim as sim
    from raycam.calib.corners_noncentral import NULL_RTOL, PixelPrior
    from raycam.models import SplineAxial

    sys.path.insert(0, str(HERE.parent / "tests" / "calib"))
    import test_corners_noncentral as T

    dev4 = SplineAxial.from_camera(sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0,
                                              pupil_shift=0.01), np.zeros(3), np.array([0.0, 0.0, 1.0]),
                                   grid=4).with_support(None)
    rows = []
    for kind, mode in T.GAUGES:
        dev = T._base_device(kind)[0] if mode == "base" else (dev4 if kind == "axial" else T._pixel_noncentral())
        for dists, tilt in [((0.25,), 0.6), ((0.15, 0.25, 0.5), 0.6), ((0.15, 0.25, 0.5), 0.2)]:
            table, R, t = T._depth_views(dev, dists, tilt)
            prior = PixelPrior(dev, 60.0, 0.25, 0.0, observed=table.pixels)
            J = prior.data_jacobian(table, R, t)
            Gd = prior.gauge_directions(R, t)
            smax = np.linalg.norm(J, 2)
            touched = np.any(J != 0.0, axis=0)
            s = np.linalg.svd(J[:, touched], compute_uv=False) / smax
            null = int(np.sum(s < NULL_RTOL))
            G = prior._global_gauge_rows()
            G = np.c_[G / np.tile(prior.output_scale(), dev.grid.n_controls), np.zeros((len(G), J.shape[1] - G.shape[1]))]
            s2 = np.linalg.svd(np.r_[J, G][:, touched], compute_uv=False) / smax
            row = {"model": kind, "mode": mode, "distances_m": dists, "tilt_rad": tilt, "corners": len(table.pixels),
                   "columns": int(J.shape[1]), "touched": int(touched.sum()), "gauges": len(Gd),
                   "gauge_residual": float(np.linalg.norm(J @ Gd.T, axis=0).max() / smax),
                   "null": null, "largest_null": float(s[len(s) - null]) if null else None,
                   "next": float(s[len(s) - null - 1]), "null_with_gauge_rows": int(np.sum(s2 < NULL_RTOL)),
                   "below_1e-8": int(np.sum(s < 1e-8)), "below_1e-6": int(np.sum(s < 1e-6))}
            rows.append(row)
            print(f"  {kind} {mode} boards at {dists} m tilt {tilt}: {row['corners']} corners, {row['touched']}/"
                  f"{row['columns']} columns touched; gauges {len(Gd)} (|J g| {row['gauge_residual']:.1e}); null "
                  f"{null} (largest {row['largest_null']:.1e}, next {row['next']:.1e}), with the gauge rows "
                  f"{row['null_with_gauge_rows']}; below 1e-8: {row['below_1e-8']}, 1e-6: {row['below_1e-6']}",
                  flush=True)
    return rows


def exact_rows() -> list[dict]:
    """The base-mode device of tests/calib/test_corners_noncentral.py (a SplineAxial, and a
    SplineNoncentral, on a Kannala-Brandt central spline's grid, its lines moved off it),
    noise-free corners at one or three board distances, adjusted by the route's passes
    (``corners_noncentral._fit``, no smoothness) from near the truth (controls + 1e-4, poses +
    1e-5) and from the route's start (zero controls on the central spline, its best poses): the
    training RMS, the ties of the data's null space, the ray errors (atan2) where every control of
    a pixel is supported and over the start's domain."""
    import raycam.calib.corners_noncentral as nc
    from raycam.calib.corner_bundle import adjust

    sys.path.insert(0, str(HERE.parent / "tests" / "calib"))
    import test_corners_noncentral as T
    from _align import board_alignment

    rows = []
    for kind in ("axial", "noncentral"):
        dev, start_model, base = T._base_device(kind)
        for dists in [(0.25,), (0.15, 0.25, 0.5)]:
            table, Rt, tt = T._depth_views(dev, dists)
            s0 = nc.with_corner_support(start_model, table.pixels)
            central = adjust(base, table, Rt, tt, free_intrinsics=False, max_iterations=50)
            f_px, depth = nc._pixels_per_radian(base, table, central.R, central.t)
            q = T._determined_pixels(s0, table)
            qd = T._determined_pixels(s0, table, 0.0)
            qd = qd[s0.with_support(table.pixels).in_domain(qd)]
            for start in ("near", "route"):
                R, t, m0 = central.R, central.t, s0
                if start == "near":
                    rng = np.random.default_rng(1)
                    m0 = s0.with_params(dev.params + 1e-4 * rng.normal(size=dev.params.size))
                    R, t = Rt, tt + 1e-5 * rng.normal(size=tt.shape)
                w0, c0 = time.perf_counter(), time.process_time()
                fit = nc._fit(nc.PixelPrior(m0, f_px, depth, 0.0, observed=table.pixels), table, R, t,
                              nc.NoncentralOptions(smoothness=0.0, max_iterations=400))
                A, b = board_alignment(T.BOARD, fit.R, fit.t, Rt, tt)
                # (one board distance: no pixel may have all 16 controls supported; NaN then)
                ang, dist = T._angles(fit.model.model, dev, q, A, b) if len(q) else (np.full(1, np.nan),) * 2
                ang_d, _ = T._angles(fit.model.model, dev, qd, A, b)
                row = {"model": kind, "distances_m": dists, "start": start, "corners": len(table.pixels),
                       "iterations": fit.iterations, "train_rms_px": _rms(fit.errors_px),
                       "null_ties": fit.model.null_dimension, "determined_pixels": len(q),
                       "ray_rms_rad": float(np.sqrt(np.mean(ang ** 2))), "ray_max_rad": float(ang.max()),
                       "ray_max_m": float(dist.max()), "domain_pixels": len(qd),
                       "domain_ray_rms_rad": float(np.sqrt(np.mean(ang_d ** 2))),
                       "wall_s": time.perf_counter() - w0, "cpu_s": time.process_time() - c0}
                rows.append(row)
                print(f"  {kind} boards at {dists} m from {start}: {row['train_rms_px']:.2e} px, {row['null_ties']} "
                      f"ties; rays on {len(q)} determined pixels rms {row['ray_rms_rad']:.2e} max "
                      f"{row['ray_max_rad']:.2e} rad ({row['ray_max_m']:.1e} m); on the {len(qd)} of the domain rms "
                      f"{row['domain_ray_rms_rad']:.2e} rad ({row['wall_s']:.0f} s wall, {row['cpu_s']:.0f} s CPU)",
                      flush=True)
    return rows


def valley_rows() -> list[dict]:
    import raycam.calib.corners_noncentral as nc
    import raycam.sim as sim
    from raycam.calib.corners import CornerOptions, calibrate_corners
    from raycam.models import SplineAxial
    from raycam.sim.corner_views import board_points, simulate_corner_views

    sys.path.insert(0, str(HERE.parent / "tests" / "calib"))
    from _align import board_alignment, line_errors

    board = board_points(8, 6, 0.03)
    central = CornerOptions(candidates=("kannala-brandt", "spline"), folds=2)
    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.01)
    device = SplineAxial.from_camera(dev, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=4).with_support(None)
    cs, poses = simulate_corner_views(device, 10, np.random.default_rng(5), board=board, distance=0.25,
                                      max_angle_rad=0.6, tilt_rad=0.6, noise_px=0.0, min_corners=20)
    cen = calibrate_corners(cs, model="spline", options=replace(central, spline_rule="lowest"))
    q = np.stack(np.meshgrid(np.arange(0.0, 160.0, 4.0), np.arange(0.0, 120.0, 4.0)), -1).reshape(-1, 2)
    q = q[np.linalg.norm(q - [79.5, 59.5], axis=1) < 45.0]
    rows, default = [], nc.CONTROL_GAUGE_WEIGHT
    print(f"valley: axial test device, central start {cen.rms_px:.4f} px", flush=True)
    for start, iters, weight in [("refit", 100, default), ("refit", 300, default), ("refit", 1000, default),
                                 ("refit", 100, 1e-1), ("refit", 100, 1e-6), ("central", 100, default)]:
        nc.CONTROL_GAUGE_WEIGHT = weight
        try:
            w0 = time.perf_counter()
            opts = nc.NoncentralOptions(knots=4, start=start, smoothness=0.0, central=central, max_iterations=iters)
            cal = nc.calibrate_corners_noncentral(cs, model="spline-axial", options=opts, central_calibration=cen)
        finally:
            nc.CONTROL_GAUGE_WEIGHT = default
        p = np.flatnonzero(cal.posed)
        A, b = board_alignment(board, cal.cam_from_target.R[p], cal.cam_from_target.t[p], poses.R[p], poses.t[p])
        ang, dist, ok = line_errors(cal.camera, device, q, A, b, 0.25)
        row = {"start": start, "iterations_per_pass": iters, "control_gauge_weight": weight, "status": cal.status,
               "train_rms_px": cal.rms_px, "ray_rms_rad": float(np.sqrt(np.mean(ang[ok] ** 2))),
               "ray_rms_m_at_0.25": float(np.sqrt(np.mean(dist[ok] ** 2))), "wall_s": time.perf_counter() - w0}
        rows.append(row)
        print(f"  start={start} {iters} iterations/pass, per-control gauge weight {weight:g}: {cal.status} "
              f"{cal.rms_px:.3e} px, rays {row['ray_rms_rad']:.2e} rad / {row['ray_rms_m_at_0.25']:.2e} m "
              f"({row['wall_s']:.1f} s wall)", flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", default="babel_ov_plane")
    ap.add_argument("--knots", default="8,10,12,16,24")
    ap.add_argument("--valley", action="store_true")
    ap.add_argument("--valley-only", action="store_true", help="the valley rows only")
    ap.add_argument("--exact", action="store_true", help="only the base-mode device's rows")
    ap.add_argument("--null", action="store_true", help="only the null-space rows at the truth")
    ap.add_argument("--json")
    a = ap.parse_args()
    single_thread()
    import bench_realdata as br

    out = {"meta": run_metadata()}
    if a.null:
        out["null"] = null_rows()
    elif a.exact:
        out["exact"] = exact_rows()
    elif a.valley_only:
        a.valley = True
    elif br.SHARED_BENCH.is_dir():
        sys.path.append(str(br.SHARED_BENCH))
        out["start"] = start_rows(a.set, [int(k) for k in a.knots.split(",")])
    else:
        print(f"no shared real-data bench at {br.SHARED_BENCH}: start rows skipped")
    if a.valley:
        out["valley"] = valley_rows()
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
