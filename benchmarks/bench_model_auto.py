"""calibrate(model="auto") on simulated sessions and real data: which model it chooses, both
held-out scores, the ground-truth ray errors (simulated) or held-out views in pixels (real).

Usage: PYTHONPATH=src python benchmarks/bench_model_auto.py [--real-root DIR | --no-real] [--json PATH]

Each row is one session (planar grid, seed 0): the devices of raycam.sim, the noise and the
sampling named in the row; real: the data sets of raycam.capture.datasets.real_data_dir (or
--real-root) through raycam calibrate-dataset's loader (every 8th pixel). "truth angle" is the median angle (deg) between each candidate's rays and
the simulator's; "held-out px" the RMS reprojection of the data set's held-out views.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from common import report, single_thread

single_thread()

from raycam import sim  # noqa: E402
from raycam.calib.pipeline import calibrate  # noqa: E402
from raycam.capture.simulated import correspondences_from_observations  # noqa: E402
from raycam.experiments.evaluation import calibration_errors  # noqa: E402
from raycam.experiments.sessions import calibration_session  # noqa: E402

#: (device, images, every n-th pixel, noise px)
SESSIONS = (("pinhole", 8, 8, 0.2), ("fisheye", 20, 4, 0.2), ("seed-spherical-mirror", 10, 8, 0.0),
            ("seed-spherical-mirror", 10, 8, 0.02), ("seed-spherical-mirror", 20, 4, 0.2),
            ("stereo-rig", 10, 8, 0.2), ("three-camera-rig", 10, 8, 0.2))
REAL = ("bouguet-mono",)


def _row(label: str, cal, seconds: float, truth) -> dict:
    ch = cal.model_selection
    row = {"session": label, "chosen": ch.chosen, "seconds": seconds,
           "heldout_central": ch.holdout_rms["central"], "heldout_noncentral": ch.holdout_rms["noncentral"],
           "improvement_sigma": ch.improvement_sigma}
    for m, c in ch.candidates.items():
        row.update(truth(m, c) if c.success else {f"{m}_status": c.status})
    return row


def _simulated(name: str, images: int, step: int, noise: float) -> dict:
    rng = np.random.default_rng(0)
    dev = sim.device(name)
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, images, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step, pixel_noise_px=noise)
    corr = correspondences_from_observations(obs, dev.width, planar=True)
    rig = dev.camera_of(corr.pixel_positions) if hasattr(dev, "camera_of") else None
    t = time.perf_counter()
    cal = calibrate(corr, model="auto", rig_cameras=rig)
    dt = time.perf_counter() - t

    def truth(m, c):
        return {f"{m}_truth_angle_deg": calibration_errors(c, corr, dev, poses)["ray_angle_deg"]["median"]}

    return _row(f"{name} {images} img /{step} {noise} px", cal, dt, truth)


def _real(name: str, root: Path) -> dict:
    from raycam.capture.real import dataset_correspondences, evaluate_held_out
    from raycam.cli.cmd_calibrate_dataset import _load

    data, train, held = _load(name, str(root))
    corr = dataset_correspondences(data, step=8, views=train, method="poly", side="auto")
    t = time.perf_counter()
    cal = calibrate(corr, model="auto")
    dt = time.perf_counter() - t

    def truth(m, c):
        return {f"{m}_heldout_views_px": evaluate_held_out(c.to_camera(corr, data.width, data.height), held).rms_px}

    return _row(f"{name} /8", cal, dt, truth)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--no-real", action="store_true", help="skip the real data sets")
    ap.add_argument("--real-root", help="folder of the real data sets (default: real_data_dir())")
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = [_simulated(*s) for s in SESSIONS]
    if not args.no_real:
        from raycam.capture.datasets import real_data_dir

        try:
            root = real_data_dir(args.real_root)
        except FileNotFoundError as exc:
            print(f"real data skipped: {exc}")
        else:
            rows += [_real(n, root) for n in REAL]
    report("bench_model_auto", rows, args.json)


if __name__ == "__main__":
    main()
