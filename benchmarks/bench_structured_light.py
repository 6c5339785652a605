"""Dense calibration at scale (issue 14 section 3, seed footnote 1): a 1 MP camera, 20 screen
positions, a 1920 x 1080 screen showing Gray code + phase shift for both axes (52 images per
position), decoded and calibrated (central and non-central) end to end.

The chain is streamed as a user's would be: one screen position at a time is rendered (the
simulation: 8-bit captures, 2 % intensity noise), decoded, and only its correspondences are
kept; the 20 x 52 x 1 MP stack never exists. Stages timed (wall clock):

- render: the simulation (not part of the user's time; reported separately),
- hash: the SHA-256 of the decoded maps (the benchmark's check of 1 against 2 threads; not the
  user's time),
- decode: ``decode_screen_patterns`` per position,
- correspondences: the per-position pixel ids and screen points, and ``Correspondences``,
- linear: the linear start (``calibrate_linear``),
- dense: ``Correspondences.dense`` inside ``calibrate``,
- poses: the incremental stage without its bundle adjustments (pose RANSAC, ray fits),
- bundle: every ray-point bundle adjustment (initial set, per added image, final),
- uncertainty: the final pose uncertainty (``pose_uncertainty``),
- rest: the remainder of ``calibrate`` (ray fits outside the incremental stage, statistics, checks).

Memory: the process's peak resident set (``ru_maxrss``) after the decode loop and after the
calibration; each (device, threads) case runs in its own process so that the peaks are its own.
Accuracy: ray angle and ray-point distance against the simulated device's true rays
(:func:`raycam.experiments.evaluation.calibration_errors`).

    PYTHONPATH=src python benchmarks/bench_structured_light.py [--width 1152 --height 864]
        [--positions 20] [--threads 2] [--cases central,noncentral] [--json out.json] [--save DIR]
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, write_json  # noqa: E402

single_thread()  # BLAS on one thread: raycam's own threads are what is measured

#: the cases: calibration model, simulated device (name, parameters beyond the image size), the
#: screen's distance range in screen radii (calibration_session)
CASES = {
    "central": ("central", "pinhole", {"f": 900.0}, (1.2, 2.5)),
    "noncentral": ("noncentral", "fisheye-noncentral", {"fov_deg": 100.0, "pupil_shift": 0.01}, (0.8, 1.6)),
}
SCREEN_PX = (1920, 1080)
PITCH = 0.00027  # m: a 24" 1080p monitor (0.52 x 0.29 m)
INTENSITY_NOISE = 0.02


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


class _Clock:
    """Wall and CPU time (this process, all its threads) by stage."""

    def __init__(self):
        self.wall: dict[str, float] = {}
        self.cpu: dict[str, float] = {}

    @staticmethod
    def now() -> tuple[float, float]:
        return time.perf_counter(), time.process_time()

    def add(self, stage: str, since: tuple[float, float], sign: float = 1.0) -> tuple[float, float]:
        w, c = self.now()
        dw, dc = w - since[0], c - since[1]
        self.wall[stage] = self.wall.get(stage, 0.0) + sign * dw
        self.cpu[stage] = self.cpu.get(stage, 0.0) + sign * dc
        return dw, dc


class _Stages(_Clock):
    """Time spent in wrapped functions, by stage (nested calls are not counted twice)."""

    def __init__(self):
        super().__init__()
        self.active: list[str] = []

    def wrap(self, owner, attr: str, stage: str) -> None:
        fn = getattr(owner, attr)

        @functools.wraps(fn)
        def timed(*a, **k):
            self.active.append(stage)
            t0 = self.now()
            try:
                return fn(*a, **k)
            finally:
                self.active.pop()
                dw, dc = self.add(stage, t0)
                if self.active:  # the enclosing stage does not count this time
                    self.wall[self.active[-1]] -= dw
                    self.cpu[self.active[-1]] -= dc

        setattr(owner, attr, timed)


def run_case(case: str, width: int, height: int, positions: int, threads: int, seed: int,
             save: str | None = None) -> dict:
    from raycam import sim
    from raycam.calib import engine, starts
    from raycam.calib.pipeline import CalibrationOptions, calibrate
    from raycam.capture import Correspondences, ImageCorrespondences
    from raycam.capture.structured_light import ScreenPatterns, decode_screen_patterns, render_screen_patterns
    from raycam.experiments.evaluation import calibration_errors
    from raycam.experiments.sessions import calibration_session

    model, dev_name, params, radii = CASES[case]
    rng = np.random.default_rng(seed)
    if "f" in params:  # the same field of view at any image size
        params = {**params, "f": params["f"] * width / 1152}
    dev = sim.device(dev_name, width=width, height=height, **params)
    patterns = ScreenPatterns(*SCREEN_PX)
    screen = sim.Screen((SCREEN_PX[0] - 1) * PITCH, (SCREEN_PX[1] - 1) * PITCH, nx=16, ny=9)
    poses = calibration_session(dev, screen, positions, rng, n_initial=min(4, positions), distance_radii=radii)
    ck = _Clock()
    t0 = ck.now()
    v, u = np.mgrid[0:height, 0:width]
    pixels = np.c_[u.ravel(), v.ravel()].astype(np.float64)
    with np.errstate(invalid="ignore"):
        rays, ok = dev.rays(pixels)  # the device's true rays, once (the simulation)
    ck.add("render", t0)
    images, decoded, decode_hash = [], 0, hashlib.sha256()
    noise_rng = np.random.default_rng([seed, 7])
    for pose in poses:
        t0 = ck.now()
        caps, _ = render_screen_patterns(lambda q: (rays, ok), width, height, pose, patterns, PITCH,
                                         noise=INTENSITY_NOISE, rng=noise_rng, dtype=np.uint8)
        ck.add("render", t0)
        t0 = ck.now()
        code = decode_screen_patterns(caps, patterns, threads=threads)
        del caps
        ck.add("decode", t0)
        t0 = ck.now()
        for a in (code.valid, code.screen_xy_px, code.modulation):
            decode_hash.update(np.ascontiguousarray(a).tobytes())
        ck.add("hash", t0)  # the benchmark's own check, not the user's time
        t0 = ck.now()
        vv, uu = np.nonzero(code.valid)
        xy = code.screen_xy_px[vv, uu] * PITCH
        images.append(ImageCorrespondences(vv.astype(np.int64) * width + uu, np.c_[xy, np.zeros(len(xy))]))
        decoded += len(xy)
        del code
        ck.add("correspondences", t0)
    t0 = ck.now()
    corr = Correspondences(tuple(images), width * height, planar=True, pixel_positions=pixels,
                           metadata={"width": width, "height": height, "route": "screen"})
    del images
    ck.add("correspondences", t0)
    rss_decode = _maxrss_mb()

    st = _Stages()
    st.wrap(starts, "calibrate_linear_dense", "linear")
    st.wrap(engine._State, "extend", "poses")
    st.wrap(engine, "refine_ray_point", "bundle")
    st.wrap(Correspondences, "dense", "dense")
    st.wrap(starts, "choose_initial_images", "linear")
    st.wrap(engine, "pose_uncertainty", "uncertainty")
    opts = CalibrationOptions(threads=threads, bundle_each_image=False)
    t0 = ck.now()
    cal = calibrate(corr, model=model, options=opts)
    ck.add("calibrate", t0)
    rss_cal = _maxrss_mb()
    t, cpu = {}, {}
    for out, src, run in ((t, ck.wall, st.wall), (cpu, ck.cpu, st.cpu)):
        out.update({k: src.get(k, 0.0) for k in ("render", "hash", "decode", "correspondences")})
        stages = ("linear", "dense", "poses", "bundle", "uncertainty")
        out.update({k: run.get(k, 0.0) for k in stages})
        out["rest"] = src["calibrate"] - sum(out[k] for k in stages)
        out["user_total"] = out["decode"] + out["correspondences"] + src["calibrate"]
    row = dict(case=case, model=model, device=dev_name,
               width=width, height=height, positions=positions, patterns=len(patterns), threads=threads,
               decoded=decoded, success=bool(cal.success), status=cal.status, times_s=t, cpu_s=cpu,
               maxrss_mb_after_decode=rss_decode, maxrss_mb=rss_cal)
    cal_hash = hashlib.sha256()
    for a in (cal.rays.origins, cal.rays.directions, cal.ref_from_object.R, cal.ref_from_object.t, cal.valid):
        cal_hash.update(np.ascontiguousarray(a).tobytes())
    row.update(decode_sha256=decode_hash.hexdigest(), calibration_sha256=cal_hash.hexdigest())
    if save:  # the calibrated rays, poses and statuses, for comparing two versions of the code
        Path(save).mkdir(parents=True, exist_ok=True)
        tmp = Path(save) / f".{case}-{threads}.tmp.npz"
        np.savez(tmp, origins=cal.rays.origins, directions=cal.rays.directions, R=cal.ref_from_object.R,
                 t=cal.ref_from_object.t, valid=cal.valid, posed=cal.posed, status=str(cal.status))
        os.replace(tmp, Path(save) / f"{case}-{threads}.npz")
    if cal.success:
        e = calibration_errors(cal, corr, dev, poses)
        row.update(calibrated=int(cal.n_calibrated), posed=int(cal.posed.sum()), rms_percent=cal.statistics.rms_percent,
                   ray_angle_deg_median=e["ray_angle_deg"]["median"], ray_angle_deg_p90=e["ray_angle_deg"]["p90"],
                   ray_distance_mm_median=1e3 * e["ray_distance"]["median"], bundle_status=cal.bundle.status,
                   bundle_iterations=cal.bundle.iterations)
    return row


def _fmt(r: dict) -> str:
    t, c = r["times_s"], r["cpu_s"]
    s = (f"{r['case']:10s} {r['width']}x{r['height']} {r['positions']} pos, threads={r['threads']}: "
         f"{r['status']}; decoded {r['decoded']} correspondences\n  wall (s) [CPU s]: "
         + ", ".join(f"{k} {v:.2f} [{c[k]:.2f}]" for k, v in t.items())
         + f"\n  peak RSS {r['maxrss_mb_after_decode']:.0f} MB after decode, {r['maxrss_mb']:.0f} MB after calibration")
    if r["success"]:
        s += (f"\n  {r['calibrated']} rays, {r['posed']} images posed, BA RMS {r['rms_percent']:.3g} %, "
              f"{r['bundle_status']} ({r['bundle_iterations']} it.); ray angle vs truth median "
              f"{r['ray_angle_deg_median']:.3g} / p90 {r['ray_angle_deg_p90']:.3g} deg, "
              f"ray-point distance median {r['ray_distance_mm_median']:.3g} mm")
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--width", type=int, default=1152)
    ap.add_argument("--height", type=int, default=864)
    ap.add_argument("--positions", type=int, default=20)
    ap.add_argument("--threads", default="2", help="comma-separated thread counts, each a separate run")
    ap.add_argument("--cases", default="central,noncentral")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    ap.add_argument("--save", default=None, help="folder: each case's rays, poses and status as CASE-THREADS.npz")
    ap.add_argument("--one", default=None, help=argparse.SUPPRESS)  # internal: one case in this process
    args = ap.parse_args()
    if args.one:
        case, threads = args.one.split(":")
        print(json.dumps(run_case(case, args.width, args.height, args.positions, int(threads), args.seed, args.save)))
        return
    meta = run_metadata()
    meta["uptime"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"load: {meta['uptime']}")
    rows = []
    for case in [c for c in args.cases.split(",") if c]:
        for threads in [int(x) for x in args.threads.split(",") if x]:
            cmd = [sys.executable, __file__, "--one", f"{case}:{threads}", "--width", str(args.width),
                   "--height", str(args.height), "--positions", str(args.positions), "--seed", str(args.seed)]
            cmd += ["--save", args.save] if args.save else []
            out = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy())
            if out.returncode != 0:
                sys.stderr.write(out.stderr)
                raise SystemExit(f"case {case} threads={threads} failed")
            r = json.loads(out.stdout.strip().splitlines()[-1])
            rows.append(r)
            print(_fmt(r), flush=True)
    for case in {r["case"] for r in rows}:
        same = {(r["decode_sha256"], r["calibration_sha256"]) for r in rows if r["case"] == case}
        if len([r for r in rows if r["case"] == case]) > 1:
            print(f"{case}: decode and calibration identical for threads {args.threads}: {len(same) == 1}")
    meta["uptime_end"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    print(f"load at the end: {meta['uptime_end']}")
    write_json(args.json, {"meta": meta, "runs": rows})


if __name__ == "__main__":
    main()
