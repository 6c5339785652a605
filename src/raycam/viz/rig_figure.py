"""The figure of a rig calibration (``raycam calibrate --corners FILE --rig``): the cameras in the rig frame.

``raycam show rig DIR`` (and ``raycam show all DIR`` on a rig's folder) reads DIR/report.json
(every camera's ``cam_from_rig``, every frame's ``rig_from_target``) and DIR/corners.json (the
target points of each frame's views) and draws, in 3D in the rig frame (camera 0's): each
camera's centre, its x y z axes and its name, and the boards at the posed frames, faint, for
scale. Axes in true proportions, as the poses figure of one camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._validate import read_input_json
from ..geometry import Pose

__all__ = ["RigData", "is_rig_dir", "load_rig_dir", "rig_figure"]


@dataclass(frozen=True, eq=False)
class RigData:
    """What the rig figure draws.

    Attributes:
        title: the folder's name.
        names: (K,) camera names.
        cam_from_rig: (K,) poses (x_cam = R x_rig + t).
        boards: per posed frame, (N,3) its target points in the rig frame.
        units: the length unit.
        status: the calibration's status.
    """

    title: str
    names: tuple[str, ...]
    cam_from_rig: Pose
    boards: list[NDArray[np.float64]]
    units: str
    status: str


def _report(folder: Path) -> dict | None:
    path = folder / "report.json"
    if not path.is_file():
        return None
    report = read_input_json("show", path)
    return report if isinstance(report, dict) else None


def is_rig_dir(folder: str | Path) -> bool:
    """Whether ``folder`` holds a rig calibration (its report.json says ``"rig": true``)."""
    report = _report(Path(folder))
    return report is not None and report.get("rig") is True


def _pose(func: str, where: str, entry) -> Pose | None:
    if entry is None:
        return None
    try:
        rv, t = np.asarray(entry["rotvec"], float), np.asarray(entry["t"], float)
    except (TypeError, KeyError, ValueError):
        rv = t = np.zeros(0)
    if rv.shape != (3,) or t.shape != (3,) or not (np.isfinite(rv).all() and np.isfinite(t).all()):
        raise ValueError(f"{func}: {where} must be {{\"rotvec\": [3 numbers], \"t\": [3 numbers]}}")
    return Pose.from_rotvec(rv, t)


def load_rig_dir(folder: str | Path) -> RigData:
    """The cameras and posed boards of a rig calibration's folder (module docstring).

    Raises:
        ValueError: not a rig's folder, or a camera without its ``cam_from_rig`` (named).
    """
    from ..io.corners import load_rig_corners

    folder = Path(folder)
    report = _report(folder)
    if report is None or report.get("rig") is not True:
        raise ValueError(f"show: {folder} is not a rig calibration (its report.json has no \"rig\": true; "
                         "raycam calibrate --corners FILE --rig writes one)")
    cams = report.get("cameras")
    if not isinstance(cams, list) or not cams or not all(isinstance(c, dict) for c in cams):
        raise ValueError(f"show: {folder / 'report.json'}: cameras must be a list of the rig's cameras")
    names = tuple(str(c.get("name", k)) for k, c in enumerate(cams))
    poses = [_pose("show", f"cameras[{k}].cam_from_rig", c.get("cam_from_rig")) for k, c in enumerate(cams)]
    missing = [n for n, p in zip(names, poses) if p is None]
    if missing:
        raise ValueError(f"show: {folder}: camera(s) {', '.join(map(repr, missing))} have no cam_from_rig "
                         f"(the rig's status is {report.get('status')!r})")
    boards = []
    frames = report.get("frames") if isinstance(report.get("frames"), list) else []
    if (folder / "corners.json").is_file() and frames:
        rig = load_rig_corners(folder / "corners.json")
        by_frame = dict(zip(rig.frames, rig.frame_views()))
        for k, f in enumerate(frames):
            if not isinstance(f, dict) or not f.get("posed") or f.get("name") not in by_frame:
                continue
            pose = _pose("show", f"frames[{k}].rig_from_target", f.get("rig_from_target"))
            points = [rig.views[j].points for j in by_frame[f["name"]]]
            if pose is not None and points:
                P = np.unique(np.concatenate(points), axis=0)
                boards.append(pose.apply(P) if len(P) else P)
    return RigData(folder.resolve().name, names, Pose(np.stack([p.R for p in poses]), np.stack([p.t for p in poses]),
                                                       check=False),
                   boards, str(report.get("units") or ""), str(report.get("status", "")))


def rig_figure(data: RigData, path: str | Path | None) -> Path:
    """3D, rig frame: each camera's centre (a dot), its x y z axes (red, green, blue) and its
    name; the boards at the posed frames as grey dots. Written as :mod:`raycam.viz.calib_figures`' figures."""
    from .calib_figures import _finish, camera_frame_axes, plot_xyz, scene_box
    from .coverage import _pyplot

    plt = _pyplot()
    centres = data.cam_from_rig.center  # (K,3) in the rig frame
    fig = plt.figure(figsize=(8.5, 7.5))
    ax = fig.add_subplot(projection="3d", computed_zorder=False)

    xyz = plot_xyz  # the rig frame is camera 0's
    boards = [b for b in data.boards if len(b)]
    for P in boards:
        ax.scatter(*xyz(P), s=1, color="0.6", depthshade=False)
    span = float(np.ptp(centres, axis=0).max()) if len(centres) > 1 else 0.0
    scene = float(np.ptp(np.concatenate([centres, *boards]), axis=0).max())
    # the axes: a third of the baseline, and long enough to be seen beside boards far away
    L = max(0.35 * span, 0.1 * scene) or 1.0
    axes_ends = [centres[k] + data.cam_from_rig.R[k] * L for k in range(len(centres))]  # rows: the camera's axes
    lo, hi = scene_box(np.concatenate([centres, *axes_ends, *boards]))
    cmap = plt.get_cmap("tab10")
    for k, (name, c) in enumerate(zip(data.names, centres)):
        ax.scatter(*xyz(c), s=40, color=cmap(k % 10), marker="o", depthshade=False, zorder=5)
        for end, col, axis in zip(axes_ends[k], ("r", "g", "b"), "xyz"):
            x, y, z = xyz(np.array([c, end]))
            ax.plot(x, y, z, color=col, lw=2.0, zorder=4)
            if k == 0:
                ax.text(x[1], y[1], z[1], axis, color=col, fontsize=8, fontweight="bold")
        # the name below the centre, past the end of its y axis (down): clear of the x and z axes
        ax.text(*[a[0] for a in xyz(c + 1.3 * L * data.cam_from_rig.R[k][1])], f"{k}: {name}", fontsize=9,
                ha="center", va="top", zorder=6,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec=cmap(k % 10), lw=0.8, alpha=0.9))
    camera_frame_axes(ax, lo, hi, data.units)
    base = "" if len(centres) < 2 else \
        f"; camera 1 at {np.linalg.norm(centres[1] - centres[0]):.4g}{' ' + data.units if data.units else ''} from camera 0"
    ax.set_title(f"{data.title}: a rig of {len(centres)} cameras in the rig frame (camera 0's){base}\n"
                 f"(dots: the camera centres, with their x y z axes in red, green, blue; grey: the boards of "
                 f"{len(boards)} posed frames)", fontsize=9)
    return _finish(fig, path)
