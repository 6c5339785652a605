"""The corners file: a user's detected calibration-target corners, as JSON.

::

    {"format": "raycam-corners", "version": 1, "image_size": [640, 480], "units": "mm",
     "views": [{"name": "Image1.tif", "pixels": [[u, v], ...], "points": [[x, y, z], ...],
                "ids": [0, 1, ...]}]}

``pixels`` are (u, v) with (0, 0) the centre of the top-left pixel; ``points`` are in the
target frame (planar boards have z = 0), in ``units``; ``ids`` (optional) are integer point ids.
A view may hold a partial board, or no corner at all (an image where detection failed).

Loading checks everything and raises only ``ValueError`` (bad content) or ``OSError``
(unreadable file), naming the view and the field.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from .._atomic import write_atomic
from .._validate import read_input_file
from ..capture.observations import MAX_VIEW_NAME, CornerSet, CornerView

__all__ = ["CORNERS_FORMAT", "CORNERS_VERSION", "load_corners", "save_corners", "corners_to_dict",
           "corners_from_dict"]

CORNERS_FORMAT = "raycam-corners"
CORNERS_VERSION = 1
_MAX_BYTES = 1 << 30  # a corners file is text of at most a few hundred MB; refuse more before reading


def corners_to_dict(corners: CornerSet) -> dict:
    """The JSON-ready dict of a :class:`CornerSet` (lists of floats, exact round trip)."""
    if not isinstance(corners, CornerSet):
        raise TypeError(f"save_corners: corners must be a CornerSet, got {type(corners).__name__}")
    views = []
    for v in corners.views:
        d = {"name": v.name, "pixels": v.pixels.tolist(), "points": v.points.tolist()}
        if v.ids is not None:
            d["ids"] = v.ids.tolist()
        views.append(d)
    return {"format": CORNERS_FORMAT, "version": CORNERS_VERSION, "image_size": list(corners.image_size),
            "units": corners.units, "views": views}


def save_corners(path: str | os.PathLike[str], corners: CornerSet) -> Path:
    """Write ``corners`` to ``path`` atomically (a crash never leaves half a file)."""
    text = json.dumps(corners_to_dict(corners), allow_nan=False)
    return write_atomic(path, text + "\n")


def _array(func: str, where: str, value, cols: int) -> np.ndarray:
    if not isinstance(value, list):
        raise ValueError(f"{func}: {where} must be a list of rows of {cols} numbers, got {type(value).__name__}")
    if not value:
        return np.zeros((0, cols))
    if not all(isinstance(r, list) and len(r) == cols for r in value):
        raise ValueError(f"{func}: {where} must be a list of rows of {cols} numbers")
    if not all(isinstance(x, (int, float)) and not isinstance(x, bool) for r in value for x in r):
        raise ValueError(f"{func}: {where} must hold only numbers")
    arr = np.array(value, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        raise ValueError(f"{func}: {where} row {bad[0]} is not finite")
    return arr


def corners_from_dict(data, *, source: str = "corners") -> CornerSet:
    """Validate a parsed corners document and build the :class:`CornerSet`."""
    func = "load_corners"
    if not isinstance(data, dict):
        raise ValueError(f"{func}: {source} must hold a JSON object, got {type(data).__name__}")
    if data.get("format") != CORNERS_FORMAT:
        raise ValueError(f"{func}: {source} is not a raycam corners file (format must be {CORNERS_FORMAT!r}, "
                         f"got {data.get('format')!r})")
    version = data.get("version")
    if isinstance(version, bool) or version != CORNERS_VERSION:
        raise ValueError(f"{func}: {source} has version {version!r}; this raycam reads version {CORNERS_VERSION}")
    missing = [k for k in ("image_size", "views") if k not in data]
    if missing:
        raise ValueError(f"{func}: {source} lacks the key {missing[0]!r}")
    size = data["image_size"]
    if (not isinstance(size, list) or len(size) != 2
            or not all(isinstance(s, int) and not isinstance(s, bool) and 0 < s <= 1 << 20 for s in size)):
        raise ValueError(f"{func}: image_size must be [width, height], two positive integers up to 2^20, got {size!r}")
    units = data.get("units", "mm")
    if not isinstance(units, str) or not units:
        raise ValueError(f"{func}: units must be a non-empty string, got {units!r}")
    if not isinstance(data["views"], list):
        raise ValueError(f"{func}: views must be a list, got {type(data['views']).__name__}")
    if not data["views"]:
        raise ValueError(f"{func}: views must hold at least one view, got an empty list")
    views = []
    for i, v in enumerate(data["views"]):
        if not isinstance(v, dict):
            raise ValueError(f"{func}: views[{i}] must be an object, got {type(v).__name__}")
        name = v.get("name", f"view{i}")
        if not isinstance(name, str) or not name or len(name) > MAX_VIEW_NAME:
            got = f"{len(name)} characters" if isinstance(name, str) else type(name).__name__
            raise ValueError(f"{func}: views[{i}].name must be a non-empty string of at most {MAX_VIEW_NAME} "
                             f"characters, got {got}")
        for k in ("pixels", "points"):
            if k not in v:
                raise ValueError(f"{func}: views[{i}] ({name!r}) lacks {k!r}")
        px = _array(func, f"views[{i}].pixels", v["pixels"], 2)
        pts = _array(func, f"views[{i}].points", v["points"], 3)
        if len(px) != len(pts):
            raise ValueError(f"{func}: views[{i}] ({name!r}) has {len(px)} pixels but {len(pts)} points")
        ids = v.get("ids")
        if ids is not None:
            if (not isinstance(ids, list) or len(ids) != len(px)
                    or not all(isinstance(x, int) and not isinstance(x, bool) and abs(x) < 1 << 62 for x in ids)):
                raise ValueError(f"{func}: views[{i}].ids must be a list of {len(px)} integers")
            if len(set(ids)) != len(ids):
                raise ValueError(f"{func}: views[{i}].ids must be unique")
            ids = np.array(ids, dtype=np.int64)
        views.append(CornerView(name, px, pts, ids))
    try:
        return CornerSet((size[0], size[1]), tuple(views), units)
    except ValueError as exc:  # corners no camera produced: outside the image, repeated (named)
        raise ValueError(f"{func}: {source}: {str(exc).removeprefix('CornerSet: ')}") from None


def _reject_constant(name: str):
    raise ValueError(f"load_corners: the file holds {name}, which is not a number JSON allows")


def load_corners(path: str | os.PathLike[str]) -> CornerSet:
    """Read a corners file written by :func:`save_corners` or by hand.

    Raises:
        OSError: the file cannot be read (FileNotFoundError when it does not exist).
        ValueError: not a raycam corners file, or any malformed field (named).
    """
    path = Path(path)
    raw = read_input_file("load_corners", path, max_bytes=_MAX_BYTES)
    try:
        data = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except UnicodeDecodeError:
        raise ValueError(f"load_corners: {path} is not UTF-8 text") from None
    except RecursionError:
        raise ValueError(f"load_corners: {path} is nested too deeply to be a corners file") from None
    except json.JSONDecodeError as exc:
        raise ValueError(f"load_corners: {path} is not valid JSON ({exc.msg} at line {exc.lineno})") from None
    return corners_from_dict(data, source=str(path))

