"""Figs. 5-6 on calibrated cameras and the seed's footnote 1 (screen patterns) reach their findings."""

import numpy as np

from raycam.experiments import hybrid_sfm, structured_light
from raycam.experiments.report import hybrid_findings, structured_light_findings


def test_structured_light_screen_is_more_accurate_than_grid_corners():
    rows = structured_light.run(quick=True)
    screen, corners = rows
    assert screen["route"] == "screen patterns" and corners["route"] == "grid corners"
    assert screen["success"] and corners["success"] and screen["posed"] == corners["posed"] == 4
    # the decoded screen positions are exact up to the phase noise; corner interpolation is not
    assert screen["ray_angle_deg"] < 0.2 * corners["ray_angle_deg"]
    assert screen["calibrated"] > corners["calibrated"]
    (f,) = structured_light_findings(rows)
    assert f["reproduced"] and f["beyond"]


def test_hybrid_sfm_pinhole_fisheye_on_calibrated_cameras():
    (r,) = hybrid_sfm.run(quick=True)
    assert r["success"] and not r["scale_observable"]  # two central cameras: no metric scale
    assert r["points"] > 100 and r["rotation_deg"] < 2.0 and r["point_rms_percent"] < 10.0
    (f,) = hybrid_findings([r])
    assert f["reproduced"]


def test_align_recovers_a_similarity():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(20, 3))
    from raycam.geometry import so3_exp

    Y = 2.5 * X @ so3_exp([0.3, -0.2, 0.1]).T + [1.0, 2.0, 3.0]
    assert np.abs(hybrid_sfm._align(X, Y, scale=True) - Y).max() < 1e-12
    assert np.abs(hybrid_sfm._align(X, Y, scale=False) - Y).max() > 0.1
