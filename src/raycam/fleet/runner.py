"""Run a fleet: one Dask task per camera, results committed by this process as they come.

The client (this process) reads the manifest and the corners files, skips the cameras whose
output folder is complete and valid, submits one task per remaining camera, and as each
finishes writes that camera's folder atomically and rewrites ``fleet.csv``. Workers only
compute: they need raycam, not the output folder. A worker that dies takes no camera with it:
Dask runs its task again elsewhere (up to ``distributed.scheduler.allowed-failures`` times, then
the camera is a failed row ``worker lost: KilledWorker ...`` with no folder, computed again by
the next run).
"""

from __future__ import annotations

import contextlib
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Mapping

from .._validate import read_input_file
from .jobs import FleetJob, as_jobs, load_manifest
from .store import commit_camera, load_complete, remove_stale, write_fleet_csv
from .worker import RECORD_FIELDS, failed_record, image_listing, run_job

__all__ = ["calibrate_fleet", "local_cluster", "FLEET_CSV", "FLEET_FIGURE"]

FLEET_CSV = "fleet.csv"
FLEET_FIGURE = "fleet_heldout.png"
#: fleet.csv is rewritten at most this often while cameras finish (seconds), and at the end
CSV_INTERVAL_S = 1.0


@dataclass(frozen=True)
class _Pending:
    job: FleetJob
    resolved: dict[str, Any]
    fingerprint: str
    corners: bytes | None


def _pending_record(resolved: dict[str, Any]) -> dict[str, Any]:
    rec = failed_record(resolved, "not run yet")
    rec["status"] = "pending"
    return rec


def _progress_bar(total: int, done: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, initial=done, desc="cameras", unit="cam", file=sys.stderr, dynamic_ncols=True,
                disable=not enabled)


def local_cluster(n_workers: int):
    """The ``LocalCluster`` the fleet starts: ``n_workers`` processes of one thread each, its
    HTTP endpoint (health, metrics; the dashboard needs bokeh) on a free loopback port."""
    from distributed import LocalCluster

    return LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"})


@contextlib.contextmanager
def _connect(client, scheduler: str | None, workers: int | None, n_tasks: int) -> Iterator[Any]:
    """The given client, a client of ``scheduler``, or a LocalCluster (1 thread per worker)."""
    if client is not None:
        yield client
        return
    try:
        from distributed import Client
    except ImportError as exc:
        raise ImportError('calibrate_fleet: running on Dask needs dask.distributed: pip install "raycam[fleet]" '
                          "(or workers=0 to run in this process)") from exc
    if scheduler is not None:
        with Client(scheduler) as c:
            yield c
        return
    n = workers if workers is not None else max(1, min(os.cpu_count() or 1, n_tasks))
    with local_cluster(n) as cluster, Client(cluster) as c:
        yield c


def _run_dask(client, todo: list[_Pending], finish: Callable[[_Pending, dict | None, str], None]) -> None:
    from distributed import as_completed

    futures = {client.submit(run_job, p.resolved, p.corners, key=f"raycam-fleet-{p.job.camera_id}-{p.fingerprint[:16]}",
                             pure=False): p for p in todo}
    try:
        for fut in as_completed(list(futures)):
            p = futures.pop(fut)
            try:
                result, reason = fut.result(), ""
            except Exception as exc:  # the task's workers died (KilledWorker), or it was cancelled
                result, reason = None, f"worker lost: {type(exc).__name__}: {exc}"
            fut.release()
            finish(p, result, reason)
    finally:
        if futures:
            client.cancel(list(futures))


def _table(records: list[dict[str, Any]]):
    try:
        import pandas as pd
    except ImportError:
        return records
    return pd.DataFrame.from_records(records, columns=list(RECORD_FIELDS))


def calibrate_fleet(jobs: str | os.PathLike[str] | Iterable[FleetJob | Mapping[str, Any]], client=None, *,
                    out: str | os.PathLike[str] = "raycam-fleet", scheduler: str | None = None,
                    workers: int | None = None, retry_failed: bool = False, progress: bool = True,
                    figure: bool = True, callback: Callable[[dict[str, Any]], None] | None = None):
    """Calibrate many cameras, one Dask task each, into one output folder; resumable.

    Args:
        jobs: a manifest path (:func:`raycam.fleet.load_manifest`), or :class:`FleetJob` objects
            or dicts of their fields.
        client: a ``distributed.Client`` to use (not closed here).
        out: output folder (see :mod:`raycam.fleet.store` for its layout).
        scheduler: address of a running ``dask scheduler`` (instead of ``client``).
        workers: without ``client`` and ``scheduler``: the LocalCluster's workers (one thread
            each; default: CPU count, at most one per camera to compute); 0 runs every camera
            in this process, one after the other, without Dask.
        retry_failed: compute again the cameras whose stored result is a failure (by default
            every complete folder, ok or failed, is reused).
        progress: a progress bar over the cameras on stderr.
        figure: draw ``fleet_heldout.png`` (needs matplotlib; skipped with a warning without).
        callback: called in this process with each camera's record as it is committed.

    Returns:
        One record per job, in the jobs' order (fields :data:`RECORD_FIELDS`: ``status`` is
        ``ok`` or ``failed`` with a ``reason``; ``reused`` says the camera came from a previous
        run): a pandas DataFrame when pandas is installed, else a list of dicts.

    Raises:
        ValueError / TypeError: malformed jobs or arguments (before any work). A camera that
            fails never raises: it is a failed record.
    """
    fn = "calibrate_fleet"
    jobs = load_manifest(jobs) if isinstance(jobs, (str, os.PathLike)) else as_jobs(jobs, where=fn)
    if not jobs:
        raise ValueError(f"{fn}: no jobs")
    if client is not None and scheduler is not None:
        raise ValueError(f"{fn}: give client or scheduler, not both")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"{fn}: workers must be a non-negative integer or None, got {workers!r}")
    if workers is not None and (client is not None or scheduler is not None):
        raise ValueError(f"{fn}: workers sizes a local cluster (0: this process); it does not go with client or "
                         "scheduler")
    out = Path(out)
    (out / "cameras").mkdir(parents=True, exist_ok=True)
    remove_stale(out)

    records: dict[str, dict[str, Any]] = {}
    todo: list[_Pending] = []
    for job in jobs:
        resolved = job.resolved()
        data = None
        if job.kind == "corners":
            try:
                data = read_input_file("calibrate_fleet", job.corners)  # a pipe hung the whole fleet
            except OSError as exc:
                records[job.camera_id] = failed_record(resolved, f"cannot read the corners file: {exc}")
                continue
        elif job.kind == "images":
            try:
                data = image_listing(job.image_glob)
            except (OSError, ValueError) as exc:
                records[job.camera_id] = failed_record(resolved, f"cannot read the images: {exc}")
                continue
        fp = job.fingerprint(data)
        rec = load_complete(out, job.camera_id, fp)
        if rec is not None and (rec["status"] == "ok" or not retry_failed):
            records[job.camera_id] = rec
        else:
            todo.append(_Pending(job, resolved, fp, data))

    def ordered() -> list[dict[str, Any]]:
        return [records.get(j.camera_id) or _pending_record(j.resolved()) for j in jobs]

    bar = _progress_bar(len(jobs), len(jobs) - len(todo), progress)
    n_failed = [0]
    last_write = [0.0]

    def finish(p: _Pending, result: dict | None, reason: str) -> None:
        if result is None:
            rec = failed_record(p.resolved, reason)
        else:
            rec = dict(result["record"], reused=False)
            try:
                commit_camera(out, p.resolved, p.fingerprint, result)
            except (OSError, ValueError) as exc:
                rec = dict(rec, status="failed", reason=f"cannot write the output folder: {exc}")
        records[p.job.camera_id] = rec
        n_failed[0] += rec["status"] != "ok"
        bar.set_postfix_str(f"{p.job.camera_id} {rec['status']}, {n_failed[0]} failed", refresh=False)
        bar.update(1)
        if callback is not None:
            callback(rec)
        now = time.monotonic()
        if now - last_write[0] >= CSV_INTERVAL_S:
            write_fleet_csv(out / FLEET_CSV, ordered())
            last_write[0] = now

    try:
        if todo and workers == 0:
            for p in todo:
                finish(p, run_job(p.resolved, p.corners), "")
        elif todo:
            with _connect(client, scheduler, workers, len(todo)) as c:
                _run_dask(c, todo, finish)
    finally:
        bar.close()
        write_fleet_csv(out / FLEET_CSV, ordered())
    table = ordered()
    if figure:
        try:
            from ..viz.fleet import heldout_histogram

            heldout_histogram(table, out / FLEET_FIGURE)
        except ImportError as exc:
            print(f"{FLEET_FIGURE} skipped: {exc}", file=sys.stderr)
    return _table(table)

