"""raycam's corner calibration on the seven real data sets, scored like every peer.

Uses the shared loader and scoring (../shared/bench/realdata: ``datasets.load``,
``common.holdout``): calibrate on the training views, then with the intrinsics fixed fit one
pose per held-out view on the pixel error of all its corners; RMS over all held-out corners,
an unprojectable corner counting as infinite. raycam gets each training view whole (every
corner with its target point, so the cube's four boards are one rigid 3D target), with
``model="auto"`` and no per-set option. OpenCV's four models run in the same process through
``opencv_methods.run`` (one planar board per observation, as in the shared README); mrcal's
figures are the README's (mrcal is not installable here).

    PYTHONPATH=src python benchmarks/bench_realdata.py [--sets a,b] [--no-opencv] [--model auto] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from common import run_metadata, single_thread  # noqa: E402

#: ../shared beside the checkout (main) or beside the worktree folder (/work/wt/NAME)
SHARED_BENCH = next((p / "shared" / "bench" / "realdata" for p in HERE.parents[1:3]
                     if (p / "shared" / "bench" / "realdata").is_dir()), HERE.parents[1] / "shared" / "bench" / "realdata")
SETS = ("bouguet_mono", "bouguet_stereo_left", "bouguet_stereo_right", "ocam_vmr", "mei_para",
        "babel_ov_plane", "babel_ov_cube")
#: the shared README's mrcal figures (opencv8, splined), same protocol; None = diverged
MRCAL = {"bouguet_mono": (0.180, 0.256), "bouguet_stereo_left": (0.223, 0.302),
         "bouguet_stereo_right": (0.223, 0.217), "ocam_vmr": (None, 1.974), "mei_para": (125.664, 6.464),
         "babel_ov_plane": (11.044, 3.655), "babel_ov_cube": (1.673, 0.313)}
OPENCV = ("cv_pinhole5", "cv_rational8", "cv_fisheye", "cv_omnidir")


class ProtocolCamera:
    """A raycam camera in the shared protocol's form: project -> px (NaN where not
    projectable), unproject -> unit rays (NaN where not)."""

    def __init__(self, camera):
        self.camera = camera

    def project(self, P):
        return self.camera.project(np.asarray(P, float))[0]

    def unproject(self, q):
        if not hasattr(self.camera, "unproject"):  # a non-central camera: its lines' directions
            return self.camera.rays(np.asarray(q, float))[0].directions
        return self.camera.unproject(np.asarray(q, float))[0]


def raycam_views(ds, indices):
    """The views as (pixels, points) dicts with names, for calibrate_corners."""
    return [{"name": ds.views[i].name, "pixels": ds.views[i].corners, "points": ds.views[i].object_points}
            for i in indices]


def run_raycam(ds, model: str = "auto") -> dict:
    import raycam

    t0, c0 = time.perf_counter(), time.process_time()
    cal = raycam.calibrate_corners(raycam_views(ds, ds.train), tuple(ds.image_size), model=model)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    out = {"status": cal.status, "model": cal.model, "time_s": elapsed, "cpu_s": cpu, "train_rms_px": cal.rms_px,
           "posed": f"{int(cal.posed.sum())}/{len(cal.posed)}", "warnings": list(cal.warnings),
           "rejected": int(sum(int(r.sum()) for r in cal.rejected)),
           "candidates": {c.label: {"cv_rms_px": c.heldout_rms_px, "cv_se_px": c.heldout_se_px,
                                    "n_params": c.n_params, "train_rms_px": c.train_rms_px,
                                    "state": c.state, "time_s": c.time_s, "note": c.note}
                          for c in cal.candidates}}
    if cal.camera is not None:
        h = _shared("common").holdout(ProtocolCamera(cal.camera), ds)
        out["test_rms_px"] = h["test"]["rms_px"]
        out["test_n"] = h["test"]["n_points"]
        out["test_scored"] = int(sum(v["n_points"] for v in h["test_per_view"] if np.isfinite(v["rms_px"])))
        out["test_unscored_views"] = [v["view"] for v in h["test_per_view"] if not np.isfinite(v["rms_px"])]
    return out


def _shared(name: str):
    """A module of the shared real-data bench (its common.py would clash with ours by name)."""
    import importlib.util

    key = f"realdata_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, SHARED_BENCH / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod
        spec.loader.exec_module(mod)
    return sys.modules[key]


def opencv_result(ds, method: str) -> dict:
    """``opencv_methods.run(ds, method)`` of the shared bench."""
    # opencv_methods imports the shared ``common`` and ``datasets`` by plain name
    saved = sys.modules.pop("common", None)
    sys.modules["common"] = _shared("common")
    try:
        import opencv_methods
    finally:
        if saved is not None:
            sys.modules["common"] = saved
    return opencv_methods.run(ds, method)


def run_opencv(ds) -> dict:
    res = {}
    for m in OPENCV:
        r = opencv_result(ds, m)
        te = (r.get("test") or {}).get("rms_px")
        res[m] = {"status": r["status"], "test_rms_px": te, "time_s": r.get("time_s")}
    return res


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", default=",".join(SETS))
    ap.add_argument("--no-opencv", action="store_true")
    ap.add_argument("--model", default="auto", help="raycam's model (default auto; 'spline' for the spline table)")
    ap.add_argument("--json")
    a = ap.parse_args()
    if not SHARED_BENCH.is_dir():
        print(f"no shared real-data bench at {SHARED_BENCH}: nothing to do")
        return 0
    single_thread()
    sys.path.append(str(SHARED_BENCH))
    datasets = _shared("datasets")
    sys.modules.setdefault("datasets", datasets)

    rows, results = [], {}
    for name in a.sets.split(","):
        ds = datasets.load(name)
        r = {"raycam": run_raycam(ds, a.model)}
        if not a.no_opencv:
            r["opencv"] = run_opencv(ds)
        results[name] = r
        rc = r["raycam"]
        cv = r.get("opencv", {})
        cvs = [cv[m]["test_rms_px"] if cv.get(m, {}).get("status") == "ok" else None for m in OPENCV]
        mr = MRCAL[name]
        peers = [x for x in cvs + list(mr) if x is not None and np.isfinite(x)]
        best = min(peers) if peers else float("nan")
        fmt = lambda x: "failed" if x is None else f"{x:.4f}"  # noqa: E731
        rows.append(f"| {name} | {fmt(rc.get('test_rms_px'))} ({rc['model']}) | {rc['posed']} | "
                    f"{rc.get('test_scored', 0)} / {rc.get('test_n', 0)} | "
                    + " | ".join(fmt(x) for x in cvs) + f" | {fmt(mr[0])} | {fmt(mr[1])} | {best:.4f} | "
                    f"{rc.get('test_rms_px', np.inf) / best:.3f} | {rc['time_s']:.1f} |")
        print(rows[-1], flush=True)
    print("| data set | raycam auto (chosen) | train views posed | held-out corners scored / all | "
          + " | ".join(OPENCV) + " | mrcal opencv8 (README) | mrcal splined (README) | best peer | raycam / best | "
          "raycam time s |")
    print("|---" * 13 + "|")
    print("\n".join(rows))
    if a.json:
        Path(a.json).write_text(json.dumps({"meta": run_metadata(), "results": results}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())
