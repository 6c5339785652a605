"""Calibration boards: specs, their points, and corner detection in images (OpenCV).

A board is named by a spec string:

- ``chessboard:COLSxROWS:SQUARE``: COLS x ROWS *inner* corners (OpenCV's ``patternSize``),
  squares of side SQUARE; detected with ``cv2.findChessboardCornersSB`` (sub-pixel);
- ``charuco:COLSxROWS:SQUARE:MARKER:DICT[:legacy]``: COLS x ROWS *squares*, ArUco markers
  of side MARKER from the dictionary DICT (``DICT_5X5_100``, ...); detected with
  ``cv2.aruco.CharucoDetector``; partial boards are kept, the ChArUco corner ids are the
  point ids; ``legacy`` for boards made by OpenCV before 4.6 (they differ when ROWS is even);
- ``circles:COLSxROWS:SPACING`` and ``acircles:COLSxROWS:SPACING``: symmetric and asymmetric
  circle grids (``cv2.findCirclesGrid``), SPACING the distance between neighbouring centres
  (see :meth:`BoardSpec.points` for the asymmetric layout).

Lengths take a unit suffix ``mm`` (default), ``cm`` or ``m``; points are returned in mm.

Frames and pixels: board points are in the board frame (x along the columns, y along the rows,
z = 0); pixels follow raycam (and OpenCV): (0, 0) is the centre of the top-left pixel.
"""

from __future__ import annotations

import os
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
from numpy.typing import NDArray

__all__ = ["BoardSpec", "DetectionReport", "parse_board", "detect_board", "detect_corners"]

KINDS = ("chessboard", "charuco", "circles", "acircles")
_UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "": 1.0}
_MIN_CHARUCO_CORNERS = 4
#: the most rows or columns a board may have (a bigger one is a typo; its corner table would not fit in memory)
MAX_BOARD_SIDE = 1000


def _cv2():
    try:
        import cv2
    except ImportError as exc:  # pragma: no cover
        raise ImportError('board detection needs OpenCV: pip install "raycam[vision]"') from exc
    return cv2


def _length_mm(spec: str, what: str, text: str) -> float:
    m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*(mm|cm|m|)\s*", text)
    if not m or float(m.group(1)) <= 0:
        raise ValueError(f"parse_board: {what} must be a positive length like 25mm, 2.5cm or 0.025m, "
                         f"got {text!r} in {spec!r}")
    return float(m.group(1)) * _UNITS_MM[m.group(2)]


@dataclass(frozen=True)
class BoardSpec:
    """A calibration board.

    Attributes:
        kind: "chessboard", "charuco", "circles" or "acircles".
        cols, rows: chessboard: inner corners; charuco: squares; circle grids: circles.
        square_mm: square side (chessboard, charuco) or circle spacing, in mm.
        marker_mm: ArUco marker side (charuco only), else None.
        dictionary: ArUco dictionary name (charuco only), e.g. "DICT_5X5_100", else None.
        legacy: charuco only: OpenCV's pre-4.6 layout (``CharucoBoard.setLegacyPattern``).
    """

    kind: str
    cols: int
    rows: int
    square_mm: float
    marker_mm: float | None = None
    dictionary: str | None = None
    legacy: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"BoardSpec: kind must be one of {', '.join(KINDS)}, got {self.kind!r}")
        low = 2 if self.kind == "charuco" else 1
        for nm in ("cols", "rows"):
            v = getattr(self, nm)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not low < v <= MAX_BOARD_SIDE:
                raise ValueError(f"BoardSpec: {nm} must be an integer > {low} and <= {MAX_BOARD_SIDE}, got {v!r}")
        if not self.square_mm > 0:
            raise ValueError(f"BoardSpec: square_mm must be positive, got {self.square_mm!r}")
        if self.kind == "charuco":
            if self.marker_mm is None or not 0 < self.marker_mm < self.square_mm:
                raise ValueError(f"BoardSpec: a charuco marker must be smaller than its square "
                                 f"({self.square_mm} mm), got {self.marker_mm!r}")
            names = _aruco_dictionaries()
            if self.dictionary not in names:
                raise ValueError(f"BoardSpec: dictionary must be one of {', '.join(names)}, got {self.dictionary!r}")
        elif self.marker_mm is not None or self.dictionary is not None or self.legacy:
            raise ValueError(f"BoardSpec: a {self.kind} board has no marker, dictionary or legacy layout")

    @property
    def spec(self) -> str:
        """The spec string, :func:`parse_board`'s inverse."""
        s = f"{self.kind}:{self.cols}x{self.rows}:{self.square_mm:g}mm"
        if self.kind == "charuco":
            s += f":{self.marker_mm:g}mm:{self.dictionary}" + (":legacy" if self.legacy else "")
        return s

    @property
    def n_points(self) -> int:
        return len(self.points())

    def points(self) -> NDArray[np.float64]:
        """(N,3) board points in mm, indexed by point id, z = 0.

        chessboard and symmetric circles: id = r * cols + c at (c s, r s); charuco: OpenCV's
        ChArUco corner ids, the inner corners at ((c + 1) s, (r + 1) s), id = r (cols - 1) + c;
        asymmetric circles (OpenCV's sample): id = r * cols + c at ((2 c + r mod 2) s, r s).
        """
        s = self.square_mm
        if self.kind == "charuco":
            r, c = np.mgrid[1:self.rows, 1:self.cols]
            return np.c_[c.ravel() * s, r.ravel() * s, np.zeros(c.size)]
        r, c = np.mgrid[0:self.rows, 0:self.cols]
        x = (2 * c + r % 2) * s if self.kind == "acircles" else c * s
        return np.c_[x.ravel(), r.ravel() * s, np.zeros(c.size)].astype(np.float64)

    def charuco_board(self):
        """The ``cv2.aruco.CharucoBoard`` of a charuco spec (lengths in mm)."""
        if self.kind != "charuco":
            raise ValueError(f"BoardSpec.charuco_board: not a charuco board: {self.spec}")
        cv2 = _cv2()
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        board = cv2.aruco.CharucoBoard((self.cols, self.rows), self.square_mm, self.marker_mm, d)
        board.setLegacyPattern(bool(self.legacy))
        return board


def _aruco_dictionaries() -> list[str]:
    cv2 = _cv2()
    return sorted(n for n in dir(cv2.aruco) if n.startswith("DICT_") and isinstance(getattr(cv2.aruco, n), int))


def parse_board(spec: str | BoardSpec) -> BoardSpec:
    """Parse a board spec such as ``chessboard:9x6:25mm`` or ``charuco:11x8:20mm:15mm:DICT_5X5_100``.

    Raises:
        ValueError: naming the part of the spec that is wrong and what was expected.
    """
    if isinstance(spec, BoardSpec):
        return spec
    if not isinstance(spec, str):
        raise TypeError(f"parse_board: spec must be a str, got {type(spec).__name__}")
    parts = spec.strip().split(":")
    kind = parts[0].lower()
    n_parts = {"chessboard": (3,), "circles": (3,), "acircles": (3,), "charuco": (5, 6)}
    if kind not in n_parts:
        raise ValueError(f"parse_board: board kind must be one of {', '.join(KINDS)}, got {parts[0]!r} in {spec!r}")
    if len(parts) not in n_parts[kind]:
        form = {"chessboard": "chessboard:COLSxROWS:SQUARE (inner corners, e.g. chessboard:9x6:25mm)",
                "circles": "circles:COLSxROWS:SPACING", "acircles": "acircles:COLSxROWS:SPACING",
                "charuco": "charuco:COLSxROWS:SQUARE:MARKER:DICT[:legacy] (squares, e.g. "
                           "charuco:11x8:20mm:15mm:DICT_5X5_100)"}
        raise ValueError(f"parse_board: expected {form[kind]}, got {spec!r}")
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", parts[1])
    if not m:
        raise ValueError(f"parse_board: size must be COLSxROWS like 9x6, got {parts[1]!r} in {spec!r}")
    cols, rows = int(m.group(1)), int(m.group(2))
    square = _length_mm(spec, "square size", parts[2])
    if kind != "charuco":
        return BoardSpec(kind, cols, rows, square)
    marker = _length_mm(spec, "marker size", parts[3])
    if len(parts) == 6 and parts[5].strip().lower() != "legacy":
        raise ValueError(f"parse_board: the last part of a charuco spec must be 'legacy', got {parts[5]!r} in {spec!r}")
    return BoardSpec(kind, cols, rows, square, marker, parts[4].strip().upper(), legacy=len(parts) == 6)


# ---------------------------------------------------------------- detection

@dataclass(frozen=True)
class DetectionReport:
    """What happened to one image: ``found``, the number of corners, and why not."""

    name: str
    found: bool
    n_corners: int
    reason: str = ""

    def __str__(self) -> str:
        # the reason already says what failed (an unreadable file, another size, no board)
        return f"{self.name}: {self.n_corners} corners" if self.found else f"{self.name}: skipped: {self.reason}"


def _gray(cv2, image: NDArray) -> NDArray[np.uint8]:
    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY if img.shape[2] == 4 else cv2.COLOR_BGR2GRAY)
    if img.ndim != 2:
        raise ValueError(f"detect_board: image must be (H,W) or (H,W,3), got shape {img.shape}")
    if img.dtype != np.uint8:  # 16-bit or float: stretched over its range; NaN and inf pixels black
        finite = np.isfinite(img)
        lo, hi = (float(img[finite].min()), float(img[finite].max())) if finite.any() else (0.0, 0.0)
        img = np.clip((np.where(finite, img, lo) - lo) * (255.0 / max(hi - lo, 1e-12)), 0, 255).astype(np.uint8)
    return np.ascontiguousarray(img)


def _refine_saddles(cv2, gray: NDArray[np.uint8], corners: NDArray, board: BoardSpec) -> NDArray[np.float64]:
    """Refine ``findChessboardCornersSB``'s corners with ``cv2.cornerSubPix``.

    The window half-size is 0.4 of the smallest distance between neighbouring corners
    (clipped to 2..10 px), so it spans most of a square without reaching the next corner; a
    corner that moves by more than half the window keeps its first estimate. On Bouguet's 25
    images this brings the median distance to the toolbox's corners from 0.33 px (SB alone)
    to 0.05 px (tests/capture/test_boards.py).
    """
    c = corners.reshape(board.rows, board.cols, 2).astype(np.float64)
    spacing = min(np.linalg.norm(np.diff(c, axis=0), axis=2).min(), np.linalg.norm(np.diff(c, axis=1), axis=2).min())
    win = int(np.clip(0.4 * spacing, 2, 10))
    criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)
    first = corners.reshape(-1, 1, 2).astype(np.float32)
    refined = cv2.cornerSubPix(gray, first.copy(), (win, win), (-1, -1), criteria).reshape(-1, 2)
    first = first.reshape(-1, 2)
    moved = np.linalg.norm(refined - first, axis=1) > 0.5 * win
    return np.where(moved[:, None], first, refined).astype(np.float64)


def _canonical_order(gray: NDArray[np.uint8], px: NDArray[np.float64], board: BoardSpec) -> NDArray[np.float64]:
    """Order chessboard corners so that the ids follow :meth:`BoardSpec.points` one way.

    OpenCV may return the grid mirrored or turned by 180 degrees. Mirrored orders are undone
    (the board is seen from its front: board x to y turns the same way as image u to v), and
    where the board's colours tell the two ends apart (cols + rows odd) the square between
    corners 0, 1, cols and cols + 1 is made the dark one. A remaining symmetry (cols + rows
    even, or a square grid turned by 90 degrees) is a rigid motion of the board, which a
    per-view pose absorbs.
    """
    g = px.reshape(board.rows, board.cols, 2)
    a, b = g[0, -1] - g[0, 0], g[-1, 0] - g[0, 0]
    if a[0] * b[1] - a[1] * b[0] < 0:
        g = g[:, ::-1]
    if (board.cols + board.rows) % 2 == 1:
        centre = g[:2, :2].reshape(4, 2).mean(0)
        u, v = np.clip(np.rint(centre).astype(int), 0, [gray.shape[1] - 1, gray.shape[0] - 1])
        far = g[-2:, -2:].reshape(4, 2).mean(0)
        u2, v2 = np.clip(np.rint(far).astype(int), 0, [gray.shape[1] - 1, gray.shape[0] - 1])
        if int(gray[v, u]) > int(gray[v2, u2]):
            g = g[::-1, ::-1]
    return np.ascontiguousarray(g.reshape(-1, 2))


def detect_board(image: NDArray, board: str | BoardSpec) -> tuple[NDArray[np.float64], NDArray[np.int64], str]:
    """Detect one board in one image.

    Args:
        image: (H,W) grey or (H,W,3) BGR image.
        board: a spec string or :class:`BoardSpec`.

    Returns:
        pixels: (N,2) corner (or circle centre) positions, (0,0) the centre of the top-left pixel.
        ids: (N,) point ids into ``board.points()``.
        reason: "" when found, else why not (then N = 0).
    """
    cv2 = _cv2()
    board = parse_board(board)
    gray = _gray(cv2, image)
    empty = np.zeros((0, 2)), np.zeros(0, np.int64)
    if board.kind == "chessboard":
        flags = cv2.CALIB_CB_EXHAUSTIVE
        ok, corners = cv2.findChessboardCornersSB(gray, (board.cols, board.rows), flags=flags)
        if not ok or corners is None:
            return *empty, f"no {board.cols}x{board.rows} chessboard found"
        px = _canonical_order(gray, _refine_saddles(cv2, gray, corners, board), board)
        return px, np.arange(board.cols * board.rows), ""
    if board.kind in ("circles", "acircles"):
        flags = cv2.CALIB_CB_SYMMETRIC_GRID if board.kind == "circles" else cv2.CALIB_CB_ASYMMETRIC_GRID
        ok, centres = cv2.findCirclesGrid(gray, (board.cols, board.rows), flags=flags)
        if not ok or centres is None:
            return *empty, f"no {board.cols}x{board.rows} {board.kind} grid found"
        return centres.reshape(-1, 2).astype(np.float64), np.arange(board.cols * board.rows), ""
    detector = cv2.aruco.CharucoDetector(board.charuco_board())
    corners, ids, marker_corners, _ = detector.detectBoard(gray)
    if ids is None or len(ids) < _MIN_CHARUCO_CORNERS:
        n_markers = 0 if marker_corners is None else len(marker_corners)
        n = 0 if ids is None else len(ids)
        return *empty, f"{n} ChArUco corners from {n_markers} markers (need {_MIN_CHARUCO_CORNERS})"
    return corners.reshape(-1, 2).astype(np.float64), ids.ravel().astype(np.int64), ""


def read_image(path: str | os.PathLike, flags: int) -> NDArray | None:
    """The image in the file ``path`` decoded by OpenCV with ``flags`` (``cv2.IMREAD_*``), or None
    when it cannot be read or decoded (missing, empty, truncated, not an image; as ``cv2.imread``).

    The bytes are read by Python and decoded in memory: ``cv2.imread`` given a file name that is
    not UTF-8 (a Latin-1 ``café.png`` on a UTF-8 system) crashed the process (a segmentation
    fault); a pipe or a device is not read (:func:`raycam._validate.read_input_file`)."""
    from .._validate import read_input_file

    try:
        data = read_input_file("read_image", path)
    except OSError:
        return None
    if not data:
        return None
    return _cv2().imdecode(np.frombuffer(data, np.uint8), flags)


def detect_corners(images: Sequence[str | os.PathLike | NDArray], board: str | BoardSpec, *,
                   names: Sequence[str] | None = None, progress: bool = True):
    """Detect a board in every image and collect the corners.

    Args:
        images: image files, or (H,W[,3]) arrays (then ``names`` names them, default
            ``image0``, ``image1``, ...). The corner set's image size is that of most
            images where the board was found; images of another size are left out (reported).
        board: spec string or :class:`BoardSpec`.
        names: optional view names (default: the file names).
        progress: show a progress bar (tqdm, on stderr).

    Returns:
        corners: a :class:`~raycam.capture.observations.CornerSet` of the images where the
            board was found (points in mm, ids the board's point ids), in input order.
        report: one :class:`DetectionReport` per input image, in input order.

    Raises:
        ValueError: no images, names of the wrong length, or the board found in no image
            (the message gives each image's reason).
    """
    from tqdm import tqdm

    from .observations import CornerSet

    cv2 = _cv2()
    board = parse_board(board)
    images = list(images)
    if not images:
        raise ValueError("detect_corners: images must not be empty")
    if names is None:
        names = [Path(im).name if isinstance(im, (str, os.PathLike)) else f"image{i}" for i, im in enumerate(images)]
    elif len(names) != len(images):
        raise ValueError(f"detect_corners: names must have {len(images)} entries, got {len(names)}")
    points = board.points()
    # every image is searched; the image size is that of most images where the board was found
    # (it was the first image's: one odd first image, a thumbnail, left out all the others)
    found: list[tuple[str, tuple[int, int], NDArray, NDArray] | None] = []
    report = []
    for name, im in zip(names, tqdm(images, desc="detect", unit="image", disable=not progress)):
        if isinstance(im, (str, os.PathLike)):
            img = read_image(im, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_ANYDEPTH)  # 16-bit and float kept: _gray stretches them
            if img is None:
                report.append(DetectionReport(name, False, 0, "cannot read the file as an image (OpenCV cannot decode it)"))
                found.append(None)
                continue
        else:
            img = np.asarray(im)
        wh = (int(img.shape[1]), int(img.shape[0]))
        px, ids, reason = detect_board(img, board)
        report.append(DetectionReport(name, not reason, len(ids), reason))
        found.append((name, wh, px, ids) if not reason else (name, wh, None, None))
    sizes = Counter(f[1] for f in found if f is not None and f[2] is not None)
    if not sizes:
        raise ValueError(f"detect_corners: board {board.spec} found in none of {len(images)} images: "
                         + "; ".join(str(r) for r in report[:5]) + ("; ..." if len(report) > 5 else ""))
    size = sizes.most_common(1)[0][0]  # ties: the first size seen
    px_list, pt_list, id_list, kept = [], [], [], []
    for i, f in enumerate(found):
        if f is None:
            continue
        name, wh, px, ids = f
        if wh != size:
            report[i] = DetectionReport(name, False, 0, f"size {wh[0]}x{wh[1]} differs from {size[0]}x{size[1]}, the "
                                                         f"size of {sizes[size]} image(s) where the board was found")
        elif px is not None:
            px_list.append(px)
            pt_list.append(points[ids])
            id_list.append(ids)
            kept.append(name)
    corners = CornerSet.from_arrays(px_list, pt_list, size, names=kept, ids=id_list, units="mm")
    return corners, report
