"""What the trustworthy-success test of estimate_absolute_pose costs (issue 12).

``estimate_absolute_pose`` now also computes the chance-inlier probability (pairwise angles of
up to 400 rays) and a binomial bound (scipy) before it calls a pose a success. This times the
whole call and that added part alone, in the same process, on the rig problems of the tests.

SYNOPSIS
    $ PYTHONPATH=src python benchmarks/bench_pose_success.py
"""

from __future__ import annotations

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "pose"))

from common import run_metadata, single_thread, time_call  # noqa: E402


def main() -> None:
    single_thread()
    from absolute_problems import FOCAL_PX, rig_problem

    from raycam.pose import AbsolutePoseOptions, estimate_absolute_pose
    from raycam.pose.absolute import _chance_inlier_probability, min_significant_inliers

    opts = AbsolutePoseOptions(max_angle_rad=3.0 / FOCAL_PX)
    print(run_metadata())
    print("| N | outliers | full call ms | success test ms | share | min_inliers | n_inliers |")
    print("|---|---|---|---|---|---|---|")
    for n in (100, 1000, 10000):
        for outliers in (0.3, 0.9):
            o, d, X, gt, inl = rig_problem(np.random.default_rng(n), n=n, outlier_ratio=outliers, noise_px=1.0)
            res = estimate_absolute_pose(o, d, X, opts)
            full = time_call(lambda: estimate_absolute_pose(o, d, X, opts), repeats=7)["median_s"]
            test = time_call(lambda: min_significant_inliers(n, _chance_inlier_probability(d, opts.max_angle_rad),
                                                             res.iterations), repeats=7)["median_s"]
            print(f"| {n} | {outliers:.0%} | {1e3 * full:.2f} | {1e3 * test:.2f} | {test / full:.0%} | "
                  f"{res.min_inliers} | {res.n_inliers} |")


if __name__ == "__main__":
    main()
