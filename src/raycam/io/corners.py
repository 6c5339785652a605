"""The corners file: a user's detected calibration-target corners, as JSON.

::

    {"format": "raycam-corners", "version": 1, "image_size": [640, 480], "units": "mm",
     "views": [{"name": "Image1.tif", "pixels": [[u, v], ...], "points": [[x, y, z], ...],
                "ids": [0, 1, ...]}]}

``pixels`` are (u, v) with (0, 0) the centre of the top-left pixel; ``points`` are in the
target frame (planar boards have z = 0), in ``units``; ``ids`` (optional) are integer point ids.
A view may hold a partial board, or no corner at all (an image where detection failed).

``units`` (optional, default ``"mm"``) is one of :data:`CORNER_UNITS` (``mm``, ``cm``, ``m``,
``in``), read whatever its case (``"MM"`` is ``"mm"``) and written lower-case; anything else
(``"metres"``, ``"px"``, ``" mm"``) is refused, naming ``units`` and the choices.

A rig (several cameras, each with its own images) names each view's camera, and groups the
views taken at the same instant by ``frame`` (a string or an integer; ``1`` and ``"1"`` are one
frame)::

     "views": [{"name": "left01.jpg", "camera": "left", "frame": 1, "pixels": ..., "points": ...},
               {"name": "right01.jpg", "camera": "right", "frame": 1, ...}, ...]

Either every view names its camera or none does; a frame holds at most one view per camera; a
view with a camera and no frame is an instant of its own (it calibrates its camera only).
Every camera has the file's ``image_size``, unless ``cameras`` gives it its own (cameras of
different sizes; the file's ``image_size`` may then be left out, when every camera has one)::

     "cameras": {"left": {"image_size": [1280, 1024]}, "right": {"image_size": [640, 480]}},

:func:`load_corners` reads a file of one camera (a rig file of one camera too),
:func:`load_rig_corners` a rig file (:class:`RigCorners`).

Loading checks everything and raises only ``ValueError`` (bad content) or ``OSError``
(unreadable file), naming the view and the field.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._atomic import write_atomic
from .._validate import MAX_IMAGE_SIDE, read_input_json
from ..capture.observations import MAX_VIEW_NAME, CornerSet, CornerView

__all__ = ["CORNERS_FORMAT", "CORNERS_VERSION", "CORNER_UNITS", "RigCorners", "load_corners", "load_rig_corners",
           "save_corners", "save_rig_corners", "corners_to_dict", "corners_from_dict", "rig_corners_from_dict"]

CORNERS_FORMAT = "raycam-corners"
CORNERS_VERSION = 1
#: the length units of ``units`` (millimetres, centimetres, metres, inches); case is ignored on reading
CORNER_UNITS = ("mm", "cm", "m", "in")
#: columns between two cameras' sub-images in :meth:`RigCorners.composite` (no pixel of one is in another)
RIG_GAP_PX = 8


def check_units(func: str, units) -> str:
    """``units`` as stored: one of :data:`CORNER_UNITS`, lower-case (any case accepted)."""
    if isinstance(units, str) and units.lower() in CORNER_UNITS:
        return units.lower()
    raise ValueError(f"{func}: units must be one of {', '.join(CORNER_UNITS)} (any case), got {units!r}")


def corners_to_dict(corners: CornerSet) -> dict:
    """The JSON-ready dict of a :class:`CornerSet` (lists of floats, exact round trip)."""
    if not isinstance(corners, CornerSet):
        raise TypeError(f"save_corners: corners must be a CornerSet, got {type(corners).__name__}")
    return _document(corners.image_size, check_units("save_corners", corners.units), [_view_dict(v) for v in corners.views])


def _view_dict(v: CornerView) -> dict:
    d = {"name": v.name, "pixels": v.pixels.tolist(), "points": v.points.tolist()}
    if v.ids is not None:
        d["ids"] = v.ids.tolist()
    return d


def _document(image_size, units: str, views: list) -> dict:
    return {"format": CORNERS_FORMAT, "version": CORNERS_VERSION, "image_size": list(image_size), "units": units,
            "views": views}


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
    try:
        arr = np.array(value, dtype=np.float64)
    except OverflowError:  # a whole number of hundreds of digits
        raise ValueError(f"{func}: {where} holds a number too large for a float") from None
    bad = np.flatnonzero(~np.isfinite(arr).all(axis=1))
    if bad.size:
        raise ValueError(f"{func}: {where} row {bad[0]} is not finite")
    return arr


def _frame_key(func: str, i: int, frame) -> str:
    if isinstance(frame, bool) or not isinstance(frame, (str, int)) or (isinstance(frame, str) and not frame) \
            or len(str(frame)) > MAX_VIEW_NAME:
        raise ValueError(f"{func}: views[{i}].frame must be a non-empty string or an integer, got {frame!r}")
    return str(frame)


def _parse(data, source: str, func: str):
    """The checked content of a corners document: (image size, units, views, per view its camera
    name or None, per view its frame key or None)."""
    if not isinstance(data, dict):
        raise ValueError(f"{func}: {source} must hold a JSON object, got {type(data).__name__}")
    if data.get("format") != CORNERS_FORMAT:
        raise ValueError(f"{func}: {source} is not a raycam corners file (format must be {CORNERS_FORMAT!r}, "
                         f"got {data.get('format')!r})")
    version = data.get("version")
    if isinstance(version, bool) or version != CORNERS_VERSION:
        raise ValueError(f"{func}: {source} has version {version!r}; this raycam reads version {CORNERS_VERSION}")
    missing = [k for k in ("image_size", "views") if k not in data and not (k == "image_size" and "cameras" in data)]
    if missing:
        raise ValueError(f"{func}: {source} lacks the key {missing[0]!r}")
    size = _image_size(func, "image_size", data["image_size"]) if "image_size" in data else None
    sizes = data.get("cameras", {})
    if not isinstance(sizes, dict) or not all(isinstance(c, dict) and set(c) <= {"image_size"} for c in sizes.values()):
        raise ValueError(f"{func}: cameras must map each camera's name to {{\"image_size\": [width, height]}}")
    sizes = {name: _image_size(func, f"cameras[{name!r}].image_size", c["image_size"])
             for name, c in sizes.items() if "image_size" in c}
    units = check_units(func, data.get("units", "mm"))
    if not isinstance(data["views"], list):
        raise ValueError(f"{func}: views must be a list, got {type(data['views']).__name__}")
    if not data["views"]:
        raise ValueError(f"{func}: views must hold at least one view, got an empty list")
    views, cams, frames = [], [], []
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
        cam = v.get("camera")
        if cam is not None and (not isinstance(cam, str) or not cam or len(cam) > MAX_VIEW_NAME):
            raise ValueError(f"{func}: views[{i}].camera must be a non-empty string, got {cam!r}")
        if cams and (cam is None) != (cams[0] is None):
            raise ValueError(f"{func}: views[{i}] ({name!r}) {'lacks' if cam is None else 'names'} a camera but "
                             f"views[0] {'does not' if cam is not None else 'does'}: either every view names its "
                             "camera or none does")
        frame = v.get("frame")
        if frame is not None and cam is None:
            raise ValueError(f"{func}: views[{i}] ({name!r}) has a frame but no camera; a frame groups the views "
                             "of several cameras taken at the same instant")
        frames.append(None if frame is None else _frame_key(func, i, frame))
        cams.append(cam)
        views.append(CornerView(name, px, pts, ids))
    seen: dict[tuple[str, str], int] = {}
    for i, key in enumerate(zip(cams, frames)):
        if key[1] is not None and seen.setdefault(key, i) != i:
            raise ValueError(f"{func}: views[{i}] and views[{seen[key]}] are both camera {key[0]!r} in frame "
                             f"{key[1]!r}; a frame holds one view per camera")
    return size, units, views, cams, frames, sizes


def _image_size(func: str, where: str, size) -> tuple[int, int]:
    if (not isinstance(size, list) or len(size) != 2
            or not all(isinstance(s, int) and not isinstance(s, bool) and 0 < s <= MAX_IMAGE_SIDE for s in size)):
        raise ValueError(f"{func}: {where} must be [width, height], two positive integers up to 2^20, got {size!r}")
    return size[0], size[1]


def _sizes_of(func: str, source: str, names, size, sizes: dict) -> tuple[tuple[int, int], ...]:
    """Each named camera's image size: its own from ``cameras``, else the file's."""
    unknown = sorted(set(sizes) - set(names), key=str)
    if unknown:
        raise ValueError(f"{func}: {source}: cameras names {unknown[0]!r}, which no view names")
    for name in names:
        if name not in sizes and size is None:
            raise ValueError(f"{func}: {source}: camera {name!r} has no image size: give the file's "
                             f"\"image_size\" or cameras[{name!r}].image_size")
    return tuple(sizes.get(name, size) for name in names)


def _corner_set(func: str, source: str, size, views, units: str) -> CornerSet:
    try:
        return CornerSet(size, tuple(views), units)
    except ValueError as exc:  # corners no camera produced: outside the image, repeated (named)
        raise ValueError(f"{func}: {source}: {str(exc).removeprefix('CornerSet: ')}") from None


def corners_from_dict(data, *, source: str = "corners") -> CornerSet:
    """Validate a parsed corners document of one camera and build the :class:`CornerSet`.

    Raises:
        ValueError: a malformed field (named), or views of several cameras (a rig file: read it
            with :func:`rig_corners_from_dict`; calibrating it as one camera would mix them).
    """
    size, units, views, cams, _, sizes = _parse(data, source, "load_corners")
    names = list(dict.fromkeys(c for c in cams if c is not None))
    if len(names) > 1:
        raise ValueError(f"load_corners: {source} holds the views of {len(names)} cameras ({', '.join(map(repr, names[:4]))}"
                         f"{', ...' if len(names) > 4 else ''}): a rig; read it with load_rig_corners "
                         "(raycam calibrate --corners FILE --rig)")
    if sizes or size is None:  # a rig file of one camera with its own image size
        (size,) = _sizes_of("load_corners", source, names or [None], size, sizes)
    return _corner_set("load_corners", source, size, views, units)


@dataclass(frozen=True, eq=False)
class RigCorners:
    """The corners of a rig file: every view as in the file, with its camera and frame.

    Attributes:
        image_size: the file's (width, height): every camera's unless :attr:`camera_sizes` says
            otherwise (None when every camera gives its own).
        units: the unit of the target points.
        cameras: (K,) camera names, in the order they first appear (camera 0 gives the rig frame).
        frames: (F,) frame names: the file's frames in order of appearance, then one per view
            without a frame (its view's name).
        views: (V,) the views.
        camera_index: (V,) each view's camera.
        frame_index: (V,) each view's frame.
        camera_sizes: (K,) each camera's (width, height) (default: :attr:`image_size` for all).
    """

    image_size: tuple[int, int] | None
    units: str
    cameras: tuple[str, ...]
    frames: tuple[str, ...]
    views: tuple[CornerView, ...]
    camera_index: NDArray[np.int64]
    frame_index: NDArray[np.int64]
    camera_sizes: tuple[tuple[int, int], ...] = ()

    def __post_init__(self):
        if not self.camera_sizes:
            object.__setattr__(self, "camera_sizes", (tuple(self.image_size),) * len(self.cameras))

    @property
    def sub_images(self) -> tuple[tuple[int, int, int], ...]:
        """(K,) ``(first column, width, height)`` of each camera in :meth:`composite` (as
        :func:`raycam.calibrate_rig_corners` takes them), ``RIG_GAP_PX`` columns apart."""
        x0 = np.r_[0, np.cumsum([w + RIG_GAP_PX for w, _ in self.camera_sizes])]
        return tuple((int(x), w, h) for x, (w, h) in zip(x0, self.camera_sizes))

    def frame_views(self) -> list[NDArray[np.int64]]:
        """(F,) the views of each frame, in file order (one pass over the views, not one per frame)."""
        order = np.argsort(self.frame_index, kind="stable")
        return np.split(order, np.cumsum(np.bincount(self.frame_index, minlength=len(self.frames)))[:-1])

    def composite(self) -> CornerSet:
        """One view per frame, the cameras' images side by side (:attr:`sub_images`), as
        :func:`raycam.calibrate_rig_corners` takes a rig; its view names are :attr:`frames`."""
        x0 = [x for x, _, _ in self.sub_images]
        views = []
        for name, sel in zip(self.frames, self.frame_views()):
            px = [self.views[j].pixels + [x0[self.camera_index[j]], 0.0] for j in sel]
            pts = [self.views[j].points for j in sel]
            views.append(CornerView(name, np.concatenate(px) if px else np.zeros((0, 2)),
                                    np.concatenate(pts) if pts else np.zeros((0, 3))))
        x, w, _ = self.sub_images[-1]
        height = max(h for _, h in self.camera_sizes)
        return _corner_set("RigCorners.composite", "the rig", (x + w, height), views, self.units)

    def camera_set(self, k: int) -> CornerSet:
        """Camera ``k``'s own views (its pixels, its image size)."""
        return CornerSet(self.camera_sizes[k], tuple(v for v, c in zip(self.views, self.camera_index) if c == k),
                         self.units)


def rig_corners_from_dict(data, *, source: str = "corners") -> RigCorners:
    """Validate a parsed rig corners document (every view names its camera) and build the
    :class:`RigCorners`."""
    func = "load_rig_corners"
    size, units, views, cams, frames, sizes = _parse(data, source, func)
    if cams[0] is None:
        raise ValueError(f"{func}: {source} names no camera: a rig file gives every view a \"camera\" "
                         "(and a \"frame\" grouping the views taken at the same instant)")
    cam_of = {name: k for k, name in enumerate(dict.fromkeys(cams))}  # dicts: a list's index() per view
    frame_of = {f: k for k, f in enumerate(dict.fromkeys(f for f in frames if f is not None))}  # was quadratic
    frame_names = list(frame_of)
    frame_index = []
    for v, f in zip(views, frames):
        if f is None:
            if v.name in frame_of:
                raise ValueError(f"{func}: {source}: the frame {v.name!r} is also the name of a view without a "
                                 "frame; rename one of them")
            frame_of[v.name] = len(frame_names)
            frame_names.append(v.name)
            f = v.name
        frame_index.append(frame_of[f])
    cam_names = tuple(cam_of)
    camera_sizes = _sizes_of(func, source, cam_names, size, sizes)
    camera_index = np.array([cam_of[c] for c in cams], np.int64)
    for k, name in enumerate(cam_names):  # each camera's corners inside its own image, none repeated
        _corner_set(func, f"{source}, camera {name!r}", camera_sizes[k], [views[j] for j in np.flatnonzero(camera_index == k)],
                    units)
    return RigCorners(size, units, cam_names, tuple(frame_names), tuple(views), camera_index,
                      np.array(frame_index, np.int64), camera_sizes)


def save_rig_corners(path: str | os.PathLike[str], rig: RigCorners) -> Path:
    """Write ``rig`` as a rig corners file (every view with its camera and frame), atomically."""
    views = []
    per_frame = np.bincount(rig.frame_index, minlength=len(rig.frames))  # a sum over every view per view was quadratic
    for v, k, f in zip(rig.views, rig.camera_index, rig.frame_index):
        d = _view_dict(v)
        d["camera"] = rig.cameras[k]
        if rig.frames[f] != v.name or per_frame[f] > 1:
            d["frame"] = rig.frames[f]
        views.append(d)
    doc = _document(rig.image_size or (0, 0), check_units("save_rig_corners", rig.units), views)
    own = {name: {"image_size": list(wh)} for name, wh in zip(rig.cameras, rig.camera_sizes)
           if rig.image_size is None or tuple(wh) != tuple(rig.image_size)}
    if rig.image_size is None:
        del doc["image_size"]
    if own:
        doc["cameras"] = own
    text = json.dumps(doc, allow_nan=False)
    return write_atomic(path, text + "\n")


def _reject_constant(name: str):
    raise ValueError(f"load_corners: the file holds {name}, which is not a number JSON allows")


def _read(func: str, path: Path):
    # a pipe, empty, not UTF-8, not JSON, NaN: named errors
    return read_input_json(func, path, parse_constant=_reject_constant)


def load_corners(path: str | os.PathLike[str]) -> CornerSet:
    """Read a corners file of one camera, written by :func:`save_corners` or by hand.

    Raises:
        OSError: the file cannot be read (FileNotFoundError when it does not exist).
        ValueError: not a raycam corners file, any malformed field (named), or a rig file of
            several cameras (read it with :func:`load_rig_corners`).
    """
    path = Path(path)
    return corners_from_dict(_read("load_corners", path), source=str(path))


def load_rig_corners(path: str | os.PathLike[str]) -> RigCorners:
    """Read a rig corners file (every view names its ``camera``; ``frame`` groups the views
    taken at the same instant; module docstring).

    Raises:
        OSError: the file cannot be read.
        ValueError: as :func:`load_corners`, and a view without a camera, a camera twice in one
            frame (named).
    """
    path = Path(path)
    return rig_corners_from_dict(_read("load_rig_corners", path), source=str(path))
