"""The data the calibration figures draw, read tolerantly from a calibration output folder.

:func:`load_calibration_dir` reads ``DIR/camera.json`` (any raycam camera file) and
``DIR/report.json`` and returns a :class:`CalibrationData`. The report's layout is read
loosely, so that small changes of the engine's file do not break the figures. Views are
looked for under ``views`` (or ``images``); in each view:

- ``name`` (or ``image``);
- observed pixels: ``pixels`` / ``observed`` / ``corners_px`` (N,2);
- target points: ``points`` / ``object_points`` (N,3);
- residuals: ``residuals`` / ``residuals_px`` (N,2), else ``reprojected`` / ``projected``
  (N,2) minus the pixels, else computed from the camera and the pose;
- pose ``cam_from_target`` (or ``pose``): {"R": 3x3, "t": 3} or {"rvec"/"rotvec", "tvec"/"t"}
  or a 6-vector ``rt`` (rotation vector then translation) or a 3x4 [R|t].

``held_out`` / ``test`` flags on a view mark it as not used for calibration. A corners file
(``DIR/corners.json`` or the ``corners`` path named in the report) fills in pixels and points
that the report leaves out. Build a :class:`CalibrationData` directly to draw data held in
Python.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._validate import read_input_json

__all__ = ["ViewData", "CalibrationData", "load_calibration_dir", "pose_from_json"]


@dataclass
class ViewData:
    """One image: observed pixels (N,2), target points (N,3) or None, residuals (N,2)
    (reprojected - observed, px) or None, pose (R (3,3), t (3,)) ``cam_from_target`` or None."""

    name: str
    pixels: NDArray[np.float64]
    points: NDArray[np.float64] | None = None
    residuals: NDArray[np.float64] | None = None
    pose: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    held_out: bool = False


@dataclass
class CalibrationData:
    """What the figures draw: image size, views, the camera (or None) and the report's ray
    uncertainty grid (or None)."""

    width: int
    height: int
    views: list[ViewData]
    camera: object | None = None
    title: str = ""
    warnings: list[str] = field(default_factory=list)
    ray_uncertainty: dict | None = None  # report.json's ``ray_uncertainty`` entry
    units: str = ""  # of the board points and the poses (report or corners file), "" if unknown

    def fill_residuals(self) -> None:
        """Residuals from the camera and the poses where the report has none."""
        if self.camera is None:
            return
        for v in self.views:
            if v.residuals is None and v.pose is not None and v.points is not None and len(v.points):
                R, t = v.pose
                res = self.camera.project(v.points @ R.T + t)
                pix, ok = res[0], res[1]
                r = pix - v.pixels
                r[~ok] = np.nan
                v.residuals = r


def _first(d: dict, *keys):
    for k in keys:
        if k in d and d[k] is not None:
            return d[k]
    return None


def pose_from_json(p) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
    """(R, t) from the pose layouts listed in the module docstring, or None."""
    from ..geometry.poses import so3_exp

    if p is None:
        return None
    if isinstance(p, dict):
        R = _first(p, "R", "rotation")
        t = _first(p, "t", "tvec", "translation")
        rv = _first(p, "rvec", "rotvec", "r")
        if R is not None and np.shape(R) == (3, 3) and t is not None:
            return np.asarray(R, float), np.asarray(t, float).reshape(3)
        if rv is not None and t is not None:
            return so3_exp(np.asarray(rv, float).reshape(3)), np.asarray(t, float).reshape(3)
        rt = _first(p, "rt", "rt_cam_target")
        return pose_from_json(rt)
    try:
        a = np.asarray(p, float)
    except (TypeError, ValueError):
        return None
    if a.shape == (6,):
        return so3_exp(a[:3]), a[3:]
    if a.shape == (3, 4):
        return a[:, :3], a[:, 3]
    if a.shape == (4, 4):
        return a[:3, :3], a[:3, 3]
    return None


def _array(v, cols: int) -> NDArray[np.float64] | None:
    if v is None:
        return None
    a = np.asarray(v, float)
    return a.reshape(-1, cols) if a.size % cols == 0 else None


def load_calibration_dir(folder: str | Path) -> CalibrationData:
    """Read DIR/camera.json, DIR/report.json (and DIR/corners.json) as :class:`CalibrationData`.

    Raises:
        FileNotFoundError: neither a report nor a corners file in the folder.
        ValueError: a report that is not JSON.
    """
    from ..io.corners import load_corners
    from ..models import load_camera

    folder = Path(folder)
    camera, warnings = None, []
    if (folder / "camera.json").is_file():
        try:
            camera = load_camera(folder / "camera.json")
        except (ValueError, OSError) as exc:
            warnings.append(f"camera.json not read: {exc}")
    report: dict = {}
    if (folder / "report.json").is_file():
        report = read_input_json("show", folder / "report.json")
    if report.get("rig") is True:  # raycam calibrate --corners FILE --rig: one camera file per camera
        files = sorted(q.name for q in folder.glob("camera_*.json"))
        raise ValueError(f"show: {folder} is a rig calibration ({', '.join(files) or 'no camera file'}): its figure "
                         "is raycam show rig (raycam.viz.rig_figure); load one camera's file with raycam.load_calibration")
    corners_path = folder / "corners.json"
    named = report.get("corners") if isinstance(report.get("corners"), str) else None
    if named and (folder / named).is_file():
        corners_path = folder / named
    corners = load_corners(corners_path) if corners_path.is_file() else None
    if not report and corners is None:
        raise FileNotFoundError(f"show: {folder} holds neither report.json nor corners.json")
    if camera is None and corners is None and isinstance(report.get("models"), dict):
        figure = ", whose figure is its coverage.png" if (folder / "coverage.png").is_file() else ""
        raise ValueError(f"show: {folder} is a per-pixel calibration (raycam calibrate-dataset, or raycam calibrate "
                         f"without --corners or --images){figure}; raycam show draws corner calibrations")
    raw_views = _first(report, "views", "images") or []
    by_name = {v.name: v for v in corners.views} if corners is not None else {}
    views = []
    for i, rv in enumerate(raw_views if isinstance(raw_views, list) else []):
        if not isinstance(rv, dict):
            continue
        name = str(_first(rv, "name", "image") or f"view{i}")
        cv = by_name.get(name) or (corners.views[i] if corners is not None and i < len(corners.views) else None)
        px = _array(_first(rv, "pixels", "observed", "corners_px"), 2)
        pts = _array(_first(rv, "points", "object_points"), 3)
        if px is None and cv is not None:
            px, pts = np.asarray(cv.pixels), np.asarray(cv.points) if pts is None else pts
        if px is None:
            continue
        res = _array(_first(rv, "residuals", "residuals_px"), 2)
        proj = _array(_first(rv, "reprojected", "projected"), 2)
        if res is None and proj is not None and len(proj) == len(px):
            res = proj - px
        if res is not None and len(res) != len(px):
            res = None
        pose = pose_from_json(_first(rv, "cam_from_target", "pose"))
        held = bool(_first(rv, "held_out", "test") or False)
        views.append(ViewData(name, px, pts, res, pose, held))
    if not views and corners is not None:
        views = [ViewData(v.name, np.asarray(v.pixels), np.asarray(v.points)) for v in corners.views]
    size = _first(report, "image_size")
    if size is not None:
        w, h = int(size[0]), int(size[1])
    elif camera is not None:
        w, h = camera.width, camera.height
    elif corners is not None:
        w, h = corners.image_size
    else:
        raise ValueError(f"show: no image size in {folder} (report image_size, camera or corners)")
    ru = report.get("ray_uncertainty")
    data = CalibrationData(w, h, views, camera, title=str(folder.name), warnings=warnings,
                           ray_uncertainty=ru if isinstance(ru, dict) else None,
                           units=str(report.get("units") or (corners.units if corners is not None else "") or ""))
    data.fill_residuals()
    return data
