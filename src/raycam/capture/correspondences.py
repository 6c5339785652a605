"""The calibration data model: per image, pixels matched to points on the calibration object.

Every generic calibration method consumes the same thing (seed section 3, note section 1):
for each image j (one position of the calibration object) and each pixel i that sees the
object, the point ``P_ij`` hit on the object, in the **object's own coordinates** (metric; a
planar target has ``z = 0``). Image coordinates of pixels never enter the linear math; they are
kept for figures, sparse targets and converters.

A pixel is named by an integer id in ``[0, n_pixels)`` (a dense structured-light capture uses
the flat index ``v * width + u``); ``pixel_positions[id]`` optionally holds its image position
(u, v). Each image may also carry the sub-pixel position at which it observed the point
(``image_points``), for sparse corner detections. Missing observations are simply absent;
an observation that was attempted but failed is kept with ``valid = False`` and NaN object
point (the NaN + mask convention of DESIGN.md).

Files: one NPZ archive holding the arrays and a JSON header with the format name, the version
and (version 2) the SHA-256 of the arrays; written to a temporary name in the same directory
and renamed, so a crash never leaves half a file. Reading never unpickles, checks every size
against the data before allocating, and turns any damage into a ``ValueError``.
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._atomic import write_atomic
from .._npz import arrays_digest, read_npz
from .._validate import as_float_array, as_index_array, read_input_file

__all__ = [
    "FORMAT_NAME",
    "FORMAT_VERSION",
    "ImageCorrespondences",
    "Correspondences",
    "save_correspondences",
    "load_correspondences",
]

FORMAT_NAME = "raycam-correspondences"
_DENSE_MAX_BYTES = 2**36  # Correspondences.dense refuses to allocate more (64 GiB)
FORMAT_VERSION = 2  # 2: the header holds the SHA-256 of the arrays (version 1 files still read)


def _frozen(a: NDArray[Any]) -> NDArray[Any]:
    a = np.array(a, copy=True)
    a.flags.writeable = False
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class ImageCorrespondences:
    """The observations of one image (one calibration-object position).

    Attributes:
        pixel_ids: (M,) int64, distinct pixel ids.
        object_points: (M,3) float64, the matched points in the object frame; NaN where
            ``valid`` is False.
        valid: (M,) bool, whether the observation succeeded (default: all True).
        image_points: (M,2) float64 sub-pixel image positions (u, v) of the observations, or
            None.

    Raises:
        ValueError: mismatched lengths, repeated pixel ids, or a valid observation that is not
            finite (the first bad row is named).
    """

    pixel_ids: NDArray[np.int64]
    object_points: NDArray[np.float64]
    valid: NDArray[np.bool_] | None = None
    image_points: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        f = "ImageCorrespondences"
        ids = as_index_array(f, "pixel_ids", self.pixel_ids)
        pts = as_float_array(f, "object_points", self.object_points, (None, 3), finite=False)
        if pts.shape[0] != ids.shape[0]:
            raise ValueError(f"{f}: pixel_ids and object_points must have the same length, got {ids.shape[0]} and {pts.shape[0]}")
        if self.valid is None:
            valid = np.ones(ids.shape[0], dtype=bool)
        else:
            valid = np.asarray(self.valid)
            if valid.dtype != bool:
                raise TypeError(f"{f}: valid must be a bool array, got dtype {valid.dtype}")
            if valid.shape != ids.shape:
                raise ValueError(f"{f}: valid must have shape ({ids.shape[0]},), got {valid.shape}")
        bad = valid & ~np.isfinite(pts).all(axis=1)
        if bad.any():
            raise ValueError(f"{f}: object_points must be finite where valid, got NaN or inf at row {int(np.argmax(bad))}")
        pts = pts.copy()
        pts[~valid] = np.nan
        # increasing ids (a dense capture's np.nonzero order) are distinct without a sort
        if ids.size > 1 and not np.all(ids[1:] > ids[:-1]) and np.unique(ids).size != ids.size:
            u, c = np.unique(ids, return_counts=True)
            raise ValueError(f"{f}: pixel_ids must be distinct, got id {int(u[np.argmax(c > 1)])} more than once")
        ip = None
        if self.image_points is not None:
            ip = as_float_array(f, "image_points", self.image_points, (ids.shape[0], 2), finite=False)
            badp = valid & ~np.isfinite(ip).all(axis=1)
            if badp.any():
                raise ValueError(f"{f}: image_points must be finite where valid, got NaN or inf at row {int(np.argmax(badp))}")
            ip = _frozen(ip)
        object.__setattr__(self, "pixel_ids", _frozen(ids))
        object.__setattr__(self, "object_points", _frozen(pts))
        object.__setattr__(self, "valid", _frozen(valid))
        object.__setattr__(self, "image_points", ip)

    def __len__(self) -> int:
        return int(self.pixel_ids.shape[0])

    @property
    def n_valid(self) -> int:
        return int(self.valid.sum())


@dataclasses.dataclass(frozen=True, eq=False)
class Correspondences:
    """Calibration data of one camera: several images of a calibration object.

    Attributes:
        images: the per-image observations, in capture order; image 0 is the reference
            (gauge) of the linear methods.
        n_pixels: number of pixel ids; every id is in ``[0, n_pixels)``.
        planar: True if the object is a planar target (all object points have z = 0, up to
            1e-12 relative rounding which is then set to exactly 0; the camera looks at its -z
            side, note section 1).
        pixel_positions: (n_pixels,2) image position (u, v) of each pixel id, or None.
        metadata: JSON-serialisable information (device name, units, ...).

    Raises:
        ValueError: an id out of range, a planar object point off z = 0, or bad shapes.
        TypeError: an element of ``images`` is not an ImageCorrespondences.
    """

    images: tuple[ImageCorrespondences, ...]
    n_pixels: int
    planar: bool = False
    pixel_positions: NDArray[np.float64] | None = None
    metadata: Mapping[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        f = "Correspondences"
        images = tuple(self.images)
        for k, im in enumerate(images):
            if not isinstance(im, ImageCorrespondences):
                raise TypeError(f"{f}: images[{k}] must be an ImageCorrespondences, got {type(im).__name__}")
        if isinstance(self.n_pixels, bool) or not isinstance(self.n_pixels, (int, np.integer)) or self.n_pixels < 0:
            raise ValueError(f"{f}: n_pixels must be a non-negative integer, got {self.n_pixels!r}")
        n = int(self.n_pixels)
        for k, im in enumerate(images):
            if len(im) and im.pixel_ids.max() >= n:
                raise ValueError(f"{f}: images[{k}].pixel_ids must be < n_pixels = {n}, got {int(im.pixel_ids.max())}")
            if self.planar and im.n_valid:
                z = np.abs(im.object_points[im.valid, 2])
                tol = 1e-12 * max(1.0, float(np.abs(im.object_points[im.valid, :2]).max()))
                if z.max() > tol:
                    raise ValueError(f"{f}: images[{k}].object_points must have z = 0 for a planar object, got |z| = {z.max():.3g} at row {int(np.flatnonzero(im.valid)[np.argmax(z)])}")
                if z.max() > 0:  # rounding from a frame change: make the plane exact
                    pts = im.object_points.copy()
                    pts[:, 2] = np.where(im.valid, 0.0, np.nan)
                    images = images[:k] + (dataclasses.replace(im, object_points=pts),) + images[k + 1:]
        pp = None
        if self.pixel_positions is not None:
            pp = _frozen(as_float_array(f, "pixel_positions", self.pixel_positions, (n, 2)))
        try:
            meta = json.loads(json.dumps(dict(self.metadata)))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{f}: metadata must be JSON-serialisable ({exc})") from None
        object.__setattr__(self, "images", images)
        object.__setattr__(self, "n_pixels", n)
        object.__setattr__(self, "planar", bool(self.planar))
        object.__setattr__(self, "pixel_positions", pp)
        object.__setattr__(self, "metadata", meta)

    @property
    def n_images(self) -> int:
        return len(self.images)

    def _check_images(self, func: str, images: Sequence[int] | None) -> list[int]:
        if images is None:
            return list(range(self.n_images))
        idx = [int(j) for j in images]
        for j in idx:
            if not 0 <= j < self.n_images:
                raise ValueError(f"{func}: images must index 0..{self.n_images - 1}, got {j}")
        if len(set(idx)) != len(idx):
            raise ValueError(f"{func}: images must be distinct, got {idx}")
        return idx

    def dense(self, images: Sequence[int] | None = None) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """The observations as dense per-pixel arrays.

        Args:
            images: which images (default all), in the order wanted.

        Returns:
            points: (n, n_pixels, 3) object points of image ``images[k]`` seen by each pixel,
                NaN where not observed.
            valid: (n, n_pixels) bool.
        """
        idx = self._check_images("Correspondences.dense", images)
        need = len(idx) * self.n_pixels * 25  # float64 x 3 + bool per pixel and image
        if need > _DENSE_MAX_BYTES:
            raise ValueError(f"Correspondences.dense: {len(idx)} images x n_pixels = {self.n_pixels} would take "
                             f"{need / 2**30:.3g} GiB (limit {_DENSE_MAX_BYTES / 2**30:.0f} GiB); pass fewer images")
        pts = np.full((len(idx), self.n_pixels, 3), np.nan)
        val = np.zeros((len(idx), self.n_pixels), dtype=bool)
        for k, j in enumerate(idx):
            im = self.images[j]
            pts[k, im.pixel_ids] = im.object_points
            val[k, im.pixel_ids] = im.valid
        return pts, val

    def coverage(self) -> NDArray[np.int64]:
        """(n_pixels,) number of images in which each pixel has a valid observation."""
        return self.dense()[1].sum(axis=0)

    def subset(self, images: Sequence[int]) -> "Correspondences":
        """The same camera with only the given images (in that order)."""
        idx = self._check_images("Correspondences.subset", images)
        return dataclasses.replace(self, images=tuple(self.images[j] for j in idx))

    def restrict_pixels(self, keep: ArrayLike) -> "Correspondences":
        """The same images with only the pixels where ``keep`` (n_pixels,) bool is True (ids
        unchanged), e.g. one camera of a rig."""
        keep = np.asarray(keep)
        if keep.dtype != bool or keep.shape != (self.n_pixels,):
            raise ValueError(f"Correspondences.restrict_pixels: keep must be a bool array of shape ({self.n_pixels},), "
                             f"got {keep.dtype} {keep.shape}")
        ims = []
        for im in self.images:
            sel = keep[im.pixel_ids]
            ims.append(ImageCorrespondences(im.pixel_ids[sel], im.object_points[sel], im.valid[sel],
                                            None if im.image_points is None else im.image_points[sel]))
        return dataclasses.replace(self, images=tuple(ims))


def save_correspondences(path: str | os.PathLike[str], corr: Correspondences) -> Path:
    """Write ``corr`` to an NPZ file atomically (temporary file + rename).

    Returns:
        The path written (``.npz`` is NOT appended: the name is used as given).

    Raises:
        TypeError: ``corr`` is not a Correspondences.
    """
    if not isinstance(corr, Correspondences):
        raise TypeError(f"save_correspondences: corr must be a Correspondences, got {type(corr).__name__}")
    path = Path(path)
    header = {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "n_images": corr.n_images,
        "n_pixels": corr.n_pixels,
        "planar": corr.planar,
        "has_pixel_positions": corr.pixel_positions is not None,
        "has_image_points": [im.image_points is not None for im in corr.images],
        "metadata": corr.metadata,
    }
    arrays: dict[str, NDArray[Any]] = {}
    if corr.pixel_positions is not None:
        arrays["pixel_positions"] = corr.pixel_positions
    for j, im in enumerate(corr.images):
        arrays[f"pixel_ids_{j}"] = im.pixel_ids
        arrays[f"object_points_{j}"] = im.object_points
        arrays[f"valid_{j}"] = im.valid
        if im.image_points is not None:
            arrays[f"image_points_{j}"] = im.image_points
    header["sha256"] = arrays_digest(arrays)
    arrays["header"] = np.array(json.dumps(header))
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    write_atomic(path, buf.getvalue())
    return path


def _header_int(f: str, where: str, header: Mapping[str, Any], key: str, lo: int, hi: int) -> int:
    v = header.get(key)
    if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
        raise ValueError(f"{f}: {where}: header {key} must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def load_correspondences(path: str | os.PathLike[str]) -> Correspondences:
    """Read a file written by :func:`save_correspondences`.

    Every size in the header is checked against the arrays the file holds before anything is
    allocated, and the arrays against the header's SHA-256 (files of version 2); a damaged or
    hostile file raises ValueError, never another exception.

    Raises:
        FileNotFoundError, IsADirectoryError, PermissionError: the file cannot be opened.
        ValueError: not a raycam correspondence file, an unsupported version, a corrupted
            archive, a checksum mismatch, or a missing or inconsistent array (the validation of
            :class:`Correspondences` runs again).
        TypeError: an array of the wrong dtype (e.g. float pixel ids).
    """
    f = "load_correspondences"
    where = repr(str(path))
    data = read_input_file(f, path)
    if data.lstrip()[:1] in (b"{", b"["):
        raise ValueError(f"{f}: {where} is a JSON file (a camera file?), not a correspondence file; those are "
                         "NPZ archives written by raycam.capture.save_correspondences")
    npz = read_npz(f, where, data)
    if "header" not in npz:
        raise ValueError(f"{f}: {where} has no header; not a raycam correspondence file")
    h = npz.pop("header")
    if h.shape != () or h.dtype.kind != "U":
        raise ValueError(f"{f}: {where}: header must be a JSON string, got a {h.dtype} array of shape {h.shape}")
    try:
        header = json.loads(str(h))
    except ValueError as exc:
        raise ValueError(f"{f}: header of {where} is not valid JSON ({exc})") from None
    if not isinstance(header, dict):
        raise ValueError(f"{f}: header of {where} must be a JSON object, got {type(header).__name__}")
    if header.get("format") != FORMAT_NAME:
        raise ValueError(f"{f}: {where} has format {header.get('format')!r}, expected {FORMAT_NAME!r}")
    version = header.get("version")
    if version not in (1, FORMAT_VERSION) or isinstance(version, bool):
        raise ValueError(f"{f}: unsupported version {version!r} (this raycam reads versions 1 to {FORMAT_VERSION})")
    n_images = _header_int(f, where, header, "n_images", 0, len(npz))
    # n_pixels bounds the ids; dense() checks its own allocation. 2**40 keeps products in int64.
    n_pixels = _header_int(f, where, header, "n_pixels", 0, 2**40)
    has_ip = header.get("has_image_points")
    if not (isinstance(has_ip, list) and len(has_ip) == n_images and all(isinstance(b, bool) for b in has_ip)):
        raise ValueError(f"{f}: {where}: header has_image_points must be a list of {n_images} booleans")
    for key in ("planar", "has_pixel_positions"):
        if not isinstance(header.get(key), bool):
            raise ValueError(f"{f}: {where}: header {key} must be a boolean, got {header.get(key)!r}")
    if not isinstance(header.get("metadata"), dict):
        raise ValueError(f"{f}: {where}: header metadata must be a JSON object")
    if version >= 2:
        if arrays_digest(npz) != header.get("sha256"):
            raise ValueError(f"{f}: {where} is corrupted: its arrays do not match the checksum in its header")
    expected = {f"{k}_{j}" for j in range(n_images) for k in ("pixel_ids", "object_points", "valid")}
    expected |= {f"image_points_{j}" for j in range(n_images) if has_ip[j]}
    expected |= {"pixel_positions"} if header["has_pixel_positions"] else set()
    if set(npz) != expected:
        missing, extra = sorted(expected - set(npz)), sorted(set(npz) - expected)
        raise ValueError(f"{f}: {where} does not hold the arrays its header lists"
                         + (f"; missing {missing[:5]}" if missing else "") + (f"; unexpected {extra[:5]}" if extra else ""))
    images = []
    for j in range(n_images):
        ip = npz[f"image_points_{j}"] if has_ip[j] else None
        images.append(ImageCorrespondences(npz[f"pixel_ids_{j}"], npz[f"object_points_{j}"], npz[f"valid_{j}"], ip))
    pp = npz.get("pixel_positions")
    return Correspondences(tuple(images), n_pixels, header["planar"], pp, header["metadata"])
