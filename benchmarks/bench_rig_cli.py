"""A stereo rig from a rig corners file: raycam's --rig route against OpenCV's stereoCalibrate.

Simulated stereo rig (``raycam.sim`` "stereo-rig": two 320x240 pinholes, f = 240 px, 12 cm
apart), 8 shots of a 10 x 8 board at 0.5 m, 0.2 px noise, seeds 0..N-1. Both are given each
camera's own corners (the file raycam calibrate --corners FILE --rig reads):

- raycam: ``load_rig_corners`` -> ``calibrate_rig_corners`` (``--model opencv5``, what the CLI
  runs), every corner of every view;
- OpenCV: ``calibrateCamera`` per camera (5 coefficients, every corner), then
  ``stereoCalibrate`` with the intrinsics fixed on the corners both cameras saw in a shot (it
  takes one object-point set per shot for both cameras).

Errors against the truth: camera 1's centre in camera 0's frame (mm) and the relative rotation
(deg). Time per rig in the same process, BLAS on one thread.

    PYTHONPATH=src python benchmarks/bench_rig_cli.py --seeds 5
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread  # noqa: E402


def rig_file(path: Path, seed: int, noise_px: float):
    """The shots as a rig corners file; returns (the rig, cam1_from_cam0 truth (R, t))."""
    import raycam.sim as sim
    from raycam.sim.corner_views import board_points, simulate_rig_corner_views

    rig = sim.device("stereo-rig")
    cs, _ = simulate_rig_corner_views(rig, 8, np.random.default_rng(seed), board=board_points(10, 8, 0.03),
                                      distance=0.5, noise_px=noise_px)
    views = []
    for j, v in enumerate(cs.views):
        for k, name in enumerate(("left", "right")):
            x0, w = rig.x0[k], rig.cams[k].width
            sel = (v.pixels[:, 0] >= x0 - 0.5) & (v.pixels[:, 0] <= x0 + w - 0.5)
            views.append({"name": f"{name}{j:02d}.png", "camera": name, "frame": j,
                          "pixels": (v.pixels[sel] - [x0, 0]).tolist(), "points": v.points[sel].tolist()})
    path.write_text(json.dumps({"format": "raycam-corners", "version": 1, "image_size": [320, 240], "units": "m",
                                "views": views}))
    p0, p1 = rig.rig_from_cams
    return p1.R.T @ p0.R, p1.R.T @ (p0.t - p1.t)


def errors(R, t, R_true, t_true):
    centre, centre_true = -R.T @ t, -R_true.T @ t_true
    cosang = np.clip((np.trace(R_true.T @ R) - 1) / 2, -1, 1)
    return float(np.linalg.norm(centre - centre_true) * 1e3), float(np.degrees(np.arccos(cosang)))


def run_raycam(path: Path):
    from raycam.calib.corners_rig import calibrate_rig_corners
    from raycam.io.corners import load_rig_corners

    rig = load_rig_corners(path)
    cal = calibrate_rig_corners(rig.composite(), sub_images=rig.sub_images, model="opencv5")
    assert cal.success, cal.status
    return cal.camera.cam_from_rig.R[1], cal.camera.cam_from_rig.t[1], cal.rms_px


def run_opencv(path: Path):
    import cv2

    from raycam.io.corners import load_rig_corners

    rig = load_rig_corners(path)
    size = rig.image_size
    flags = 0
    K, D = [], []
    for k in range(2):
        obj = [v.points.astype(np.float32) for v, c in zip(rig.views, rig.camera_index) if c == k and len(v) >= 6]
        img = [v.pixels.astype(np.float32) for v, c in zip(rig.views, rig.camera_index) if c == k and len(v) >= 6]
        _, Kk, Dk, _, _ = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
        K.append(Kk)
        D.append(Dk)
    obj, img0, img1 = [], [], []
    for f in range(len(rig.frames)):
        js = {int(rig.camera_index[j]): j for j in np.flatnonzero(rig.frame_index == f)}
        if len(js) < 2:
            continue
        a, b = rig.views[js[0]], rig.views[js[1]]
        key_a = {tuple(np.round(p, 9)): i for i, p in enumerate(a.points)}
        pairs = [(key_a[tuple(np.round(p, 9))], i) for i, p in enumerate(b.points) if tuple(np.round(p, 9)) in key_a]
        if len(pairs) < 6:
            continue
        ia, ib = np.array(pairs).T
        obj.append(a.points[ia].astype(np.float32))
        img0.append(a.pixels[ia].astype(np.float32))
        img1.append(b.pixels[ib].astype(np.float32))
    rms, *_, R, T, _, _ = cv2.stereoCalibrate(obj, img0, img1, K[0], D[0], K[1], D[1], size,
                                              flags=cv2.CALIB_FIX_INTRINSIC)
    return R, T.ravel(), float(rms)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--noise-px", type=float, default=0.2)
    args = ap.parse_args()
    single_thread()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(args.seeds):
            path = Path(tmp) / f"rig{seed}.json"
            R_true, t_true = rig_file(path, seed, args.noise_px)
            row = {"seed": seed}
            for name, fn in (("raycam", run_raycam), ("opencv", run_opencv)):
                fn(path) if seed == 0 else None  # warm-up (imports, caches) on the first rig
                t0 = time.perf_counter()
                R, t, rms = fn(path)
                row[name] = {"time_s": time.perf_counter() - t0, "rms_px": rms}
                row[name]["centre_err_mm"], row[name]["rot_err_deg"] = errors(R, t, R_true, t_true)
            rows.append(row)
            print(json.dumps(row))
    med = {n: {k: float(np.median([r[n][k] for r in rows])) for k in rows[0][n]} for n in ("raycam", "opencv")}
    print(json.dumps({"median": med, "time_ratio_raycam_over_opencv": med["raycam"]["time_s"] / med["opencv"]["time_s"],
                      "loadavg": os.getloadavg(), "meta": run_metadata()}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
