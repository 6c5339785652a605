"""What runs on a Dask worker: one camera, from its job to its record and output files.

:func:`run_job` is a plain function of plain data, so it runs the same on a ``LocalCluster``
worker, on a worker on another host (no shared file system needed: the corners file travels as
bytes, the outputs come back as bytes) and in this process. It never raises for a camera that
fails: the failure is the record's ``status`` and ``reason``.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import math
import os
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from .._validate import read_input_file

__all__ = ["run_job", "failed_record", "image_listing", "RECORD_FIELDS"]

#: the columns of fleet.csv, in order
RECORD_FIELDS = ("camera_id", "kind", "status", "model", "heldout_error", "heldout_unit", "truth_ray_angle_deg",
                 "time_s", "warnings", "reason", "worker", "reused")


def _where() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{socket.gethostname()}:{os.getpid()}"


def failed_record(job: dict[str, Any], reason: str, *, time_s: float = math.nan, worker: str = "") -> dict[str, Any]:
    """A failed camera's record."""
    return {"camera_id": job["camera_id"], "kind": job["kind"], "status": "failed", "model": "",
            "heldout_error": math.nan, "heldout_unit": "", "truth_ray_angle_deg": math.nan, "time_s": time_s,
            "warnings": "", "reason": reason, "worker": worker, "reused": False}


def _simulated(job: dict[str, Any], tmp: Path, log: io.StringIO) -> dict[str, Any]:
    """The ``raycam calibrate`` route, as its command line, into ``tmp``."""
    from ..cli import main

    argv = ["calibrate", "--device", job["device"], "--images", str(job["images"]), "--step", str(job["step"]),
            "--noise-px", repr(job["noise_px"]), "--target", job["target"], "--seed", str(job["seed"]),
            "--model", job["model"], "--threads", "1", "--out", str(tmp), "--quiet", "--no-figure"]  # one camera per core
    saved = sys.argv
    # the files' provenance names this command, with the folder they end up in (not the temporary one)
    sys.argv = ["raycam", *argv[:-3], "cameras/" + job["camera_id"], *argv[-2:]]
    try:
        rc = main(argv)
    finally:
        sys.argv = saved
    if rc == 130:  # Ctrl-C inside main (which reports it as exit 130): stop the fleet, do not record a failed camera
        raise KeyboardInterrupt
    report_path = tmp / "report.json"
    if rc == 2 or not report_path.exists():
        said = [ln for ln in log.getvalue().splitlines() if ln.strip()]
        return {"status": "failed", "reason": said[-1] if said else f"raycam calibrate exited with status {rc}"}
    report = json.loads(report_path.read_text())
    models = report["models"]
    sel = report.get("model_selection") or {}
    ok = [m for m in ("central", "noncentral") if models.get(m, {}).get("success")]
    if not ok:
        return {"status": "failed", "reason": "; ".join(f"{m}: {e['status']}: {e['diagnosis']}" for m, e in models.items())}
    warnings = []
    # model auto: the model raycam calibrate chose (parsimony rule); otherwise its last, non-central
    model = report.get("chosen_model") or (sel["by_prediction"] if sel.get("success") else ok[-1])
    if model not in ok:  # the selection prefers a model whose own calibration failed
        warnings.append(f"SELECTED_{model.upper()}_FAILED")
        model = ok[0]
    heldout = 100.0 * sel[model]["holdout_rms"] / sel["scene_size"] if sel.get("success") else math.nan
    if not math.isfinite(heldout) and len(models) > 1:
        warnings.append("NO_HELDOUT")
        heldout = math.nan
    entry = models[model]
    truth = entry.get("errors_vs_truth", {})
    return {"status": "ok", "model": model, "heldout_error": heldout, "heldout_unit": "%scene",
            "truth_ray_angle_deg": truth["ray_angle_deg"]["median"] if truth.get("success") else math.nan,
            "warnings": ";".join(list(entry["warnings"]) + warnings), "reason": ""}


def image_listing(pattern: str) -> bytes:
    """The images of an images job as JSON bytes: their paths (natural order) and SHA-256, so
    that the job's fingerprint changes when an image does."""
    from ..cli.cmd_detect import expand_images

    paths = expand_images([pattern])
    files = [{"path": str(p), "sha256": hashlib.sha256(read_input_file("calibrate_fleet", p)).hexdigest()}
             for p in paths]  # a pipe matched by the glob is refused, not read forever
    return json.dumps({"images": files}).encode()


def _images(job: dict[str, Any], data: bytes, tmp: Path) -> dict[str, Any]:
    """Detect the board in the images (``raycam detect``'s route), keep the corners file, then
    calibrate it as a corners job."""
    from ..capture.boards import detect_corners, parse_board
    from ..io.corners import save_corners

    paths = [Path(f["path"]) for f in json.loads(data)["images"]]
    corner_set, report = detect_corners(paths, parse_board(job["board"]), names=[p.name for p in paths],
                                        progress=False)
    for line in report:
        print(line)
    if not len(corner_set):
        return {"status": "failed", "reason": f"the board {job['board']} was found in none of the {len(paths)} images"}
    save_corners(tmp / "corners.json", corner_set)
    return _calibrate(job, corner_set, tmp)


def _corners(job: dict[str, Any], data: bytes, tmp: Path) -> dict[str, Any]:
    """``raycam.calibrate_corners`` on the corners file, its results into ``tmp``."""
    from ..io.corners import load_corners

    src = tmp / "input" / Path(job["corners"]).name  # errors name the file, not a temporary name
    src.parent.mkdir()
    src.write_bytes(data)
    try:
        corner_set = load_corners(src)
    except ValueError as exc:
        raise ValueError(str(exc).replace(str(src), job["corners"])) from None
    shutil.rmtree(src.parent)
    return _calibrate(job, corner_set, tmp)


def _calibrate(job: dict[str, Any], corner_set, tmp: Path) -> dict[str, Any]:
    """``raycam.calibrate_corners`` on a corner set, camera.json and report.json into ``tmp``."""
    import raycam

    cal = raycam.calibrate_corners(corner_set, model=job["model"])  # through the package (a test's stand-in)
    warnings = ";".join(cal.warnings)
    if not cal.success:
        return {"status": "failed", "reason": f"{cal.status}: {cal.diagnosis}".rstrip(": "), "warnings": warnings}
    cal.save(tmp / "camera.json")
    (tmp / "report.json").write_text(json.dumps(cal.report(), indent=2))  # as `raycam calibrate --corners`
    chosen = [c for c in cal.candidates if c.chosen]  # the chosen candidate's cross-validated held-out error
    heldout = chosen[0].heldout_rms_px if chosen else math.nan
    return {"status": "ok", "model": cal.model, "heldout_error": float(heldout), "heldout_unit": "px",
            "truth_ray_angle_deg": math.nan, "warnings": warnings, "reason": ""}


def run_job(job: dict[str, Any], corners: bytes | None = None) -> dict[str, Any]:
    """Calibrate one camera.

    Args:
        job: :meth:`raycam.fleet.FleetJob.resolved` (plain data).
        corners: the corners file's content (corners jobs).

    Returns:
        ``{"record": dict (RECORD_FIELDS), "files": {name: bytes}}``: the files to put in
        the camera's output folder (the calibrate route's outputs and ``log.txt``, what the
        run printed). An exception inside the calibration is a failed record with its type
        and message; only losing the worker itself fails the task.
    """
    t0 = time.perf_counter()
    log = io.StringIO()
    with tempfile.TemporaryDirectory(prefix="raycam-fleet-") as tmp_name:
        tmp = Path(tmp_name)
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                if job["kind"] == "simulated":
                    res = _simulated(job, tmp, log)
                elif job["kind"] == "images":
                    res = _images(job, corners or b"", tmp)
                else:
                    res = _corners(job, corners or b"", tmp)
        except Exception as exc:  # a failing camera is a failed row, never a failed run
            res = {"status": "failed", "reason": f"{type(exc).__name__}: {exc}"}
        files = {p.name: p.read_bytes() for p in sorted(tmp.iterdir()) if p.is_file()}
    files["log.txt"] = log.getvalue().encode()
    record = failed_record(job, "", time_s=time.perf_counter() - t0, worker=_where())
    record.update(res)
    record["reason"] = " ".join(record["reason"].split())  # one line per camera in fleet.csv
    return {"record": record, "files": files}
