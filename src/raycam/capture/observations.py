"""Corner observations: what a user has after detecting a calibration target in images.

A :class:`CornerSet` is the input of corner-based calibration: per view (one image), the
pixels where target points were seen and those points in the target's own frame (planar or
3D, any unit). Views may hold partial boards. Pixels follow the convention of the whole
package: (u, v) = (column, row), (0, 0) the centre of the top-left pixel.

The file form is :mod:`raycam.io.corners` (``raycam-corners`` JSON).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._validate import MAX_IMAGE_SIDE, as_float_array

__all__ = ["CornerView", "CornerSet", "check_image_size", "check_corner_views"]



def check_image_size(func: str, image_size) -> tuple[int, int]:
    """``image_size`` as ``(width, height)``: two positive integers up to 2^20 (integral floats
    accepted), else ValueError naming ``func`` and the value."""
    size = tuple(image_size) if isinstance(image_size, (tuple, list, np.ndarray)) else None
    ok = size is not None and len(size) == 2 and all(
        not isinstance(s, (bool, np.bool_)) and isinstance(s, (int, float, np.integer, np.floating))
        and np.isfinite(s) and s == int(s) and 0 < s <= MAX_IMAGE_SIDE for s in size)
    if not ok:
        raise ValueError(f"{func}: image_size must be (width, height), two positive integers up to 2^20, "
                         f"got {image_size!r}")
    return int(size[0]), int(size[1])


def check_corner_views(func: str, names: Sequence[str], pixels: Sequence[NDArray[np.float64]],
                       points: Sequence[NDArray[np.float64]], image_size: tuple[int, int], *,
                       distinct_views: bool = False) -> None:
    """Refuse corners no camera can have produced, naming the view and the row: a pixel outside
    the image (u in [-0.5, width - 0.5], v likewise: (0, 0) is the centre of the top-left
    pixel), the same corner (pixel and target point) twice in one view, two views of one name, and with
    ``distinct_views`` (a calibration's input) two views holding the same corners (one image
    given twice: it would count as independent evidence, and be its own held-out check)."""
    w, h = image_size
    seen_names: dict[str, int] = {}
    seen_views: dict[bytes, int] = {}
    for j, (name, q, X) in enumerate(zip(names, pixels, points)):
        if name in seen_names:
            raise ValueError(f"{func}: views {seen_names[name]} and {j} are both named {name!r}; view names must be unique")
        seen_names[name] = j
        out = np.flatnonzero(~np.all((q >= -0.5) & (q <= [w - 0.5, h - 0.5]), axis=1))
        if out.size:
            u, v = q[out[0]]
            raise ValueError(f"{func}: view {name!r} pixel row {out[0]} ({u:g}, {v:g}) lies outside the {w}x{h} image "
                             f"(u in [-0.5, {w - 0.5:g}], v in [-0.5, {h - 0.5:g}])")
        if len(X) > 1:  # the same point at two pixels is allowed: a rig's sub-images, a mirror's two images
            rows = np.c_[q, X]
            _, first, counts = np.unique(rows, axis=0, return_index=True, return_counts=True)
            if (counts > 1).any():
                row = int(first[np.flatnonzero(counts > 1)[0]])
                again = int(np.flatnonzero(np.all(rows == rows[row], axis=1))[1])
                raise ValueError(f"{func}: view {name!r} holds the corner of row {row} (the same pixel and target "
                                 f"point) again at row {again}; a corner may appear once per view")
        if distinct_views and len(q):
            key = q.tobytes() + X.tobytes()
            if key in seen_views:
                raise ValueError(f"{func}: views {seen_views[key]} and {j} ({names[seen_views[key]]!r}, {name!r}) hold "
                                 "the same corners: one image given twice")
            seen_views[key] = j


MAX_VIEW_NAME = 4096  # the longest image name a calibration file records (raycam.io.calibration_file)
#: the largest |coordinate| of a pixel or a target point: beyond it squared distances lose all
#: precision (1e300 overflowed in the linear start and was reported as TOO_SPARSE)
MAX_COORDINATE = 1e12


@dataclass(frozen=True)
class CornerView:
    """The corners seen in one image.

    Args:
        name: the image's name (file name or any label), for reports.
        pixels: (N,2) float64 pixel positions (u, v) of the corners.
        points: (N,3) float64 target-frame coordinates of the same corners.
        ids: optional (N,) int64 point ids (board corner or ChArUco ids), unique in the view.
    """

    name: str
    pixels: NDArray[np.float64]
    points: NDArray[np.float64]
    ids: NDArray[np.int64] | None = None

    def __post_init__(self) -> None:
        func = "CornerView"
        if not isinstance(self.name, str):
            raise TypeError(f"{func}: name must be a str, got {type(self.name).__name__}")
        if not self.name or len(self.name) > MAX_VIEW_NAME:  # what a calibration file can record
            raise ValueError(f"{func}: name must be a non-empty string of at most {MAX_VIEW_NAME} characters, "
                             f"got {len(self.name)} characters")
        px = as_float_array(func, f"pixels of view {self.name!r}", self.pixels, (None, 2))
        pts = as_float_array(func, f"points of view {self.name!r}", self.points, (None, 3))
        if len(px) != len(pts):
            raise ValueError(f"{func}: view {self.name!r} has {len(px)} pixels but {len(pts)} points")
        for what, a in (("pixels", px), ("points", pts)):
            if a.size and float(np.max(np.abs(a))) > MAX_COORDINATE:
                raise ValueError(f"{func}: {what} of view {self.name!r} must be at most {MAX_COORDINATE:g} in "
                                 f"magnitude, got {float(np.max(np.abs(a))):.3g} (a unit mix-up?)")
        # frozen: read-only copies where the arrays are the caller's (their flags stay as they were)
        px, pts = (a.copy() if a is b else a for a, b in ((px, self.pixels), (pts, self.points)))
        px.setflags(write=False)
        pts.setflags(write=False)
        object.__setattr__(self, "pixels", px)
        object.__setattr__(self, "points", pts)
        if self.ids is not None:
            ids = np.asarray(self.ids)
            if ids.ndim != 1 or len(ids) != len(px):
                raise ValueError(f"{func}: ids of view {self.name!r} must have shape ({len(px)},), got {ids.shape}")
            if ids.size and not np.issubdtype(ids.dtype, np.integer):
                raise TypeError(f"{func}: ids of view {self.name!r} must be integers, got dtype {ids.dtype}")
            ids = ids.astype(np.int64)
            if len(np.unique(ids)) != len(ids):
                raise ValueError(f"{func}: ids of view {self.name!r} must be unique")
            ids.setflags(write=False)
            object.__setattr__(self, "ids", ids)

    def __len__(self) -> int:
        return len(self.pixels)


@dataclass(frozen=True)
class CornerSet:
    """Corner observations of one camera: a sequence of views and the image size.

    Args:
        image_size: (width, height) in pixels.
        views: the views, each a :class:`CornerView`.
        units: the unit of the target coordinates (for reports only; calibration results are
            in this unit and do not otherwise depend on it).
    """

    image_size: tuple[int, int]
    views: tuple[CornerView, ...]
    units: str = "mm"
    planar: bool = field(init=False)

    def __post_init__(self) -> None:
        func = "CornerSet"
        size = check_image_size(func, self.image_size)
        object.__setattr__(self, "image_size", size)
        views = tuple(self.views)
        if not all(isinstance(v, CornerView) for v in views):
            raise TypeError(f"{func}: views must be CornerView objects")
        check_corner_views(func, [v.name for v in views], [v.pixels for v in views], [v.points for v in views], size)
        object.__setattr__(self, "views", views)
        if not isinstance(self.units, str) or not self.units:
            raise ValueError(f"{func}: units must be a non-empty str, got {self.units!r}")
        # Planar when every point of every view has z == 0 (the usual board frame).
        planar = all(not len(v) or bool(np.all(v.points[:, 2] == 0.0)) for v in views)
        object.__setattr__(self, "planar", planar)

    @classmethod
    def from_arrays(cls, pixels: Sequence[ArrayLike], points: Sequence[ArrayLike], image_size: tuple[int, int], *,
                    names: Sequence[str] | None = None, ids: Sequence[ArrayLike | None] | None = None,
                    units: str = "mm") -> "CornerSet":
        """Build a set from per-view arrays: ``pixels[i]`` (N_i,2) and ``points[i]`` (N_i,3)."""
        func = "CornerSet.from_arrays"
        if len(pixels) != len(points):
            raise ValueError(f"{func}: got {len(pixels)} pixel arrays but {len(points)} point arrays")
        if names is not None and len(names) != len(pixels):
            raise ValueError(f"{func}: names must have {len(pixels)} entries, got {len(names)}")
        if ids is not None and len(ids) != len(pixels):
            raise ValueError(f"{func}: ids must have {len(pixels)} entries, got {len(ids)}")
        views = tuple(
            CornerView(names[i] if names is not None else f"view{i}", pixels[i], points[i],
                       None if ids is None else ids[i])
            for i in range(len(pixels))
        )
        return cls(image_size, views, units)

    @property
    def width(self) -> int:
        return self.image_size[0]

    @property
    def height(self) -> int:
        return self.image_size[1]

    @property
    def n_corners(self) -> int:
        return sum(len(v) for v in self.views)

    def __len__(self) -> int:
        return len(self.views)

    def subset(self, view_indices: Sequence[int]) -> "CornerSet":
        """The set restricted to some views (in the given order)."""
        idx = list(view_indices)
        bad = [i for i in idx if not (isinstance(i, (int, np.integer)) and -len(self.views) <= i < len(self.views))]
        if bad:
            raise ValueError(f"CornerSet.subset: view index {bad[0]!r} out of range for {len(self.views)} views")
        return CornerSet(self.image_size, tuple(self.views[i] for i in idx), self.units)
