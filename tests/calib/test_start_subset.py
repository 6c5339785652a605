"""A large corner set starts on every k-th view (raycam.calib.corners.START_MAX_CORNERS), then
fits every candidate on all views: the same calibration as a start on all views."""

from __future__ import annotations

import numpy as np

from raycam.calib import corners as cc
from raycam.calib.corner_bundle import CornerTable
from raycam.models import PinholeBrown
from raycam.sim.corner_views import simulate_corner_views


def _table(counts):
    return CornerTable.from_views([np.zeros((n, 2)) for n in counts], [np.zeros((n, 3)) for n in counts])


def test_start_views_all_below_the_cap_every_kth_above(monkeypatch):
    assert np.array_equal(cc._start_views(_table([1000] * 100)), np.arange(100))  # 1e5 corners: all
    assert np.array_equal(cc._start_views(_table([1000] * 1000)), np.arange(0, 1000, 10))  # 1e6: 100 views
    # few views of many corners: never fewer than START_MIN_VIEWS views
    assert np.array_equal(cc._start_views(_table([50_000] * 60)), np.arange(60))
    monkeypatch.setattr(cc, "START_MAX_CORNERS", 10)
    assert len(cc._start_views(_table([5] * 200))) == 200 // (200 // cc.START_MIN_VIEWS)


def test_subset_start_gives_the_same_calibration(rng, monkeypatch):
    truth = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
    cs, _ = simulate_corner_views(truth, 24, rng)  # noise-free
    full = cc.calibrate_corners(cs, model="opencv5")
    lines = []
    monkeypatch.setattr(cc, "START_MAX_CORNERS", 200)
    monkeypatch.setattr(cc, "START_MIN_VIEWS", 6)
    sub = cc.calibrate_corners(cs, model="opencv5", progress=lines.append)
    assert lines[0].startswith("start: equidistant focal-length sweep on 8 views, then 6 of 24 views posed")
    for cal in (full, sub):
        assert cal.status == "OK" and cal.posed.all()
        assert np.allclose(cal.camera.params, truth.params, rtol=1e-7, atol=1e-9)
    assert sub.rms_px < 1e-6 and full.rms_px < 1e-6
