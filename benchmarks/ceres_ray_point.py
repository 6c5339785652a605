"""The ray-point bundle adjustment of ``bench_bundle.py`` posed to Ceres (pyceres), for the
side-by-side of issue 14 section 3.

Same problem, same start, same residual and cost as raycam's adjustment and the SciPy set-up
(``bench_bundle.ScipyProblem``): ray i is the line {C_i + lambda D_i} with 4 parameters in a
chart at the start, D_i = (D0_i + B0_i dd) / |.|, C_i = C0_i + B0_i dc; pose j has a rotation
vector w_j (R_j = exp(w_j) R0_j, as raycam's left increments) and t_j; pose 0 is held constant.
Residuals e_ij = (I - D_i D_i^T)(R_j P_ij + t_j - C_i), cost 1/2 sum |e|^2 (Ceres' and raycam's
definition). One Ceres residual block per ray (its 3 k residuals over the ray's k observations),
analytic Jacobians, Levenberg-Marquardt with DENSE_SCHUR (the rays eliminated, the 6 (n-1)
pose parameters dense: raycam's algorithm).

Two routes to Ceres:

- ``solve_ceres``: pyceres with a Python cost function (pyceres has no C++ ray-point cost):
  Ceres' summary separates the time spent in the Python residual and Jacobian evaluations from
  its own (linear solver, Schur elimination, bookkeeping), and both are reported. About 2 ms per
  ray and evaluation: impractical beyond 1e4 rays.
- ``solve_ceres_cpp``: the same problem in Ceres' C++ API (ceres_ray_point.cc: one residual
  block of 3 residuals per observation, analytic Jacobians), compiled on first use against the
  system Ceres (Debian's ``libceres-dev``) into a shared library that ctypes loads into this
  process. pyceres cannot carry it: it has no evaluation callback to batch the Python
  evaluations, and the Schur solvers need one eliminated block per residual block, so the rays
  cannot be grouped into one Python call.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from bench_bundle import left_jacobian, tangent_basis

try:  # the bench extra; the benchmark skips Ceres when it is absent
    import pyceres
except ImportError:  # pragma: no cover - depends on the environment
    pyceres = None


def _exp_and_left_jacobian(W):
    """Rotation matrices exp(w) and SO(3) left Jacobians, (k,3) -> (k,3,3), (k,3,3); from the
    left Jacobian J = I + a K + b K^2: exp(w) = I + (1 - th^2 b) K + a K^2 (no validation, which
    would cost more than the rest of a ray's evaluation)."""
    J = left_jacobian(W)
    sym = 0.5 * (J + np.transpose(J, (0, 2, 1)))  # I + b K^2 (K^2 is symmetric)
    aK = 0.5 * (J - np.transpose(J, (0, 2, 1)))  # a K
    th2 = np.einsum("ka,ka->k", W, W)
    with np.errstate(invalid="ignore", divide="ignore"):
        b = np.where(th2 < 1e-8, 1.0 / 6.0 - th2 / 120.0, (np.sqrt(th2) - np.sin(np.sqrt(th2))) / np.maximum(th2, 1e-300) ** 1.5)
        a = np.where(th2 < 1e-8, 0.5 - th2 / 24.0, (1.0 - np.cos(np.sqrt(th2))) / np.maximum(th2, 1e-300))
    K2 = (sym - np.eye(3)) / b[:, None, None]
    K = aK / a[:, None, None]
    return np.eye(3) + (1.0 - th2 * b)[:, None, None] * K + a[:, None, None] * K2, J


if pyceres is not None:

    class RayCost(pyceres.CostFunction):
        """The residuals of one ray over its k observations; blocks [ray (4), pose (w_j, t_j) per obs]."""

        def __init__(self, D0, B0, C0, P, R0):
            super().__init__()
            self.D0, self.B0, self.C0, self.P, self.R0 = D0, B0, C0, P, R0
            self.k = P.shape[0]
            self.set_num_residuals(3 * self.k)
            self.set_parameter_block_sizes([4] + [6] * self.k)

        def Evaluate(self, parameters, residuals, jacobians):
            k = self.k
            x = parameters[0]
            Du = self.D0 + self.B0 @ x[:2]
            nD = np.sqrt(Du @ Du)
            D = Du / nD
            C = self.C0 + self.B0 @ x[2:]
            Q = np.array(parameters[1:])  # (k, 6)
            E, Jl = _exp_and_left_jacobian(Q[:, :3])
            RP = np.einsum("kab,kb->ka", E @ self.R0, self.P)
            v = RP + Q[:, 3:] - C
            s = v @ D
            e = v - s[:, None] * D
            residuals[:] = e.ravel()
            if jacobians is None:
                return True
            Pi = np.eye(3) - np.outer(D, D)
            PB = Pi @ self.B0 / nD
            # de/dD = -(s I + D v^T), through the chart: (3k, 2); de/dc = -Pi B0
            JD = -(s[:, None, None] * PB[None] + D[None, :, None] * (v @ PB)[:, None, :])
            if jacobians[0] is not None:
                Jr = np.concatenate([JD, np.broadcast_to(-Pi @ self.B0, (k, 3, 2))], axis=2)
                jacobians[0][:] = Jr.reshape(-1)
            hatRP = np.zeros((k, 3, 3))
            hatRP[:, 0, 1], hatRP[:, 0, 2], hatRP[:, 1, 2] = -RP[:, 2], RP[:, 1], -RP[:, 0]
            hatRP[:, 1, 0], hatRP[:, 2, 0], hatRP[:, 2, 1] = RP[:, 2], -RP[:, 1], RP[:, 0]
            Jw = -Pi @ hatRP @ Jl  # (k, 3, 3)
            Jpose = np.zeros((k, 3 * k, 6))  # observation a's rows only
            rows = np.arange(k)
            for r in range(3):
                Jpose[rows, 3 * rows + r, :3] = Jw[:, r]
                Jpose[rows, 3 * rows + r, 3:] = Pi[r]
            for a in range(k):
                if jacobians[1 + a] is not None:
                    jacobians[1 + a][:] = Jpose[a].reshape(-1)
            return True

    class _Trace(pyceres.IterationCallback):
        def __init__(self):
            super().__init__()
            self.rows: list[tuple[float, float]] = []
            self.t0 = time.perf_counter()

        def __call__(self, summary):
            self.rows.append((time.perf_counter() - self.t0, float(summary.cost)))
            return pyceres.CallbackReturnType.SOLVER_CONTINUE


def solve_ceres(rays, poses, ray_index, pose_index, points, *, max_iterations: int = 100,
                tolerance: float = 1e-12, threads: int = 1) -> dict:
    """Ceres on the problem; returns the summary's times and costs, the cost after each
    iteration with its wall time (``trace``), and the final poses (R (n,3,3), t (n,3))."""
    if pyceres is None:
        raise RuntimeError("solve_ceres: pyceres is not installed (the bench extra)")
    t_setup = time.perf_counter()
    D0, C0 = rays.directions, rays.origins
    B0 = tangent_basis(D0)
    R0, t0 = poses.R, poses.t
    n = R0.shape[0]
    xr = np.zeros((D0.shape[0], 4))
    pose = np.hstack([np.zeros((n, 3)), t0])  # (w_j, t_j)
    prob = pyceres.Problem()
    order = np.argsort(ray_index, kind="stable")
    starts = np.searchsorted(ray_index[order], np.arange(D0.shape[0] + 1))
    keep = []
    for i in range(D0.shape[0]):
        obs = order[starts[i]:starts[i + 1]]
        if obs.size == 0:
            continue
        js = pose_index[obs]
        cost = RayCost(D0[i], B0[i], C0[i], points[obs], R0[js])
        keep.append(cost)
        prob.add_residual_block(cost, None, [xr[i]] + [pose[j] for j in js])
    prob.set_parameter_block_constant(pose[0])
    opts = pyceres.SolverOptions()
    opts.linear_solver_type = pyceres.LinearSolverType.DENSE_SCHUR
    opts.max_num_iterations = max_iterations
    opts.function_tolerance = tolerance
    opts.parameter_tolerance = tolerance
    opts.gradient_tolerance = 1e-14
    opts.num_threads = threads
    trace = _Trace()
    opts.callbacks = [trace]
    opts.update_state_every_iteration = False
    summary = pyceres.SolverSummary()
    setup = time.perf_counter() - t_setup
    trace.t0 = time.perf_counter()
    c0 = time.process_time()
    pyceres.solve(opts, prob, summary)
    wall, cpu = time.perf_counter() - trace.t0, time.process_time() - c0
    E, _ = _exp_and_left_jacobian(pose[:, :3])
    return dict(setup_s=setup, wall_s=wall, cpu_s=cpu, total_s=summary.total_time_in_seconds,
                residual_eval_s=summary.residual_evaluation_time_in_seconds,
                jacobian_eval_s=summary.jacobian_evaluation_time_in_seconds,
                linear_solver_s=summary.linear_solver_time_in_seconds,
                iterations=int(summary.num_successful_steps + summary.num_unsuccessful_steps),
                initial_cost=float(summary.initial_cost), final_cost=float(summary.final_cost),
                termination=str(summary.termination_type), trace=trace.rows, R=E @ R0, t=pose[:, 3:].copy())


_CC = Path(__file__).resolve().with_name("ceres_ray_point.cc")
_CERES_HEADER = Path("/usr/include/ceres/ceres.h")


def ceres_cpp_library() -> ctypes.CDLL | None:
    """The compiled ceres_ray_point.cc (built once per source version into the temp folder,
    written to a temporary name and renamed); None when Ceres' headers or a compiler are absent."""
    cxx = shutil.which(os.environ.get("CXX", "c++")) or shutil.which("g++")
    if cxx is None or not _CERES_HEADER.exists():
        return None
    tag = hashlib.sha256(_CC.read_bytes()).hexdigest()[:12]
    lib = Path(tempfile.gettempdir()) / f"raycam-bench-ceres-{tag}.so"
    if not lib.exists():
        tmp = lib.with_name(f".{lib.name}.{os.getpid()}.tmp")
        subprocess.run([cxx, "-std=c++17", "-O2", "-DNDEBUG", "-shared", "-fPIC", "-I/usr/include/eigen3",
                        str(_CC), "-o", str(tmp), "-lceres", "-lglog"], check=True)
        os.replace(tmp, lib)
    so = ctypes.CDLL(str(lib))
    i64, dbl, ptr = ctypes.c_int64, ctypes.c_double, ctypes.c_void_p
    so.rp_ceres_solve.argtypes = [i64, i64, i64] + [ptr] * 9 + [ctypes.c_int, dbl, ctypes.c_int, ptr, ptr,
                                                                  ctypes.c_int]
    so.rp_ceres_solve.restype = ctypes.c_int
    return so


def solve_ceres_cpp(rays, poses, ray_index, pose_index, points, *, max_iterations: int = 100,
                    tolerance: float = 1e-12, threads: int = 1) -> dict:
    """Ceres' C++ API on the problem (see ``solve_ceres`` for the returned dict; the
    evaluation times are C++ here, and ``setup_s`` includes building the Ceres problem)."""
    so = ceres_cpp_library()
    if so is None:
        raise RuntimeError("solve_ceres_cpp: Ceres' C++ headers (libceres-dev) or a C++ compiler are missing")
    c = np.ascontiguousarray
    D0, C0 = c(rays.directions), c(rays.origins)
    B0 = c(tangent_basis(D0))
    R0, t0 = c(poses.R), poses.t
    n = R0.shape[0]
    ri, pj, P = c(ray_index, dtype=np.int64), c(pose_index, dtype=np.int64), c(points, dtype=np.float64)
    xr = np.zeros((D0.shape[0], 4))
    pose = c(np.hstack([np.zeros((n, 3)), t0]))
    stats = np.zeros(12)
    cap = max_iterations + 2
    trace = np.zeros((cap, 2))
    p = lambda a: a.ctypes.data  # noqa: E731
    t_all, c0 = time.perf_counter(), time.process_time()
    so.rp_ceres_solve(D0.shape[0], n, ri.size, p(ri), p(pj), p(P), p(D0), p(C0), p(B0), p(R0), p(xr), p(pose),
                      int(max_iterations), float(tolerance), int(threads), p(stats), p(trace), cap)
    wall, cpu = time.perf_counter() - t_all, time.process_time() - c0
    E, _ = _exp_and_left_jacobian(pose[:, :3])
    rows = [(float(a), float(b)) for a, b in trace[: int(stats[10])]]
    return dict(setup_s=float(stats[9]), wall_s=wall, cpu_s=cpu, total_s=float(stats[4]),
                residual_eval_s=float(stats[6]), jacobian_eval_s=float(stats[7]), linear_solver_s=float(stats[5]),
                iterations=int(stats[2] + stats[3]), initial_cost=float(stats[0]), final_cost=float(stats[1]),
                termination=int(stats[8]), usable=bool(stats[11]), trace=rows, R=E @ R0, t=pose[:, 3:].copy())
