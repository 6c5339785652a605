"""Convergence of the near-minimal generalized relative pose solver from its starts.

``raycam.pose.relative.gen_relpose_minimal`` is a local solver (rotation-only
Levenberg-Marquardt, t eliminated): it reaches the true pose only from a start in its basin.
This script measures, on noise-free random problems (raycam.sim.two_view.relpose_problem, kinds
"generic" and "rig"; k = 6, 7, 8 pairs), how often a run ends at the true pose (rotation and
translation within 1e-8):

1. from a start at the true rotation turned by 1, 5, 20, 45 deg about a random axis;
2. from the identity and from the best of the 24 rotations of the cube group (the starts
   the estimator cycles through), with rotations as in the benchmark (``max_angle`` 0.5 rad)
   or uniform on SO(3);
3. end to end: ``estimate_relative_pose`` (default options, threshold 4e-3 rad) on 500 noisy
   pairs (1e-3 rad) with rotations uniform on SO(3), 30 % and 50 % outliers: failures
   (no pose, or rotation error above 1 deg) and RANSAC samples.

Usage: PYTHONPATH=src python benchmarks/relpose_minimal_convergence.py [--trials 200] [--problems 100]
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np
from scipy.spatial.transform import Rotation

from raycam.geometry import rotation_angle, so3_exp
from raycam.pose.relative import RelativePoseOptions, estimate_relative_pose, gen_relpose_minimal
from raycam.sim.two_view import relpose_problem


def cube_group():
    out = []
    for p in itertools.permutations(range(3)):
        for s in itertools.product([1.0, -1.0], repeat=3):
            M = np.zeros((3, 3))
            M[range(3), p] = s
            if np.linalg.det(M) > 0:
                out.append(M)
    return out


def at_truth(r, R, t):
    return r.success and rotation_angle(r.pose.R @ R.T) < 1e-8 and np.linalg.norm(r.pose.t - t) < 1e-8


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--problems", type=int, default=100)
    args = ap.parse_args()
    rng = np.random.default_rng(8)
    G = cube_group()
    print("1. start = truth turned by the angle; fraction of runs at the true pose")
    for kind in ("generic", "rig"):
        for k in (6, 7, 8):
            row = []
            for deg in (1, 5, 20, 45):
                hit = 0
                for _ in range(args.trials):
                    o1, d1, o2, d2, gt, *_ = relpose_problem(rng, k, kind)
                    ax = rng.normal(size=3)
                    hit += at_truth(gen_relpose_minimal(o1, d1, o2, d2, so3_exp(ax * np.deg2rad(deg) / np.linalg.norm(ax)) @ gt.R), gt.R, gt.t)
                row.append(f"{deg:2d} deg {hit / args.trials:.2f}")
            print(f"  {kind:8s} k={k}: " + "  ".join(row))
    print("2. fraction of problems solved from the identity / from at least one cube rotation")
    for kind in ("generic", "rig"):
        for k in (6, 7, 8):
            for rot in ("bench", "uniform"):
                from_id = from_any = 0
                for _ in range(args.trials):
                    o1, d1, o2, d2, gt, *_ = relpose_problem(rng, k, kind)
                    R, t = gt.R, gt.t
                    if rot == "uniform":
                        Q = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
                        o2, d2, R, t = o2 @ Q.T, d2 @ Q.T, Q @ R, Q @ t
                    hits = [at_truth(gen_relpose_minimal(o1, d1, o2, d2, g), R, t) for g in G]
                    from_id += hits[0]
                    from_any += any(hits)
                print(f"  {kind:8s} k={k} rotation {rot:8s}: identity {from_id / args.trials:.2f}  some cube start {from_any / args.trials:.2f}")
    print("3. estimator, rotations uniform on SO(3), 500 pairs")
    rng = np.random.default_rng(11)
    for kind in ("rig", "generic"):
        for ratio in (0.3, 0.5):
            bad, its = 0, []
            for _ in range(args.problems):
                o1, d1, o2, d2, gt, *_ = relpose_problem(rng, 500, kind, noise_rad=1e-3, outlier_ratio=ratio)
                Q = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
                r = estimate_relative_pose(o1, d1, o2 @ Q.T, d2 @ Q.T, RelativePoseOptions(max_error_rad=4e-3))
                its.append(r.iterations)
                bad += not r.success or np.rad2deg(rotation_angle(r.pose.R @ (Q @ gt.R).T)) > 1.0
            print(f"  {kind:8s} outliers {ratio:.0%}: failures {bad}/{args.problems}, samples median {np.median(its):.0f} max {max(its)}")


if __name__ == "__main__":
    main()
