"""Fleet calibration on Dask: 16 simulated cameras in this process, on 1 and on 2 workers.

Reports per mode the wall time of ``calibrate_fleet`` (median and IQR over repeats, each into a
fresh output folder, the cluster started and warmed once before), the sum of the cameras' own
compute times, the speed-up against 1 worker, the overhead per camera (wall time minus the
compute time per worker, divided by the cameras: scheduling, transfer and the client's
atomic writes), the CPU seconds spent by the process(es) that compute and the cores they got
(CPU seconds / wall time: on a shared machine the speed-up is bounded by it), the cluster's
start-up, a re-run that reuses every camera, the peak memory of a
worker, and whether every mode gives the same records as the in-process run.

Usage:  PYTHONPATH=src python benchmarks/bench_fleet.py [--json PATH] [--repeats 3] [--quick]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import run_metadata, single_thread, write_json  # noqa: E402

DEVICES = ("pinhole", "fisheye", "fisheye-noncentral", "x-slit", "stereo-rig", "spherical-mirror", "pinhole",
           "fisheye")


def _jobs(n: int, images: int, step: int) -> list[dict]:
    return [{"camera_id": f"cam{k:02d}", "device": DEVICES[k % len(DEVICES)], "seed": 1 + k // len(DEVICES),
             "images": images, "step": step} for k in range(n)]


def _warm() -> int:
    """Import what a camera needs (on each worker), so the timed runs measure the work."""
    import raycam.calib.pipeline  # noqa: F401
    import raycam.calib.selection  # noqa: F401
    import raycam.cli.cmd_calibrate  # noqa: F401
    import raycam.experiments.sessions  # noqa: F401
    import raycam.fleet.worker  # noqa: F401

    return os.getpid()


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _cpu_s() -> float:
    return time.process_time()


def _comparable(records):
    return [{k: v for k, v in r.items() if k not in ("time_s", "worker", "reused")} for r in records]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--json", type=Path)
    ap.add_argument("--cameras", type=int, default=16)
    ap.add_argument("--images", type=int, default=8)
    ap.add_argument("--step", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="4 cameras of 6 images, 1 repeat")
    args = ap.parse_args(argv)
    if args.quick:
        args.cameras, args.images, args.step, args.repeats = 4, 6, 16, 1
    single_thread()
    import distributed

    from raycam.fleet import calibrate_fleet, records_of
    from raycam.fleet.runner import local_cluster

    _warm()
    jobs = _jobs(args.cameras, args.images, args.step)
    root = Path(tempfile.mkdtemp(prefix="bench-fleet-"))
    load_before = os.getloadavg()
    modes = {"in-process": 0, "dask 1 worker": 1, "dask 2 workers": 2}
    runs = {m: {"wall": [], "compute": [], "cpu": []} for m in modes}
    clusters, startup, base, reference, same = {}, {}, {}, None, {m: True for m in modes}
    try:
        for mode, n in modes.items():  # every cluster up front: idle workers cost no CPU
            if n:
                t0 = time.perf_counter()
                cluster = local_cluster(n)
                clusters[mode] = (cluster, distributed.Client(cluster))
                clusters[mode][1].run(_warm)
                startup[mode] = time.perf_counter() - t0
                base[mode] = clusters[mode][1].run(_rss_mb)

        def cpu_seconds(mode):
            if mode not in clusters:
                return time.process_time()
            return sum(clusters[mode][1].run(_cpu_s).values())

        def run(mode, out):
            client = clusters[mode][1] if mode in clusters else None
            return records_of(calibrate_fleet(jobs, client, out=out, workers=None if client else 0, progress=False,
                                              figure=False))

        for rep in range(args.repeats):  # the modes interleaved, so that a change of load hits them alike
            order = list(modes)[rep % 3:] + list(modes)[:rep % 3]
            for mode in order:
                out = root / f"{modes[mode]}w-{rep}"
                c0, t0 = cpu_seconds(mode), time.perf_counter()
                recs = run(mode, out)
                runs[mode]["wall"].append(time.perf_counter() - t0)
                runs[mode]["cpu"].append(cpu_seconds(mode) - c0)
                runs[mode]["compute"].append(float(sum(r["time_s"] for r in recs)))
                assert all(r["status"] == "ok" for r in recs), [r["reason"] for r in recs if r["status"] != "ok"]
                if reference is None:
                    reference = _comparable(recs)
                same[mode] = same[mode] and _comparable(recs) == reference
        results = {}
        for mode, n in modes.items():
            t0 = time.perf_counter()
            run(mode, root / f"{n}w-0")
            rerun = time.perf_counter() - t0
            if n:
                peak = clusters[mode][1].run(_peak_rss_mb)
                mem = {"worker_rss_after_imports_mb": float(np.median(list(base[mode].values()))),
                       "worker_peak_rss_mb": float(max(peak.values()))}
            else:
                mem = {"process_peak_rss_mb": _peak_rss_mb()}
            q1, wall, q3 = np.percentile(runs[mode]["wall"], [25, 50, 75])
            compute = float(np.median(runs[mode]["compute"]))
            results[mode] = {"workers": n, "wall_s": float(wall), "wall_iqr_s": float(q3 - q1), "compute_s": compute,
                             "overhead_per_camera_ms": 1e3 * (wall - compute / max(n, 1)) / args.cameras,
                             "cpu_s": float(np.median(runs[mode]["cpu"])),
                             "cores_used": float(np.median(np.array(runs[mode]["cpu"]) / np.array(runs[mode]["wall"]))),
                             "startup_s": startup.get(mode), "rerun_all_reused_s": rerun,
                             "same_records_as_in_process": same[mode], **mem}
    finally:
        for cluster, client in clusters.values():
            client.close()
            cluster.close()
        shutil.rmtree(root, ignore_errors=True)
    one = results["dask 1 worker"]["wall_s"]
    for r in results.values():
        r["speedup_vs_1_worker"] = one / r["wall_s"]
    load_after = os.getloadavg()

    print(f"\n{args.cameras} simulated cameras ({args.images} images, every {args.step}th pixel, both models and the "
          f"model selection), {args.repeats} repeats; load average {load_before[0]:.1f} before, "
          f"{load_after[0]:.1f} after\n")
    print("| mode | wall (s) median / IQR | cameras' compute (s) | speed-up vs 1 worker | overhead per camera (ms) "
          "| CPU (s) | cores used | cluster start + warm-up (s) | re-run, all reused (s) | peak RSS (MB) | same records |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for mode, r in results.items():
        peak = r.get("worker_peak_rss_mb", r.get("process_peak_rss_mb"))
        start = "-" if r["startup_s"] is None else f"{r['startup_s']:.1f}"
        print(f"| {mode} | {r['wall_s']:.1f} / {r['wall_iqr_s']:.1f} | {r['compute_s']:.1f} | "
              f"{r['speedup_vs_1_worker']:.2f}x | {r['overhead_per_camera_ms']:.0f} | {r['cpu_s']:.1f} | {r['cores_used']:.2f} | {start} | "
              f"{r['rerun_all_reused_s']:.2f} | {peak:.0f} | {'yes' if r['same_records_as_in_process'] else 'NO'} |")
    write_json(args.json, {"meta": run_metadata(), "load_average": [load_before, load_after], "args": {**vars(args), "json": str(args.json)},
                           "results": results})
    return 0


if __name__ == "__main__":
    sys.exit(main())
