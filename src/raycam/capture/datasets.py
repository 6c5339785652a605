"""Loaders for real third-party calibration data sets (corner detections on known targets).

The data live outside the package (``../shared/data/real`` beside a raycam checkout, or the
folder named by the environment variable ``RAYCAM_REAL_DATA``); nothing is downloaded. Each
loader returns a :class:`TargetDataset`: per view, the detected corner pixels and the matching
target points in the target's own frame.

Pixel convention: raycam puts (0, 0) at the centre of the top-left pixel. Bouguet's toolbox
and OCamCalib/Mei store MATLAB-style coordinates; the loaders return them unchanged and state
the convention in ``TargetDataset.pixel_convention``; the tests settle it by reprojection
(see tests/capture/test_datasets.py).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .._validate import parse_image_side, read_input_file, read_input_json, read_input_text

__all__ = [
    "TargetView",
    "TargetDataset",
    "real_data_dir",
    "load_bouguet_mono",
    "load_bouguet_stereo",
    "load_babelcalib",
    "load_ocamcalib",
]


@dataclass(frozen=True)
class TargetView:
    """One image of a calibration target.

    Attributes:
        image: file name of the image (relative to the data set folder).
        pixels: (N,2) detected corners (u, v).
        points: (N,3) the matching target points in the target frame (z = 0 for a plane).
        point_ids: (N,) int, the index of each target point in ``TargetDataset.target_points``.
    """

    image: str
    pixels: NDArray[np.float64]
    points: NDArray[np.float64]
    point_ids: NDArray[np.int64]


@dataclass(frozen=True)
class TargetDataset:
    """A set of views of one target seen by one camera.

    Attributes:
        name: data set name.
        width, height: image size in pixels.
        views: the views, in file order.
        target_points: (M,3) every point of the target, in the target frame.
        unit: unit of the target coordinates ("mm", "cm").
        pixel_convention: how the source stores pixel coordinates.
        folder: where the files are.
        reference: a reference calibration shipped with the data (source-specific dict), or None.
    """

    name: str
    width: int
    height: int
    views: list[TargetView]
    target_points: NDArray[np.float64]
    unit: str
    pixel_convention: str
    folder: Path
    reference: dict | None = field(default=None)

    @property
    def n_observations(self) -> int:
        return sum(len(v.point_ids) for v in self.views)

    def __repr__(self) -> str:
        return (f"TargetDataset({self.name!r}: {len(self.views)} views, {self.n_observations} corners, "
                f"{self.width}x{self.height} px, target of {len(self.target_points)} points in {self.unit})")


def real_data_dir(root: str | os.PathLike | None = None) -> Path:
    """The folder of real data sets: ``root``, else ``$RAYCAM_REAL_DATA``, else
    ``../shared/data/real`` relative to the current directory or the package's checkout.

    Raises:
        FileNotFoundError: if none exists (the message lists where it looked).
    """
    candidates = []
    if root is not None:
        candidates.append(Path(root))
    elif os.environ.get("RAYCAM_REAL_DATA"):
        candidates.append(Path(os.environ["RAYCAM_REAL_DATA"]))
    else:
        candidates.append(Path.cwd().parent / "shared" / "data" / "real")
        candidates.append(Path(__file__).resolve().parents[3].parent / "shared" / "data" / "real")
    for c in candidates:
        if c.is_dir():
            return c
    raise FileNotFoundError("real data not found; looked in " + ", ".join(str(c) for c in candidates)
                            + " (give the folder: --root DIR on the command line, root= in Python, or set RAYCAM_REAL_DATA)")


def _grid_views(folder: Path, file: str, func: str) -> tuple[list[TargetView], NDArray[np.float64], dict]:
    raw = read_input_json(func, folder / file)
    views = []
    all_points: dict[tuple, int] = {}
    for v in raw["views"]:
        px = np.asarray(v["corners_px"], dtype=np.float64).reshape(-1, 2)
        P = np.asarray(v["object_points_mm"], dtype=np.float64).reshape(-1, 3)
        if len(px) != len(P):
            raise ValueError(f"{folder / file}: view {v['image']} has {len(px)} corners but {len(P)} points")
        ids = np.array([all_points.setdefault(tuple(np.round(p, 9)), len(all_points)) for p in P], dtype=np.int64)
        views.append(TargetView(v["image"], px, P, ids))
    target = np.array(list(all_points.keys()), dtype=np.float64).reshape(-1, 3)
    return views, target, raw


def load_bouguet_mono(root: str | os.PathLike | None = None) -> TargetDataset:
    """Bouguet's first calibration example: 25 views of a 30 mm checkerboard, 640x480, with the
    toolbox's reference intrinsics (``reference['20img']``, ``reference['25img']``)."""
    folder = real_data_dir(root) / "bouguet_calib_example_mono"
    views, target, raw = _grid_views(folder, "corners.json", "load_bouguet_mono")
    ref = read_input_json("load_bouguet_mono", folder / "reference_calibration.json")
    w, h = raw["image_size_wh"]
    return TargetDataset("bouguet_calib_example_mono", int(w), int(h), views, target, "mm",
                         raw.get("pixel_convention", "Bouguet toolbox"), folder, ref)


def load_bouguet_stereo(root: str | os.PathLike | None = None) -> tuple[TargetDataset, TargetDataset]:
    """Bouguet's stereo example (the OpenCV left/right images): (left, right) data sets with
    the stereo reference (``reference['stereo_results']``: X_right = R(om) X_left + T, mm)."""
    folder = real_data_dir(root) / "bouguet_stereo_example"
    ref = read_input_json("load_bouguet_stereo", folder / "reference_calibration.json")
    out = []
    for side in ("left", "right"):
        views, target, raw = _grid_views(folder, f"corners_{side}.json", "load_bouguet_stereo")
        w, h = raw.get("image_size_wh", (640, 480))
        out.append(TargetDataset(f"bouguet_stereo_example/{side}", int(w), int(h), views, target, "mm",
                                 raw.get("pixel_convention", "Bouguet toolbox"), folder, ref))
    return out[0], out[1]


def load_ocamcalib(name: str = "VMRImage", root: str | os.PathLike | None = None) -> TargetDataset:
    """Catadioptric sample sets with corners: ``"VMRImage"`` (1024x768) or
    ``"Mei_paracatadioptric"`` (1280x1024). No reference calibration ships with them."""
    files = {"VMRImage": ("VMRImage", "VMRImagePts.corners.json", (1024, 768)),
             "Mei_paracatadioptric": ("Mei_paracatadioptric", "imgParaPts.corners.json", (1280, 1024))}
    if name not in files:
        raise ValueError(f"load_ocamcalib: name must be one of {', '.join(map(repr, files))}, got {name!r}")
    sub, file, (w, h) = files[name]
    folder = real_data_dir(root) / "ocamcalib_catadioptric" / sub
    views, target, raw = _grid_views(folder, file, "load_ocamcalib")
    return TargetDataset(f"ocamcalib/{name}", w, h, views, target, "mm",
                         raw.get("pixel_convention", "undocumented (MATLAB)"), folder, None)


def orpc_header(path: Path, lines: list[str], func: str = "load_babelcalib") -> dict[str, str]:
    """The five ``key: value`` header lines of a BabelCalib ``.orpc`` file, checked: ValueError
    naming the file and the line (a truncated or foreign file said only what Python's dict or
    int said); width and height are image sides (1 to 2^20 pixels)."""
    header = {}
    for k, line in enumerate(lines[:5]):
        key, sep, value = line.partition(":")
        if not sep:
            raise ValueError(f"{func}: {path}: line {k + 1} must be a 'key: value' header line, got {line[:40]!r}")
        header[key.strip()] = value.strip()
    for key in ("filename", "width", "height", "num_corners"):
        if key not in header:
            raise ValueError(f"{func}: {path}: the header lacks {key!r} (an .orpc file starts with filename, width, "
                             "height, num_corners, encoding)")
    for key in ("width", "height"):
        parse_image_side(func, f"{path}: the header's {key}", header[key])
    if not header["num_corners"].isdigit():
        raise ValueError(f"{func}: {path}: the header's num_corners must be a non-negative integer, "
                         f"got {header['num_corners'][:40]!r}")
    return header


def read_orpc(path: Path, func: str = "load_babelcalib"):
    """One ``.orpc`` file, read once (:func:`raycam._validate.read_input_text`: a pipe, a folder,
    an empty file or one that is not UTF-8 is a named error): its header, image name, and per
    corner the board id, the point id and the pixel (each number finite, or the line is named)."""
    lines = read_input_text(func, path).splitlines()
    header = orpc_header(path, lines, func)
    n = int(header["num_corners"])
    body = lines[5:5 + n]
    rows = np.zeros((len(body), 5))
    for k, line in enumerate(body):
        try:
            rows[k] = [float(x) for x in line.split(",")]
        except ValueError:
            rows[k] = np.nan
        if not np.isfinite(rows[k]).all():  # text, too few fields, or a number that overflows (1e999)
            raise ValueError(f"{func}: {path}: line {k + 6} must be 5 comma-separated numbers "
                             f"(board_id, point_id, flag, x, y), each finite, got {line[:60]!r}")
    if len(rows) != n:
        raise ValueError(f"{func}: {path}: header says {n} corners, found {len(rows)} (a truncated file?)")
    return header, header["filename"], rows[:, 0].astype(np.int64), rows[:, 1].astype(np.int64), rows[:, 3:5]


def load_babelcalib(subset: str = "ov_plane", split: str = "train",
                    root: str | os.PathLike | None = None) -> TargetDataset:
    """BabelCalib's OV fisheye (1280x800): ``subset`` "ov_plane" (one AprilTag checkerboard) or
    "ov_cube" (4 boards on a cube, each placed by its pose in the target frame); ``split``
    "train" or "test". Corners come from the ``.orpc`` files (0-based pixels); the target
    geometry from BabelCalib's parsed ``.mat`` (board points and board poses, unit cm)."""
    import scipy.io

    if subset not in ("ov_plane", "ov_cube"):
        raise ValueError(f"load_babelcalib: subset must be 'ov_plane' or 'ov_cube', got {subset!r}")
    if split not in ("train", "test"):
        raise ValueError(f"load_babelcalib: split must be 'train' or 'test', got {split!r}")
    folder = real_data_dir(root) / "babelcalib_ov_fisheye" / subset
    mat = scipy.io.loadmat(io.BytesIO(read_input_file("load_babelcalib", folder / f"{split}.mat")),
                           squeeze_me=True, struct_as_record=False)
    boards = np.atleast_1d(mat["boards"])
    # board b (0-based) has points X_b (2,K) on its plane; its pose Rt_b maps them into the target frame
    board_points, offsets = [], [0]
    for b in boards:
        X = np.asarray(b.X, dtype=np.float64)
        Rt = np.asarray(b.Rt, dtype=np.float64).reshape(3, 4)
        P = np.c_[X.T, np.zeros(X.shape[1])] @ Rt[:, :3].T + Rt[:, 3]
        board_points.append(P)
        offsets.append(offsets[-1] + len(P))
    target = np.concatenate(board_points)
    # the .orpc board id b indexes BabelCalib's board list (its .mat uses b + 1)
    views = []
    for f in sorted((folder / "corners" / split).glob("*.orpc")):
        _, name, board_id, point_id, px = read_orpc(f)
        if board_id.size and (board_id.max() >= len(boards) or point_id.max() >= max(np.diff(offsets))):
            raise ValueError(f"{f}: board or point ids out of range of {folder / (split + '.mat')}")
        ids = np.asarray(offsets)[board_id] + point_id
        views.append(TargetView(f"corners/{split}/{Path(name).name}", px, target[ids], ids.astype(np.int64)))
    w, h = int(np.asarray(mat["imgsize"])[1]), int(np.asarray(mat["imgsize"])[0])
    return TargetDataset(f"babelcalib/{subset}/{split}", w, h, views, target, "cm",
                         "0-based pixels as in the .orpc files", folder, None)
