"""INTRINSICS_UNCERTAIN for non-central winners: the predicted whole-target held-out ratio of the
non-central and axial corner route (raycam.calib.determinacy) on simulated whole boards and
patches, the first-order prediction against a seeded Monte Carlo, and the real BabelCalib sets.

    PYTHONPATH=src python benchmarks/bench_determinacy_noncentral.py [--seeds 3] [--samples 12]
        [--kinds spline-axial,spline-noncentral] [--real babel_ov_plane,babel_ov_cube] [--no-sim] [--json PATH]

Simulated (tests/calib/_determinacy_sim.py): the axial / non-central spline (4 knots) fitted to
the non-central fisheye of the route's tests (160 x 120, 100 deg, pupil 1 cm), an 8 x 6 board of
3 cm squares at 0.25 m, 0.2 px noise. ``whole``: 12 views of the whole board; ``patch``: 80
views each cut to 6-12 contiguous corners (as the central test). Per seed:

- route: ``calibrate_corners_noncentral`` (default options; the central start's candidates
  Kannala-Brandt and the spline, 2 folds): its own prediction (the call inside the route,
  captured), whether it warned, the time of that call;
- Monte Carlo (``--samples`` re-noised copies of noise-free views, each adjusted from the truth
  with the route's prior): the measured mean squared error of the whole board at the true
  training poses (noise-free, posed with the fit fixed) against the predicted excess^2, as
  sqrt(measured / predicted) (1: the first order exact).

Real (``RAYCAM_REAL_DATA``): ``raycam.calibrate_corners(model="auto")`` on the training views
(as benchmarks/bench_realdata.py); every prediction the route makes is captured (central and
non-central), with its time. Times are wall times on a machine shared by four engineers.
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
sys.path.insert(0, str(HERE.parent / "tests" / "calib"))
from common import run_metadata, single_thread  # noqa: E402

single_thread()

import _determinacy_sim as dsim  # noqa: E402

import raycam.calib.corners as corners_mod  # noqa: E402
import raycam.calib.corners_noncentral as nc_mod  # noqa: E402
from raycam.calib.corners import CornerOptions  # noqa: E402
from raycam.calib.corners_noncentral import NoncentralOptions, calibrate_corners_noncentral  # noqa: E402
from raycam.capture.observations import CornerSet  # noqa: E402

CENTRAL = CornerOptions(candidates=("kannala-brandt", "spline"), folds=2)
VIEWS = {"whole": 12, "patch": 80}
CAPTURED: list[dict] = []


def _capture(module, where: str) -> None:
    """Record every ``predicted_heldout`` call of ``module``: its ratio and time."""
    inner = module.predicted_heldout

    def wrapped(*args, **kwargs):
        t0 = time.perf_counter()
        p = inner(*args, **kwargs)
        ms = 1e3 * (time.perf_counter() - t0)
        CAPTURED.append({"where": where, "camera": type(args[0]).__name__, "ms": ms,
                         **({} if p is None else {"ratio": p.ratio, "sigma_px": p.sigma_px, "excess_px": p.excess_px,
                                                  "heldout_px": p.heldout_px, "n_points": p.n_points})})
        return p

    module.predicted_heldout = wrapped


def run_sim(kind: str, case: str, seed: int, samples: int) -> dict:
    P, X, cs, _ = dsim.views(kind, VIEWS[case], case, np.random.default_rng(seed))
    CAPTURED.clear()
    t0 = time.perf_counter()
    cal = calibrate_corners_noncentral(CornerSet.from_arrays(P, X, cs.image_size), model=kind,
                                       options=NoncentralOptions(central=CENTRAL))
    row = {"kind": kind, "case": case, "views": VIEWS[case], "seed": seed, "status": cal.status,
           "time_s": time.perf_counter() - t0, "warns": "INTRINSICS_UNCERTAIN" in cal.warnings}
    own = [c for c in CAPTURED if c["where"] == "noncentral"]
    if own:
        row.update(own[-1])
    pred, meas, _ = dsim.monte_carlo(kind, case, VIEWS[case], samples, seed)
    row.update(mc_predicted_excess_px=float(np.sqrt(pred)), mc_measured_px=float(np.sqrt(meas)),
               mc_measured_over_predicted=float(np.sqrt(meas / pred)))
    return row


def run_real(name: str) -> list[dict]:
    import raycam
    from bench_realdata import _shared, raycam_views

    datasets = _shared("datasets")
    sys.modules.setdefault("datasets", datasets)
    ds = datasets.load(name)
    CAPTURED.clear()
    t0 = time.perf_counter()
    cal = raycam.calibrate_corners(raycam_views(ds, ds.train), tuple(ds.image_size), model="auto")
    rows = [{"set": name, "model": cal.model, "status": cal.status, "warnings": list(cal.warnings),
             "time_s": time.perf_counter() - t0, **c} for c in CAPTURED]
    return rows or [{"set": name, "model": cal.model, "status": cal.status, "warnings": list(cal.warnings)}]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--samples", type=int, default=12)
    ap.add_argument("--kinds", default="spline-axial,spline-noncentral")
    ap.add_argument("--real", default="babel_ov_plane,babel_ov_cube")
    ap.add_argument("--no-sim", action="store_true")
    ap.add_argument("--json")
    a = ap.parse_args()
    _capture(corners_mod, "central")
    _capture(nc_mod, "noncentral")
    out = {"meta": run_metadata(), "sim": [], "real": []}
    if not a.no_sim:
        for kind in a.kinds.split(","):
            for case in ("whole", "patch"):
                for seed in range(a.seeds):
                    r = run_sim(kind, case, seed, a.samples)
                    out["sim"].append(r)
                    print(json.dumps(r), flush=True)
    for name in [s for s in a.real.split(",") if s]:
        for r in run_real(name):
            out["real"].append(r)
            print(json.dumps(r), flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
