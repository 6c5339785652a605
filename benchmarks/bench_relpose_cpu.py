"""CPU time of the 17-point solver and of the robust relative pose (issue 14, section 5).

For checking that a change of the C++ build (e.g. dynamic-size matrices to cut compile time)
leaves the run time alone. CPU time of this process (time.process_time), which other jobs on a
shared machine disturb much less than wall time; run the two builds side by side at the same
time to compare them. Problems: raycam.sim.two_view's 4-camera rig, 1000 matches, 30 % outliers,
1e-3 rad noise, threshold 4e-3 rad. Timed: the linear solver on 17 pairs and on all 1000
inlier-free pairs (raycam._core.gen_relpose_17pt), and estimate_relative_pose with both
samplers (the 17-point sampler runs the minimal 17-pair path of the solver ~5600 times).

Usage: PYTHONPATH=src python benchmarks/bench_relpose_cpu.py [--problems 5] [--repeats 5]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import single_thread, time_call  # noqa: E402

single_thread()

import numpy as np  # noqa: E402

import raycam._core as core  # noqa: E402
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose  # noqa: E402
from raycam.sim.two_view import relpose_problem  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--problems", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--seed", type=int, default=12345)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows: dict[str, list[float]] = {}
    for _ in range(args.problems):
        o1, d1, o2, d2, _gt, _X, inl = relpose_problem(rng, 1000, "rig", noise_rad=1e-3, outlier_ratio=0.3)
        clean = [np.ascontiguousarray(a[inl]) for a in (o1, d1, o2, d2)]
        cases = {
            "gen_relpose_17pt, 17 pairs": lambda: core.gen_relpose_17pt(*[a[:17] for a in clean]),
            "gen_relpose_17pt, all inliers": lambda: core.gen_relpose_17pt(*clean),
        }
        for sampler in ("17pt", "minimal"):
            opt = RelativePoseOptions(max_error_rad=4e-3, success_prob=0.9999, sampler=sampler)
            cases[f"estimate_relative_pose sampler={sampler}"] = (
                lambda opt=opt: estimate_relative_pose(o1, d1, o2, d2, opt))
        for name, fn in cases.items():
            rows.setdefault(name, []).append(time_call(fn, repeats=args.repeats, clock=time.process_time)["median_s"])
    for name, ts in rows.items():
        print(f"{name:40s} median CPU {1e3 * np.median(ts):9.3f} ms  (min over problems {1e3 * min(ts):9.3f} ms)")


if __name__ == "__main__":
    main()
