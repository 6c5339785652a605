"""Progress lines of a long calibration (raycam._progress): stages and heartbeats reach the
receiver, nothing else changes, and no receiver means no lines."""

from __future__ import annotations

import numpy as np
import pytest

from raycam import _progress
from raycam.calib.corners import calibrate_corners
from raycam.models import PinholeBrown
from raycam.sim.corner_views import simulate_corner_views


def test_report_reaches_only_the_current_receiver():
    got = []
    _progress.report("nobody listens")
    with _progress.report_to(got.append):
        _progress.report("a")
        with _progress.report_to(None):
            _progress.report("muted")
        _progress.report("b")
    _progress.report("after")
    assert got == ["a", "b"]


def test_heartbeat_waits_for_silence(monkeypatch):
    got = []
    with _progress.report_to(got.append):
        _progress.heartbeat(lambda: "too soon")
        monkeypatch.setattr(_progress, "HEARTBEAT_S", 0.0)
        _progress.heartbeat(lambda: "now")
    assert got == ["now"]


def test_report_to_refuses_a_non_callable():
    with pytest.raises(TypeError, match="progress must be a callable taking one str, or None, got int"):
        with _progress.report_to(3):
            pass


def test_calibrate_corners_progress_lines_and_same_result(rng, monkeypatch):
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 6, rng, noise_px=0.2)
    quiet = calibrate_corners(cs, model="opencv5")
    monkeypatch.setattr(_progress, "HEARTBEAT_S", 0.0)  # every iteration of every adjustment reports
    lines = []
    loud = calibrate_corners(cs, model="opencv5", progress=lines.append)
    assert lines[0].startswith("start: equidistant focal-length sweep on 6 views, then all 6 views posed")
    assert any(ln.startswith("opencv5: fitting 9 parameters and 6 poses") for ln in lines)
    assert any(ln.startswith("opencv5: training RMS") and "cross-validating (5 folds)" in ln for ln in lines)
    assert any(ln.startswith("  adjusting the intrinsics and the poses on ") for ln in lines)
    assert loud.status == quiet.status == "OK"
    assert loud.rms_px == quiet.rms_px and np.array_equal(loud.camera.params, quiet.camera.params)
