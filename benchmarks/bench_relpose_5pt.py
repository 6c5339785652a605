"""The central 5-point solver: raycam's ``relpose_5pt`` against PoseLib's on the same samples.

Both are called from Python in one process on the same noise-free 5-pair samples (random
motion, points 3-5 m in front of camera 1), taking turns batch by batch, and the least-disturbed
batch of each counts (the machine is shared: other jobs only ever add time). ``_core`` is
raycam's native call without the public function's validation, so the binding's share shows.
With ``--stages`` it also builds and runs the C++ stage profile (benchmarks/relpose_5pt_stages.cc:
where one call's time goes).

Usage: PYTHONPATH=src python benchmarks/bench_relpose_5pt.py [--samples 5000] [--batches 20] [--repeats 1] [--stages]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from raycam import _core
from raycam.geometry import so3_exp
from raycam.pose.relative import relpose_5pt

HERE = Path(__file__).resolve().parent


def samples(rng, n):
    out = []
    for _ in range(n):
        w = rng.normal(size=3)
        R = so3_exp(0.3 * w)
        t = rng.normal(size=3)
        X = np.column_stack([rng.normal(size=(5, 2)), 4.0 + rng.normal(size=5)])
        y1 = X / np.linalg.norm(X, axis=1, keepdims=True)
        X2 = X @ R.T + t
        out.append((np.ascontiguousarray(y1), np.ascontiguousarray(X2 / np.linalg.norm(X2, axis=1, keepdims=True)), R, t))
    return out


def rot_err(Rs, R):
    return min((np.arccos(np.clip((np.trace(Re @ R.T) - 1) / 2, -1, 1)) for Re in Rs), default=np.inf)


def stages() -> str:

    eigen = next(Path(sys.prefix).glob("lib/python*/site-packages/cmeel.prefix/include/eigen3"))
    exe = Path(tempfile.mkdtemp()) / "relpose_5pt_stages"
    root = HERE.parent
    subprocess.run(["g++", "-O3", "-std=c++17", "-DRAYCAM_5PT_STAGES", f"-I{root / 'cpp/include'}", f"-I{eigen}",
                    str(HERE / "relpose_5pt_stages.cc"),
                    *(str(root / "cpp/src" / f) for f in ("relpose_8pt.cc", "eigen_instances.cc")),
                    "-o", str(exe)], check=True)
    return subprocess.run([str(exe), "20000"], check=True, capture_output=True, text=True).stdout


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=5000)
    ap.add_argument("--batches", type=int, default=20)
    ap.add_argument("--seed", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=1, help="the whole interleaved timing this many times: medians")
    ap.add_argument("--stages", action="store_true", help="also build and run the C++ stage profile")
    args = ap.parse_args()
    import poselib

    data = samples(np.random.default_rng(args.seed), args.samples)
    runners = {
        "raycam relpose_5pt": lambda y1, y2: relpose_5pt(y1, y2),
        "raycam _core.relpose_5pt": lambda y1, y2: _core.relpose_5pt(y1, y2),
        "poselib relpose_5pt": lambda y1, y2: poselib.relpose_5pt(y1, y2),
    }
    size = max(1, args.samples // args.batches)
    runs = []  # per repeat: each runner's least-disturbed batch
    for _ in range(args.repeats):
        best = {k: np.inf for k in runners}
        for b in range(args.batches):
            chunk = data[b * size:(b + 1) * size]
            for name, fn in runners.items():
                t0 = time.perf_counter()
                for y1, y2, _, _ in chunk:
                    fn(y1, y2)
                best[name] = min(best[name], (time.perf_counter() - t0) / len(chunk))
        runs.append(best)
    # accuracy on the same samples: the true rotation among the candidates
    errs = {"raycam": [], "poselib": []}
    counts = {"raycam": 0, "poselib": 0}
    for y1, y2, R, _ in data:
        a = relpose_5pt(y1, y2)
        p = poselib.relpose_5pt(y1, y2)
        errs["raycam"].append(rot_err([q.R for q in a], R))
        errs["poselib"].append(rot_err([q.R for q in p], R))
        counts["raycam"] += len(a)
        counts["poselib"] += len(p)
    print(f"load average {os.getloadavg()[0]:.1f}; {args.samples} samples, least-disturbed of {args.batches} batches"
          + (f", median of {args.repeats} repeats" if args.repeats > 1 else ""))
    peer = "poselib relpose_5pt"
    for name in runners:
        v = float(np.median([r[name] for r in runs]))
        ratio = float(np.median([r[name] / r[peer] for r in runs]))
        each = "" if args.repeats == 1 else "  repeats: " + ", ".join(f"{r[name] / r[peer]:.2f}x" for r in runs)
        print(f"{name:26s} {1e6 * v:8.2f} us per call  ({ratio:.2f}x poselib){each}")
    for name in errs:
        e = np.array(errs[name])
        print(f"{name:8s} poses per sample {counts[name] / len(data):.2f}, true rotation among them: "
              f"median {np.median(e):.1e} rad, p99 {np.quantile(e, 0.99):.1e}, worst {e.max():.1e}")
    if args.stages:
        print(stages())


if __name__ == "__main__":
    main()
