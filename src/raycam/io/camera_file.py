"""Camera files: a versioned JSON header plus an NPZ sidecar for the arrays, written atomically.

Layout of ``cam.json`` (``format_version`` 1)::

    {
      "format_version": 1,
      "model": "generic-central",          # config string of the model
      "width": 640, "height": 480,
      "grid": {...},                       # optional: sample layout of generic cameras
      "params": {...},                     # small model parameters, exact through JSON
      "metadata": {...},                   # optional, free user content
      "calibration": {...},                # optional: frame, cam_from_target, cam_from_rig
                                           # (raycam.io.calibration_file, checked on read)
      "arrays": {"file": "cam.3fa9c2d1e0b4.npz", "sha256": "...", "names": [...]},  # optional
      "provenance": {"raycam_version": "0.1.0", "date": "2026-...Z", "argv": [...]}
    }

Unknown keys (at the top level, in ``arrays`` and in ``provenance``) and a ``format_version``
newer than this raycam reads are ValueErrors. Floats are written with ``repr`` precision and
arrays as uncompressed ``.npy`` members, so a round trip is bitwise exact.

Atomicity: the sidecar's name carries the first 12 hex digits of its SHA-256, so a new write
never overwrites the sidecar the current header points to. The sidecar is written to a
temporary name and renamed first, then the header likewise (``os.replace``, the commit
point), then the previous sidecar is removed. A crash at any moment leaves either the old or
the new consistent pair (at worst plus an orphan sidecar, which the next write of the same
header removes); the header's digest catches a sidecar that was changed by other means.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from numpy.typing import NDArray

from .._atomic import sweep_temporaries, write_atomic
from .._npz import read_npz
from .._validate import read_input_file

__all__ = ["FORMAT_VERSION", "write_camera_file", "read_camera_file"]

FORMAT_VERSION = 1
_REQUIRED = {"format_version", "model", "width", "height", "params", "provenance"}
_OPTIONAL = {"grid", "metadata", "calibration", "arrays"}
_ARRAYS_KEYS = {"file", "sha256", "names"}
_PROVENANCE_KEYS = {"raycam_version", "date", "argv"}
_ORDER = ("model", "width", "height", "grid", "params", "metadata", "calibration")


def _stem(path: Path) -> str:
    return path.name[: -len(".json")] if path.name.endswith(".json") else path.name


def _provenance(argv: list[str] | None) -> dict[str, Any]:
    from .. import __version__

    now = _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0)
    return {"raycam_version": __version__, "date": now.isoformat().replace("+00:00", "Z"),
            "argv": list(sys.argv if argv is None else argv)}


def write_camera_file(path: str | os.PathLike, header: Mapping[str, Any],
                      arrays: Mapping[str, NDArray] | None = None, *, argv: list[str] | None = None) -> None:
    """Write a camera file atomically.

    Args:
        path: the JSON header's path (conventionally ``*.json``); the sidecar goes beside it.
        header: ``model``, ``width``, ``height``, ``params`` and optionally ``grid``,
            ``metadata`` and ``calibration`` (checked by
            :func:`raycam.io.calibration_file.check_calibration_block`); ``format_version``,
            ``arrays`` and ``provenance`` are filled in.
        arrays: name -> array, stored in the NPZ sidecar (no sidecar when None or empty).
        argv: command line recorded in the provenance; default ``sys.argv``.

    Raises:
        ValueError: unknown or missing header keys, or values JSON cannot represent (NaN).
        TypeError: values that are not JSON-serialisable.
    """
    func = "write_camera_file"
    path = Path(path)
    user = set(header) - {"format_version", "arrays", "provenance"}
    extra = user - _REQUIRED - _OPTIONAL
    if extra:
        raise ValueError(f"{func}: unknown header key(s) {sorted(extra)}")
    missing = (_REQUIRED - {"format_version", "provenance"}) - user
    if missing:
        raise ValueError(f"{func}: missing header key(s) {sorted(missing)}")
    out: dict[str, Any] = {"format_version": FORMAT_VERSION}
    out.update({k: header[k] for k in sorted(user, key=lambda k: _ORDER.index(k))})
    if "calibration" in out:
        from .calibration_file import check_calibration_block

        check_calibration_block(func, out["calibration"])
    sidecar = None
    if arrays:
        buf = io.BytesIO()
        np.savez(buf, **{k: np.asarray(v) for k, v in arrays.items()})
        data = buf.getvalue()
        digest = hashlib.sha256(data).hexdigest()
        sidecar = path.parent / f"{_stem(path)}.{digest[:12]}.npz"
        out["arrays"] = {"file": sidecar.name, "sha256": digest, "names": sorted(arrays)}
    out["provenance"] = _provenance(argv)
    try:
        text = json.dumps(out, indent=2, allow_nan=False) + "\n"
    except ValueError as exc:
        raise ValueError(f"{func}: header holds a value JSON cannot store ({exc})") from None
    except TypeError as exc:
        raise TypeError(f"{func}: header is not JSON-serialisable ({exc})") from None
    old_sidecar = None
    try:
        old = json.loads(path.read_text())
        name = old.get("arrays", {}).get("file")
        if isinstance(name, str) and name.startswith(_stem(path) + ".") and name.endswith(".npz") and "/" not in name:
            old_sidecar = path.parent / name
    except (OSError, ValueError, AttributeError):
        pass
    if sidecar is not None and not sidecar.exists():
        write_atomic(sidecar, data)
    write_atomic(path, text)
    if old_sidecar is not None and old_sidecar != sidecar and old_sidecar.exists():
        old_sidecar.unlink()
    # sidecars orphaned by a writer killed between its header and its clean-up, and their temporaries
    sidecar_rx = re.escape(_stem(path)) + r"\.[0-9a-f]{12}\.npz"
    sweep_temporaries(path.parent, path.name, pattern=sidecar_rx)
    pattern = re.compile(sidecar_rx)
    for e in os.scandir(path.parent):
        if pattern.fullmatch(e.name) and (sidecar is None or e.name != sidecar.name):
            try:
                os.unlink(e.path)
            except OSError:
                pass


def read_camera_file(path: str | os.PathLike) -> tuple[dict[str, Any], dict[str, NDArray]]:
    """Read and check a camera file.

    Returns:
        header: the JSON header as a dict (``format_version`` and ``provenance`` included).
        arrays: name -> array from the sidecar (empty when the file has none).

    Raises:
        FileNotFoundError: the header or its sidecar does not exist.
        ValueError: not a camera file, unknown or missing keys, a newer ``format_version``,
            a damaged ``calibration`` block (the message names the field), or a sidecar
            whose digest or members do not match the header.
    """
    func = "read_camera_file"
    path = Path(path)
    try:
        header = json.loads(read_input_file(func, path).decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{func}: {path} is not valid JSON ({type(exc).__name__}: {exc})") from None
    if not isinstance(header, dict):
        raise ValueError(f"{func}: {path} must hold a JSON object, got {type(header).__name__}")
    if "format_version" not in header:  # e.g. a report.json or a corners file given as the camera
        raise ValueError(f"{func}: {path} is not a raycam camera file (it has no format_version; camera "
                         "files are the camera.json / camera_<model>.json that raycam calibrate writes)")
    ver = header.get("format_version")
    if isinstance(ver, bool) or not isinstance(ver, int) or ver < 1:
        raise ValueError(f"{func}: {path}: format_version must be a positive integer, got {ver!r}")
    if ver > FORMAT_VERSION:
        raise ValueError(f"{func}: {path} has format_version {ver}, newer than the {FORMAT_VERSION} this "
                         "raycam reads; upgrade raycam")
    extra = set(header) - _REQUIRED - _OPTIONAL
    if extra:
        raise ValueError(f"{func}: {path}: unknown key(s) {sorted(extra)}")
    missing = _REQUIRED - set(header)
    if missing:
        raise ValueError(f"{func}: {path}: missing key(s) {sorted(missing)}")
    for key, want in (("provenance", _PROVENANCE_KEYS), ("arrays", _ARRAYS_KEYS)):
        if key not in header:
            continue
        sub = header[key]
        if not isinstance(sub, dict) or set(sub) != want:
            raise ValueError(f"{func}: {path}: {key} must have exactly the keys {sorted(want)}, "
                             f"got {sorted(sub) if isinstance(sub, dict) else type(sub).__name__}")
    if "calibration" in header:
        from .calibration_file import check_calibration_block

        check_calibration_block(f"{func}: {path}", header["calibration"])
    arrays: dict[str, NDArray] = {}
    if "arrays" in header:
        spec = header["arrays"]
        name = spec["file"]
        if not isinstance(name, str) or Path(name).name != name:
            raise ValueError(f"{func}: {path}: arrays.file must be a file name beside the header, got {name!r}")
        side = path.parent / name
        if not side.exists():
            raise FileNotFoundError(f"{func}: the sidecar {side} named by {path} is missing")
        data = read_input_file(func, side)
        if hashlib.sha256(data).hexdigest() != spec["sha256"]:
            raise ValueError(f"{func}: the sidecar {side} does not match the digest in {path}")
        arrays = {k: np.array(v) for k, v in read_npz(func, f"the sidecar {side}", data).items()}  # writeable copies
        if not isinstance(spec["names"], list) or not all(isinstance(n, str) for n in spec["names"]):
            raise ValueError(f"{func}: {path}: arrays.names must be a list of strings")
        if sorted(arrays) != sorted(spec["names"]):
            raise ValueError(f"{func}: the sidecar {side} holds {sorted(arrays)}, the header lists {sorted(spec['names'])}")
    return header, arrays
