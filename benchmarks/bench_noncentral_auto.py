"""The cost of the non-central splines as candidates of ``model="auto"`` (issue 10 section 2,
issue 14 section 2), measured in one process, CPU time.

For each data set, ``calibrate_corners(model="auto")`` twice, back to back: with the central
candidates and the per-pixel screen (``central``: the default before the non-central splines
joined it) and with every candidate (``all``: :data:`raycam.calib.corners.AUTO_MODELS`, the
non-central splines screened and, where they pass, fitted and cross-validated). Reports the
process CPU time of each (``time.process_time``: less disturbed than wall time on a shared
machine), their ratio, the chosen model, and the held-out RMS of the shared real-data protocol
(../shared/bench/realdata, as ``bench_realdata.py``), after one warm-up run; ``sim20x100`` is bench_corners.py's
simulated set (20 views x 100 corners, 0.2 px, no held-out protocol: its training RMS).
Then, with ``--single``, one ``model="spline-noncentral"`` and one ``"spline-axial"`` fit per set,
with the adjustments' iteration counts.

    PYTHONPATH=src python benchmarks/bench_noncentral_auto.py [--sets sim20x100,babel_ov_plane,...] [--single]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import run_metadata, single_thread  # noqa: E402

SETS = ("sim20x100", "bouguet_mono", "bouguet_stereo_left", "bouguet_stereo_right", "ocam_vmr", "mei_para",
        "babel_ov_plane", "babel_ov_cube")


def _sim_views():
    from raycam.models import PinholeBrown
    from raycam.sim.corner_views import board_points, simulate_corner_views

    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 20, np.random.default_rng(0), board=board_points(10, 10, 20.0),
                                  noise_px=0.2, min_corners=100, distance=450.0, max_angle_rad=0.35)
    return cs, None, None


def _real_views(name):
    import bench_realdata as br

    ds = br._shared("datasets").load(name)
    return br.raycam_views(ds, ds.train), tuple(ds.image_size), ds


def _counted(fn):
    """fn() with the corner adjustments' calls and iterations counted per model class."""
    from raycam.calib import corner_bundle as cb

    counts: dict = {}
    orig = cb._adjust

    def wrapped(model, table, *a):
        r = orig(model, table, *a)
        c = counts.setdefault(type(model).__name__, [0, 0])
        c[0] += 1
        c[1] += r.iterations
        return r

    cb._adjust = wrapped
    try:
        return fn(), counts
    finally:
        cb._adjust = orig


def _run(views, size, ds, **kw):
    import bench_realdata as br
    import raycam

    t0, w0 = time.process_time(), time.perf_counter()
    cal, counts = _counted(lambda: raycam.calibrate_corners(views, size, **kw))
    cpu, wall = time.process_time() - t0, time.perf_counter() - w0
    test = float("nan")
    if ds is not None and cal.camera is not None:
        test = br._shared("common").holdout(br.ProtocolCamera(cal.camera), ds)["test"]["rms_px"]
    return {"cpu_s": cpu, "wall_s": wall, "model": cal.model, "status": cal.status, "train_rms_px": cal.rms_px,
            "test_rms_px": test, "counts": counts, "cal": cal}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--single", action="store_true", help="also one spline-noncentral and one spline-axial fit")
    a = ap.parse_args()
    single_thread()
    from raycam.calib.corners import AUTO_MODELS, CORNER_MODELS, PER_PIXEL_MODEL, CornerOptions

    meta = run_metadata()
    print(f"# commit {meta['commit']}, {meta.get('cpu', '')}, load average {os.getloadavg()}")
    central = CornerOptions(candidates=CORNER_MODELS + (PER_PIXEL_MODEL,))
    every = CornerOptions(candidates=AUTO_MODELS)
    _run(*_sim_views(), options=central)  # warm-up: imports and first calls out of the first row
    print("| set | central: CPU s / held-out px (model) | all: CPU s / held-out px (model) | all / central CPU "
          "| non-central candidates (state, held-out px, s) |")
    print("|---|---|---|---|---|")
    for name in a.sets.split(","):
        views, size, ds = _sim_views() if name == "sim20x100" else _real_views(name)
        c = _run(views, size, ds, options=central)
        e = _run(views, size, ds, options=every)
        nc = "; ".join(f"{s.model}: {s.state}, {s.heldout_rms_px:.4g}, {s.time_s:.1f}" for s in e["cal"].candidates
                       if s.model in ("spline-axial", "spline-noncentral"))
        fig = "test_rms_px" if ds is not None else "train_rms_px"
        print(f"| {name} | {c['cpu_s']:.2f} / {c[fig]:.4f} ({c['model']}) | {e['cpu_s']:.2f} / {e[fig]:.4f} "
              f"({e['model']}) | {e['cpu_s'] / c['cpu_s']:.2f} | {nc} |", flush=True)
        if a.single:
            for m in ("spline-noncentral", "spline-axial"):
                r = _run(views, size, ds, model=m)
                it = ", ".join(f"{k} {v[0]} calls / {v[1]} it" for k, v in r["counts"].items() if k == "PixelPrior")
                print(f"|   {name} model={m} | {r['cpu_s']:.2f} s CPU, {r['status']}, train {r['train_rms_px']:.4f} "
                      f"px, held-out {r['test_rms_px']:.4f} px | {it} | | |", flush=True)
    print(f"# load average at the end {os.getloadavg()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
