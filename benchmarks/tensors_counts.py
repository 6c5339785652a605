"""Measured numbers behind docs/tensors.md: Table 2, tensor dimensions, counts, null spaces,
pose observability, residual separation, accuracy and timing of the matching tensors.

    PYTHONPATH=src python benchmarks/tensors_counts.py            # markdown on stdout
"""

from __future__ import annotations

import collections
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, time_call  # noqa: E402

single_thread()

from raycam.geometry import Pose, closest_points, plucker_from_rays, so3_exp  # noqa: E402
from raycam.tensors import (  # noqa: E402
    axial_line_subspace,
    central_line_subspace,
    estimate_generalized_essential,
    estimate_generalized_essential_axial,
    estimate_tensor,
    estimate_tensor_family,
    estimate_three_view_poses,
    matching_residual,
    matching_tensor,
    matching_tensors,
    restricted_dimension,
    row_count_patterns,
    tensor_subspace,
    useful_row_selections,
    xslit_line_subspace,
)
from raycam.tensors.synthetic import KINDS, XSLIT_OFFSET, perturb_lines, random_views  # noqa: E402

FULL = (0, 1, 2, 3)
BASES = {
    "noncentral": np.eye(6),
    "axial": axial_line_subspace(),
    "xslit": xslit_line_subspace([0, 0, 1, 0, 0, 0], [1, 0, 0, 0, 0, -XSLIT_OFFSET]),
    "central": central_line_subspace(),
}


def signature(sel):
    """Per view: 'all' (4 rows), '-W' (row W dropped) or '-xyz' (a Euclidean row dropped)."""
    return tuple("all" if len(v) == 4 else ("-W" if 3 not in v else "-xyz") for v in sel)


def observable_pose_parameters(sel, rng):
    """Rank of d(T/|T|)/d(poses 2..n), camera 1 = world: the locally determined pose dofs."""
    n = len(sel)
    x0 = rng.normal(size=6 * (n - 1)) * 0.5

    def f(x):
        P = [Pose.identity()] + [Pose(so3_exp(x[6 * k:6 * k + 3]), x[6 * k + 3:6 * k + 6], check=False) for k in range(n - 1)]
        T = matching_tensor(P, sel).ravel()
        return T / np.linalg.norm(T) * np.sign(T[ref])

    ref = int(np.argmax(np.abs(matching_tensor([Pose.identity()] + [Pose(so3_exp(x0[6 * k:6 * k + 3]), x0[6 * k + 3:6 * k + 6], check=False) for k in range(n - 1)], sel))))
    h = 1e-6
    J = np.stack([(f(x0 + h * e) - f(x0 - h * e)) / (2 * h) for e in np.eye(x0.size)], 1)
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > 1e-6 * s[0])), x0.size


def main() -> None:
    rng = np.random.default_rng(12345)
    print("## Table 2 (submatrices of M)\n")
    print("| n | square patterns (non-central) | useful (>= 3 rows each) | useful row selections | central useful | central selections |")
    print("|---|---|---|---|---|---|")
    for n in range(2, 7):
        pn = row_count_patterns(n, central=False)
        un = row_count_patterns(n, central=False, min_rows=3)
        uc = row_count_patterns(n, central=True, min_rows=2)
        print(f"| {n} | {len(pn)} | {sorted(set('-'.join(map(str, sorted(c, reverse=True))) for c in un)) or '-'} | "
              f"{len(useful_row_selections(n))} | {sorted(set('-'.join(map(str, sorted(c, reverse=True))) for c in uc)) or '-'} | "
              f"{len(useful_row_selections(n, central=True))} |")

    print("\n## Tensor family dimension dim V, correspondences, observable pose parameters, restricted counts\n")
    print("Per class of row selection (views: all rows / row W dropped / a row X, Y or Z dropped).")
    print("`null(kind)` = null-space dimension of the generic structured estimator on rays of that kind "
          "(canonical frames), `rho(kind)` = dim V restricted to that kind's line subspace.\n")
    print("| n | views | selections | dim V | correspondences | pose dofs seen / total | rho axial | rho x-slit | rho central | null axial | null x-slit | null central |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in (2, 3, 4):
        groups = collections.defaultdict(list)
        for sel in useful_row_selections(n):
            groups[tuple(sorted(signature(sel)))].append(sel)
        for sig, sels in sorted(groups.items()):
            dims = sorted({tensor_subspace(s).shape[1] for s in sels})
            sample = sels[:: max(1, len(sels) // 4)]
            obs = sorted({observable_pose_parameters(s, rng) for s in sample[:2]})
            rho = {k: sorted({restricted_dimension(s, [BASES[k]] * n)[1] for s in sample}) for k in ("axial", "xslit", "central")}
            nulls = {}
            for k in ("axial", "xslit", "central"):
                vals = set()
                for s in sample[:2]:
                    r = tensor_subspace(s).shape[1]
                    _, L, _ = random_views(rng, n, r + 20, k)
                    vals.add(estimate_tensor(L, s).null_dim)
                nulls[k] = sorted(vals)
            fmt = lambda v: ",".join(map(str, v))  # noqa: E731
            print(f"| {n} | {' '.join(sig)} | {len(sels)} | {fmt(dims)} | {fmt([d - 1 for d in dims])} | "
                  f"{', '.join(f'{a}/{b}' for a, b in obs)} | {fmt(rho['axial'])} | {fmt(rho['xslit'])} | {fmt(rho['central'])} | "
                  f"{fmt(nulls['axial'])} | {fmt(nulls['xslit'])} | {fmt(nulls['central'])} |")

    print("\n## Joint estimation of tensor families (all tensors from the same tuples)\n")
    print("| n | tensors | family dimension | independent equations per tuple | minimal tuples (measured) | single-tensor minimum |")
    print("|---|---|---|---|---|---|")
    fams = [(3, "view 1 has 4 rows", [s for s in useful_row_selections(3) if len(s[0]) == 4]),
            (3, "all", useful_row_selections(3)), (4, "all", useful_row_selections(4))]
    for n, label, sels in fams:
        N_min, eqs, dim = None, None, None
        for N in range(2, 60):
            _, L, _ = random_views(rng, n, N)
            est = estimate_tensor_family(L, sels)
            dim = est.n_unknowns
            if N == 2:
                eqs = (dim - est.null_dim) // 2
            if est.valid:
                N_min = N
                break
        single = min(tensor_subspace(s).shape[1] for s in sels) - 1
        print(f"| {n} | {len(sels)} ({label}) | {dim} | {eqs} | {N_min} | {single} |")

    print("\n## 17-point null space by camera class (2 views, 60 correspondences, 5 random scenes)\n")
    print("| rays | null_dim of the 18-unknown system | unstructured 36-unknown system |")
    print("|---|---|---|")
    for kind in KINDS:
        a, b = set(), set()
        for _ in range(5):
            _, L, _ = random_views(rng, 2, 60, kind)
            a.add(estimate_generalized_essential(L[0], L[1]).null_dim)
            b.add(estimate_tensor(L, (FULL, FULL), structured=False).null_dim)
        print(f"| {kind} | {sorted(a)} | {sorted(b)} |")

    print("\n## Accuracy with noise (ray noise 1e-4 rad on directions, 1e-4 units on positions; scene ~4 units away)\n")
    print("| method | correspondences | trials | median rot err (rad) | median trans err (units) | 90% rot | 90% trans |")
    print("|---|---|---|---|---|---|---|")
    for name, n, N in (("17-point (2 views)", 2, 100), ("16-point axial (2 axial views)", 2, 100), ("4-3-3 read-off (3 views)", 3, 200),
                       ("4-3-3 read-off, joint 48 tensors (3 views)", 3, 200), ("4-3-3 read-off, joint 48 tensors (3 views)", 3, 30)):
        errs = []
        for _ in range(50):
            poses, L, _ = random_views(rng, n, N, "axial" if "axial" in name else "noncentral")
            if "axial" in name:  # noise keeping the rays on the axis
                on_axis = closest_points(L, np.broadcast_to([0.0, 0, 1, 0, 0, 0], L.shape))[1]
                on_axis[..., 2] += rng.normal(scale=1e-4, size=on_axis.shape[:-1])
                Ln = plucker_from_rays(on_axis, L[..., :3] + rng.normal(scale=1e-4, size=on_axis.shape))
                out = [estimate_generalized_essential_axial(Ln[0], Ln[1]).cam2_from_cam1]
            else:
                Ln = perturb_lines(L, rng, angle_sigma_rad=1e-4, offset_sigma=1e-4)
            if "axial" in name:
                pass
            elif n == 2:
                est = estimate_generalized_essential(Ln[0], Ln[1])
                out = [est.cam2_from_cam1]
            else:
                est = estimate_three_view_poses(Ln, joint="joint" in name)
                out = [est.cam2_from_cam1, est.cam3_from_cam1]
            for k, p in enumerate(out, start=1):
                errs.append((poses[k] @ poses[0].inverse()).distance_to(p))
        e = np.array(errs)
        print(f"| {name} | {N} | 50 | {np.median(e[:, 0]):.2e} | {np.median(e[:, 1]):.2e} | "
              f"{np.quantile(e[:, 0], 0.9):.2e} | {np.quantile(e[:, 1], 0.9):.2e} |")

    print("\n## Residual separation (noise 1e-3 rad / 1e-3 units; false = last view's rays permuted; 2000 tuples)\n")
    print("| n | tensors | median true residual | threshold = max true | false rejected | one tensor only: false rejected |")
    print("|---|---|---|---|---|---|")
    for n in (2, 3, 4):
        poses, L, _ = random_views(rng, n, 2000)
        Ln = perturb_lines(L, rng, angle_sigma_rad=1e-3, offset_sigma=1e-3)
        Lf = Ln.copy()
        Lf[-1] = Ln[-1][rng.permutation(2000)]
        Ts = matching_tensors(poses).tensors
        rt, rf = matching_residual(Ts, Ln), matching_residual(Ts, Lf)
        rt1, rf1 = matching_residual(Ts[:1], Ln), matching_residual(Ts[:1], Lf)
        print(f"| {n} | {len(Ts)} | {np.median(rt):.2e} | {rt.max():.2e} | {np.mean(rf > rt.max()):.4f} | {np.mean(rf1 > rt1.max()):.4f} |")

    print("\n## Timing (single thread; median of 7)\n")
    print("| call | median ms |")
    print("|---|---|")
    for n in (2, 3, 4):
        P = Pose.random(rng, n)
        t = time_call(lambda: matching_tensors(P))
        print(f"| matching_tensors, {n} views ({len(useful_row_selections(n))} tensors) | {1e3 * t['median_s']:.2f} |")
    _, L, _ = random_views(rng, 2, 100)
    print(f"| estimate_generalized_essential, 100 rays | {1e3 * time_call(lambda: estimate_generalized_essential(L[0], L[1]))['median_s']:.2f} |")
    _, L3, _ = random_views(rng, 3, 200)
    print(f"| estimate_three_view_poses, 200 triplets | {1e3 * time_call(lambda: estimate_three_view_poses(L3))['median_s']:.2f} |")
    print(f"| estimate_three_view_poses(joint=True), 200 triplets (family basis cached) | {1e3 * time_call(lambda: estimate_three_view_poses(L3, joint=True))['median_s']:.2f} |")
    _, L4, _ = random_views(rng, 4, 1000)
    Ts = matching_tensors(Pose.random(rng, 4)).tensors
    print(f"| matching_residual, 4 views x 256 tensors x 1000 tuples | {1e3 * time_call(lambda: matching_residual(Ts, L4), repeats=3)['median_s']:.2f} |")
    meta = run_metadata()
    print(f"\nmachine: {meta.get('cpu', meta.get('machine', '?'))}; commit {meta.get('commit', '?')}")


if __name__ == "__main__":
    main()
