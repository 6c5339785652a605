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

from .._validate import as_float_array

__all__ = ["CornerView", "CornerSet"]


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
        px = as_float_array(func, f"pixels of view {self.name!r}", self.pixels, (None, 2))
        pts = as_float_array(func, f"points of view {self.name!r}", self.points, (None, 3))
        if len(px) != len(pts):
            raise ValueError(f"{func}: view {self.name!r} has {len(px)} pixels but {len(pts)} points")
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
        size = tuple(self.image_size) if isinstance(self.image_size, (tuple, list, np.ndarray)) else None
        if (size is None or len(size) != 2
                or not all(isinstance(s, (int, np.integer)) and not isinstance(s, bool) and s > 0 for s in size)):
            raise ValueError(f"{func}: image_size must be two positive integers (width, height), got {self.image_size!r}")
        object.__setattr__(self, "image_size", (int(size[0]), int(size[1])))
        views = tuple(self.views)
        if not all(isinstance(v, CornerView) for v in views):
            raise TypeError(f"{func}: views must be CornerView objects")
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
