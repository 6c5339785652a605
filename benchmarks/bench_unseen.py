"""``calibrate_corners`` (model="auto") on simulated corner sets that resemble real ones we do not have.

Issue 10 says raycam's corner calibration "will also be checked on real sets that are not in
shared/". This survey makes such sets with the simulators of :mod:`raycam.sim` and reports, per
case: status, warnings, the chosen model, the held-out RMS (the shared real-data protocol:
intrinsics fixed, one pose per held-out view fitted on pixel error, RMS over all its corners,
``../shared/bench/realdata/common.py``'s ``best_pose``) beside the floor (the generating camera
scored the same way on the same held-out views: the noise's own level), and wall/CPU time.
Held-out views are always clean (no outliers) views of the same camera.

Cases: a 640x480 Brown pinhole baseline (20 views x 100 corners, 0.2 px); gross outliers
(mislabelled corners, shifts of 5-50 px); the set in metres and inches (intrinsics must not
move, poses scale); tiny and huge boards; a telephoto (f 5000 px, ~22 deg); a 12 MP sensor at
0.5 px; a 230 deg fisheye; a 2048x256 strip; many views; partial boards of 6-12 corners;
boards in one quadrant; nearly the same pose in every view; a 3-D cube-corner target, alone and
mixed with planar views; malformed inputs (NaN pixels, a 3-corner view, a doubly seen point,
1-based pixels, swapped image size); and the CLI (``raycam calibrate --corners --out``) on a
clean and a broken file (a traceback counts as a failure).

    PYTHONPATH=src python benchmarks/bench_unseen.py [--quick] [--cases a,b] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from bench_realdata import SHARED_BENCH, ProtocolCamera, _shared  # noqa: E402
from common import run_metadata, single_thread  # noqa: E402

single_thread()

import raycam  # noqa: E402
from raycam.models import KannalaBrandt, PinholeBrown  # noqa: E402
from raycam.sim.corner_views import board_points, simulate_corner_views, simulate_shifted_corner_views  # noqa: E402

TEST_VIEWS = 8
INCH_MM = 25.4
#: the shared protocol's module (one pose per held-out view), None when ../shared is absent
PROTOCOL = _shared("common") if SHARED_BENCH.is_dir() else None


def heldout_rms(camera, test) -> float:
    """The protocol's RMS over every held-out corner (inf where a view cannot be posed)."""
    if PROTOCOL is None or camera is None:
        return float("nan"), float("nan"), 0, 0
    e = np.concatenate([PROTOCOL.best_pose(ProtocolCamera(camera), v["points"], v["pixels"])[2] for v in test])
    return PROTOCOL.rms(e), PROTOCOL.rms(e[np.isfinite(e)]), int(np.isfinite(e).sum()), len(e)


# ------------------------------------------------------------------------------ cameras and sets

def brown(w=640, h=480, f=500.0):
    return PinholeBrown(w, h, f, f * 1.01, (w - 1) / 2 + 2.5, (h - 1) / 2 - 1.5,
                        dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


def views_of(cs) -> list[dict]:
    return [{"name": v.name, "pixels": np.array(v.pixels), "points": np.array(v.points)} for v in cs.views]


def simulate(camera, n, seed, *, board=None, noise_px=0.2, test=True, **kw):
    """(training views, held-out views) of ``camera``: dict views (name, pixels, points)."""
    rng = np.random.default_rng(seed)
    board = board_points(10, 10, 20.0) if board is None else board
    kw.setdefault("min_corners", min(40, len(board)))
    cs, _ = simulate_corner_views(camera, n + (TEST_VIEWS if test else 0), rng, board=board, noise_px=noise_px,
                                  **kw)
    v = views_of(cs)
    for j, x in enumerate(v):
        x["name"] = f"{'test' if j >= n else 'img'}{j:03d}"
    return v[:n], v[n:]


def base_set(seed=0, n=20):
    cam = brown()
    train, test = simulate(cam, n, seed, distance=450.0, max_angle_rad=0.35, min_corners=60)
    return cam, train, test


def mislabel(views, frac, rng):
    """``frac`` of the corners of every view take a neighbouring board point's coordinates."""
    out, bad = [], {}
    for v in views:
        X = v["points"].copy()
        n = max(1, int(round(frac * len(X))))
        idx = rng.choice(len(X), n, replace=False)
        for i in idx:
            d = np.linalg.norm(X - X[i], axis=1)
            d[i] = np.inf
            X[i] = v["points"][int(np.argmin(d))]
        out.append({**v, "points": X})
        bad[v["name"]] = sorted(int(i) for i in idx)
    return out, bad


def shift(views, frac, rng, size, lo=5.0, hi=50.0):
    """``frac`` of the corners of every view moved by lo..hi px in a random direction (kept
    inside the image); (views, rows moved by view name)."""
    out, bad = [], {}
    for v in views:
        q = v["pixels"].copy()
        n = max(1, int(round(frac * len(q))))
        idx = rng.choice(len(q), n, replace=False)
        a = rng.uniform(0, 2 * np.pi, n)
        q[idx] += rng.uniform(lo, hi, (n, 1)) * np.c_[np.cos(a), np.sin(a)]
        out.append({**v, "pixels": np.clip(q, -0.5, np.array(size) - 0.5)})
        bad[v["name"]] = sorted(int(i) for i in idx)
    return out, bad


def scaled(views, s):
    return [{**v, "points": v["points"] * s} for v in views]


def cube_corner(n=6, spacing=20.0):
    """The inside of a cube's corner: three n x n grids on x=0, y=0, z=0, turned so that the
    direction (1,1,1) (out of the corner) faces the camera (the simulator's -z side)."""
    g = (np.stack(np.meshgrid(np.arange(n), np.arange(n)), -1).reshape(-1, 2) + 1.0) * spacing
    z0 = np.zeros(len(g))
    X = np.concatenate([np.c_[g, z0], np.c_[g[:, 0], z0, g[:, 1]], np.c_[z0, g]])
    a = np.ones(3) / np.sqrt(3)  # rotate a onto -z
    b = np.array([0.0, 0.0, -1.0])
    v, c = np.cross(a, b), float(a @ b)
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    R = np.eye(3) + K + K @ K / (1 + c)
    Y = X @ R.T
    return Y - Y.mean(0)


# ------------------------------------------------------------------------------ runs

def run_calibration(train, size, truth=None, test=None, **kw) -> dict:
    t0, c0 = time.perf_counter(), time.process_time()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            cal = raycam.calibrate_corners(train, size, **kw)
            err = None
        except Exception as e:  # noqa: BLE001 - the survey records what a user would see
            cal, err = None, e
    row = {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0,
           "py_warnings": [str(w.message)[:80] for w in caught]}
    if cal is None:
        row.update(status=f"{type(err).__name__}", diagnosis=str(err)[:160], model="-", warnings=[])
        return row
    row.update(status=cal.status, model=cal.model, warnings=list(cal.warnings), diagnosis=cal.diagnosis[:200],
               posed=f"{int(cal.posed.sum())}/{len(cal.posed)}", train_rms_px=cal.rms_px, cal=cal)
    if test is not None:
        if cal.success:
            row["heldout_px"], scored_rms, n_ok, n = heldout_rms(cal.camera, test)
            if n_ok < n:
                row["note"] = f"held-out scored {n_ok}/{n} corners, {scored_rms:.3g} px on those"
        row["floor_px"] = heldout_rms(truth, test)[0] if truth is not None else float("nan")
    return row


def case_base():
    cam, train, test = base_set()
    return run_calibration(train, (640, 480), cam, test)


def _outlier_row(make, label):
    cam, train, test = base_set()
    clean = run_calibration(train, (640, 480), cam, test)
    rng = np.random.default_rng(7)
    bad_train, bad = make(train, rng)
    row = run_calibration(bad_train, (640, 480), cam, test)
    row["clean_px"] = clean["heldout_px"]
    if "cal" in row and row["cal"].camera is not None:
        cal = row["cal"]
        # do the largest per-corner errors point at the corrupted corners?
        hits, total = 0, 0
        for j, v in enumerate(bad_train):
            idx = bad.get(v["name"], [])
            if not idx:
                continue
            e = cal.view_errors_px[j]
            worst = set(np.argsort(-np.nan_to_num(e, nan=0.0))[:len(idx)].tolist())
            hits += len(worst & set(idx))
            total += len(idx)
        row["note"] = f"{label}; worst-corner recall {hits}/{total}; clean set {clean['cpu_s']:.1f} s CPU"
    return row


def case_mislabel_2pct():
    return _outlier_row(lambda v, rng: mislabel(v, 0.02, rng), "2% of corners given a neighbour's board point")


def case_shift_3pct():
    return _outlier_row(lambda v, rng: shift(v, 0.03, rng, (640, 480)), "3% of corners shifted 5-50 px")


def _units_row(s, label):
    cam, train, test = base_set()
    ref = run_calibration(train, (640, 480), cam, test)
    row = run_calibration(scaled(train, s), (640, 480), cam, scaled(test, s))
    if "cal" in row and "cal" in ref and row["cal"].success and ref["cal"].success:
        q = np.random.default_rng(1).uniform([0, 0], [639, 479], (2000, 2))
        d0, d1 = ref["cal"].camera.unproject(q)[0], row["cal"].camera.unproject(q)[0]
        ang = np.degrees(np.arccos(np.clip(np.sum(d0 * d1, 1), -1, 1)))
        tr = np.nanmax(np.abs(row["cal"].cam_from_target.t / s - ref["cal"].cam_from_target.t))
        row["note"] = (f"{label}: model {ref['model']} -> {row['model']}; rays vs the mm fit max {np.nanmax(ang):.2g} "
                       f"deg; |t/scale - t_mm| max {tr:.2g} mm")
    return row


def case_metres():
    return _units_row(1e-3, "points x 1e-3 (metres)")


def case_inches():
    return _units_row(1 / INCH_MM, "points / 25.4 (inches)")


def case_tiny_board():
    return _units_row(1e-4, "0.002 mm squares (points x 1e-4)")


def case_huge_board():
    return _units_row(1e3, "20 m squares (points x 1e3)")


def case_telephoto():
    cam = PinholeBrown(1920, 1080, 5000.0, 5000.0, 962.0, 538.0, dist=(0.05, 0.0, 0.0, 0.0, 0.0))
    train, test = simulate(cam, 20, 3, board=board_points(10, 8, 30.0), distance=2500.0, max_angle_rad=0.08,
                           min_corners=40)
    return run_calibration(train, (1920, 1080), cam, test)


def case_12mp():
    cam = PinholeBrown(4000, 3000, 3200.0, 3200.0, 2003.0, 1496.0, dist=(-0.1, 0.02, 0.0005, -0.0005, 0.0))
    train, test = simulate(cam, 20, 4, board=board_points(12, 9, 25.0), noise_px=0.5, distance=600.0,
                           max_angle_rad=0.4, min_corners=60)
    return run_calibration(train, (4000, 3000), cam, test)


def case_fisheye_230():
    cam = KannalaBrandt(1024, 1024, 1000 / np.radians(230), 1000 / np.radians(230), 511.5, 511.5,
                        k=(0.01, -0.005, 0.0, 0.0))
    train, test = simulate(cam, 25, 5, board=board_points(10, 8, 30.0), distance=350.0, max_angle_rad=1.9,
                           min_corners=30)
    return run_calibration(train, (1024, 1024), cam, test)


def case_strip():
    cam = PinholeBrown(2048, 256, 1500.0, 1500.0, 1025.0, 127.0, dist=(-0.05, 0.0, 0.0, 0.0, 0.0))
    train, test = simulate(cam, 20, 6, board=board_points(14, 4, 20.0), distance=700.0, max_angle_rad=0.5,
                           tilt_rad=0.4, min_corners=20)
    return run_calibration(train, (2048, 256), cam, test)


def case_many_views(n=100, board=None, min_corners=60):
    cam = brown()
    train, test = simulate(cam, n, 8, board=board, distance=450.0, max_angle_rad=0.35, min_corners=min_corners)
    row = run_calibration(train, (640, 480), cam, test)
    row["note"] = f"{len(train)} views, {sum(len(v['pixels']) for v in train)} corners"
    return row


def case_many_views_150():
    return case_many_views(150, board_points(12, 12, 16.0), 100)


def case_many_views_150_shift():
    """The 150 views of ``many-views-150`` with 3 % of their corners shifted 5-50 px (through
    the subset comparison, AUTO_COMPARE_CORNERS), beside the clean set's held-out RMS and CPU."""
    cam = brown()
    train, test = simulate(cam, 150, 8, board=board_points(12, 12, 16.0), distance=450.0, max_angle_rad=0.35,
                           min_corners=100)
    clean = run_calibration(train, (640, 480), cam, test)
    row = run_calibration(shift(train, 0.03, np.random.default_rng(7), (640, 480))[0], (640, 480), cam, test)
    row["clean_px"] = clean.get("heldout_px", float("nan"))
    row["note"] = (f"{len(train)} views, {sum(len(v['pixels']) for v in train)} corners, 3 % shifted 5-50 px; "
                   f"clean set {clean['cpu_s']:.1f} s CPU ({clean['model']})")
    return row


def case_partial_boards():
    cam, train, test = base_set(n=30)
    rng = np.random.default_rng(9)
    part = []
    for v in train:  # a contiguous patch of 6-12 corners around a random corner
        k = int(rng.integers(6, 13))
        c = v["pixels"][rng.integers(len(v["pixels"]))]
        idx = np.argsort(np.linalg.norm(v["pixels"] - c, axis=1))[:k]
        part.append({**v, "pixels": v["pixels"][idx], "points": v["points"][idx]})
    return run_calibration(part, (640, 480), cam, test)


def case_one_quadrant():
    cam = brown()
    rng = np.random.default_rng(10)
    cs, _ = simulate_corner_views(cam, 200, rng, board=board_points(6, 6, 15.0), noise_px=0.2, distance=450.0,
                                  max_angle_rad=0.45, min_corners=20)
    train = [v for v in views_of(cs) if np.all(v["pixels"] < [320, 240])][:20]
    _, _, test = base_set()
    row = run_calibration(train, (640, 480), cam, test)
    row["note"] = (f"{len(train)} views all in the top-left quadrant; held out over the whole image; "
                   + row.get("note", ""))
    return row


def case_same_pose():
    cam = brown()
    rng = np.random.default_rng(11)
    cs, _ = simulate_shifted_corner_views(cam, 20, rng, board=board_points(10, 10, 20.0), rotvec_rad=(0.3, 0.2, 0.0),
                                          max_angle_rad=0.02, distance=450.0, tilt_jitter_rad=0.01, noise_px=0.2,
                                          min_corners=60)
    _, _, test = base_set()
    return run_calibration(views_of(cs), (640, 480), cam, test)


def case_cube():
    cam = brown()
    train, test = simulate(cam, 12, 12, board=cube_corner(), distance=500.0, max_angle_rad=0.3, tilt_rad=0.3,
                           min_corners=60)
    return run_calibration(train, (640, 480), cam, test)


def case_cube_mixed():
    cam = brown()
    cube, test = simulate(cam, 6, 12, board=cube_corner(), distance=500.0, max_angle_rad=0.3, tilt_rad=0.3,
                          min_corners=60)
    _, planar, _ = base_set(n=10)
    for j, v in enumerate(planar):
        v["name"] = f"plane{j:03d}"
    return run_calibration(cube + planar, (640, 480), cam, test)


def case_nan_pixels():
    cam, train, test = base_set()
    train[3]["pixels"][5] = np.nan
    return run_calibration(train, (640, 480), cam, test)


def case_three_corner_view():
    cam, train, test = base_set()
    train[4] = {**train[4], "pixels": train[4]["pixels"][:3], "points": train[4]["points"][:3]}
    return run_calibration(train, (640, 480), cam, test)


def case_duplicated_points():
    cam, train, test = base_set()
    v = train[2]  # the detector reports two corners (5 px apart) for the same board point
    train[2] = {**v, "pixels": np.r_[v["pixels"], v["pixels"][:4] + [5.0, 0.0]], "points": np.r_[v["points"],
                                                                                                   v["points"][:4]]}
    return run_calibration(train, (640, 480), cam, test)


def case_one_based():
    cam, train, test = base_set()
    moved = [{**v, "pixels": v["pixels"] + 1.0} for v in train]
    moved = [{**v, "pixels": np.clip(v["pixels"], -0.5, [639.5, 479.5])} for v in moved]
    row = run_calibration(moved, (640, 480), cam, [{**v, "pixels": v["pixels"] + 1.0} for v in test])
    row["note"] = "pixels +1 (1-based); held-out views shifted too"
    return row


def case_swapped_size():
    cam, train, test = base_set()
    return run_calibration(train, (480, 640), cam, test)


def _cli(views, size):
    """``raycam calibrate --corners FILE --out DIR`` on a corners file of ``views`` with the
    header's image size ``size`` (written as JSON directly: it may disagree with the pixels)."""
    doc = {"format": "raycam-corners", "version": 1, "image_size": list(size), "units": "mm",
           "views": [{"name": v["name"], "pixels": v["pixels"].tolist(), "points": v["points"].tolist()}
                     for v in views]}
    with tempfile.TemporaryDirectory() as d:
        f = Path(d) / "corners.json"
        f.write_text(json.dumps(doc))
        t0 = time.perf_counter()
        env = {**os.environ, "PYTHONPATH": str(HERE.parent / "src")}
        p = subprocess.run([sys.executable, "-m", "raycam", "calibrate", "--corners", str(f), "--out",
                            str(Path(d) / "out")], capture_output=True, text=True, env=env, cwd=d, timeout=900)
        wall = time.perf_counter() - t0
        rep = Path(d) / "out" / "report.json"
        r = json.loads(rep.read_text()) if rep.is_file() else {}
    tb = "Traceback" in p.stderr
    return {"status": r.get("status", f"exit {p.returncode}"), "model": r.get("model", "-"),
            "warnings": r.get("warnings", []), "wall_s": wall, "cpu_s": float("nan"),
            "note": f"exit {p.returncode}{', TRACEBACK' if tb else ''}; stderr ends {p.stderr.strip()[-120:]!r}"}


def case_cli_clean():
    return _cli(base_set()[1], (640, 480))


def case_cli_swapped():
    return _cli(base_set()[1], (480, 640))


def case_cli_outliers():
    views, _ = shift(base_set()[1], 0.03, np.random.default_rng(7), (640, 480))
    return _cli(views, (640, 480))


CASES = {
    "base": case_base, "mislabel-2pct": case_mislabel_2pct, "shift-3pct": case_shift_3pct,
    "metres": case_metres, "inches": case_inches, "tiny-board": case_tiny_board, "huge-board": case_huge_board,
    "telephoto": case_telephoto, "12mp": case_12mp, "fisheye-230": case_fisheye_230, "strip-2048x256": case_strip,
    "many-views-100": case_many_views, "many-views-150": case_many_views_150,
    "many-views-150-shift": case_many_views_150_shift, "partial-6-12": case_partial_boards,
    "one-quadrant": case_one_quadrant,
    "same-pose": case_same_pose, "cube-corner": case_cube, "cube+planar": case_cube_mixed,
    "nan-pixel": case_nan_pixels, "3-corner-view": case_three_corner_view, "dup-point": case_duplicated_points,
    "1-based": case_one_based, "swapped-size": case_swapped_size, "cli-clean": case_cli_clean,
    "cli-swapped": case_cli_swapped, "cli-outliers": case_cli_outliers,
}
QUICK = ("base", "mislabel-2pct", "metres", "3-corner-view", "nan-pixel", "swapped-size")


def _f(x, fmt="{:.3g}"):
    return "-" if x is None or (isinstance(x, float) and np.isnan(x)) else fmt.format(x)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help=f"only {', '.join(QUICK)}")
    ap.add_argument("--cases", default=None, help="comma-separated case names (default all)")
    ap.add_argument("--json")
    a = ap.parse_args()
    names = a.cases.split(",") if a.cases else list(QUICK if a.quick else CASES)
    meta = run_metadata()
    print(f"commit {meta.get('commit', '?')}; load average {os.getloadavg()[0]:.1f} (shared machine: times are "
          f"disturbed by other jobs)")
    print("| case | status | model | warnings | held-out px | floor px | clean px | wall s | CPU s | note |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    out = {}
    for name in names:
        row = CASES[name]()
        row.pop("cal", None)
        out[name] = row
        note = row.get("note") or (row.get("diagnosis", "") if row["status"] != "OK" else "")
        print(f"| {name} | {row['status']} | {row['model']} | {', '.join(row['warnings']) or '-'} | "
              f"{_f(row.get('heldout_px'))} | {_f(row.get('floor_px'))} | {_f(row.get('clean_px'))} | "
              f"{_f(row['wall_s'], '{:.1f}')} | {_f(row['cpu_s'], '{:.1f}')} | {note} |", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"meta": meta, "rows": out}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
