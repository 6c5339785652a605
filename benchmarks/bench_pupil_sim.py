"""``model="auto"`` on a lens whose entrance pupil moves 20 mm over its field, judged on fresh views.

The capture of tests/calib/test_corners_kb_axial.py (``KannalaBrandtAxial`` e = (20, -3) mm,
640 x 480, 5 views at each of 250 and 500 mm, 0.2 px) made from each geometry seed; per seed:
the corners ``auto`` rejected as gross outliers (CORNERS_REJECTED: the central start's misfit
of this lens is no outlier, ``calib.corners.readmitted``), the chosen model and its pupil
``e[0]``, and the RMS over 10 fresh clean views of the same camera (seed + 1000) posed with the
calibrated intrinsics fixed (the shared protocol's scoring), beside the floor: the true camera
scored the same way on the same views.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=src python benchmarks/bench_pupil_sim.py [--seeds 7,8,9,10]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread  # noqa: E402

import raycam  # noqa: E402
from raycam.calib.corner_bundle import CornerTable  # noqa: E402
from raycam.calib.corners import _pose_views  # noqa: E402
from raycam.models import KannalaBrandtAxial  # noqa: E402
from raycam.sim.corner_views import simulate_corner_views  # noqa: E402

TRUTH = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, k=(0.01, -0.002, 0.0, 0.0), e=(20.0, -3.0))


def capture(seed: int) -> list:
    """(pixels, points mm) per view: 5 boards at 250 mm, 5 at 500 mm, 0.2 px noise."""
    rng = np.random.default_rng(seed)
    views = []
    for d in (250.0, 500.0):
        cs, _ = simulate_corner_views(TRUTH, 5, rng, max_angle_rad=0.9, distance=d, noise_px=0.2)
        views += [(v.pixels, v.points) for v in cs.views]
    return views


def fresh_rms(camera, views) -> float:
    """RMS px over the views, each posed with ``camera``'s intrinsics fixed."""
    _, _, e = _pose_views(camera, CornerTable.from_views([q for q, _ in views], [X for _, X in views]))
    return float(np.sqrt(np.mean(e ** 2)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="7,8,9,10", help="comma-separated geometry seeds")
    args = ap.parse_args(argv)
    single_thread()
    print(json.dumps(run_metadata()))
    print("| seed | rejected | warned | model | e0 mm (truth 20) | fresh-view RMS px | floor px | CPU s |")
    print("|---|---|---|---|---|---|---|---|")
    for g in (int(x) for x in args.seeds.split(",")):
        c0 = time.process_time()
        cal = raycam.calibrate_corners(capture(g), (640, 480))
        cpu = time.process_time() - c0
        test = capture(1000 + g)
        print(f"| {g} | {int(sum(int(r.sum()) for r in cal.rejected))} | {'CORNERS_REJECTED' in cal.warnings} | "
              f"{cal.model} | {float(getattr(cal.camera, 'e', [np.nan])[0]):.2f} | {fresh_rms(cal.camera, test):.4f} | "
              f"{fresh_rms(TRUTH, test):.4f} | {cpu:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
