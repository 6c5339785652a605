"""Simulated devices: cost of rays / project per element, observation generation per image,
and the closed-form projections against OpenCV (pinhole, equidistant fisheye).

Usage:  PYTHONPATH=src python benchmarks/bench_sim.py [--json PATH] [--quick]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, time_call  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--quick", action="store_true", help="fewer elements and repeats")
    args = ap.parse_args(argv)
    single_thread()
    import raycam.sim as sim

    rng = np.random.default_rng(0)
    n_rays, n_proj, reps = (5000, 500, 3) if args.quick else (20000, 2000, 5)
    rows, out = [], {"meta": run_metadata(), "devices": {}, "opencv": {}}
    for name in sim.DEVICES:
        dev = sim.device(name)
        dev.mask()
        base = dev.pixels(1)
        uv = base[rng.integers(len(base), size=n_rays)] + (0 if dev.is_1d else rng.uniform(-0.5, 0.5, (n_rays, 2)))
        if dev.is_1d:
            uv[:, 1] = 0.0
        rays, ok = dev.rays(uv)
        X = rays[ok].points_at(rng.uniform(0.3, 3.0, ok.sum()))[:n_proj]
        t_r = time_call(lambda: dev.rays(uv), repeats=reps)
        t_p = time_call(lambda: dev.project(X), repeats=reps)
        err = np.inf
        for pix, v in dev.project_all(X):
            e = np.linalg.norm(pix - uv[ok][:n_proj], axis=1)
            err = np.minimum(err, np.where(v, e, np.inf))
        target = sim.PlanarGrid(10, 8, 0.03)
        poses = sim.random_target_poses(dev, target, 2, np.random.default_rng(1))
        t_o = time_call(lambda: sim.observe(dev, target, poses, np.random.default_rng(2), step=2), repeats=reps)
        n_obs = sum(len(o) for o in sim.observe(dev, target, poses, np.random.default_rng(2), step=2)) / 2
        r = {"rays_us_per_px": 1e6 * t_r["median_s"] / n_rays, "project_us_per_pt": 1e6 * t_p["median_s"] / len(X),
             "roundtrip_max_px": float(np.max(err)), "observe_ms_per_image": 1e3 * t_o["median_s"] / 2,
             "obs_per_image": n_obs}
        out["devices"][name] = r
        rows.append(f"| {name} | {r['rays_us_per_px']:.2f} | {r['project_us_per_pt']:.1f} | {r['roundtrip_max_px']:.1e} "
                    f"| {r['observe_ms_per_image']:.1f} | {n_obs:.0f} |")

    print(f"machine: {out['meta']['cpu']}, commit {out['meta']['commit']}, one thread")
    print("\n| device | rays µs/px | project µs/pt | round trip max px | observe ms/image (step 2) | correspondences/image |")
    print("|---|---|---|---|---|---|")
    print("\n".join(rows))

    try:
        import cv2
    except ImportError:
        print("\nOpenCV not installed: peer comparison skipped")
    else:
        n = 20000
        pin = sim.device("pinhole")
        Xp = rng.uniform([-1, -1, 1], [1, 1, 4], (n, 3))
        ours = time_call(lambda: pin.project(Xp), repeats=reps)
        theirs = time_call(lambda: cv2.projectPoints(Xp, np.zeros(3), np.zeros(3), pin.K, None), repeats=reps)
        a, ok = pin.project(Xp)
        b = cv2.projectPoints(Xp, np.zeros(3), np.zeros(3), pin.K, None)[0].reshape(-1, 2)
        fe = sim.device("fisheye", fov_deg=170.0)
        Xf = rng.normal(size=(n, 3))
        Xf[:, 2] = np.abs(Xf[:, 2]) + 0.2
        Kf = np.array([[fe.f, 0, fe.cx], [0, fe.f, fe.cy], [0, 0, 1.0]])
        ours_f = time_call(lambda: fe.project(Xf), repeats=reps)
        theirs_f = time_call(lambda: cv2.fisheye.projectPoints(Xf[None], np.zeros(3), np.zeros(3), Kf, np.zeros(4)),
                             repeats=reps)
        af, okf = fe.project(Xf)
        bf = cv2.fisheye.projectPoints(Xf[None], np.zeros(3), np.zeros(3), Kf, np.zeros(4))[0].reshape(-1, 2)
        print(f"\n| projection of {n} points | raycam.sim ms | OpenCV ms | ratio (raycam / OpenCV) | max difference px |")
        print("|---|---|---|---|---|")
        for label, o_, t_, d_ in (("pinhole (cv2.projectPoints)", ours, theirs, np.abs(a[ok] - b[ok]).max()),
                                  ("equidistant fisheye (cv2.fisheye, D = 0)", ours_f, theirs_f, np.abs(af[okf] - bf[okf]).max())):
            print(f"| {label} | {1e3 * o_['median_s']:.2f} | {1e3 * t_['median_s']:.2f} | "
                  f"{o_['median_s'] / t_['median_s']:.2f} | {d_:.1e} |")
            out["opencv"][label] = {"raycam_s": o_["median_s"], "opencv_s": t_["median_s"], "max_diff_px": float(d_)}
        print("raycam.sim.project also re-traces every pixel to verify it (about half its cost).")
    if args.json:
        args.json.write_text(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
