"""Boards shifted, never tilted (issue 10, "no confident wrong answer"): what calibrate_corners returns.

Simulated captures (``raycam.sim.corner_views``) of a 10 x 8 board, 10 views, seeds x pixel
noise, for a 640 x 480 pinhole (f = 500 px, fitted as ``opencv5``) and an 800 x 800
Kannala-Brandt fisheye (f = 250 px, fitted as ``kannala-brandt``); ``--model auto`` fits every
candidate instead:

- ``shifted``: one orientation (the board facing the camera), only translated;
- ``tilted-shifted``: one orientation, rotated (0, -0.4, 0.1) rad from facing, only translated;
- ``jitter-0.02`` / ``jitter-0.1``: facing, with a random tilt of that many radians per axis;
- ``ordinary``: :func:`~raycam.sim.corner_views.simulate_corner_views` (0.5 rad tilts).

Per row: the status, the relative focal error, the FOCAL_* and BOARD_PLANES_PARALLEL warnings
and the CPU time of the calibration. A confident wrong answer is status OK, no
FOCAL_WEAKLY_DETERMINED warning and a focal error above 5 %; a conservative failure is a failed
status with a focal error within 5 % (whether the data determine f is for the profile to say:
some are honest); the summary counts and lists both.

    PYTHONPATH=src python benchmarks/bench_flat_boards.py [--devices pinhole,fisheye] [--seeds 3] [--model forced|auto]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

KINDS = ("shifted", "tilted-shifted", "jitter-0.02", "jitter-0.1", "ordinary")
NOISES = (0.0, 0.2, 1.0)


def capture(device: str, kind: str, seed: int, noise: float):
    from raycam.models import KannalaBrandt, PinholeBrown
    from raycam.sim.corner_views import simulate_corner_views, simulate_shifted_corner_views

    if device == "pinhole":
        cam, spread, model = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(0.0,) * 5), 0.35, "opencv5"
    else:
        cam, spread = KannalaBrandt(800, 800, 250.0, 250.0, 399.5, 399.5, k=(0.02, -0.01, 0.0, 0.0)), 1.2
        model = "kannala-brandt"
    rng = np.random.default_rng(seed)
    if kind == "ordinary":
        cs, _ = simulate_corner_views(cam, 10, rng, noise_px=noise, max_angle_rad=spread)
    else:
        rotvec = (0.0, -0.4, 0.1) if kind == "tilted-shifted" else (0.0, 0.0, 0.0)
        jitter = float(kind.split("-")[1]) if kind.startswith("jitter") else 0.0
        cs, _ = simulate_shifted_corner_views(cam, 10, rng, noise_px=noise, max_angle_rad=spread, rotvec_rad=rotvec,
                                              tilt_jitter_rad=jitter)
    return cs, cam.fx, model


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--devices", default="pinhole,fisheye")
    ap.add_argument("--kinds", default=",".join(KINDS))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--model", choices=("forced", "auto"), default="forced")
    a = ap.parse_args()
    import os
    import warnings

    import raycam
    from raycam.models.camera import focal_on_axis

    warnings.simplefilter("ignore")
    print(f"load average {os.getloadavg()[0]:.1f}; model {a.model}")
    print("| device | capture | seed | noise px | status | model | f error | warnings (FOCAL, planes) | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|")
    wrong, failed = [], []
    for device in a.devices.split(","):
        for kind in a.kinds.split(","):
            for seed in range(a.seeds):
                for noise in NOISES:
                    cs, f_true, model = capture(device, kind, seed, noise)
                    t0 = time.process_time()
                    cal = raycam.calibrate_corners(cs, model=model if a.model == "forced" else "auto")
                    cpu = time.process_time() - t0
                    # pixels per radian on the axis: every model's f comparable (a spline's fx is the
                    # scale of its stereographic domain, the unified model's f is (1 + xi) times it)
                    on_axis = focal_on_axis(cal.camera) if cal.camera is not None else None
                    f = on_axis[0] if on_axis else float("nan")
                    err = f / f_true - 1
                    warn = ",".join(w for w in cal.warnings if w.startswith(("FOCAL", "BOARD_PLANES"))) or "-"
                    print(f"| {device} | {kind} | {seed} | {noise:g} | {cal.status} | {cal.model} | {100 * err:+.1f} % "
                          f"| {warn} | {cpu:.1f} |", flush=True)
                    run = f"{device} {kind} seed {seed} noise {noise:g}: f {100 * err:+.1f} %"
                    if cal.success and "FOCAL" not in warn and not abs(err) <= 0.05:
                        wrong.append(run)
                    if not cal.success and abs(err) <= 0.05:
                        failed.append(f"{run}, {cal.status}")
    print(f"confident wrong answers (OK, no FOCAL warning, |f error| > 5 %): {len(wrong)}"
          + "".join(f"\n- {w}" for w in wrong))
    print(f"conservative failures (failed, |f error| <= 5 %): {len(failed)}" + "".join(f"\n- {w}" for w in failed))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
