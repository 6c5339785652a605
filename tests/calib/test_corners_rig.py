"""A multi-camera rig from corners: one central spline per camera plus cam_from_rig."""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from _align import board_alignment, line_errors
from raycam.calib.corners import CornerOptions, calibrate_corners
from raycam.calib.corners_rig import SplineRig, calibrate_rig_corners
from raycam.sim.corner_views import board_points, simulate_corner_views, simulate_rig_corner_views

BOARD = board_points(8, 6, 0.04)
OPTIONS = CornerOptions(candidates=("opencv5",), folds=2)


@pytest.fixture(scope="module")
def rig():
    return sim.device("stereo-rig", width=160, height=120, f=150.0)


def _sub(rig):
    return list(zip(rig.x0, [c.width for c in rig.cams]))


def _errors(cal, rig, poses):
    """Ray angles (rad) in the rig frame after the rigid motion of the board corners."""
    posed = np.flatnonzero(cal.posed)
    A, b = board_alignment(BOARD, cal.rig_from_target.R[posed], cal.rig_from_target.t[posed], poses.R[posed], poses.t[posed])
    q = np.stack(np.meshgrid(np.arange(0.0, rig.width, 6.0), np.arange(0.0, rig.height, 6.0)), -1).reshape(-1, 2)
    return line_errors(cal.camera, rig, q, A, b, 0.4)


class TestCalibrateRigCorners:
    def test_noise_free(self, rig):
        """OpenCV's 5-coefficient model is each camera's class: exact rays and baseline."""
        cs, poses = simulate_rig_corner_views(rig, 8, np.random.default_rng(3), board=BOARD, distance=0.4,
                                              max_angle_rad=0.3)
        cal = calibrate_rig_corners(cs, sub_images=_sub(rig), model="opencv5", options=OPTIONS)
        assert cal.success, cal.diagnosis
        assert isinstance(cal.camera, SplineRig) and cal.posed.all()
        assert cal.rms_px < 1e-8
        ang, dist, ok = _errors(cal, rig, poses)
        assert ok.mean() > 0.9
        assert ang.max() < 1e-9 and dist.max() < 1e-9
        base = np.linalg.norm(cal.camera.cam_from_rig.inverse().t[1] - cal.camera.cam_from_rig.inverse().t[0])
        assert abs(base - 0.12) < 1e-9
        # pixels -> rays -> points -> pixels in the rig frame
        q = np.array([[40.0, 60.0], [320.0, 30.0]])  # the second: camera 1 only (camera 0 wins where both see)
        r, ok = cal.camera.rays(q)
        uv, okp = cal.camera.project(r.origins + 0.7 * r.directions)
        assert ok.all() and okp.all()
        np.testing.assert_allclose(uv, q, atol=1e-7)

    def test_noisy(self, rig):
        cs, poses = simulate_rig_corner_views(rig, 8, np.random.default_rng(4), board=BOARD, distance=0.4,
                                              max_angle_rad=0.3, noise_px=0.2)
        cal = calibrate_rig_corners(cs, sub_images=_sub(rig), model="opencv5", options=OPTIONS)
        assert cal.success, cal.diagnosis
        assert 0.2 < cal.rms_px < 0.3  # sqrt(2) sigma, less the fitted share
        ang, _, _ = _errors(cal, rig, poses)
        assert np.sqrt(np.mean(ang ** 2)) < 3e-3

    def test_disconnected(self, rig, rng):
        """Camera 1 never sees a board together with camera 0: a named failure."""
        cs, _ = simulate_rig_corner_views(rig, 8, rng, board=BOARD, distance=0.4, max_angle_rad=0.3)
        views = []
        for j, v in enumerate(cs.views):
            keep = (v.pixels[:, 0] < rig.x0[1] - 0.5) if j % 2 else (v.pixels[:, 0] >= rig.x0[1] - 0.5)
            views.append((v.pixels[keep], v.points[keep]))
        cal = calibrate_rig_corners(views, cs.image_size, sub_images=_sub(rig), model="opencv5", options=OPTIONS)
        assert not cal.success and cal.status == "RIG_DISCONNECTED" and cal.camera is None

    def test_exceptions(self, rig, rng):
        cs, _ = simulate_rig_corner_views(rig, 2, rng, board=BOARD, distance=0.4, max_angle_rad=0.3)
        with pytest.raises(ValueError, match="calibrate_rig_corners: sub_images must name at least one camera"):
            calibrate_rig_corners(cs, sub_images=[])


def test_three_camera_rig_from_corners():
    """The three divergent cameras: exact noise-free, and at 0.2 px the seeded ray error small
    (at 120 x 120 px, f 120, 10 views the 9 coefficients per camera leave cx, cy 1-2.5 px off: 6.5
    mrad at seed 6; at 240 x 240, f 240, 1.8 mrad)."""
    rig = sim.device("three-camera-rig", width=240, height=240, f=240.0)
    for noise, seed in ((0.0, 5), (0.2, 6)):
        cs, poses = simulate_rig_corner_views(rig, 10, np.random.default_rng(seed), board=BOARD, distance=0.4,
                                              max_angle_rad=0.4, noise_px=noise)
        cal = calibrate_rig_corners(cs, sub_images=_sub(rig), model="opencv5", options=OPTIONS)
        assert cal.success, cal.diagnosis
        assert len(cal.camera.cam_from_rig) == 3
        ang, dist, ok = _errors(cal, rig, poses)
        assert ok.mean() > 0.8
        if noise == 0:
            assert cal.rms_px < 1e-8 and ang.max() < 1e-7 and dist.max() < 1e-9  # (arccos: 1.5e-8 rad resolution)
            for k, truth in enumerate(rig.rig_from_cams):  # the calibrated rig frame is camera 0's
                rel, rel_true = cal.camera.cam_from_rig[k], truth.inverse() @ rig.rig_from_cams[0]
                assert np.abs(rel.t - rel_true.t).max() < 1e-9 and np.abs(rel.R - rel_true.R).max() < 1e-9
        else:
            assert 0.2 < cal.rms_px < 0.3
            assert np.sqrt(np.mean(ang ** 2)) < 3e-3


def test_one_camera_model_on_a_rig_image_names_the_rig_route(rig):
    """calibrate_corners given a rig image: POOR_FIT (about 120 px), and the diagnosis says why
    and which route to take."""
    cs, _ = simulate_rig_corner_views(rig, 6, np.random.default_rng(0), board=BOARD, distance=0.4,
                                      max_angle_rad=0.3, noise_px=0.2)
    cal = calibrate_corners(cs, options=OPTIONS)
    assert cal.status == "POOR_FIT" and not cal.success
    assert "6 of 6 views (view0, view1, view2, ...) hold the same board point at two pixels" in cal.diagnosis
    assert "raycam.calibrate_rig_corners(corners, sub_images=" in cal.diagnosis


def test_poor_fit_of_one_camera_only_asks_about_a_rig(rng):
    """Shuffled corners of one camera: no board point twice, so no claim that it is a rig."""
    cs, _ = simulate_corner_views(sim.device("pinhole"), 5, rng, board=BOARD, distance=0.6)
    shuffled = [(rng.permutation(v.pixels), v.points) for v in cs.views]
    cal = calibrate_corners(shuffled, cs.image_size, options=OPTIONS)
    assert cal.status == "POOR_FIT"
    assert "two pixels" not in cal.diagnosis
    assert "is the image several cameras side by side? then calibrate it with raycam.calibrate_rig_corners" \
        in cal.diagnosis


def test_a_camera_shorter_than_the_image_names_its_corners_below_it():
    """sub_images with a camera's own height: a corner below that camera's image is an error
    naming calibrate_rig_corners and the camera (it failed inside calibrate_corners)."""
    rig = sim.registry.stereo_rig()
    cs = simulate_rig_corner_views(rig, 6, np.random.default_rng(0), noise_px=0.2)
    cs = cs[0] if isinstance(cs, tuple) else cs
    sub = [(x0, c.width, 200) for x0, c in zip(rig.x0, rig.cams)]
    with pytest.raises(ValueError, match=r"calibrate_rig_corners: camera 0 \('left'\): view .* below the camera's"):
        calibrate_rig_corners(cs, sub_images=sub, model="opencv5", camera_names=["left", "right"])
