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


def test_a_scale_too_uncertain_to_claim_is_reported_with_its_sigma():
    """Fig. 6's stereo rig carries a scale; when its sigma is above the bound the table and the
    finding say so instead of a bare "up to scale" (two central cameras: no sigma at all)."""
    row = dict(figure="Fig. 6", camera1="stereo-rig", camera2="seed-fisheye", success=True, matches=226,
               points=143, scale_observable=False, scale_sigma=0.153, rotation_deg=0.2, translation_dir_deg=3.0,
               baseline_ratio=1.0, point_rms_percent=3.7)
    assert hybrid_sfm._scale_cell(row) == "up to scale (sigma 0.15)"
    assert hybrid_sfm._scale_cell(dict(row, scale_sigma=float("nan"))) == "up to scale"
    assert hybrid_sfm._scale_cell(dict(row, scale_observable=True)) == "metric"
    (f,) = hybrid_findings([row])
    assert f["reproduced"] and "relative standard deviation 0.15 is above the bound 0.06" in f["raycam"]
