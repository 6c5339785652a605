"""Ray-point bundle adjustment: raycam (LM + per-ray Schur complement, C++) against SciPy's
``least_squares`` (trf, lsmr, sparse analytic Jacobian) on the issue's problem, and raycam's
scaling to 1,000,000 rays.

Problem (issue 4, section 4): 10,000 non-central rays (4-DOF lines) and 20 poses of a
0.4 x 0.3 planar target (the first fixed: 40,114 parameters), each ray seen by 3-11 targets
(about 5.6 on average), target-point noise 0.1 mm, start 2 deg / 2 cm per target and
0.3 deg / 3 mm per ray off the truth. Units: metres.

    PYTHONPATH=src python benchmarks/bench_bundle.py [--repeats 3] [--scaling 1e4,1e5,1e6] [--json out.json]
    PYTHONPATH=src python benchmarks/bench_bundle.py --ceres 1e4,1e5   # only raycam against Ceres
    PYTHONPATH=src python benchmarks/bench_bundle.py --peers 1e4,1e5 --stages 1e6   # Ceres C++ and SciPy

Ceres (``--ceres``, pyceres from the bench extra; skipped when it is not installed): the same
problem, start, residual and cost in Ceres' Levenberg-Marquardt with DENSE_SCHUR
(benchmarks/ceres_ray_point.py), one thread each, in one process.

``--peers``: raycam against Ceres' C++ API (ceres_ray_point.cc, built on first use against the
system's libceres-dev and loaded with ctypes into this process; skipped without it), pyceres
with its Python cost (up to ``--pyceres-max`` rays) and SciPy's trf/lsmr with the sparse
analytic Jacobian and with ``jac_sparsity`` finite differences (up to ``--scipy-max`` rays):
same start, final cost, CPU time, iterations and CPU per iteration, ratios to raycam's CPU.
``--stages``: raycam's CPU per stage (RayPointResult.stage_cpu_s) and memory at these sizes,
with one SciPy Jacobian and cost evaluation there (its time and memory; a whole SciPy solve
at 1e6 rays does not fit the session).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import peak_rss_mb, rss_mb, run_metadata, single_thread, time_call, write_json  # noqa: E402

single_thread()

import scipy.sparse as sp  # noqa: E402
from scipy.optimize import least_squares  # noqa: E402

from raycam.calib.bundle import RayPointOptions, refine_ray_point  # noqa: E402
from raycam.sim.ray_point import planar_target_problem  # noqa: E402
from raycam.geometry import hat, so3_exp  # noqa: E402

TOL = 1e-12


def tangent_basis(D):
    """Any orthonormal basis of D^perp, (K,3) -> (K,3,2)."""
    a = np.where(np.abs(D[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
    b1 = np.cross(D, a)
    b1 /= np.linalg.norm(b1, axis=1, keepdims=True)
    return np.stack([b1, np.cross(D, b1)], 2)


def left_jacobian(w):
    """SO(3) left Jacobian: d(exp(w) x)/dw = -[exp(w) x]x J_l(w), (K,3) -> (K,3,3)."""
    th2 = np.sum(w * w, axis=1)
    th = np.sqrt(th2)
    small = th2 < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (safe - np.sin(safe)) / safe**3)
    K = hat(w)
    return np.eye(3) + a[:, None, None] * K + b[:, None, None] * K @ K


class ScipyProblem:
    """The same cost for scipy: x = [per ray (dd, dc) in a chart at the start | rotvec, t of poses 1..].

    Ray i is the line {C_i + lambda D_i}, D_i = (D0_i + B0_i dd) / |.|, C_i = C0_i + B0_i dc;
    pose j: R_j = exp(w_j) R0_j, t_j. Residuals: e_ij = (I - D D^T)(R_j P + t_j - C_i), (3M,).
    """

    def __init__(self, rays, poses, ri, pj, P):
        self.D0, self.C0 = rays.directions, rays.origins
        self.B0 = tangent_basis(self.D0)
        self.R0, self.t0 = poses.R, poses.t
        self.ri, self.pj, self.P = ri, pj, P
        self.nr, self.n = self.D0.shape[0], self.R0.shape[0]
        w0 = np.zeros((self.n - 1, 3))
        self.x0 = np.concatenate([np.zeros(4 * self.nr), np.hstack([w0, self.t0[1:]]).ravel()])
        # CSR structure: per observation 3 rows, each [4 ray columns | 6 pose columns if j > 0]
        m = ri.size
        free = pj > 0
        self.indptr = np.concatenate([[0], np.cumsum(np.repeat(4 + 6 * free, 3))])
        ray_cols = 4 * ri[:, None] + np.arange(4)
        pose_cols = 4 * self.nr + 6 * (pj[:, None] - 1) + np.arange(6)
        full = np.concatenate([ray_cols, pose_cols], 1)  # (m, 10)
        mask = np.concatenate([np.ones((m, 4), bool), np.repeat(free[:, None], 6, 1)], 1)
        self.indices = np.repeat(full[:, None, :], 3, 1)[np.repeat(mask[:, None, :], 3, 1)]
        self.mask3 = np.repeat(mask[:, None, :], 3, 1)
        self.shape = (3 * m, self.x0.size)

    def unpack(self, x):
        xr = x[: 4 * self.nr].reshape(self.nr, 4)
        xp = x[4 * self.nr:].reshape(self.n - 1, 6)
        Du = self.D0 + np.einsum("kij,kj->ki", self.B0, xr[:, :2])
        nD = np.linalg.norm(Du, axis=1)
        D = Du / nD[:, None]
        C = self.C0 + np.einsum("kij,kj->ki", self.B0, xr[:, 2:])
        w = np.vstack([np.zeros((1, 3)), xp[:, :3]])
        R = so3_exp(w) @ self.R0
        t = np.vstack([self.t0[:1], xp[:, 3:]])
        return D, nD, C, w, R, t

    def fun(self, x):
        D, _, C, _, R, t = self.unpack(x)
        v = np.einsum("mij,mj->mi", R[self.pj], self.P) + t[self.pj] - C[self.ri]
        d = D[self.ri]
        return (v - np.einsum("mi,mi->m", d, v)[:, None] * d).ravel()

    def jac(self, x):
        D, nD, C, w, R, t = self.unpack(x)
        ri, pj = self.ri, self.pj
        RP = np.einsum("mij,mj->mi", R[pj], self.P)
        v = RP + t[pj] - C[ri]
        d = D[ri]
        s = np.einsum("mi,mi->m", d, v)
        Pi = np.eye(3) - d[:, :, None] * d[:, None, :]
        B0 = self.B0[ri]
        de_dD = -(s[:, None, None] * np.eye(3) + d[:, :, None] * v[:, None, :])
        J_dd = de_dD @ (Pi @ B0) / nD[ri, None, None]
        J_dc = -Pi @ B0
        J_w = -Pi @ hat(RP) @ left_jacobian(w)[pj]
        J = np.concatenate([J_dd, J_dc, J_w, Pi], 2)  # (m, 3, 10)
        return sp.csr_matrix((J[self.mask3], self.indices, self.indptr), shape=self.shape)

    def sparsity(self):
        """The Jacobian's structure (for ``jac_sparsity``: finite differences by column groups)."""
        return sp.csr_matrix((np.ones(self.indices.size, np.int8), self.indices, self.indptr), shape=self.shape)


#: SciPy set-ups: x_scale="jac" is needed (without it trf/lsmr had not converged after 60
#: evaluations); "tight" also tightens lsmr's inner tolerances, which it needs to reach the optimum.
SCIPY = {
    "scipy trf/lsmr, x_scale=jac, tol 1e-10, lsmr atol/btol 1e-10": dict(
        x_scale="jac", ftol=1e-10, xtol=1e-10, gtol=1e-10, tr_options=dict(atol=1e-10, btol=1e-10)),
    "scipy trf/lsmr, x_scale=jac, tol 1e-12, lsmr atol/btol 1e-12": dict(
        x_scale="jac", ftol=TOL, xtol=TOL, gtol=TOL, tr_options=dict(atol=TOL, btol=TOL)),
    "scipy trf/lsmr, x_scale=jac, default tol 1e-8": dict(x_scale="jac"),
}


def run_scipy(pb, kw):
    sc = ScipyProblem(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points)
    return least_squares(sc.fun, sc.x0, jac=sc.jac, method="trf", tr_solver="lsmr", max_nfev=100, **kw)


def run_raycam(pb, threads: int = 1):
    return refine_ray_point(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                            options=RayPointOptions(threads=threads))  # defaults: function_tolerance 1e-12


def pose_errors(pb, poses):
    ang, dt = pb.poses_true.distance_to(poses)
    return float(np.rad2deg(np.max(ang))), float(np.max(dt))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--scaling", default="1e4,3e4,1e5,3e5,1e6")
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--json")
    ap.add_argument("--threads", type=int, default=1,
                    help="scaling: also run with this many threads and check the result is identical")
    ap.add_argument("--selection", action="store_true", help="only the central/non-central model selection report")
    ap.add_argument("--incremental", action="store_true", help="only the incremental calibration and drift report")
    ap.add_argument("--chain-noise", type=float, default=3e-5, help="object-point noise of the drift chain (m)")
    ap.add_argument("--ceres", default=None, help="only raycam against Ceres (pyceres) at these ray counts, e.g. 1e4,1e5")
    ap.add_argument("--peers", default=None, help="raycam against Ceres C++, pyceres and SciPy at these ray counts")
    ap.add_argument("--stages", default=None, help="raycam's CPU per stage and memory at these ray counts, e.g. 1e6")
    ap.add_argument("--pyceres-max", type=float, default=1e4, help="--peers: pyceres (Python cost) up to this many rays")
    ap.add_argument("--scipy-max", type=float, default=1e5, help="--peers: SciPy up to this many rays")
    ap.add_argument("--ceres-max", type=float, default=1e6, help="--peers: Ceres C++ up to this many rays")
    args = ap.parse_args()
    if args.peers or args.stages:
        peers_report(_sizes(args.peers), _sizes(args.stages), args)
        return
    if args.ceres:
        ceres_report([int(float(x)) for x in args.ceres.split(",") if x], args.seed, args.json)
        return
    if args.selection:
        selection_report(args.seed)
        return
    if args.incremental:
        incremental_report(args.seed, args.chain_noise)
        return
    meta = run_metadata()
    rng = np.random.default_rng(args.seed)
    pb = planar_target_problem(rng, 10_000)
    m = pb.ray_index.size
    n_params = 4 * 10_000 + 6 * 19
    views = np.bincount(pb.ray_index)
    print(f"problem: 10000 rays, 20 poses, {m} observations ({views.min()}-{views.max()} per ray, "
          f"mean {views.mean():.2f}), {n_params} parameters")

    res_rc = run_raycam(pb)
    t_rc = time_call(lambda: run_raycam(pb), repeats=args.repeats, warmup=0)
    rows = [("raycam LM + Schur (C++), defaults", t_rc["median_s"], t_rc["iqr_s"], res_rc.iterations,
             res_rc.final_cost, *pose_errors(pb, res_rc.poses), res_rc.status)]
    record = {"raycam": {**t_rc, "cost": res_rc.final_cost}}
    for name, kw in SCIPY.items():
        out = []
        t_sc = time_call(lambda: out.append(run_scipy(pb, kw)), repeats=max(1, args.repeats // 3), warmup=0)
        res_sc = out[-1]
        # scipy's cost is 1/2 sum |e|^2, the same definition as raycam's
        rows.append((name, t_sc["median_s"], t_sc["iqr_s"], res_sc.nfev, float(res_sc.cost),
                     *pose_errors(pb, _scipy_poses(pb, res_sc.x)), f"status {res_sc.status}"))
        record[name] = {**t_sc, "cost": float(res_sc.cost)}
    print("\n| solver | time (s) | IQR (s) | iterations (nfev) | final cost | rel. cost diff vs raycam "
          "| speed-up of raycam | max pose err (deg) | max pose err (m) | status |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        rel = abs(r[4] - res_rc.final_cost) / r[4]
        print(f"| {r[0]} | {r[1]:.3f} | {r[2]:.3f} | {r[3]} | {r[4]:.12e} | {rel:.1e} | {r[1] / t_rc['median_s']:.1f}x "
              f"| {r[5]:.2e} | {r[6]:.2e} | {r[7]} |")
    print(f"\ninitial cost {res_rc.initial_cost:.6e}; raycam RMS ray-point distance {res_rc.rms:.3e} m")

    scaling = []
    print("\n| rays | observations | time (s) | iterations | time / iteration / 1e5 obs (s) | RMS (m) | status "
          "| threads: time (s), speed-up, identical |")
    print("|---|---|---|---|---|---|---|---|")
    for n in [int(float(s)) for s in args.scaling.split(",") if s]:
        pbn = planar_target_problem(np.random.default_rng(args.seed + n), n)
        t0 = time.perf_counter()
        r = run_raycam(pbn)
        dt = time.perf_counter() - t0
        mo = pbn.ray_index.size
        row = {"rays": n, "observations": mo, "time_s": dt, "iterations": r.iterations, "status": r.status}
        par = "-"
        if args.threads > 1:
            t0 = time.perf_counter()
            rt = run_raycam(pbn, args.threads)
            dtt = time.perf_counter() - t0
            same = (np.array_equal(rt.rays.directions, r.rays.directions) and np.array_equal(rt.poses.R, r.poses.R)
                    and np.array_equal(rt.rays.origins, r.rays.origins) and rt.final_cost == r.final_cost)
            row.update(threads=args.threads, threads_time_s=dtt, identical=bool(same))
            par = f"{args.threads}: {dtt:.2f}, {dt / dtt:.2f}x, {same}"
        scaling.append(row)
        print(f"| {n} | {mo} | {dt:.2f} | {r.iterations} | {dt / r.iterations / mo * 1e5:.4f} | {r.rms:.3e} | {r.status} "
              f"| {par} |")
        del pbn, r
    print(f"\nmachine: {meta['cpu']}, {meta['cores']} cores, one thread; commit {meta['commit']}")
    write_json(args.json, {"meta": meta, "runs": record, "scaling": scaling})


def ceres_report(sizes: list[int], seed: int, json_path: str | None) -> None:
    """raycam's adjustment against Ceres on the same problems (one thread each, one process):
    time, iterations, final cost, and the time Ceres takes to first reach raycam's final cost."""
    from ceres_ray_point import pyceres, solve_ceres

    meta = run_metadata()
    if pyceres is None:
        print("pyceres is not installed (pip install pyceres, or the bench extra): Ceres skipped")
        return
    rows = []
    print("| rays | observations | raycam wall (s) | raycam CPU (s) | raycam it. | Ceres wall (s) | Ceres CPU (s) | "
          "Ceres: Python cost evaluations (s) | Ceres: own time (s) | Ceres: own CPU, est. (s) | Ceres it. | Ceres "
          "to raycam's cost (s, it.) | final cost raycam / Ceres | max pose diff (rad, m) |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for n in sizes:
        pb = planar_target_problem(np.random.default_rng(seed + n), n)
        args = (pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points)
        t0, c0 = time.perf_counter(), time.process_time()
        r = run_raycam(pb)
        t_rc, c_rc = time.perf_counter() - t0, time.process_time() - c0
        c = solve_ceres(*args)
        evals = c["residual_eval_s"] + c["jacobian_eval_s"]
        own_cpu = c["cpu_s"] * (c["total_s"] - evals) / c["total_s"]  # CPU in proportion to Ceres' own wall share
        target = r.final_cost * (1 + 1e-9)
        reach = next(((k, tt) for k, (tt, cost) in enumerate(c["trace"]) if cost <= target), None)
        dR = float(np.max(np.abs(c["R"] - r.poses.R)))
        dt = float(np.max(np.abs(c["t"] - r.poses.t)))
        row = dict(rays=n, observations=int(pb.ray_index.size), raycam_wall_s=t_rc, raycam_cpu_s=c_rc,
                   raycam_iterations=r.iterations, raycam_cost=r.final_cost, raycam_initial_cost=r.initial_cost,
                   **{f"ceres_{k}": v for k, v in c.items() if k not in ("R", "t", "trace")},
                   ceres_trace=c["trace"], ceres_reach=reach, ceres_own_cpu_estimate_s=own_cpu, pose_diff_rad=dR,
                   pose_diff_m=dt)
        rows.append(row)
        reach_s = f"{reach[1]:.2f}, {reach[0]}" if reach else "not reached"
        print(f"| {n} | {pb.ray_index.size} | {t_rc:.2f} | {c_rc:.2f} | {r.iterations} | {c['wall_s']:.2f} | "
              f"{c['cpu_s']:.2f} | {evals:.2f} | {c['total_s'] - evals:.2f} | {own_cpu:.2f} | {c['iterations']} | {reach_s} | "
              f"{r.final_cost:.12e} / {c['final_cost']:.12e} | {dR:.1e}, {dt:.1e} |", flush=True)
        del pb, r, c
    print(f"\nmachine: {meta['cpu']}, {meta['cores']} cores, one thread each; commit {meta['commit']}; "
          f"Ceres' own time = its total minus its residual and Jacobian evaluations (Python callbacks); its own CPU is "
          f"estimated as the solve's CPU times that share")
    write_json(json_path, {"meta": meta, "ceres": rows})


def _sizes(text: str | None) -> list[int]:
    return [int(float(x)) for x in (text or "").split(",") if x]


def _scipy_setups(sc: ScipyProblem) -> dict:
    """The SciPy set-ups of --peers: trf/lsmr, x_scale="jac", tolerances 1e-10 (the set-up that
    reaches the optimum at 1e4 rays), with the analytic sparse Jacobian and with finite
    differences over ``jac_sparsity``."""
    kw = SCIPY["scipy trf/lsmr, x_scale=jac, tol 1e-10, lsmr atol/btol 1e-10"]
    return {"scipy trf/lsmr, analytic sparse J": dict(jac=sc.jac, **kw),
            "scipy trf/lsmr, 2-point J over jac_sparsity": dict(jac="2-point", jac_sparsity=sc.sparsity(), **kw)}


def _measure(fn):
    """(result, wall s, CPU s, peak RSS MB after) of fn()."""
    t0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t0, time.process_time() - c0, peak_rss_mb()


def peers_report(sizes: list[int], stage_sizes: list[int], args) -> None:
    """--peers and --stages (see the module docstring): one process, one thread each."""
    from ceres_ray_point import ceres_cpp_library, pyceres, solve_ceres, solve_ceres_cpp

    meta = run_metadata()
    meta["load_average"] = list(__import__("os").getloadavg())
    have_cpp = ceres_cpp_library() is not None
    if not have_cpp:
        print("Ceres' C++ headers (libceres-dev) or a compiler are missing: Ceres C++ skipped")
    rows = []
    hdr = ("| rays | observations | solver | wall (s) | CPU (s) | iterations | CPU / iteration (s) | CPU / raycam's "
           "| final cost | rel. diff to raycam's | max pose diff (rad, m) | peak RSS after (MB) |")
    if sizes:
        print(hdr + "\n|" + "---|" * 12, flush=True)
    for n in sizes:
        pb = planar_target_problem(np.random.default_rng(args.seed + n), n)
        pargs = (pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points)
        m = int(pb.ray_index.size)
        r, w, c, rss = _measure(lambda: run_raycam(pb))
        ref = dict(cost=r.final_cost, R=r.poses.R, t=r.poses.t, cpu=c)

        def emit(name, wall, cpu, its, cost, R, t, rss, extra=None):
            dR, dt = float(np.max(np.abs(R - ref["R"]))), float(np.max(np.abs(t - ref["t"])))
            rel = abs(cost - ref["cost"]) / ref["cost"]
            row = dict(rays=n, observations=m, solver=name, wall_s=wall, cpu_s=cpu, iterations=its,
                       cpu_per_iteration_s=cpu / max(its, 1), cpu_ratio=cpu / ref["cpu"], final_cost=cost,
                       rel_cost_diff=rel, pose_diff_rad=dR, pose_diff_m=dt, peak_rss_mb=rss, **(extra or {}))
            rows.append(row)
            print(f"| {n} | {m} | {name} | {wall:.2f} | {cpu:.2f} | {its} | {cpu / max(its, 1):.3f} | "
                  f"{cpu / ref['cpu']:.1f}x | {cost:.12e} | {rel:.1e} | {dR:.1e}, {dt:.1e} | {rss:.0f} |", flush=True)

        emit("raycam LM + Schur (C++)", w, c, r.iterations, r.final_cost, r.poses.R, r.poses.t, rss,
             dict(stage_cpu_s=getattr(r, "stage_cpu_s", {}), initial_cost=r.initial_cost))  # (a parent has none)
        if have_cpp and n <= args.ceres_max:
            o, w, c, rss = _measure(lambda: solve_ceres_cpp(*pargs))
            emit("Ceres 2.1 C++ (analytic cost), LM + DENSE_SCHUR", w, c, o["iterations"], o["final_cost"], o["R"],
                 o["t"], rss, {k: o[k] for k in ("setup_s", "total_s", "residual_eval_s", "jacobian_eval_s",
                                                 "linear_solver_s", "initial_cost", "termination", "trace")})
        if pyceres is not None and n <= args.pyceres_max:
            o, w, c, rss = _measure(lambda: solve_ceres(*pargs))
            emit(f"pyceres {getattr(pyceres, '__version__', '')} (Python cost), LM + DENSE_SCHUR", w, c,
                 o["iterations"], o["final_cost"], o["R"], o["t"], rss,
                 {k: o[k] for k in ("setup_s", "total_s", "residual_eval_s", "jacobian_eval_s", "linear_solver_s")})
        if n <= args.scipy_max:
            sc = ScipyProblem(*pargs)
            for name, kw in _scipy_setups(sc).items():
                o, w, c, rss = _measure(lambda: least_squares(sc.fun, sc.x0, method="trf", tr_solver="lsmr",
                                                              max_nfev=100, **kw))
                P = _scipy_poses(pb, o.x)
                emit(name, w, c, int(o.njev), float(o.cost), P.R, P.t, rss, dict(nfev=int(o.nfev), status=int(o.status)))
            del sc
        del pb, r

    stage_rows = []
    for n in stage_sizes:
        pb = planar_target_problem(np.random.default_rng(args.seed + n), n)
        pargs = (pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points)
        base, peak0 = rss_mb(), peak_rss_mb()
        r, w, c, rss = _measure(lambda: run_raycam(pb))
        row = dict(rays=n, observations=int(pb.ray_index.size), wall_s=w, cpu_s=c, iterations=r.iterations,
                   accepted=r.accepted, status=r.status, final_cost=r.final_cost, rss_before_mb=base,
                   peak_rss_mb=rss, peak_rss_grew=rss > peak0, stage_cpu_s=r.stage_cpu_s)
        del r
        if n <= args.scipy_max * 10:  # one SciPy evaluation at this size: its time and memory
            sc = ScipyProblem(*pargs)
            _, _, c_f, _ = _measure(lambda: sc.fun(sc.x0))
            base_s = rss_mb()
            J, _, c_j, rss_j = _measure(lambda: sc.jac(sc.x0))
            row.update(scipy_fun_cpu_s=c_f, scipy_jac_cpu_s=c_j, scipy_jac_nnz=int(J.nnz),
                       scipy_jac_mb=(J.data.nbytes + J.indices.nbytes + J.indptr.nbytes) / 2**20,
                       scipy_rss_before_jac_mb=base_s, scipy_peak_rss_mb=rss_j)
            del J, sc
        stage_rows.append(row)
        print(f"\nraycam at {n} rays ({row['observations']} observations): wall {w:.2f} s, CPU {c:.2f} s, "
              f"{r_its(row)}; RSS before {base:.0f} MB, peak after {rss:.0f} MB"
              f"{'' if row['peak_rss_grew'] else ' (the peak was set before the call)'}")
        print("| stage | CPU (s) | share |\n|---|---|---|")
        tot = sum(row["stage_cpu_s"].values())
        for k, v in row["stage_cpu_s"].items():
            print(f"| {k} | {v:.3f} | {100 * v / tot:.1f} % |")
        if "scipy_jac_cpu_s" in row:
            print(f"SciPy at {n} rays: one cost evaluation {row['scipy_fun_cpu_s']:.2f} s CPU, one analytic sparse "
                  f"Jacobian {row['scipy_jac_cpu_s']:.2f} s CPU ({row['scipy_jac_nnz']} non-zeros, "
                  f"{row['scipy_jac_mb']:.0f} MB as CSR; process peak RSS {row['scipy_peak_rss_mb']:.0f} MB)", flush=True)
        del pb
    print(f"\nmachine: {meta['cpu']}, {meta['cores']} cores, one thread each; commit {meta['commit']}; "
          f"load average at the start {meta['load_average']}, at the end {list(__import__('os').getloadavg())}")
    write_json(args.json, {"meta": meta, "peers": rows, "stages": stage_rows})


def r_its(row: dict) -> str:
    return f"{row['iterations']} linear solves ({row['accepted']} accepted), {row['status']}"


def selection_report(seed: int) -> None:
    """Seed Tables 3-4 on simulated cameras: both models side by side (fit, prediction, BIC)."""
    from raycam.calib.report import bundle_statistics, format_table3, scene_size
    from raycam.calib.selection import SelectionOptions, format_model_selection, select_camera_model

    cams = [("central", True, 0.0), ("nearly central (1 mm)", False, 0.001), ("non-central (5 cm)", False, 0.05)]
    for name, central, radius in cams:
        pb = planar_target_problem(np.random.default_rng(seed), 2000, n_poses=12, central=central,
                                   origin_radius=radius, noise=1e-4)
        t0 = time.perf_counter()
        sel = select_camera_model(pb.rays_start, pb.poses_start, pb.ray_index, pb.pose_index, pb.object_points,
                                  options=SelectionOptions(n_folds=4))
        dt = time.perf_counter() - t0
        size = scene_size(pb.object_points, pb.pose_index, pb.poses_true)
        print(f"\n### {name}: 2000 rays, 12 images, noise 0.1 mm, scene size {size:.3f} m ({dt:.1f} s)\n")
        rows = [(name, bundle_statistics(sel.central.full, *_sel_obs(pb))),
                (name, bundle_statistics(sel.non_central.full, *_sel_obs(pb)))]
        print("```\n" + format_table3(rows) + "\n\n" + format_model_selection(sel, scene_size=size) + "\n```")


def incremental_report(seed: int, chain_noise: float = 3e-5) -> None:
    """The incremental calibration (raycam.calib.calibrate) from scratch, and its drift on a
    chain with and without the adjustment after each image."""
    from raycam.calib import CalibrationOptions, calibrate
    from raycam.sim.ray_point import target_chain
    from raycam.geometry import Pose

    def pose_errors(cal, truth):
        ang, dtr = truth[cal.posed].distance_to(cal.ref_from_object[cal.posed])
        return f"{np.rad2deg(ang.max()):.2e} / {1e3 * dtr.max():.2e}"

    print("| noise (mm) | model | success | images posed | time (s) | max pose error (deg / mm) | rays | RMS (mm) |")
    print("|---|---|---|---|---|---|---|---|")
    for noise in (0.0, 1e-4):  # default target layout, linear planar initialisation
        for model in ("noncentral", "central"):
            pb = planar_target_problem(np.random.default_rng(4), 3000, n_poses=9, central=model == "central",
                                       noise=noise)
            t0 = time.perf_counter()
            cal = calibrate(pb.correspondences(), model=model)
            dt = time.perf_counter() - t0
            truth = pb.poses_true[cal.reference_image].inverse() @ pb.poses_true
            print(f"| {1e3 * noise:g} | {model} | {cal.success} | {cal.posed.sum()}/9 | {dt:.2f} "
                  f"| {pose_errors(cal, truth)} | {cal.n_calibrated} | {1e3 * cal.statistics.rms:.3g} |")

    rng = np.random.default_rng(seed)
    pb = planar_target_problem(rng, 4000, noise=chain_noise, cam_from_target=target_chain(rng), max_views=6,
                               mean_views=3.6)
    n = len(pb.poses_true)
    corr = pb.correspondences()
    print(f"\nchain: {n} target positions (9 yaw angles 15 deg apart x 2 depths), 4000 non-central rays, "
          f"{pb.ray_index.size} observations, noise {1e3 * chain_noise:g} mm; from scratch "
          f"(calibrate(corr, model='noncentral'))\n")
    print("| adjustment | initial set | images posed | time (s) | pose error of each added image when added (deg) "
          "| final max pose error (deg / mm) |")
    print("|---|---|---|---|---|---|")
    for each, name in ((True, "after every image"), (False, "only at the end")):
        t0 = time.perf_counter()
        cal = calibrate(corr, model="noncentral", options=CalibrationOptions(bundle_each_image=each))
        dt = time.perf_counter() - t0
        if not cal.success:
            print(f"| {name} | - | 0/{n} | {dt:.2f} | failed: {cal.status} | - |")
            continue
        truth = pb.poses_true[cal.reference_image].inverse() @ pb.poses_true
        steps = " ".join(f"{np.rad2deg(truth[h['image']].distance_to(Pose(h['rotation'], h['translation']))[0]):.2f}"
                         for h in cal.history if h["step"] == "added")
        init = cal.history[0].get("images", "?")
        ang, dtr = truth[cal.posed].distance_to(cal.ref_from_object[cal.posed])
        print(f"| {name} | {init} | {cal.posed.sum()}/{n} | {dt:.2f} | {steps} "
              f"| {np.rad2deg(ang.max()):.3f} / {1e3 * dtr.max():.2f} |")


def _sel_obs(pb):
    keep = (np.bincount(pb.ray_index) >= 3)[pb.ray_index]  # the data select_camera_model uses
    return pb.object_points[keep], pb.pose_index[keep]


def _scipy_poses(pb, x):
    from raycam.geometry import Pose

    xp = x[4 * len(pb.rays_start):].reshape(-1, 6)
    R = np.concatenate([pb.poses_start.R[:1], so3_exp(xp[:, :3]) @ pb.poses_start.R[1:]])
    t = np.concatenate([pb.poses_start.t[:1], xp[:, 3:]])
    return Pose(R, t, check=False)


if __name__ == "__main__":
    main()
