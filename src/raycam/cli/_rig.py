"""``raycam calibrate --corners FILE --rig``: a rig of cameras from a rig corners file.

The file names each view's camera and groups the views of one instant by ``frame``
(:mod:`raycam.io.corners`). The cameras' images are put side by side
(:meth:`~raycam.io.corners.RigCorners.composite`) and calibrated by
:func:`raycam.calibrate_rig_corners`; what is written uses the file's own names:

    camera_<name>.json     one per camera (raycam.load_camera), in that camera's own frame, with
                           its calibration block: cam_from_target of each of its views and the
                           rig's cam_from_rig (camera 0, the first camera named, gives the rig frame)
    report.json            status, every camera's cam_from_rig and start, every frame's
                           rig_from_target, every view's RMS
    corners.json           the rig corners file calibrated from
"""

from __future__ import annotations

import re
import time
import warnings
from pathlib import Path

import numpy as np

#: the central models a rig's cameras take (``auto`` compares non-central ones, which a rig's piece cannot be)
RIG_MODELS = ("spline", "opencv8", "opencv5", "kannala-brandt", "unified", "unified-nodist")
_SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")


def camera_files(names) -> list[str]:
    """The file of each camera: ``camera_<name>.json`` where every name is a plain, distinct
    file name (letters, digits, ``._-``; case-insensitively distinct), else ``camera_<k>.json``."""
    plain = all(_SAFE_NAME.fullmatch(n) for n in names) and len({n.lower() for n in names}) == len(names)
    return [f"camera_{n if plain else k}.json" for k, n in enumerate(names)]


def _pose_entry(R, t) -> dict | None:
    from ..geometry import so3_log

    if not (np.isfinite(R).all() and np.isfinite(t).all()):
        return None
    return {"rotvec": so3_log(R).tolist(), "t": np.asarray(t, float).tolist()}


def _cam_from_target(cal, rig, k: int, views):
    """``cam_from_target`` of camera ``k`` in ``views`` (its own): ``cam_from_rig[k] @ rig_from_target``."""
    return cal.camera.cam_from_rig[int(k)] @ cal.rig_from_target[rig.frame_index[views]]


def _view_errors(cal, rig) -> list[float]:
    """(V,) RMS pixel error of each view of the file through its own camera (NaN: not posed)."""
    out = [float("nan")] * len(rig.views)
    if cal.camera is None:
        return out
    for k, cam in enumerate(cal.camera.cameras):
        mine = np.flatnonzero(rig.camera_index == k)
        for j, pose in zip(mine, _cam_from_target(cal, rig, k, mine)):
            v = rig.views[j]
            if not cal.posed[rig.frame_index[j]] or not len(v):
                continue
            q, ok = cam.project(pose.apply(v.points))
            err = np.where(ok, np.linalg.norm(q - v.pixels, axis=1), np.inf)
            out[j] = float(np.sqrt(np.mean(err ** 2)))
    return out


def rig_report(rig, cal=None) -> tuple[list[dict], list[dict]]:
    """report.json's ``frames`` and ``views`` of ``rig`` (calibrated by ``cal``; None: the file
    alone): the views of each frame grouped in one pass (a pass over every view per frame was
    quadratic: 1.2 s for a 4000-view file, benchmarks/bench_rig_load.py)."""
    posed = np.zeros(len(rig.frames), bool) if cal is None else cal.posed
    poses = [None] * len(rig.frames) if cal is None else \
        [_pose_entry(R, t) for R, t in zip(cal.rig_from_target.R, cal.rig_from_target.t)]
    errors = [float("nan")] * len(rig.views) if cal is None else _view_errors(cal, rig)
    frames = [{"name": name, "posed": bool(posed[f]), "rig_from_target": poses[f],
               "views": {rig.cameras[rig.camera_index[j]]: rig.views[j].name for j in sel}}
              for f, (name, sel) in enumerate(zip(rig.frames, rig.frame_views()))]
    views = [{"name": v.name, "camera": rig.cameras[k], "frame": rig.frames[f], "corners": len(v),
              "posed": bool(posed[f]), "rms_px": e}
             for v, k, f, e in zip(rig.views, rig.camera_index, rig.frame_index, errors)]
    return frames, views


def run_rig(args, dest: Path, model: str, say, t0: float, generated: str) -> int:
    """Calibrate the rig of ``args.corners`` and write the cameras, report.json and corners.json
    into ``dest`` (nothing when the calibration fails: exit status 1)."""
    from .._atomic import atomic_directory
    from ..calib.corners_rig import calibrate_rig_corners
    from ..io.calibration_file import save_calibration
    from ..io.corners import load_rig_corners, save_rig_corners
    from ._output import print_outcome, write_json

    rig = load_rig_corners(args.corners)
    composite = rig.composite()
    K = len(rig.cameras)
    sizes = ", ".join(f"{w}x{h}" for w, h in rig.camera_sizes) if len(set(rig.camera_sizes)) > 1 else \
        f"{rig.camera_sizes[0][0]}x{rig.camera_sizes[0][1]} each"
    say(f"{len(rig.views)} views of {K} cameras ({', '.join(rig.cameras)}) in {len(rig.frames)} frames, "
        f"{composite.n_corners} corners, {sizes}: calibrating the rig (model {model} per camera)")
    with warnings.catch_warnings():  # the same facts are in each camera's status, printed below
        warnings.simplefilter("ignore", UserWarning)
        cal = calibrate_rig_corners(composite, sub_images=rig.sub_images, model=model, camera_names=rig.cameras)
    files = camera_files(rig.cameras)
    cam_from_rig = cal.camera.cam_from_rig if cal.camera is not None else None
    cameras = []
    for k, name in enumerate(rig.cameras):
        start = cal.cameras[k] if k < len(cal.cameras) else None
        cameras.append({
            "name": name, "index": k, "file": files[k] if cal.success else None,
            "image_size": list(rig.camera_sizes[k]),
            "cam_from_rig": None if cam_from_rig is None else _pose_entry(cam_from_rig.R[k], cam_from_rig.t[k]),
            "start": None if start is None else {"status": start.status, "model": start.model,
                                                 "diagnosis": start.diagnosis}})
    frames, views = rig_report(rig, cal)
    report = {"generated_by": generated, "input": str(args.corners), "rig": True, "success": cal.success,
              "status": cal.status, "diagnosis": cal.diagnosis, "model": model, "units": rig.units,
              "rms_px": cal.rms_px, "rig_frame": f"the frame of camera 0 ({rig.cameras[0]!r}): x_cam = R x_rig + t",
              "cameras": cameras, "frames": frames, "views": views}
    out = Path(args.out)
    if cal.success:
        say(f"writing {out}/")
        with atomic_directory(dest) as target:  # the folder appears complete or not at all
            for k, name in enumerate(rig.cameras):
                mine = np.flatnonzero(rig.camera_index == k)
                f = rig.frame_index[mine]
                pose = _cam_from_target(cal, rig, k, mine)
                meta = {"image_size": list(rig.camera_sizes[k]), "units": rig.units, "model": model, "status": cal.status,
                        "rig_camera": name, "rig_camera_index": k, "rig_cameras": list(rig.cameras),
                        "generated_by": generated}
                save_calibration(target / files[k], cal.camera.cameras[k],
                                 frame=f"the camera frame of rig camera {k} ({name!r}): its centre at the origin, "
                                       "axes as its model's project() takes them (z its optical axis); "
                                       "cam_from_target maps the target's frame into it, cam_from_rig the rig "
                                       "frame (camera 0's) into each camera's",
                                 image_names=[rig.views[j].name for j in mine], cam_from_target=(pose.R, pose.t),
                                 posed=cal.posed[f], units=rig.units, rig_cameras=list(range(K)),
                                 cam_from_rig=cam_from_rig, metadata=meta)
            write_json(target / "report.json", report)
            save_rig_corners(target / "corners.json", rig)
    print(f"rig of {K} cameras ({', '.join(rig.cameras)}): {cal.status}: {cal.diagnosis}")
    if cal.success:
        print(f"  RMS {cal.rms_px:.3f} px over {int(cal.posed.sum())} of {len(rig.frames)} frames posed")
    for c in cameras:
        pose = c["cam_from_rig"]
        where = "" if pose is None else f"; cam_from_rig t = [{', '.join(f'{x:.4g}' for x in pose['t'])}] {rig.units}"
        start = c["start"] or {"status": "not run", "model": model}
        print(f"  camera {c['index']} {c['name']!r}: start {start['model']} {start['status']}{where}")
    return print_outcome(out, dest, time.perf_counter() - t0,
                         [*files, "report.json", "corners.json"] if cal.success else None)
