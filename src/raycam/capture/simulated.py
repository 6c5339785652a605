"""Correspondences from the simulator (raycam.sim observations) in the calibration data model."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .correspondences import Correspondences, ImageCorrespondences

__all__ = ["correspondences_from_observations"]


def correspondences_from_observations(observations: Sequence, width: int, *, planar: bool,
                                      metadata: dict | None = None, height: int | None = None) -> Correspondences:
    """Pack dense simulated observations (``raycam.sim.observe(..., dense=True)``).

    Pixel ids are renumbered compactly over the pixels that appear in any image (so a sparse
    pixel grid does not cost a full image of storage); ``pixel_positions`` keeps their (u, v).

    Args:
        observations: the per-image :class:`raycam.sim.Observation` list (dense ones).
        width: image width of the device (the simulator's ids are ``v * width + u``).
        planar: the target is a planar grid or a screen (z = 0, seen from -z).
        metadata: stored with the correspondences (device, target, noise ...).
        height: image height of the device; when given, ``metadata["image_size"]`` is
            ``[width, height]`` (so ``raycam.calibrate(corr).camera`` needs no argument).

    Raises:
        ValueError: sparse observations (they have no pixel ids: interpolate corners first,
            :func:`raycam.calib.correspondences_from_corners`), or no observation at all.
    """
    obs = list(observations)
    if any(o.pixel_ids is None for o in obs):
        raise ValueError("correspondences_from_observations: observations must be dense (pixel_ids set); "
                         "sparse corners need raycam.calib.correspondences_from_corners")
    if not obs or not any(len(o) for o in obs):
        raise ValueError("correspondences_from_observations: no observation in any image")
    all_ids = np.unique(np.concatenate([np.asarray(o.pixel_ids, dtype=np.int64) for o in obs]))
    images = []
    for o in obs:
        ids = np.searchsorted(all_ids, np.asarray(o.pixel_ids, dtype=np.int64))
        pts = np.array(o.points_target, dtype=np.float64)
        if planar:
            pts[:, 2] = 0.0  # exactly on the plane (the simulator's hits carry round-off)
        images.append(ImageCorrespondences(ids, pts))
    positions = np.c_[all_ids % width, all_ids // width].astype(np.float64)
    meta = dict(metadata or {})
    if height is not None:
        meta.setdefault("image_size", [int(width), int(height)])
    if planar:  # the simulator sees a board from its front, the -z side (raycam.calib: board_side)
        meta.setdefault("board_side", "-z")
    return Correspondences(tuple(images), int(all_ids.size), planar=planar, pixel_positions=positions,
                           metadata=meta)
