"""What ``calibrate_corners(model="auto")`` chooses on simulated devices, central and not.

Usage: PYTHONPATH=src python benchmarks/bench_ncauto.py [--seeds 3] [--devices a,b] [--json PATH] [--no-screen]

Issue 10, model selection: ``auto`` compares the central models with the axial and non-central
splines (screened by one fold, then cross-validated and chosen only when they predict the
held-out views clearly better: ``raycam.calib.corners._clearly_better``). A false non-central
choice on a central camera is the failure to guard against; this runs ``auto`` (its default
candidates) with 0.2 px corner noise on

- the central devices of benchmarks/bench_spline_sim.py (``CENTRAL``: pinholes, fisheye,
  central mirrors; its board, distance and angles, 20 views) and the 20 x 100 corner set of
  benchmarks/bench_corners.py (a pinhole with Brown distortion), ``--seeds`` seeds each;
- the non-central devices: the spherical mirror with the boards at 0.3 m (corners inside the
  rim, as bench_spline_sim.py) and the stereo and three-camera rigs (every image of every corner
  in the rig image), the same seeds;

(``--no-screen``: the splines fitted and cross-validated everywhere, what the screen saves) and
prints per run: the chosen model, each non-central candidate's state, held-out RMS and the
note saying why it was or was not chosen, wall and CPU seconds (the machine is shared: CPU is
the steadier figure).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_spline_sim import BOARD, CENTRAL, DISTANCE, NOISE_PX, NONCENTRAL, inside_rim  # noqa: E402
from common import run_metadata, single_thread  # noqa: E402

#: the spherical mirror's boards (m): close, where the corners see its non-centrality most
MIRROR_DISTANCE = 0.3
RIGS = ("stereo-rig", "three-camera-rig")
VIEWS = 20


def _corner_set_20x100(seed: int):
    """bench_corners.py's simulated set (its truth and geometry), with ``seed``."""
    from raycam.models import PinholeBrown
    from raycam.sim.corner_views import board_points, simulate_corner_views

    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 20, np.random.default_rng(seed), board=board_points(10, 10, 20.0),
                                  noise_px=NOISE_PX, min_corners=100, distance=450.0, max_angle_rad=0.35)
    return cs


def corner_sets(name: str, seed: int):
    """(kind, CornerSet) of device ``name`` with ``seed``."""
    from raycam import sim
    from raycam.sim.corner_views import simulate_corner_views, simulate_rig_corner_views

    rng = np.random.default_rng(seed)
    if name == "corners-20x100":
        return "central", _corner_set_20x100(seed)
    if name in CENTRAL:
        build, _, max_angle = CENTRAL[name]
        cs, _ = simulate_corner_views(build(), VIEWS, rng, board=BOARD, distance=DISTANCE, max_angle_rad=max_angle,
                                      noise_px=NOISE_PX)
        return "central", cs
    if name in NONCENTRAL:
        build, max_angle = NONCENTRAL[name]
        dev = build()
        cs, poses = simulate_corner_views(dev, VIEWS, rng, board=BOARD, distance=MIRROR_DISTANCE,
                                          max_angle_rad=max_angle, noise_px=NOISE_PX)
        return "non-central", inside_rim(cs, poses, dev)[0]
    cs, _ = simulate_rig_corner_views(sim.device(name), VIEWS, rng, board=BOARD, distance=DISTANCE, noise_px=NOISE_PX)
    return "non-central", cs


def run(name: str, seed: int) -> dict:
    import raycam
    from raycam.calib.corners import NONCENTRAL_CORNER_MODELS

    kind, cs = corner_sets(name, seed)  # (the rigs' corners inside the image since w-simrig)
    t0, c0 = time.perf_counter(), time.process_time()
    cal = raycam.calibrate_corners(cs)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    nc = {c.model: {"state": c.state, "heldout_rms_px": c.heldout_rms_px, "time_s": c.time_s, "note": c.note,
                    "chosen": c.chosen}
          for c in cal.candidates if c.model in NONCENTRAL_CORNER_MODELS}
    best_central = min((c for c in cal.candidates if c.state == "scored" and c.model not in NONCENTRAL_CORNER_MODELS
                        and c.model != "per-pixel"), key=lambda c: c.heldout_rms_px, default=None)
    return {"device": name, "kind": kind, "seed": seed, "status": cal.status, "model": cal.model,
            "posed": f"{int(cal.posed.sum())}/{len(cal.posed)}", "corners": cs.n_corners,
            "central_heldout_rms_px": None if best_central is None else best_central.heldout_rms_px,
            "noncentral": nc, "wall_s": wall, "cpu_s": cpu, "diagnosis": cal.diagnosis}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--devices", default=",".join([*CENTRAL, "corners-20x100", *NONCENTRAL, *RIGS]))
    ap.add_argument("--json", type=Path)
    ap.add_argument("--no-screen", action="store_true",
                    help="fit and cross-validate the non-central splines everywhere (no one-fold screen)")
    a = ap.parse_args()
    single_thread()
    if a.no_screen:
        from raycam.calib import corners

        corners.NONCENTRAL_FOLD_SCREEN = False
    rows = []
    print("| device | kind | seed | chosen | status | posed | spline-axial | spline-noncentral | wall s | CPU s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in a.devices.split(","):
        for seed in range(a.seeds):
            r = run(name, seed)
            rows.append(r)
            cells = []
            for m in ("spline-axial", "spline-noncentral"):
                c = r["noncentral"].get(m, {})
                cells.append(f"{c.get('state', '-')} {c.get('heldout_rms_px', float('nan')):.4g}")
            print(f"| {name} | {r['kind']} | {seed} | {r['model']} | {r['status']} | {r['posed']} | {cells[0]} | "
                  f"{cells[1]} | {r['wall_s']:.1f} | {r['cpu_s']:.1f} |", flush=True)
    meta = run_metadata()
    print(f"commit {meta.get('commit', '?')}; load average {os.getloadavg()[0]:.1f}")
    false_nc = [r for r in rows if r["kind"] == "central" and r["model"] in ("spline-axial", "spline-noncentral")]
    print(f"central devices with a non-central choice: {len(false_nc)} of "
          f"{sum(r['kind'] == 'central' for r in rows)}")
    if a.json:
        a.json.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
