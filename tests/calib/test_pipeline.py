"""End-to-end generic calibration (seed section 3.2) on simulated devices."""

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.pipeline import CalibrationOptions, calibrate, choose_initial_images
from raycam.capture import Correspondences, ImageCorrespondences
from raycam.capture.simulated import correspondences_from_observations
from raycam.experiments.evaluation import calibration_errors
from raycam.experiments.sessions import calibration_session


def session(name, n, noise, rng, step=6):
    dev = sim.device(name)
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, n, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step, pixel_noise_px=noise)
    return dev, poses, correspondences_from_observations(obs, dev.width, planar=True)


def test_central_fisheye_noise_free_is_exact(rng):
    dev, poses, corr = session("fisheye", 12, 0.0, rng)
    cal = calibrate(corr, model="central")
    assert cal.success and cal.posed.sum() >= 10
    err = calibration_errors(cal, corr, dev, poses)
    assert err["ray_angle_deg"]["max"] < 1e-5
    assert err["rotation_deg"]["max"] < 1e-9 and err["translation"]["max"] < 1e-10
    assert cal.statistics.rms < 1e-12
    # the incremental extension calibrated far more pixels than the initial linear set
    assert cal.n_calibrated > 1.3 * cal.linear.valid.sum()
    assert [h["step"] for h in cal.history][0] == "linear"


def test_noncentral_axial_device_starts_central_noise_free(rng):
    # an axial camera: the non-central linear method is degenerate (note D3), so the pipeline
    # starts from the central model and refines non-centrally; exact without noise
    dev, poses, corr = session("fisheye-noncentral", 14, 0.0, rng)
    cal = calibrate(corr, model="noncentral")
    assert cal.success
    assert "CAMERA_AXIAL" in cal.diagnosis or "CAMERA_CENTRAL" in cal.diagnosis
    err = calibration_errors(cal, corr, dev, poses)
    assert err["rotation_deg"]["max"] < 1e-6
    # free lines (pixels seen in >= 3 posed images, or 2 far enough apart) are exact; the
    # others keep the central ray, off by the entrance pupil's travel (5 mm) at most
    free = cal.valid & (cal.n_observations >= 3)
    d = _line_errors(cal, corr, dev, poses, free)
    assert free.sum() > 100 and np.max(d) < 1e-9
    two = cal.valid & (cal.n_observations == 2)
    assert np.median(_line_errors(cal, corr, dev, poses, two)) < 1e-9
    once = cal.valid & (cal.n_observations == 1)
    assert np.max(_line_errors(cal, corr, dev, poses, once)) < 5e-3


def _line_errors(cal, corr, dev, poses, sel):
    """Distance of each selected calibrated line to the true ray, at the true ray's origin and
    0.5 m along it (device frame)."""
    dev_from_ref = poses[cal.reference_image]
    truth, _ = dev.rays(corr.pixel_positions[sel])
    o = dev_from_ref.apply(cal.rays.origins[sel])
    d = dev_from_ref.apply_rotation(cal.rays.directions[sel])
    out = []
    for lam in (0.0, 0.5):
        X = truth.origins + lam * truth.directions
        out.append(np.linalg.norm(np.cross(X - o, d), axis=1))
    return np.max(out, axis=0)


def test_central_noise_statistics(rng):
    dev, poses, corr = session("fisheye", 16, 0.2, rng)
    cal = calibrate(corr, model="central")
    err = calibration_errors(cal, corr, dev, poses)
    # 0.2 px on a 143 px focal length is 0.08 deg per observation; poses of a 0.36 m grid at
    # 0.3-0.8 m come out at a fraction of a degree
    assert cal.success and 0.005 < err["ray_angle_deg"]["median"] < 1.5
    assert err["rotation_deg"]["median"] < 2.0
    assert 1e-4 < cal.statistics.rms < 5e-3


def test_choose_initial_images_prefers_overlap():
    V = np.zeros((5, 100), bool)
    V[0, :60] = V[1, 10:70] = V[2, 20:80] = True  # three images overlapping on 40 pixels
    V[3, 90:] = V[4, 85:] = True
    assert choose_initial_images(V, "noncentral", planar=True)[0] == [0, 1, 2]
    assert choose_initial_images(V, "central", planar=False)[0] in ([0, 1], [1, 2])


def test_failure_is_a_result(rng):
    # three images of one pixel each: nothing can be calibrated linearly
    ims = tuple(ImageCorrespondences(np.array([0]), np.array([[0.1 * j, 0.0, 0.0]])) for j in range(3))
    cal = calibrate(Correspondences(ims, 1, planar=True), model="central")
    assert not cal.success and not cal.valid.any() and "linearly" in cal.diagnosis


def test_errors(rng):
    _, _, corr = session("pinhole", 4, 0.0, rng, step=20)
    with pytest.raises(ValueError, match="model must be one of"):
        calibrate(corr, model="axial")
    with pytest.raises(TypeError, match="corr must be a Correspondences"):
        calibrate("corr")
    with pytest.raises(ValueError, match="at least 3 images"):
        calibrate(corr.subset([0, 1]), model="noncentral")
    with pytest.raises(ValueError, match="min_pose_pixels must be a positive integer"):
        CalibrationOptions(min_pose_pixels=0)
    with pytest.raises(ValueError, match="loss must be one of"):
        CalibrationOptions(loss="l1")


def test_to_camera_round_trip(rng, tmp_path):
    dev, poses, corr = session("fisheye", 8, 0.0, rng)
    cal = calibrate(corr, model="central")
    cam = cal.to_camera(corr, dev.width, dev.height)
    px = corr.pixel_positions[cal.valid]
    rays, ok = cam.rays(px)
    assert ok.mean() > 0.99
    assert np.allclose(np.abs(np.einsum("ij,ij->i", rays.directions[ok], cal.rays.directions[cal.valid][ok])), 1, atol=1e-9)
    cam.save(str(tmp_path / "cam.json"))
    assert (tmp_path / "cam.json").exists()
