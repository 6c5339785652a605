"""The rebuilt per-pixel route (issue 10 section 1): frozen starts, one engine, the input
prepared once."""

import dataclasses

import numpy as np
import pytest

from raycam.calib import engine, starts
from raycam.calib.pipeline import CalibrationOptions, calibrate
from raycam.capture import Correspondences
from test_pipeline import session


@pytest.fixture(scope="module")
def fisheye():
    return session("fisheye", 8, 0.0, np.random.default_rng(11), step=8)


def test_linear_start_is_frozen_and_holds_its_poses(fisheye):
    dev, poses, corr = fisheye
    P, V = corr.dense()
    start = starts.linear(P, V, corr.planar, "central", CalibrationOptions())
    assert start.ok and start.extend and start.model == "central"
    assert start.posed.sum() == len(start.order) >= 3 and start.posed[list(start.order)].all()
    assert np.isnan(start.ref_from_object.R[~start.posed]).all()
    assert start.history[0]["step"] == "linear" and start.centre.shape == (3,)
    # noise-free: the start's relative poses are the truth's (ref_from_object_j = ref_from_dev dev_from_object_j)
    ref = start.order[0]
    for j in start.order[1:]:
        truth = poses[ref].inverse() @ poses[j]
        assert np.abs(start.ref_from_object.R[j] - truth.R).max() < 1e-9
    with pytest.raises(dataclasses.FrozenInstanceError):
        start.status = "X"


def test_engine_turns_a_failed_start_into_a_failed_calibration(fisheye):
    _, _, corr = fisheye
    P, V = corr.dense()
    cal = engine.run(starts.Start("central", "TOO_FEW_POINTS", "nothing shared"), P, V, CalibrationOptions())
    assert not cal.success and cal.status == "TOO_FEW_POINTS" and cal.diagnosis == "nothing shared"
    assert cal.posed.shape == (corr.n_images,) and not cal.valid.any() and np.isnan(cal.rays.origins).all()


def test_the_noncentral_route_from_central_is_the_engine_on_the_central_result(fisheye):
    """calibrate(model="noncentral") of a central camera = the engine run from the central
    calibration (starts.from_central), to the last bit."""
    _, _, corr = fisheye
    nc = calibrate(corr, model="noncentral")
    assert nc.success and "CAMERA_CENTRAL" in nc.diagnosis
    # the side of the boards read as the non-central route reads it: its start's diagnosis
    # states it as this central calibration does
    central = calibrate(corr, model="central")
    P, V = corr.dense()
    start = starts.from_central(central, "CAMERA_CENTRAL")
    assert not start.extend and start.fallback[0] is central.rays.origins and start.central is central
    direct = engine.run(start, P, V, CalibrationOptions(board_side="-z"))
    np.testing.assert_array_equal(direct.rays.origins, nc.rays.origins)
    np.testing.assert_array_equal(direct.rays.directions, nc.rays.directions)
    np.testing.assert_array_equal(direct.ref_from_object.R, nc.ref_from_object.R)
    assert nc.diagnosis.startswith(direct.diagnosis)


def test_the_input_is_prepared_once(fisheye, monkeypatch):
    """The non-central route through the central start and the auto route build the dense
    arrays and read the board orientation once (before the rebuild: once per inner calibrate
    and once more per usability check)."""
    import raycam.calib.pipeline as pipeline

    _, _, corr = fisheye
    calls = {"dense": 0, "orient": 0}
    dense, orient = Correspondences.dense, pipeline.image_orientations

    def counted_dense(self, *a, **k):
        calls["dense"] += 1
        return dense(self, *a, **k)

    def counted_orient(c):
        calls["orient"] += 1
        return orient(c)

    monkeypatch.setattr(Correspondences, "dense", counted_dense)
    monkeypatch.setattr(pipeline, "image_orientations", counted_orient)
    cal = calibrate(corr, model="noncentral")
    assert cal.success and "central model" in cal.diagnosis
    assert calls == {"dense": 1, "orient": 1}


def test_rig_start_registers_the_cameras():
    from test_pipeline import _accuracy_session

    run = _accuracy_session("stereo-rig", 6, 0.0, rig=True)
    cams = run.dev.camera_of(run.corr.pixel_positions)
    cal = calibrate(run.corr, model="noncentral", rig_cameras=cams)
    start = starts.rig(cal.rig.cameras, cams)
    assert start.ok and start.rig.centres.shape == (2, 3)
    assert abs(np.linalg.norm(start.rig.centres[1] - start.rig.centres[0]) - 0.12) < 1e-6
    assert [h["step"] for h in start.history] == ["rig camera", "rig camera", "noncentral refinement from the rig start"]
    # cameras that share no posed image: no start, named
    lonely = dataclasses.replace(cal.rig.cameras[1], posed=np.zeros_like(cal.rig.cameras[1].posed))
    bad = starts.rig((cal.rig.cameras[0], lonely), cams)
    assert not bad.ok and bad.status == "TOO_FEW_POINTS" and "not observable" in bad.diagnosis
