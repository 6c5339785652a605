"""``Calibration.camera``: the per-pixel route's result is self-contained (issue 10, section 1)."""

import dataclasses

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.pipeline import calibrate
from raycam.capture.simulated import correspondences_from_observations
from raycam.experiments.sessions import calibration_session
from raycam.models import GenericCamera


def _session(rng, height=True, noise=0.0):
    dev = sim.device("pinhole")
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, 8, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=8, pixel_noise_px=noise)
    corr = correspondences_from_observations(obs, dev.width, planar=True, height=dev.height if height else None)
    return dev, corr


def test_camera_needs_no_argument_and_equals_to_camera(rng):
    dev, corr = _session(rng)
    assert corr.metadata["image_size"] == [dev.width, dev.height]
    cal = calibrate(corr, model="central")
    assert cal.success and cal.image_size == (dev.width, dev.height)
    cam = cal.camera
    assert isinstance(cam, GenericCamera) and (cam.width, cam.height) == (dev.width, dev.height)
    ref = cal.to_camera(corr, dev.width, dev.height)
    px = corr.pixel_positions[cal.valid]
    r1, ok1 = cam.rays(px)
    r2, ok2 = ref.rays(px)
    assert ok1.all() and ok2.all()
    np.testing.assert_array_equal(r1.directions, r2.directions)
    # a point on a calibrated ray projects back to its pixel
    X = r1.origins + 2.0 * r1.directions
    uv, ok = cam.project(X)
    assert ok.all() and np.max(np.abs(uv - px)) < 1e-6


def test_camera_of_auto_holds_the_chosen_model(rng):
    _, corr = _session(rng, noise=0.1)
    cal = calibrate(corr)
    assert cal.model_selection is not None and cal.camera.kind == ("central" if cal.model == "central" else "noncentral")


def test_image_size_argument_and_errors(rng):
    dev, corr = _session(rng, height=False)
    cal = calibrate(corr, model="central")
    assert cal.success and cal.image_size is None
    with pytest.raises(ValueError, match="Calibration.camera: the image size is unknown"):
        cal.camera
    cal = calibrate(corr, model="central", image_size=(dev.width, dev.height))
    assert (cal.camera.width, cal.camera.height) == (dev.width, dev.height)
    for bad in ((640,), (640, 0), (640.5, 480), "640x480", (True, 480)):
        with pytest.raises(ValueError, match="calibrate: image_size must be"):
            calibrate(corr, model="central", image_size=bad)
    no_pixels = dataclasses.replace(cal, pixel_positions=None)
    with pytest.raises(ValueError, match="had no pixel_positions"):
        no_pixels.camera
    failed = dataclasses.replace(cal, success=False, status="TOO_FEW_POINTS")
    with pytest.raises(ValueError, match=r"the calibration failed \(TOO_FEW_POINTS\)"):
        failed.camera
