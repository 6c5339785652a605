"""Shared benchmark helpers: timing with warm-up, run metadata, single-threaded BLAS.

Contract (benchmarks/README.md): warm-up, median and IQR over repeats, pinned seeds, the
machine and versions in the output, losses reported as well as wins.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def single_thread() -> None:
    """Pin BLAS/OpenMP to one thread (on 2 shared cores threads cost more than they give)."""
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:  # pragma: no cover
        pass


def time_call(fn: Callable[[], object], *, repeats: int = 7, warmup: int = 1, min_time: float = 0.0,
              clock: Callable[[], float] = time.perf_counter) -> dict:
    """Median and IQR time (seconds) of ``fn()`` over ``repeats`` runs after warm-up.

    ``clock`` is wall time by default; ``time.process_time`` gives this process's CPU time,
    which the other jobs on a shared machine disturb much less.
    """
    for _ in range(warmup):
        fn()
    times = []
    t_total = time.perf_counter()
    while len(times) < repeats or time.perf_counter() - t_total < min_time:
        t0 = clock()
        fn()
        times.append(clock() - t0)
    q1, med, q3 = np.percentile(times, [25, 50, 75])
    return {"median_s": float(med), "iqr_s": float(q3 - q1), "n": len(times)}


def run_metadata() -> dict:
    """Commit, versions, CPU and thread settings, for the record."""
    def _git(*args: str) -> str:
        try:
            return subprocess.check_output(["git", *args], cwd=ROOT, text=True, stderr=subprocess.DEVNULL).strip()
        except Exception:
            return "unknown"

    versions = {"python": sys.version.split()[0], "numpy": np.__version__}
    for mod in ("scipy", "cv2", "poselib", "pycolmap", "raycam"):
        try:
            m = __import__(mod)
            versions[mod] = getattr(m, "__version__", "?")
        except Exception:
            versions[mod] = "not installed"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "commit": _git("rev-parse", "--short", "HEAD"),
        "date": time.strftime("%Y-%m-%d %H:%M:%S"),
        "cpu": cpu,
        "cores": os.cpu_count(),
        "threads": {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS")},
        "versions": versions,
    }


def rss_mb() -> float:
    """This process's resident set now (MB; Linux /proc)."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mb() -> float:
    """This process's peak resident set so far (MB; ru_maxrss is in kB on Linux)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def write_json(path: str | None, payload: dict) -> None:
    if path:
        Path(path).write_text(json.dumps(payload, indent=2, default=float))


def report(name: str, rows: list[dict], json_path: str | None) -> None:
    """Print the run's header line and the rows as a table; write them with the metadata as JSON."""
    meta = run_metadata()
    print(f"# {name}  commit {meta['commit']}  {meta['cpu']}  {meta['date']}\n")
    print_table(rows)
    write_json(json_path, {"meta": meta, "rows": rows})


def print_table(rows: list[dict]) -> None:
    """Print rows (dicts) as one markdown table: the union of their keys, floats as %.3g."""
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for r in rows:
        print("| " + " | ".join(
            ("" if k not in r else f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k])) for k in keys) + " |")
