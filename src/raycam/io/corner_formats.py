"""Importers of the corner files other calibration tools write, to a :class:`CornerSet`.

Every importer returns pixels in raycam's convention, (0, 0) the centre of the top-left pixel;
the shift each source needs was settled on the real files in ``../shared/data/real`` by
refining the stored corners on their images with ``cv2.cornerSubPix`` (see
tests/io/test_corner_formats.py):

=================================  ==================================================  =========
source                             layout                                              shift
=================================  ==================================================  =========
BabelCalib ``.orpc`` (+ ``.dsc``)  ``board_id, point_id, flag, x, y`` per corner;      none
                                   the target from the ``.dsc`` (and ``.tp`` poses)
mrcal ``corners.vnl``              ``filename x y level`` per board point, row-major,  none
                                   ``-`` where missing; the board geometry is given
Mei / Bouguet ``gridInfo`` .mat    ``x{i}`` (2,N) pixels, ``X{i}`` (3,N) points        Mei -1,
                                   (Mei toolbox); ``x_i``, ``X_i`` (Bouguet)           Bouguet 0
OCamCalib ``Xp_abs``/``Yp_abs``    (N, n_images); Xp is the row, Yp the column          -1
OpenCV XML/YAML                    ``objectPoints``, ``imagePoints`` (sequences of     none
                                   Mats), ``imageSize`` (``omni_calib_data.xml``)
=================================  ==================================================  =========

:func:`import_corners` picks the reader from the file name; ``raycam convert-corners``
writes the result as a corners file.
"""

from __future__ import annotations

import io
import os
import re
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

from .._validate import check_choice, check_input_file, parse_float, read_input_file, read_input_text
from ..capture.observations import CornerSet

__all__ = ["CORNER_FORMATS", "corner_format_of", "load_orpc", "load_mrcal_vnl", "load_matlab_corners", "load_opencv_corners",
           "import_corners"]

CORNER_FORMATS = ("orpc", "mrcal", "matlab", "opencv")


def _size(func: str, image_size) -> tuple[int, int]:
    if image_size is None:
        raise ValueError(f"{func}: image_size (width, height) is needed: the file does not record it")
    s = tuple(int(x) for x in image_size)
    if len(s) != 2 or min(s) <= 0:
        raise ValueError(f"{func}: image_size must be (width, height), got {image_size!r}")
    return s


def _numbers(func: str, where: str, fields) -> list[float]:
    """Finite numbers of a line of a file, else ValueError naming the file and the line."""
    return [parse_float(func, where, x) for x in fields]


# ---------------------------------------------------------------- BabelCalib

def _board_id(func: str, path: Path, text: str) -> int:
    if not re.fullmatch(r"-?[0-9]{1,17}", text):
        raise ValueError(f"{func}: {path}: a board id must be an integer, got {text[:20]!r}")
    return int(text)


def _read_dsc(path: Path, tp: Path | None, func: str = "load_orpc") -> tuple[dict[tuple[int, int], NDArray[np.float64]], str]:
    """(board id, point id) -> target point, from a .dsc (and its boards' poses in a .tp)."""
    poses: dict[int, tuple[NDArray, NDArray]] = {}
    if tp is not None:
        rows = [ln.split() for ln in read_input_text(func, tp).splitlines() if ln.strip() and not ln.startswith("#")]
        i = 0
        while i + 3 < len(rows) and len(rows[i]) == 1:
            if any(len(r) != 4 for r in rows[i + 1:i + 4]):
                raise ValueError(f"{func}: {tp}: board {rows[i][0][:20]} needs a 3x4 [R|t]")
            Rt = np.array([_numbers(func, f"{tp}: board {rows[i][0][:20]}'s [R|t]", r) for r in rows[i + 1:i + 4]])
            # BabelCalib's loader scales the .tp translations by 1/10 into the .dsc's unit
            poses[_board_id(func, tp, rows[i][0])] = (Rt[:, :3], Rt[:, 3] / 10.0)
            i += 4
    # a board section: "board_id,rows,cols,size", "family,size", then one line per point
    # "tag_id or -1, i, j, X, Y, Z"; the point id is the line's index in its section
    points: dict[tuple[int, int], NDArray[np.float64]] = {}
    board, n = None, 0
    for k, ln in enumerate(read_input_text(func, path).splitlines()):
        f = [x.strip() for x in ln.split(",")]
        if len(f) == 4:
            board, n = _board_id(func, path, f[0]), 0
        elif len(f) == 6:
            if board is None:
                raise ValueError(f"{func}: {path}: a point comes before any board header")
            R, t = poses.get(board, (np.eye(3), np.zeros(3)))
            points[(board, n)] = R @ np.array(_numbers(func, f"{path}: line {k + 1}'s X, Y, Z", f[3:6])) + t
            n += 1
    if not points:
        raise ValueError(f"{func}: {path} holds no target points (lines -1,id,flag,X,Y,Z)")
    return points, "cm"


def load_orpc(orpc_files: Sequence[str | os.PathLike], dsc: str | os.PathLike, *, tp: str | os.PathLike | None = None) -> CornerSet:
    """BabelCalib corners: one ``.orpc`` per image, the target in a ``.dsc`` (+ ``.tp``).

    The ``.orpc`` pixels are 0-based (BabelCalib adds 1 when it loads them into MATLAB), so
    they are kept. Point ids are ``board_id * 100000 + point_id``.

    Raises:
        ValueError: a corner whose (board, point) the ``.dsc`` does not define, or sizes that differ.
    """
    from ..capture.datasets import read_orpc

    func = "load_orpc"
    points, units = _read_dsc(Path(dsc), None if tp is None else Path(tp), func)
    pixels, pts, ids, names, size = [], [], [], [], None
    for f in orpc_files:
        f = Path(f)
        header, name, board_id, point_id, px = read_orpc(f, func)  # each file read once
        wh = (int(header["width"]), int(header["height"]))
        if size is not None and wh != size:
            raise ValueError(f"{func}: {f} is {wh[0]}x{wh[1]}, the others {size[0]}x{size[1]}")
        size = wh
        keys = list(zip(board_id.tolist(), point_id.tolist()))
        missing = [key for key in keys if key not in points]
        if missing:
            raise ValueError(f"{func}: {f}: board {missing[0][0]} point {missing[0][1]} is not in {dsc}")
        pixels.append(px)
        pts.append(np.array([points[key] for key in keys]).reshape(-1, 3))
        ids.append(board_id * 100000 + point_id)
        names.append(Path(name).name)
    if size is None:
        raise ValueError(f"{func}: orpc_files must not be empty")
    return CornerSet.from_arrays(pixels, pts, size, names=names, ids=ids, units=units)


# ---------------------------------------------------------------- mrcal

def load_mrcal_vnl(path: str | os.PathLike, board, image_size, *, min_level: int = 0) -> CornerSet:
    """mrcal's ``corners.vnl`` (``# filename x y level``), with the board geometry given.

    Each image lists the board's cols x rows points in row-major order (mrcal's convention,
    point (i, j) at (j s, i s)); ``-`` marks a point not seen, and a point whose decimation
    ``level`` is below ``min_level`` (mrcal uses negative levels to drop points) is left out.
    An image line ``filename - - -`` (no board) gives an empty view. mrcal's pixels put (0, 0)
    at the centre of the top-left pixel, as raycam does.

    Args:
        path: the vnl file.
        board: a chessboard spec (or BoardSpec): COLSxROWS points and their spacing.
        image_size: (width, height); the vnl file does not store it.
    """
    from ..capture.boards import parse_board

    func = "load_mrcal_vnl"
    board = parse_board(board)
    size = _size(func, image_size)
    P = board.points()
    per: dict[str, list] = {}
    order: list[str] = []
    for ln in read_input_text(func, path).splitlines():
        if not ln.strip() or ln.lstrip().startswith("#"):
            continue
        f = ln.split()
        if len(f) < 3:
            raise ValueError(f"{func}: {path}: expected 'filename x y [level]', got {ln!r}")
        if f[0] not in per:
            per[f[0]] = []
            order.append(f[0])
        per[f[0]].append(f[1:4] if len(f) >= 4 else f[1:3] + ["0"])
    pixels, pts, ids = [], [], []
    for name in order:
        rows = per[name]
        if len(rows) == 1 and rows[0][0] == "-":
            pixels.append(np.zeros((0, 2)))
            pts.append(np.zeros((0, 3)))
            ids.append(np.zeros(0, np.int64))
            continue
        if len(rows) != len(P):
            raise ValueError(f"{func}: {path}: {name} has {len(rows)} points, the board {board.spec} has {len(P)}")
        # Python's own message named neither the file nor the image; 1e999 was an infinite pixel
        where = f"{path}: {name}: x, y and level ('-' where missing)"
        keep = [k for k, r in enumerate(rows) if r[0] != "-" and r[2] != "-" and parse_float(func, where, r[2]) >= min_level]
        pixels.append(np.array([_numbers(func, where, rows[k][:2]) for k in keep]).reshape(-1, 2))
        pts.append(P[keep])
        ids.append(np.asarray(keep, np.int64))
    if not order:
        raise ValueError(f"{func}: {path} holds no corners")
    return CornerSet.from_arrays(pixels, pts, size, names=order, ids=ids, units="mm")


# ---------------------------------------------------------------- MATLAB toolboxes

def load_matlab_corners(path: str | os.PathLike, image_size, *, layout: str | None = None,
                        board=None, names: Sequence[str] | None = None) -> CornerSet:
    """Corners from a MATLAB toolbox's .mat (``scipy.io.loadmat``).

    Layouts (default: guessed from the variables):

    - ``"mei"``: a ``gridInfo`` struct with cells ``x`` (2,N) pixels and ``X`` (3,N) points
      (Mei's toolbox, also OCamCalib sample sets); 1-based pixels, shifted by -1;
    - ``"bouguet"``: variables ``x_1, X_1, x_2, ...`` (Bouguet's ``calib_data.mat``); Bouguet
      puts (0, 0) at the centre of the top-left pixel, so no shift;
    - ``"ocamcalib"``: ``Xp_abs``, ``Yp_abs`` (N, n_images), Xp the row and Yp the column,
      1-based; the points come from ``board`` (a chessboard spec): corner k is board column
      k mod cols, board row rows - 1 - k div cols (the order of the Mei sample's files).

    Args:
        path: the .mat file.
        image_size: (width, height).
        layout: "mei", "bouguet" or "ocamcalib".
        board: the board, for "ocamcalib".
        names: view names (default ``view1``, ``view2``, ... in the file's order).
    """
    import scipy.io

    func = "load_matlab_corners"
    size = _size(func, image_size)
    raw = io.BytesIO(read_input_file(func, path))  # a pipe, a folder: refused as such, not as a bad .mat
    try:
        m = scipy.io.loadmat(raw, squeeze_me=True, struct_as_record=False)
    except (ValueError, TypeError, OSError, EOFError, NotImplementedError) as exc:  # truncated, foreign, v7.3 (HDF5)
        raise ValueError(f"{func}: {path} is not a readable MATLAB .mat file ({type(exc).__name__}: {exc})") from None
    if layout is None:
        layout = "mei" if "gridInfo" in m else "ocamcalib" if "Xp_abs" in m else "bouguet" if "x_1" in m else None
        if layout is None:
            raise ValueError(f"{func}: {path}: no gridInfo, Xp_abs/Yp_abs or x_1/X_1 variables")
    check_choice(func, "layout", layout, ("mei", "bouguet", "ocamcalib"))
    pixels, pts = [], []
    if layout == "mei":
        g = m["gridInfo"]
        xs, Xs = np.atleast_1d(g.x), np.atleast_1d(g.X)
        for x, X in zip(xs, Xs):
            pixels.append(np.asarray(x, float).reshape(2, -1).T - 1.0)
            pts.append(np.asarray(X, float).reshape(3, -1).T)
    elif layout == "bouguet":
        i = 1
        while f"x_{i}" in m:
            x, X = np.asarray(m[f"x_{i}"], float), np.asarray(m[f"X_{i}"], float)
            if x.size and not np.isnan(x).all():
                pixels.append(x.reshape(2, -1).T)
                pts.append(X.reshape(3, -1).T)
            i += 1
    else:
        from ..capture.boards import parse_board

        if board is None:
            raise ValueError(f"{func}: the ocamcalib layout stores no board points: give board (a chessboard spec)")
        b = parse_board(board)
        Xp, Yp = np.atleast_2d(m["Xp_abs"].T).T, np.atleast_2d(m["Yp_abs"].T).T
        if Xp.shape[0] != b.cols * b.rows:
            raise ValueError(f"{func}: {path} has {Xp.shape[0]} corners per image, the board {b.spec} {b.cols * b.rows}")
        k = np.arange(Xp.shape[0])
        P = np.c_[(k % b.cols) * b.square_mm, (b.rows - 1 - k // b.cols) * b.square_mm, np.zeros(len(k))]
        for i in range(Xp.shape[1]):
            pixels.append(np.c_[Yp[:, i], Xp[:, i]] - 1.0)
            pts.append(P)
    if names is not None and len(names) != len(pixels):
        raise ValueError(f"{func}: names must have {len(pixels)} entries, got {len(names)}")
    names = list(names) if names is not None else [f"view{i + 1}" for i in range(len(pixels))]
    return CornerSet.from_arrays(pixels, pts, size, names=names, units="mm")


# ---------------------------------------------------------------- OpenCV

def load_opencv_corners(path: str | os.PathLike, image_size=None) -> CornerSet:
    """OpenCV calibration data (``omni_calib_data.xml`` style) read with ``cv2.FileStorage``:
    ``objectPoints`` and ``imagePoints`` (sequences of Mats, one per image, N x 1 three- and
    two-channel or N x 3 / N x 2) and ``imageSize`` ([w, h]); OpenCV's pixels need no shift."""
    from ._opencv import open_file_storage

    func = "load_opencv_corners"
    fs = open_file_storage(func, path)
    try:
        def seq(key: str, ch: int) -> list[NDArray]:
            node = fs.getNode(key)
            if node.empty() or not node.isSeq():
                raise ValueError(f"{func}: {path} has no sequence {key!r}")
            return [np.asarray(node.at(i).mat(), float).reshape(-1, ch) for i in range(node.size())]

        obj, img = seq("objectPoints", 3), seq("imagePoints", 2)
        node = fs.getNode("imageSize")
        if image_size is None and not node.empty():
            image_size = ([int(node.at(i).real()) for i in range(node.size())] if node.isSeq()
                          else np.asarray(node.mat()).ravel().astype(int).tolist())
    finally:
        fs.release()
    if len(obj) != len(img):
        raise ValueError(f"{func}: {path}: {len(obj)} objectPoints but {len(img)} imagePoints")
    return CornerSet.from_arrays(img, obj, _size(func, image_size), names=[f"view{i + 1}" for i in range(len(img))],
                                 units="mm")


def corner_format_of(path: str | os.PathLike) -> str:
    """The format :func:`import_corners` reads ``path`` as by default, from its name: .orpc,
    .vnl (mrcal), .mat (matlab), anything else opencv."""
    return {".orpc": "orpc", ".vnl": "mrcal", ".mat": "matlab"}.get(Path(path).suffix.lower(), "opencv")


def import_corners(path: str | os.PathLike | Sequence[str | os.PathLike], format: str | None = None, **kw) -> CornerSet:
    """Read corners from another tool's files: ``format`` one of :data:`CORNER_FORMATS`
    (default from the file name: .orpc, .vnl, .mat, .xml/.yaml/.yml/.json); the keyword
    arguments go to the reader (``dsc``/``tp``, ``board``, ``image_size``, ``layout``)."""
    func = "import_corners"
    paths = [Path(p) for p in ([path] if isinstance(path, (str, os.PathLike)) else path)]
    if not paths:
        raise ValueError(f"{func}: path must name at least one file")
    for p in paths:  # a pipe or a folder was "no such file"
        check_input_file(func, p)
    if format is None:
        format = corner_format_of(paths[0])
    check_choice(func, "format", format, CORNER_FORMATS)
    if format != "orpc" and len(paths) != 1:
        raise ValueError(f"{func}: the {format} format is one file, got {len(paths)}")
    if format == "orpc":
        return load_orpc(paths, **kw)
    if format == "mrcal":
        return load_mrcal_vnl(paths[0], **kw)
    if format == "matlab":
        return load_matlab_corners(paths[0], **kw)
    return load_opencv_corners(paths[0], **kw)
