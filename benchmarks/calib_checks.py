"""The usability checks of the per-pixel calibration (raycam.calib.checks) over many sessions.

For each session (the ``raycam calibrate`` simulation with its defaults unless stated) and each
model: the final status, the truth errors of the rays and poses (computed also for results the
checks failed: their rays and poses are kept), and the share of observations on rays inside
their grid's plane. A good session has a median ray error < 5 deg and a median pose error
< 10 deg; a false alarm is a good session that the checks fail; a bad session has a median ray
error above 20 deg, a miss is a bad one that ends with success. Prints a markdown table and the
counts (also of the sessions with good rays but poses > 10 deg off, which are neither).

    PYTHONPATH=src python benchmarks/calib_checks.py [--quick]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import single_thread  # noqa: E402

single_thread()

from raycam.calib.checks import collapse_share, refinement_drift_deg  # noqa: E402
from raycam.calib.pipeline import calibrate  # noqa: E402
from raycam.cli.cmd_calibrate import _simulate  # noqa: E402
from raycam.experiments.common import simulate_calibration  # noqa: E402
from raycam.experiments.evaluation import calibration_errors  # noqa: E402

GOOD_DEG, GOOD_POSE_DEG, BAD_DEG = 5.0, 10.0, 20.0


def sessions(quick: bool):
    """(label, corr, dev, poses, rig_cameras) per session."""
    devices = ("fisheye", "spherical-mirror", "three-camera-rig", "hyperbolic-mirror", "pinhole")
    images = (4, 6, 8) if quick else (4, 5, 6, 8, 12)
    seeds = (1, 2) if quick else (0, 1, 2, 3)
    for dev_name in devices:
        for n in images:
            for seed in seeds:
                args = argparse.Namespace(device=dev_name, images=n, step=4 if n < 12 else 8, noise_px=0.2,
                                          target="grid", seed=seed)
                corr, dev, poses, _, _ = _simulate(args)
                cams = dev.camera_of(corr.pixel_positions) if hasattr(dev, "camera_of") else None
                yield f"{dev_name} --images {n} --step {args.step} --seed {seed}", corr, dev, poses, cams
    for seed in (1, 2):  # the sparse noisy sessions of the previous note (issue 10/12 item 3)
        run = simulate_calibration("hyperbolic-mirror", 16, 1.0, np.random.default_rng(seed), step=6)
        yield f"simulate_calibration(hyperbolic-mirror, 16, 1.0, rng({seed}), step=6)", run.corr, run.dev, run.poses, None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    print("| session | model | status | warnings | ray err median (deg) | pose err median (deg) | in-plane share | pose sigma median (deg) | drift from central start (deg) |")
    print("|---|---|---|---|---|---|---|---|---|")
    counts = dict(good=0, false_alarm=0, bad=0, missed=0, failed_checks=0, pose_off=0, pose_off_failed=0,
                  pose_off_success=0)
    for label, corr, dev, poses, cams in sessions(a.quick):
        P, V = corr.dense()
        cals = {}
        for model in ("central", "noncentral"):
            cal = cals[model] = calibrate(corr, model=model, rig_cameras=cams if model == "noncentral" else None)
            by_checks = cal.status in ("CENTRE_ON_BOARD_PLANE", "NOT_FINITE", "REFINEMENT_DRIFTED") or (
                cal.status == "TOO_FEW_POINTS" and cal.statistics is not None)
            view = replace(cal, success=True) if by_checks else cal
            e = calibration_errors(view, corr, dev, poses) if view.success else {}
            ang = e["ray_angle_deg"]["median"] if e.get("success") else float("nan")
            rot = e["rotation_deg"]["median"] if e.get("success") else float("nan")
            share = collapse_share(cal, P, V) if view.success else float("nan")
            sig = cal.pose_sigma_deg
            sig = float(np.nanmedian(sig[np.flatnonzero(cal.posed)[1:]])) if sig is not None and cal.posed.sum() > 1 else float("nan")
            drift = float("nan")
            if model == "noncentral" and cals["central"].success and "initialised with the central model" in cal.diagnosis:
                drift = refinement_drift_deg(cals["central"], view)
            counts["failed_checks"] += by_checks
            if ang < GOOD_DEG and rot < GOOD_POSE_DEG:
                counts["good"] += 1
                counts["false_alarm"] += by_checks
            elif ang < GOOD_DEG and rot >= GOOD_POSE_DEG:
                counts["pose_off"] += 1
                counts["pose_off_failed"] += by_checks
                counts["pose_off_success"] += cal.success
            if ang > BAD_DEG:
                counts["bad"] += 1
                counts["missed"] += cal.success
            print(f"| {label} | {model} | {cal.status if not cal.success else 'OK (success)'} | "
                  f"{','.join(cal.warnings) or '-'} | {ang:.3g} | {rot:.3g} | {share:.2f} | {sig:.3g} | {drift:.3g} |", flush=True)
    print(f"\nsessions x models good (ray median < {GOOD_DEG} deg, pose median < {GOOD_POSE_DEG} deg): {counts['good']}, "
          f"failed by the checks (false alarms): {counts['false_alarm']}; with bad rays (> {BAD_DEG} deg): "
          f"{counts['bad']}, still success: {counts['missed']}; good rays but poses >= {GOOD_POSE_DEG} deg off: "
          f"{counts['pose_off']} (failed by the checks {counts['pose_off_failed']}, still success "
          f"{counts['pose_off_success']}); failed by the checks in all: {counts['failed_checks']}")


if __name__ == "__main__":
    main()
