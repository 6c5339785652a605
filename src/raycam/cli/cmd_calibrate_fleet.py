"""Calibrate a fleet of cameras, one Dask task per camera, resumable.

MANIFEST is a CSV (header row) or JSON list of jobs, one camera each: either a simulated device
(``camera_id,device,seed,images,noise_px,step,target,model``: the ``raycam calibrate`` route) or
a corners file (``camera_id,corners,model``: ``raycam.calibrate_corners``). Without --scheduler a
local Dask cluster is started (--workers N, one thread each); with it, the run goes to that
``dask scheduler`` and its workers, unchanged. See docs/fleet.md.

SYNOPSIS
    $ cat cameras.csv
    camera_id,device,corners,seed,images
    cam01,pinhole,,1,8
    cam02,fisheye,,2,8
    lab07,,lab07/corners.json,,
    $ raycam calibrate-fleet cameras.csv --out results/ --workers 2
    $ raycam calibrate-fleet cameras.csv --out results/ --scheduler tcp://scheduler-host:8786
    $ raycam calibrate-fleet cameras.csv --out results/          # again: reuses every finished camera

OUTPUT (in --out)
    fleet.csv                 one row per camera: id, status, model, held-out error, time, warnings, reason
    fleet_heldout.png         histogram of the held-out errors across the fleet
    cameras/<camera_id>/      each camera's results, written atomically (complete or absent)

A camera that fails is a failed row with its reason; the exit status is 0 when at least one
camera is calibrated, 1 when none is, 2 for a bad manifest or option.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

NAME = "calibrate-fleet"
HELP = "calibrate many cameras from a manifest, one Dask task per camera (resumable)"


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("manifest", metavar="MANIFEST", help="CSV or JSON list of camera jobs")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (fleet.csv, cameras/<id>/)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="address of a running dask scheduler (default: a local cluster)")
    p.add_argument("--workers", type=int, metavar="N",
                   help="local cluster workers, one thread each (default: CPU count); 0: in this process, no Dask")
    p.add_argument("--retry-failed", action="store_true", help="compute again the cameras that failed before")
    p.add_argument("--no-figure", action="store_true", help="do not draw fleet_heldout.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from .._atomic import check_output_folder
    from ..fleet import FLEET_CSV, calibrate_fleet, format_summary, load_manifest, records_of

    if args.workers is not None:
        from .._validate import resolve_threads

        most = 4 * resolve_threads("calibrate-fleet", "--workers", None)  # 100000 started processes until killed
        if not 0 <= args.workers <= most:
            raise ValueError(f"--workers must be from 0 to {most} (4 per core of this machine), got {args.workers}")
    if args.scheduler and args.workers is not None:
        raise ValueError("--workers starts a local cluster; it does not go with --scheduler")
    check_output_folder(args.out)  # before any work: its parent must exist; earlier cameras are kept
    jobs = load_manifest(args.manifest)
    t0 = time.perf_counter()
    try:
        table = calibrate_fleet(jobs, out=args.out, scheduler=args.scheduler, workers=args.workers,
                                retry_failed=args.retry_failed, progress=not args.quiet, figure=not args.no_figure)
    except (ImportError, OSError) as exc:  # no dask; no scheduler at that address; an unwritable --out
        print(f"raycam {NAME}: error: {exc}", file=sys.stderr)
        return 2
    records = records_of(table)
    print(format_summary(records, elapsed_s=time.perf_counter() - t0))
    print(f"\nwrote {Path(args.out) / FLEET_CSV}")
    return 0 if any(r["status"] == "ok" for r in records) else 1
