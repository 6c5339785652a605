"""The candidate lines of a corner calibration: an inf RMS says why (KaidanOmni's "train inf px")."""

from __future__ import annotations

import math

import numpy as np

from raycam.calib.corners import CandidateScore, calibrate_corners
from raycam.models import KannalaBrandt
from raycam.sim.corner_views import simulate_corner_views

# a 200 degree fisheye (as test_corner_calibration's): boards up to 97 deg off the axis
FISHEYE = KannalaBrandt(1000, 1000, 250.0, 251.0, 501.0, 498.0, k=(0.01, -0.002, 0.0003, 0.0))


def test_a_pinhole_model_beyond_90_deg_reports_its_unprojectable_training_corners(rng):
    cs, _ = simulate_corner_views(FISHEYE, 8, rng, max_angle_rad=1.7, distance=400.0)
    cal = calibrate_corners(cs, model="opencv8")
    sc = next(c for c in cal.candidates if c.model == "opencv8")
    n = sum(len(v.pixels) for v in cs.views)
    assert 0 < sc.train_unscored < n and math.isinf(sc.train_rms_px) and np.isfinite(sc.train_scored_rms_px)
    line = sc.line()
    assert f"train inf ({sc.train_unscored} unprojectable, {sc.train_scored_rms_px:.4g} px on the rest)" in line
    assert "train inf px" not in line and "inf +-" not in line
    entry = next(c for c in cal.report()["candidates"] if c["model"] == "opencv8")  # report.json's
    assert entry["train_unscored"] == sc.train_unscored and entry["train_rms_px"] is None
    assert entry["train_scored_rms_px"] == sc.train_scored_rms_px


def test_the_device_model_has_no_unprojectable_training_corner(rng):
    cs, _ = simulate_corner_views(FISHEYE, 8, rng, max_angle_rad=1.7, distance=400.0)
    sc = calibrate_corners(cs, model="kannala-brandt").candidates[0]
    assert sc.train_unscored == 0 and np.isfinite(sc.train_rms_px)
    assert "unprojectable" not in sc.line() and f"train {sc.train_rms_px:.4g} px" in sc.line()


def test_line_formats():
    finite = CandidateScore("kannala-brandt", 8, 0.38, 0.40, 0, 0.40, heldout_se_px=0.022, heldout_total=1232,
                            time_s=0.2, chosen=True)
    assert "train 0.38 px  held-out 0.4 +- 0.022 px  scored 1232/1232" in finite.line()
    inf = CandidateScore("opencv8", 12, math.inf, math.inf, 142, 3.0, heldout_se_px=0.13, heldout_total=1232,
                         time_s=0.4, train_unscored=142, train_scored_rms_px=2.864)
    assert ("train inf (142 unprojectable, 2.864 px on the rest)  held-out inf (3 +- 0.13 px on the scored)  "
            "scored 1090/1232") in inf.line()
    per_pixel = CandidateScore("per-pixel", 2000, math.nan, 0.5, 3, 0.49, heldout_total=1232, time_s=1.0)
    assert "train not computed  held-out 0.5 px" in per_pixel.line()  # was "train nan px"
