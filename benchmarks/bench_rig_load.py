"""Loading a large rig corners file: what ``raycam calibrate --corners FILE --rig`` does before
and after the calibration, on a file of many views.

A file of ``--frames`` frames of ``--cameras`` cameras (2000 views by default: 1000 frames of
a stereo pair), 48 corners per view, written by ``save_rig_corners``. Timed, in this process:
``load_rig_corners`` (parse and check), ``RigCorners.composite()`` (one view per frame, the
cameras side by side, as ``calibrate_rig_corners`` takes a rig), ``save_rig_corners`` (the
``corners.json`` the CLI writes back) and, where this raycam has it,
``raycam.cli._rig.rig_report`` (report.json's frames and views). A lookup per view in a list of
frames made these quadratic in the number of views; the rows give the time per stage and the
ratio of 4000 views to 1000 (linear: about 4, quadratic: about 16).

    PYTHONPATH=src python benchmarks/bench_rig_load.py --views 1000,2000,4000
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata  # noqa: E402


def rig_document(n_views: int, n_cameras: int, seed: int = 0) -> dict:
    """A rig corners document of ``n_views`` views (``n_views / n_cameras`` frames)."""
    rng = np.random.default_rng(seed)
    i, j = np.meshgrid(np.arange(8), np.arange(6))
    points = np.c_[i.ravel() * 30.0, j.ravel() * 30.0, np.zeros(48)].tolist()
    views = []
    for v in range(n_views):
        f, k = divmod(v, n_cameras)
        px = (rng.uniform(0, 1, (48, 2)) * [639, 479]).round(3).tolist()
        views.append({"name": f"cam{k}_{f:05d}.png", "camera": f"cam{k}", "frame": f, "pixels": px,
                      "points": points})
    return {"format": "raycam-corners", "version": 1, "image_size": [640, 480], "units": "mm", "views": views}


def _timed(fn, repeats: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--views", default="1000,2000,4000", help="comma-separated view counts")
    ap.add_argument("--cameras", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", metavar="FILE")
    args = ap.parse_args(argv)

    from raycam.io.corners import load_rig_corners, save_rig_corners

    try:
        from raycam.cli._rig import rig_report
    except ImportError:  # a raycam before the report had a function of its own
        rig_report = None
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(x) for x in args.views.split(",")):
            path = Path(tmp) / f"rig{n}.json"
            path.write_text(json.dumps(rig_document(n, args.cameras)))
            t_load, rig = _timed(lambda: load_rig_corners(path), args.repeats)
            t_comp, _ = _timed(rig.composite, args.repeats)
            t_save, _ = _timed(lambda: save_rig_corners(Path(tmp) / "out.json", rig), args.repeats)
            row = {"views": n, "frames": len(rig.frames), "load_s": t_load, "composite_s": t_comp, "save_s": t_save}
            if rig_report is not None:
                row["report_s"], _ = _timed(lambda: rig_report(rig), args.repeats)
            rows.append(row)
            print("  ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}" for k, v in row.items()), flush=True)
    if len(rows) >= 2:
        a, b = rows[0], rows[-1]
        print(f"ratio {b['views']} / {a['views']} views:", "  ".join(
            f"{k} {b[k] / a[k]:.1f}" for k in b if k.endswith("_s")))
    if args.json:
        Path(args.json).write_text(json.dumps({"meta": run_metadata(), "rows": rows}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
