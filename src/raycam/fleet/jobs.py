"""Fleet jobs: one camera each, read from a manifest (CSV or JSON) and checked before any work.

A job is one of

* a **simulated device** (``device`` set): a calibration session of a built-in device of
  :data:`raycam.sim.DEVICES`, calibrated by the ``raycam calibrate`` route with the options
  ``images``, ``step``, ``noise_px``, ``target``, ``seed`` and ``model`` (its defaults);
* a **corners file** (``corners`` set): a ``raycam-corners`` JSON file, calibrated by
  ``raycam.calibrate_corners(corner_set, model=model)`` (``model`` default ``"auto"``);
* **images** (``image_glob`` and ``board`` set): the board (a ``raycam detect`` spec) is
  detected in the images on the worker, then calibrated as a corners file. The workers read
  the images at the same paths as the client (a shared file system, or a local cluster).

Manifest, CSV: a header row naming the fields below (only ``camera_id`` and one of ``device`` /
``corners`` / ``image_glob`` are required), one job per row, empty cells take the default, lines starting with
``#`` are comments. JSON: a list of objects with the same fields, or
``{"format": "raycam-fleet-manifest", "version": 1, "jobs": [...]}``. A relative ``corners``
path or ``image_glob`` is relative to the manifest's folder. Unknown fields are errors.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping

from .._validate import check_choice, read_input_file

__all__ = ["FleetJob", "load_manifest", "as_jobs", "SIMULATED_MODELS"]

#: the models of the ``raycam calibrate`` route (``both`` also selects one of them by prediction)
SIMULATED_MODELS = ("central", "noncentral", "both")
_SIM_FIELDS = ("images", "step", "noise_px", "target", "seed")
_SIM_DEFAULTS = {"images": 20, "step": 4, "noise_px": 0.2, "target": "grid", "seed": 0, "model": "both"}
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
_MANIFEST_FORMAT = "raycam-fleet-manifest"


def _check_int(fn: str, name: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{fn}: {name} must be an integer, got {type(value).__name__}")
    if value < low:
        raise ValueError(f"{fn}: {name} must be >= {low}, got {value}")
    if high is not None and value > high:
        raise ValueError(f"{fn}: {name} must be from {low} to {high}, got {value}")
    return value


@dataclass(frozen=True)
class FleetJob:
    """One camera of a fleet.

    Attributes:
        camera_id: the camera's name, also its output folder: letters, digits, ``.``, ``_``,
            ``-`` (up to 128, not starting with ``.``, ``_`` or ``-``).
        device: simulated device name (a simulated job), or None.
        corners: path of a ``raycam-corners`` file (a corners job), or None.
        image_glob: a glob of image files (an images job, with ``board``), or None.
        board: the board to detect in the images, e.g. ``chessboard:9x6:25mm``.
        model: simulated: ``central``, ``noncentral`` or ``both`` (default: both, then the
            one ``raycam calibrate --model auto`` chooses: central unless non-central predicts
            held-out images clearly better); corners: passed to
            ``raycam.calibrate_corners`` (default ``auto``).
        images, step, noise_px, target, seed: the simulated session (``raycam calibrate``'s
            options; None takes its default). Not allowed on a corners job.
    """

    camera_id: str
    device: str | None = None
    corners: str | None = None
    model: str | None = None
    images: int | None = None
    step: int | None = None
    noise_px: float | None = None
    target: str | None = None
    seed: int | None = None
    image_glob: str | None = None
    board: str | None = None

    def __post_init__(self) -> None:
        fn = "FleetJob"
        if not isinstance(self.camera_id, str):
            raise TypeError(f"{fn}: camera_id must be a str, got {type(self.camera_id).__name__}")
        if not _ID.fullmatch(self.camera_id):
            raise ValueError(f"{fn}: camera_id must be 1-128 letters, digits, '.', '_' or '-' (not first), "
                             f"got {self.camera_id!r}")
        for name in ("device", "corners", "model", "target", "image_glob", "board"):
            v = getattr(self, name)
            if v is not None and not isinstance(v, str):
                raise TypeError(f"{fn}: {name} must be a str or None, got {type(v).__name__}")
        given_inputs = [n for n in ("device", "corners", "image_glob") if getattr(self, n) is not None]
        if len(given_inputs) != 1:
            raise ValueError(f"{fn}: camera {self.camera_id!r} needs exactly one of device, corners and image_glob, "
                             f"got {', '.join(given_inputs) if given_inputs else 'none'}")
        if (self.board is None) != (self.image_glob is None):
            raise ValueError(f"{fn}: camera {self.camera_id!r}: image_glob and board go together")
        if self.image_glob is not None:
            from ..capture.boards import parse_board

            parse_board(self.board)  # a bad spec fails with the manifest, before any work
        if self.corners is not None or self.image_glob is not None:
            given = [n for n in _SIM_FIELDS if getattr(self, n) is not None]
            if given:
                raise ValueError(f"{fn}: camera {self.camera_id!r}: {', '.join(given)} apply to simulated jobs only")
            if not (self.corners or self.image_glob):
                raise ValueError(f"{fn}: camera {self.camera_id!r}: corners / image_glob must be a path, got ''")
            if self.model is not None:  # checked with the manifest, not by the worker after the others ran
                from ..calib.corners import AXIAL_PARAMETRIC_MODELS, CORNER_MODELS, NONCENTRAL_CORNER_MODELS

                check_choice(f"{fn}: camera {self.camera_id!r}", "model", self.model,
                             ("auto",) + CORNER_MODELS + AXIAL_PARAMETRIC_MODELS + NONCENTRAL_CORNER_MODELS)
            return
        from ..sim import DEVICES

        check_choice(fn, "device", self.device, list(DEVICES))
        if self.model is not None:
            check_choice(fn, "model", self.model, SIMULATED_MODELS)
        if self.target is not None:
            check_choice(fn, "target", self.target, ("grid", "object3d"))
        if self.images is not None:
            from ..cli.cmd_calibrate import MAX_SIMULATED_IMAGES

            _check_int(fn, "images", self.images, 4, MAX_SIMULATED_IMAGES)  # raycam calibrate --images
        if self.step is not None:
            from ..cli._args import MAX_STEP_PX

            _check_int(fn, "step", self.step, 1, MAX_STEP_PX)  # raycam calibrate --step
        if self.seed is not None:
            _check_int(fn, "seed", self.seed, 0)
        if self.noise_px is not None:
            if isinstance(self.noise_px, bool) or not isinstance(self.noise_px, (int, float)):
                raise TypeError(f"{fn}: noise_px must be a number, got {type(self.noise_px).__name__}")
            if not 0 <= self.noise_px < float("inf"):
                raise ValueError(f"{fn}: noise_px must be finite and >= 0, got {self.noise_px!r}")

    @property
    def kind(self) -> str:
        """``"simulated"``, ``"corners"`` or ``"images"``."""
        return "simulated" if self.device is not None else "corners" if self.corners is not None else "images"

    def resolved(self) -> dict[str, Any]:
        """The job with every default filled in (what is calibrated), as a plain dict."""
        d = {"camera_id": self.camera_id, "kind": self.kind}
        if self.kind == "corners":
            d.update(corners=self.corners, model=self.model or "auto")
            return d
        if self.kind == "images":
            d.update(image_glob=self.image_glob, board=self.board, model=self.model or "auto")
            return d
        d["device"] = self.device
        for name, default in _SIM_DEFAULTS.items():
            v = getattr(self, name)
            d[name] = default if v is None else v
        d["noise_px"] = float(d["noise_px"])
        return d

    def fingerprint(self, corners_bytes: bytes | None = None) -> str:
        """SHA-256 over what determines the result: the resolved job and, for a corners job,
        the file's content (not its path: a moved file is the same camera)."""
        d = self.resolved()
        if d.pop("corners", None) is not None or d.pop("image_glob", None) is not None:
            if corners_bytes is None:
                raise ValueError(f"FleetJob.fingerprint: a {self.kind} job needs its input's content")
            d["input_sha256"] = hashlib.sha256(corners_bytes).hexdigest()
        return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], *, where: str = "FleetJob.from_dict") -> "FleetJob":
        """From a manifest entry; unknown keys are a ValueError naming them."""
        if not isinstance(d, Mapping):
            raise TypeError(f"{where}: a job must be an object, got {type(d).__name__}")
        names = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ValueError(f"{where}: unknown field(s) {', '.join(map(repr, unknown))}; "
                             f"known: {', '.join(sorted(names))}")
        try:
            return cls(**d)
        except (ValueError, TypeError) as exc:  # which manifest and job: it named only FleetJob
            raise type(exc)(f"{where}: {exc}") from None


_CSV_TYPES = {"images": int, "step": int, "seed": int, "noise_px": float}


def _jobs_from_csv(text: str, where: str) -> list[dict[str, Any]]:
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = []
    for k, row in enumerate(csv.DictReader(io.StringIO("\n".join(lines)))):
        if None in row:
            raise ValueError(f"{where}: row {k + 1} has more cells than the header")
        entry = {}
        for name, cell in row.items():
            cell = (cell or "").strip()
            if not cell:
                continue
            conv = _CSV_TYPES.get(name.strip())
            try:
                entry[name.strip()] = conv(cell) if conv else cell
            except ValueError:
                raise ValueError(f"{where}: row {k + 1}: {name.strip()} must be a number, got {cell!r}") from None
        rows.append(entry)
    return rows


def _jobs_from_json(text: str, where: str) -> list:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{where}: not valid JSON: {exc}") from None
    if isinstance(data, dict):
        if data.get("format") != _MANIFEST_FORMAT or data.get("version") != 1 or set(data) != {"format", "version", "jobs"}:
            raise ValueError(f"{where}: a JSON object manifest must be {{\"format\": \"{_MANIFEST_FORMAT}\", "
                             f"\"version\": 1, \"jobs\": [...]}}, got keys {sorted(data)}")
        data = data["jobs"]
    if not isinstance(data, list):
        raise ValueError(f"{where}: a JSON manifest must be a list of jobs, got {type(data).__name__}")
    return data


def as_jobs(jobs: Iterable[FleetJob | Mapping[str, Any]], *, where: str = "calibrate_fleet") -> list[FleetJob]:
    """Jobs from :class:`FleetJob` objects or dicts; camera ids must be unique."""
    out = [j if isinstance(j, FleetJob) else FleetJob.from_dict(j, where=f"{where}: job {k}")
           for k, j in enumerate(jobs)]
    seen: dict[str, int] = {}
    for k, j in enumerate(out):
        if j.camera_id in seen:
            raise ValueError(f"{where}: camera_id {j.camera_id!r} appears twice (jobs {seen[j.camera_id]} and {k})")
        seen[j.camera_id] = k
    return out


def load_manifest(path: str | os.PathLike[str]) -> list[FleetJob]:
    """Read a fleet manifest (``.csv``, else JSON); relative corners paths are made absolute
    against the manifest's folder.

    Raises:
        FileNotFoundError: no such manifest. ValueError / TypeError: a malformed manifest or
            job (the message names the row and the field); an empty manifest.
    """
    path = Path(path)
    where = f"load_manifest: {path}"
    try:
        text = read_input_file("load_manifest", path).decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"{where} is not UTF-8 text") from None
    entries = _jobs_from_csv(text, where) if path.suffix.lower() == ".csv" else _jobs_from_json(text, where)
    if not entries:
        raise ValueError(f"{where}: no jobs")
    jobs = as_jobs(entries, where=where)
    base = path.resolve().parent
    def absolute(j: FleetJob) -> FleetJob:
        if j.corners and not os.path.isabs(j.corners):
            return dataclasses.replace(j, corners=str(base / j.corners))
        if j.image_glob and not os.path.isabs(j.image_glob):
            return dataclasses.replace(j, image_glob=str(base / j.image_glob))
        return j

    return [absolute(j) for j in jobs]
