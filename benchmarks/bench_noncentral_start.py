"""Where a non-central spline fit starts, and where it ends (issue 10, branch w-nc).

``start`` (a real set, default BabelCalib plane; ../shared/bench/realdata as bench_realdata.py):
the central spline corner calibration (``model="spline"``, the non-central route's start), then
for each non-central model the reprojection RMS of its start at the central poses, before any
iteration: the base-mode start (``NoncentralOptions.start="central"``, the line field on the
central spline's grid) and the pixel-grid refits (``start="refit"``) at several knot counts,
with the RMS angle between the refit's rays and the central ones at the corners; then the full
``calibrate_corners_noncentral`` of each start (training RMS, status, wall and CPU time).

``exact`` (``--exact``): a device the base mode holds exactly (a SplineAxial on a Kannala-Brandt
central spline's grid, its lines moved off that spline: directions by ~1e-2, the pupil 5 cm x
|q|^2 along the axis), noise-free corners (10 views per board distance), adjusted from zero
controls on that same central spline (the central spline's best poses): training RMS and ray
error inside the corners' support after 30-1000 iterations, for boards at 0.25 m or at
0.15 / 0.25 / 0.5 m and per-control gauge weights 1e-3 / 1e-6.

``valley`` (``--valley``): the axial test device of tests/calib/test_corners_noncentral.py (a
4-knot pixel-grid SplineAxial, noise-free corners): the "refit" fit's training RMS and ray error
after 100 / 300 / 1000 iterations per pass, and with other per-control gauge weights.

    PYTHONPATH=src RAYCAM_REAL_DATA=/work/shared/data/real python benchmarks/bench_noncentral_start.py [--set babel_ov_plane] [--knots 8,10,12,16,24] [--valley | --valley-only | --exact]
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


def exact_rows() -> list[dict]:
    from types import SimpleNamespace

    import raycam.calib.corners_noncentral as nc
    from raycam.calib.corner_bundle import ILL_CONDITIONED_DAMPING, CornerTable, adjust
    from raycam.models import KannalaBrandt, SplineAxial, SplineCentral
    from raycam.sim.corner_views import board_points, simulate_corner_views

    sys.path.insert(0, str(HERE.parent / "tests" / "calib"))
    from _align import board_alignment, line_errors

    kb = KannalaBrandt(160, 120, 55.0, 55.0, 79.5, 59.5, k=(0.02, -0.01, 0.002, 0.0))
    base = SplineCentral.from_camera(kb, 6)
    axis = (np.zeros(3), np.array([0.0, 0.0, 1.0]))
    g = base.grid
    a, b = np.meshgrid(np.arange(g.nx), np.arange(g.ny))
    qc = np.c_[g.x0 + (a.ravel() - 1) * g.hx, g.y0 + (b.ravel() - 1) * g.hy]
    r2 = np.sum(qc ** 2, axis=1)
    c = np.zeros((g.n_controls, 4))
    c[:, :3] = 0.01 * np.c_[qc[:, 0] * qc[:, 1], 0.5 * r2, 0 * r2]
    c[:, 3] = 0.05 * r2
    device = SplineAxial.from_central(base, *axis).with_params(c.ravel()).with_support(None)
    board = board_points(8, 6, 0.03)
    q = np.stack(np.meshgrid(np.arange(20.0, 140.0, 6.0), np.arange(15.0, 105.0, 6.0)), -1).reshape(-1, 2)
    rows, default = [], nc.CONTROL_GAUGE_WEIGHT
    for dists, weight in [((0.25,), default), ((0.15, 0.25, 0.5), default), ((0.15, 0.25, 0.5), 1e-6)]:
        views, Rs, ts = [], [], []
        for i, dd in enumerate(dists):
            cs, poses = simulate_corner_views(device, 10, np.random.default_rng(5 + i), board=board, distance=dd,
                                              max_angle_rad=0.6, tilt_rad=0.6, noise_px=0.0, min_corners=20)
            views += list(cs.views)
            Rs.append(poses.R)
            ts.append(poses.t)
        poses = SimpleNamespace(R=np.concatenate(Rs), t=np.concatenate(ts))
        table = CornerTable.from_views([v.pixels for v in views], [v.points for v in views])
        seen = SplineAxial.from_central(base, *axis).with_support(table.pixels).in_domain(q)
        res0 = adjust(base, table, poses.R, poses.t, free_intrinsics=False, max_iterations=50)
        start = nc.with_corner_support(SplineAxial.from_central(base, *axis), table.pixels)
        f_px, depth = nc._pixels_per_radian(base, table, res0.R, res0.t)
        prior, R, t, total = nc.PixelPrior(start, f_px, depth, 0.0, observed=table.pixels), res0.R, res0.t, 0
        print(f"exact: boards at {dists} m, {len(views)} views, {len(table.pixels)} corners, per-control gauge "
              f"weight {weight:g}; the central spline at its best poses {_rms(res0.errors_px):.4f} px", flush=True)
        nc.CONTROL_GAUGE_WEIGHT = weight
        try:
            for k in (30, 70, 200, 700):
                res = adjust(prior, table, R, t, max_iterations=k, tolerance=1e-15, min_damping=ILL_CONDITIONED_DAMPING)
                prior, R, t, total = res.model, res.R, res.t, total + res.iterations
                A, bb = board_alignment(board, R, t, poses.R, poses.t)
                ang, dist, ok = line_errors(prior.model, device, q, A, bb, 0.25)
                ok &= seen
                row = {"distances_m": dists, "control_gauge_weight": weight, "iterations": total,
                       "train_rms_px": _rms(res.errors_px), "ray_rms_rad": float(np.sqrt(np.mean(ang[ok] ** 2))),
                       "ray_max_rad": float(ang[ok].max()), "ray_rms_m": float(np.sqrt(np.mean(dist[ok] ** 2)))}
                rows.append(row)
                print(f"  {total} iterations: {row['train_rms_px']:.3e} px, rays {row['ray_rms_rad']:.2e} rad "
                      f"(max {row['ray_max_rad']:.2e}), {row['ray_rms_m']:.2e} m", flush=True)
        finally:
            nc.CONTROL_GAUGE_WEIGHT = default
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
    ap.add_argument("--json")
    a = ap.parse_args()
    single_thread()
    import bench_realdata as br

    out = {"meta": run_metadata()}
    if a.exact:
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
