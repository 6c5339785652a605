"""The calibration block of a camera file: the camera frame, the per-image target poses
(``cam_from_target``) and, for a rig, each camera's frame (``cam_from_rig``).

Every camera type (generic, parametric, spline) is written with the same block, as the
optional top-level key ``calibration`` of its camera file (:mod:`raycam.io.camera_file`)::

    "calibration": {
      "frame": "the camera frame: ...",           # required, a non-empty string
      "units": "mm",                               # optional: the length unit of every t
      "cam_from_target": [                         # one entry per image, in image order
        {"image": "Image1.tif", "rotvec": [rx, ry, rz], "t": [tx, ty, tz]},
        {"image": "Image2.tif", "rotvec": null, "t": null}   # an image that was not posed
      ],
      "cam_from_rig": [                            # optional, rigs only
        {"camera": 0, "rotvec": [...], "t": [...]}
      ]
    }

Poses follow raycam's convention ``x_cam = R x_target + t`` (``cam_from_rig``: ``x_cam_k =
R x_rig + t``); files store rotation vectors (radians), the API gives 3x3 matrices. Image names
are unique strings, rig camera labels unique non-negative integers. A file without the block
(every file written before it existed) still loads: :func:`load_calibration` then returns
``frame=None`` and no poses. :func:`raycam.models.load_camera` reads the camera alone and
ignores the block (it is still checked when the file is read).

SYNOPSIS
    >>> save_calibration("camera.json", cam, frame="...", image_names=names, cam_from_target=poses)
    >>> cal = load_calibration("camera.json")
    >>> cal.camera, cal.frame, cal.pose("Image1.tif").R
"""

from __future__ import annotations

import math
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry.poses import MAX_ROTVEC_COMPONENT

__all__ = ["CameraCalibration", "check_calibration_block", "load_calibration", "save_calibration"]

_KEYS = {"frame", "units", "cam_from_target", "cam_from_rig"}
_MAX_TEXT = 4096
_MAX_ENTRIES = 1_000_000


def _vec3(where: str, v: Any) -> list[float]:
    ok = (isinstance(v, list) and len(v) == 3
          and all(not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) for x in v))
    if not ok:
        shown = repr(v)
        raise ValueError(f"{where} must be a list of 3 finite numbers, got {shown[:80]}")
    return [float(x) for x in v]


def _text(where: str, v: Any) -> str:
    if not isinstance(v, str) or not v or len(v) > _MAX_TEXT:
        raise ValueError(f"{where} must be a non-empty string of at most {_MAX_TEXT} characters, got "
                         f"{type(v).__name__ if not isinstance(v, str) else f'{len(v)} characters'}")
    return v


def _entries(where: str, v: Any, label: str, allow_unposed: bool) -> list[dict]:
    if not isinstance(v, list) or len(v) > _MAX_ENTRIES:
        raise ValueError(f"{where} must be a list of at most {_MAX_ENTRIES} entries, got {type(v).__name__}")
    seen = set()
    for i, e in enumerate(v):
        w = f"{where}[{i}]"
        if not isinstance(e, dict) or set(e) != {label, "rotvec", "t"}:
            got = sorted(e) if isinstance(e, dict) else type(e).__name__
            raise ValueError(f"{w} must have exactly the keys {sorted([label, 'rotvec', 't'])}, got {got}")
        key = e[label]
        if label == "image":
            _text(f"{w}.image", key)
        elif isinstance(key, bool) or not isinstance(key, int) or key < 0:
            raise ValueError(f"{w}.camera must be a non-negative integer, got {key!r}")
        if key in seen:
            raise ValueError(f"{w}.{label} {key!r} appears twice")
        seen.add(key)
        if allow_unposed and e["rotvec"] is None and e["t"] is None:
            continue
        rotvec = _vec3(f"{w}.rotvec", e["rotvec"])
        if max(map(abs, rotvec)) > MAX_ROTVEC_COMPONENT:  # its rotation was NaN, silently
            raise ValueError(f"{w}.rotvec must have components of at most {MAX_ROTVEC_COMPONENT:g} rad, got {rotvec}")
        _vec3(f"{w}.t", e["t"])
    return v


def check_calibration_block(where: str, block: Any) -> dict:
    """Check a camera file's ``calibration`` block (layout in the module docstring).

    Args:
        where: prefix of the error messages (function and file).

    Returns:
        The block, unchanged.

    Raises:
        ValueError: naming the offending field, e.g. ``calibration.cam_from_target[3].t``.
    """
    w = f"{where}: calibration"
    if not isinstance(block, dict):
        raise ValueError(f"{w} must be a JSON object, got {type(block).__name__}")
    extra = set(block) - _KEYS
    if extra:
        raise ValueError(f"{w} has unknown key(s) {sorted(extra)}; the keys are {sorted(_KEYS)}")
    for key in ("frame", "cam_from_target"):
        if key not in block:
            raise ValueError(f"{w}.{key} is missing")
    _text(f"{w}.frame", block["frame"])
    if "units" in block:
        _text(f"{w}.units", block["units"])
    _entries(f"{w}.cam_from_target", block["cam_from_target"], "image", True)
    if "cam_from_rig" in block:
        _entries(f"{w}.cam_from_rig", block["cam_from_rig"], "camera", False)
    return block


@dataclass(frozen=True, eq=False)
class CameraCalibration:
    """A camera file read with its calibration block (:func:`load_calibration`).

    Attributes:
        camera: the camera (as :func:`raycam.models.load_camera` returns it).
        frame: the description of the camera frame; None for a file without the block.
        units: the length unit of the translations, or None.
        image_names: (V,) the images, in file order.
        cam_from_target: (V,) batch of poses ``x_cam = R x_target + t``; NaN where not posed.
        posed: (V,) bool.
        rig_cameras: (G,) labels of the rig's cameras (empty when not a rig).
        cam_from_rig: (G,) batch of poses ``x_cam_k = R x_rig + t``, or None when not a rig.
        metadata: the file's free ``metadata`` (empty when it has none).
    """

    camera: Any
    frame: str | None
    units: str | None
    image_names: tuple[str, ...]
    cam_from_target: Any
    posed: NDArray[np.bool_]
    rig_cameras: tuple[int, ...] = ()
    cam_from_rig: Any = None
    metadata: dict = field(default_factory=dict)

    def pose(self, image: str):
        """The :class:`~raycam.geometry.Pose` ``cam_from_target`` of the image named ``image``.

        Raises:
            KeyError: no such image, or it was not posed.
        """
        from ..geometry import Pose

        if image not in self.image_names:
            raise KeyError(f"CameraCalibration.pose: no image {image!r}; the file has {len(self.image_names)}")
        j = self.image_names.index(image)
        if not self.posed[j]:
            raise KeyError(f"CameraCalibration.pose: image {image!r} was not posed")
        return Pose(self.cam_from_target.R[j], self.cam_from_target.t[j], check=False)


def _pose_entries(func: str, arg: str, label: str, keys: Sequence, R, t, posed) -> list[dict]:
    from .._validate import as_float_array
    from ..geometry import so3_log

    n = len(keys)
    R = as_float_array(func, f"{arg}.R", R, (n, 3, 3), finite=False)
    t = as_float_array(func, f"{arg}.t", t, (n, 3), finite=False)
    posed = np.isfinite(R).all(axis=(1, 2)) & np.isfinite(t).all(axis=1) if posed is None else np.asarray(posed, bool)
    if posed.shape != (n,):
        raise ValueError(f"{func}: posed must have shape ({n},), got {posed.shape}")
    out = []
    for j, k in enumerate(keys):
        if posed[j]:
            if not (np.isfinite(R[j]).all() and np.isfinite(t[j]).all()):
                raise ValueError(f"{func}: {arg} row {j} ({k!r}) is marked posed but is not finite")
            err = np.abs(R[j].T @ R[j] - np.eye(3)).max()
            if err > 1e-6 or np.linalg.det(R[j]) < 0:
                raise ValueError(f"{func}: {arg} row {j} ({k!r}) is not a rotation (|R^T R - I| = {err:.1e}, "
                                 f"det {np.linalg.det(R[j]):+.3f})")
            out.append({label: k, "rotvec": so3_log(R[j]).tolist(), "t": t[j].tolist()})
        else:
            out.append({label: k, "rotvec": None, "t": None})
    return out


def _as_rt(func: str, name: str, cam_from: Any) -> tuple[ArrayLike, ArrayLike]:
    if hasattr(cam_from, "R") and hasattr(cam_from, "t"):
        return cam_from.R, cam_from.t
    if not isinstance(cam_from, (tuple, list)) or len(cam_from) != 2:  # None said "cannot unpack NoneType"
        raise TypeError(f"{func}: {name} must be a Pose batch or a pair (R (V,3,3), t (V,3)), "
                        f"got {type(cam_from).__name__}")
    R, t = cam_from
    return R, t


def save_calibration(path: str | os.PathLike, camera, *, frame: str, image_names: Sequence[str],
                     cam_from_target, posed: ArrayLike | None = None, units: str | None = None,
                     rig_cameras: Sequence[int] | None = None, cam_from_rig=None,
                     metadata: dict | None = None) -> None:
    """Write ``camera`` (any raycam camera with ``save``) with a calibration block, atomically.

    Args:
        path: the camera file (``*.json``; a sidecar goes beside it as the camera writes it).
        camera: the camera.
        frame: what the camera frame is (e.g. "centre at the origin, axes of the best-fitting
            pinhole"); required, so that a reader knows what the poses are relative to.
        image_names: (V,) unique image names.
        cam_from_target: (V,) poses, a :class:`~raycam.geometry.Pose` batch or ``(R (V,3,3),
            t (V,3))``; rows that are NaN (or False in ``posed``) are written as not posed.
        posed: (V,) bool, default: the finite rows.
        units: the length unit of the translations (the calibration object's).
        rig_cameras: (G,) labels of a rig's cameras; with ``cam_from_rig`` (G,) poses.
        metadata: JSON-ready entries added to the file's free ``metadata`` (over the camera's
            own, e.g. a GenericCamera's); every camera type keeps them in the file
            (:attr:`CameraCalibration.metadata`).

    Raises:
        ValueError: a bad frame, names, poses or rig, naming the argument.
    """
    from .camera_file import read_camera_file, write_camera_file

    func = "save_calibration"
    names = list(image_names)
    block: dict[str, Any] = {"frame": frame}
    if units is not None:
        block["units"] = units
    block["cam_from_target"] = _pose_entries(func, "cam_from_target", "image", names, *_as_rt(func, "cam_from_target", cam_from_target), posed)
    if (rig_cameras is None) != (cam_from_rig is None):
        raise ValueError(f"{func}: rig_cameras and cam_from_rig go together, got only one of them")
    if rig_cameras is not None:
        labels = [int(k) if isinstance(k, (int, np.integer)) and not isinstance(k, bool) else k for k in rig_cameras]
        block["cam_from_rig"] = _pose_entries(func, "cam_from_rig", "camera", labels, *_as_rt(func, "cam_from_rig", cam_from_rig),
                                              np.ones(len(labels), bool))
    check_calibration_block(func, block)
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    # the camera writes its own file into a private folder; the final file is then written once,
    # with the block, so a crash leaves the previous file or the complete new one
    from .._atomic import _tmp_prefix, sweep_temporaries

    sweep_temporaries(parent, path.name)
    tmp = Path(tempfile.mkdtemp(dir=parent, prefix=_tmp_prefix(path), suffix=".tmp"))
    try:
        camera.save(tmp / path.name)
        header, arrays = read_camera_file(tmp / path.name)
        header = {k: v for k, v in header.items() if k not in ("format_version", "arrays", "provenance")}
        header["calibration"] = block
        if metadata:
            header["metadata"] = {**header.get("metadata", {}), **metadata}
        write_camera_file(path, header, arrays)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def load_calibration(path: str | os.PathLike) -> CameraCalibration:
    """Read a camera file with its calibration block (see the module docstring).

    A file without the block loads too: ``frame`` and ``units`` are None, no images, no rig.

    Raises:
        FileNotFoundError, ValueError: as :func:`raycam.models.load_camera`; a damaged block
            is a ValueError naming the field.
    """
    from ..geometry import Pose, so3_exp
    from ..models import load_camera
    from .camera_file import read_camera_file

    header = read_camera_file(path)[0]  # checks the block
    camera = load_camera(path)
    block = header.get("calibration")
    meta = header.get("metadata") if isinstance(header.get("metadata"), dict) else {}
    if block is None:
        return CameraCalibration(camera, None, None, (), Pose(np.zeros((0, 3, 3)), np.zeros((0, 3)), check=False),
                                 np.zeros(0, bool), metadata=meta)

    def poses(entries):
        n = len(entries)
        R, t = np.full((n, 3, 3), np.nan), np.full((n, 3), np.nan)
        ok = np.array([e["rotvec"] is not None for e in entries], bool)
        if ok.any():
            R[ok] = so3_exp(np.array([e["rotvec"] for e in entries if e["rotvec"] is not None], float))
            t[ok] = np.array([e["t"] for e in entries if e["t"] is not None], float)
        return Pose(R, t, check=False), ok

    targets, posed = poses(block["cam_from_target"])
    rig = block.get("cam_from_rig")
    rig_pose = poses(rig)[0] if rig is not None else None
    return CameraCalibration(camera, block["frame"], block.get("units"),
                             tuple(e["image"] for e in block["cam_from_target"]), targets, posed,
                             tuple(e["camera"] for e in rig) if rig is not None else (), rig_pose, meta)
