"""rig_centres: the centre of each half of a side-by-side rig, from well-observed rays only."""

from __future__ import annotations

import types

import numpy as np
import pytest

from raycam.capture import Correspondences, ImageCorrespondences
from raycam.capture.real import rig_centres
from raycam.geometry import Rays


def _rig(rng, n_good=30, n_poor=10, W=100):
    centres = np.array([[-0.06, 0.0, 0.0], [0.06, 0.01, 0.0]])
    pix, origins, dirs, seen = [], [], [], []
    for g, c in enumerate(centres):
        for k in range(n_good + n_poor):
            poor = k >= n_good
            d = rng.normal(size=3) * [0.3, 0.3, 0.0] + [0, 0, 1]
            # a poorly observed ray keeps the central start: it passes through the middle of the rig
            o = centres.mean(axis=0) if poor else c
            pix.append([g * W + rng.uniform(0, W), rng.uniform(0, 50)])
            origins.append(o + rng.uniform(-1, 1) * d)
            dirs.append(d)
            seen.append(1 if poor else 4)
    seen = np.array(seen)
    n = len(seen)
    ims = []
    for j in range(4):
        ids = np.flatnonzero(seen > j)
        ims.append(ImageCorrespondences(ids, np.c_[rng.normal(size=(ids.size, 2)), np.zeros(ids.size)]))
    corr = Correspondences(tuple(ims), n, planar=True, pixel_positions=np.array(pix), metadata={"widths": [W, W]})
    cal = types.SimpleNamespace(posed=np.ones(4, bool), valid=np.ones(n, bool), rays=Rays(np.array(origins), np.array(dirs)))
    return cal, corr, centres


def test_centres_use_only_rays_seen_often_enough(rng):
    cal, corr, truth = _rig(rng)
    centres, rms, n = rig_centres(cal, corr)
    np.testing.assert_allclose(centres, truth, atol=1e-10)
    assert np.all(rms < 1e-10) and list(n) == [30, 30]
    # with every ray (the filter off) the poor rays pull both centres towards the middle
    pulled, rms_all, n_all = rig_centres(cal, corr, min_observations=1)
    assert list(n_all) == [40, 40]
    assert np.all(np.linalg.norm(pulled - truth, axis=1) > 1e-3)


def test_rig_centres_needs_widths(rng):
    cal, corr, _ = _rig(rng)
    bare = Correspondences(corr.images, corr.n_pixels, planar=True, pixel_positions=corr.pixel_positions)
    with pytest.raises(ValueError, match=r"rig_centres: corr must come from dataset_correspondences"):
        rig_centres(cal, bare)
