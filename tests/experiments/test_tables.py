"""Qualitative findings of the seed's experiments that must hold on the simulators."""

import numpy as np
import pytest

from raycam.experiments import table3, table4, table5
from raycam.experiments.common import GRID, fit_circle_3d


def test_table3_noise_free_pinhole_is_exact():
    rows = table3.run(devices=(("Pinhole", "pinhole", 3, ("central", "noncentral")),), noise_px=0.0)
    for r in rows:
        assert r["success"], r["diagnosis"]
        assert r["rms_percent"] < 1e-9
        assert r["ray_angle_p90_deg"] < 1e-5 and r["ray_distance"] < 1e-9
        assert r["rotation_max_deg"] < 1e-8 and r["translation"] < 1e-9


def test_turntable_poses_move_points_on_circles():
    from raycam import sim
    from raycam.geometry import Pose

    target = sim.PlanarGrid(**GRID)
    pose0 = Pose(np.eye(3), [-0.15, -0.1, 0.8])
    poses, point, axis = table4.turntable_poses(pose0, target, 9)
    X = np.array([p.apply(target.points[5]) for p in poses])
    f = fit_circle_3d(X)
    assert f.rms < 1e-12
    assert abs(abs(f.normal @ axis) - 1) < 1e-12
    # the circle's centre is on the turntable axis
    assert np.linalg.norm(np.cross(f.centre - point, axis)) < 1e-12


def test_table4_noise_free_fisheye_gives_exact_circles_with_both_models():
    rows = table4.run(devices=(("Fisheye", "fisheye", 8, 5),), noise_px=0.0, quick=True)
    for r in rows:
        assert r["grids"] == 5, r["model"]
        # also checks that non-central rays point at the scene (a flipped ray gives a 180 deg pose)
        assert r["circle_rms_percent"] < 1e-7 and r["rotation_max_deg"] < 1e-6, r["model"]


def test_table4_central_model_predicts_well_with_noise():
    rows = {r["model"]: r for r in table4.run(quick=True)}
    c = rows["central"]
    assert c["grids"] >= 5
    # poses predicted from the central calibration put the point on a circle to well under 1 %
    assert c["circle_rms_percent"] < 0.5
    assert "Spherical" in table4.format_table(list(rows.values()))


def test_table5_noise_free_agrees_with_truth():
    pytest.importorskip("cv2")
    res = table5.run(quick=True, noise_px=0.0)
    assert res["success"], res["diagnosis"]
    rt = res["raycam_truth"]
    assert max(rt["R"]) < 1e-8 and max(rt["t"]) < 1e-7 and max(rt["center"]) < 1e-7
    for r in res["rows"]:
        assert max(r["R"]) < 1e-4 and max(r["t"]) < 1e-2 and r["center"] < 1e-2


def test_table5_noisy_discrepancies_are_low():
    pytest.importorskip("cv2")
    res = table5.run(quick=True)
    assert res["success"], res["diagnosis"]
    for r in res["rows"] + res["truth"]:
        assert np.all(np.array(r["R"]) < 0.05) and np.all(np.array(r["t"]) < 3.0) and r["center"] < 5.0
    assert "R2" in table5.format_table(res) and "Center" in table5.to_markdown(res)


def test_overlap_more_pixels_seen_three_times_helps_the_noncentral_model():
    from raycam.experiments import overlap

    rows = overlap.run(quick=True)
    nc = {r["reach"]: r for r in rows if r["model"] == "noncentral"}
    sparse, dense = nc[0.8], nc[0.3]
    assert dense["seen3"] > 2 * sparse["seen3"]
    assert dense["success"] and sparse["success"]
    assert dense["rotation_deg"] < sparse["rotation_deg"]
