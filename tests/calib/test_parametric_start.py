"""``raycam.calibrate(..., start=...)``: the per-pixel central calibration started from a
parametric camera and its poses (:func:`raycam.calib.starts.parametric`), where the seed's
linear start cannot reach every image (too little overlap)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from raycam.calib import starts
from raycam.calib.pipeline import calibrate
from raycam.geometry import Pose
from raycam.models import KannalaBrandt
from raycam.sim.board_ring import board_correspondences as _capture
from raycam.sim.board_ring import ring_poses as _ring_poses

CAM = KannalaBrandt(320, 240, 120.0, 121.0, 161.0, 118.0, k=(0.05, -0.01, 0.002, 0.0))


def _errors(cal, poses, scale=1.0):
    """Largest ray angle (rad, from the cross product: exact near 0) and centre error against the
    truth in the calibration's reference frame (the object frame of its reference image)."""
    ref = cal.reference_image
    rays, _ = CAM.rays(cal.pixel_positions)
    d_true = rays.directions @ poses.R[ref]
    v = cal.valid
    ang = np.linalg.norm(np.cross(cal.rays.directions[v], d_true[v]), axis=1).max()
    return float(ang), float(np.linalg.norm(cal.centre - scale * (-poses.R[ref].T @ poses.t[ref])))


@pytest.fixture(scope="module")
def sparse_ring():
    """8 boards around the axis whose neighbours share 25-39 sample pixels: the linear start
    calibrates the first set and can pose only 4 images."""
    poses = _ring_poses(np.random.default_rng(0), 8)
    return poses, _capture(CAM, poses, 0.25)


def test_parametric_start_poses_what_the_linear_start_cannot(sparse_ring):
    poses, corr = sparse_ring
    lin = calibrate(corr, model="central")
    assert lin.success and lin.posed.sum() == 4  # the linear route: half the images lost
    cal = calibrate(corr, model="central", start="parametric")
    assert cal.success and cal.posed.all(), cal.diagnosis
    assert cal.diagnosis.startswith("kannala-brandt start: 8 of 8 images posed by it")
    assert cal.history[0]["step"] == "parametric start"
    assert cal.valid.sum() > 1.9 * lin.valid.sum()
    ang, dc = _errors(cal, poses)
    assert ang < 1e-9 and dc < 1e-9  # noise-free: exact rays and centre
    # every pose exact in the reference frame
    ref_from_cam = poses[cal.reference_image].inverse()
    true = ref_from_cam @ poses
    assert np.abs(cal.ref_from_object.R - true.R).max() < 1e-9
    assert np.abs(cal.ref_from_object.t - true.t).max() < 1e-9


def test_given_camera_start_in_another_unit():
    """A given camera and poses (the object in mm, so scaled inside): exact rays, the centre in
    the caller's unit; images the start did not pose are posed by the engine."""
    poses = _ring_poses(np.random.default_rng(1), 6, spread=0.4)
    corr = _capture(CAM, poses, 0.4, scale=1000.0)
    R, t = poses.R.copy(), 1000.0 * poses.t
    R[2], t[2] = np.nan, np.nan  # the start lost image 2
    given = SimpleNamespace(camera=CAM, cam_from_target=Pose(R, t, check=False), success=True)
    cal = calibrate(corr, model="central", start=given)
    assert cal.success and cal.posed.all(), cal.diagnosis
    assert "given camera start: 5 of 6 images posed by it" in cal.diagnosis
    assert any(h["step"] == "added" and h["image"] == 2 for h in cal.history)
    ang, dc = _errors(cal, poses, scale=1000.0)
    assert ang < 1e-9 and dc < 1e-6


def test_start_argument_errors(sparse_ring):
    _, corr = sparse_ring
    with pytest.raises(ValueError, match="calibrate: start must be one of"):
        calibrate(corr, model="central", start="parametrc")
    with pytest.raises(ValueError, match="calibrate: start other than 'linear' needs model='central'"):
        calibrate(corr, start="parametric")
    with pytest.raises(TypeError, match="calibrate: start must be one of .* got int"):
        calibrate(corr, model="central", start=3)
    short = SimpleNamespace(camera=CAM, cam_from_target=Pose(np.tile(np.eye(3), (2, 1, 1)), np.zeros((2, 3))),
                            success=True)
    with pytest.raises(ValueError, match="calibrate: start.cam_from_target must hold 8 poses"):
        calibrate(corr, model="central", start=short)
    failed = SimpleNamespace(camera=None, cam_from_target=None, success=False, status="TOO_SPARSE", diagnosis="few")
    cal = calibrate(corr, model="central", start=failed)
    assert not cal.success and cal.status == "TOO_SPARSE" and "the parametric start failed: few" in cal.diagnosis


def test_start_with_one_posed_image_fails():
    V = np.ones((3, 5), bool)
    R = np.full((3, 3, 3), np.nan)
    R[0] = np.eye(3)
    t = np.zeros((3, 3))
    rays = SimpleNamespace(origins=np.zeros((5, 3)), directions=np.tile([0.0, 0.0, 1.0], (5, 1)))
    st = starts.parametric(rays, np.ones(5, bool), Pose(R, t, check=False), V)
    assert not st.ok and st.status == "TOO_FEW_POINTS" and "posed 1 image(s)" in st.diagnosis
