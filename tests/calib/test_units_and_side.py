"""The per-pixel route (``raycam.calibrate``) does not depend on the unit of the object, and
it knows which side of the boards the camera is on (issue 12).

Before: object coordinates scaled by 1e5 or 1e6 gave ``success=True`` with 9 of 10 images
dropped and a NaN RMS; a board seen from its +z side (or with mirrored coordinates (x, -y))
calibrated with status OK to the mirror image of the camera."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.checks import image_orientations
from raycam.calib.pipeline import BOARD_TURN, CalibrationOptions, calibrate, unit_scale
from raycam.capture.simulated import correspondences_from_observations
from raycam.experiments.sessions import calibration_session

SCALES = [1e-3, 1e-1, 1e3, 1e5, 1e6]


def _session(name, noise=0.0, n=10, seed=0, step=8):
    rng = np.random.default_rng(seed)
    dev = sim.device(name)
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, n, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=step, pixel_noise_px=noise)
    return correspondences_from_observations(obs, dev.width, planar=True)


def _mapped(corr, f, metadata=None):
    ims = tuple(dataclasses.replace(im, object_points=f(im.object_points)) for im in corr.images)
    return dataclasses.replace(corr, images=ims, metadata=corr.metadata if metadata is None else metadata)


def _angle(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))


def _same(cal, ref, k=1.0, F=np.eye(3), tol=1e-9):
    """``cal`` is ``ref`` seen in frames x -> k F x: same pixels and images, rays and poses."""
    assert cal.success and ref.success, (cal.diagnosis, ref.diagnosis)
    assert np.array_equal(cal.valid, ref.valid) and np.array_equal(cal.posed, ref.posed)
    ok, p = ref.valid, ref.posed
    size = ref.statistics.scene_size
    assert np.max(_angle(cal.rays.directions[ok], ref.rays.directions[ok] @ F.T)) < tol
    # origins: compare the lines (distance of the reference origin from the scaled line)
    o = ref.rays.origins[ok] @ F.T * k
    diff = np.cross(o - cal.rays.origins[ok], cal.rays.directions[ok])
    assert np.max(np.linalg.norm(diff, axis=1)) < tol * k * size
    R = np.einsum("ab,jbc,dc->jad", F, ref.ref_from_object.R[p], F)
    assert np.max(np.abs(cal.ref_from_object.R[p] - R)) < tol
    assert np.max(np.abs(cal.ref_from_object.t[p] - k * ref.ref_from_object.t[p] @ F.T)) < tol * k * size
    assert cal.statistics.rms == pytest.approx(k * ref.statistics.rms, rel=1e-3, abs=1e-12 * k * size)
    assert cal.statistics.scene_size == pytest.approx(k * size, rel=1e-9)


@pytest.fixture(scope="module")
def fisheye():
    corr = _session("fisheye")
    return corr, calibrate(corr, model="central")


@pytest.mark.parametrize("k", SCALES)
def test_central_calibration_scales_with_the_object(fisheye, k):
    corr, ref = fisheye
    cal = calibrate(_mapped(corr, lambda X: X * k), model="central")
    _same(cal, ref, k)
    assert np.allclose(cal.centre, k * ref.centre, rtol=0, atol=1e-9 * k)


@pytest.mark.parametrize("k", [1e-3, 1e6])
def test_noisy_noncentral_calibration_scales_with_the_object(k):
    corr = _session("fisheye-noncentral", noise=0.3, seed=2)
    ref = calibrate(corr, model="noncentral", options=CalibrationOptions(loss="huber", loss_scale=1e-3))
    cal = calibrate(_mapped(corr, lambda X: X * k), model="noncentral",
                    options=CalibrationOptions(loss="huber", loss_scale=1e-3 * k))
    _same(cal, ref, k, tol=1e-6)
    assert cal.bundle.final_cost == pytest.approx(k * k * ref.bundle.final_cost, rel=1e-4)


def test_unit_scale_is_a_power_of_two_near_the_scene_size(fisheye):
    corr, ref = fisheye
    for k in (1e-3, 1.0, 1e6):
        s = unit_scale(_mapped(corr, lambda X: X * k))
        assert np.log2(s) == int(np.log2(s))
        assert 0.5 < ref.statistics.scene_size * k / s < 2.5


# board side --------------------------------------------------------------------------------

def _turn(X):
    return X @ BOARD_TURN  # (x, -y, -z); on a board (z = 0) the same as mirrored (x, -y, 0)


def test_the_simulator_states_the_side_and_the_result_says_it(fisheye):
    corr, ref = fisheye
    assert corr.metadata["board_side"] == "-z"
    assert ref.board_side == "-z" and "camera on the -z side of the boards" in ref.diagnosis
    assert (image_orientations(corr) == 1).all()


@pytest.mark.parametrize("how", ["seen_from_plus_z", "mirrored_coordinates"])
def test_a_lens_camera_on_the_other_side_is_refused_not_mirrored(fisheye, how):
    corr, _ = fisheye
    f = _turn if how == "seen_from_plus_z" else (lambda X: X * [1.0, -1.0, 1.0])
    bad = _mapped(corr, f, metadata={})
    assert (image_orientations(bad) == -1).all()
    cal = calibrate(bad, model="central")
    assert not cal.success and cal.status == "BOARD_SIDE_AMBIGUOUS" and cal.board_side == ""
    assert "board_side='+z'" in cal.diagnosis


def test_board_side_plus_z_gives_the_camera_in_the_callers_frames(fisheye):
    corr, ref = fisheye
    bad = _mapped(corr, _turn, metadata={})
    cal = calibrate(bad, model="central", options=CalibrationOptions(board_side="+z"))
    assert cal.board_side == "+z" and "as given" in cal.diagnosis
    _same(cal, ref, 1.0, BOARD_TURN)
    # the side stated by the correspondences is used as well
    cal2 = calibrate(_mapped(corr, _turn, metadata={"board_side": "+z"}), model="central")
    assert cal2.board_side == "+z" and "as the correspondences state" in cal2.diagnosis
    _same(cal2, ref, 1.0, BOARD_TURN)


def test_a_mirror_camera_needs_its_side_stated():
    """A catadioptric image is mirrored: read alone it looks like a lens camera on +z."""
    corr = _session("hyperbolic-mirror", n=8)
    assert (image_orientations(corr) == -1).all()
    cal = calibrate(corr, model="central")  # the simulator states -z
    assert cal.success and cal.board_side == "-z"
    bare = dataclasses.replace(corr, metadata={})
    assert calibrate(bare, model="central").status == "BOARD_SIDE_AMBIGUOUS"
    _same(calibrate(bare, model="central", options=CalibrationOptions(board_side="-z")), cal)


def test_one_mirrored_board_among_direct_ones_is_never_a_silent_ok(fisheye):
    corr, _ = fisheye
    ims = list(corr.images)
    ims[4] = dataclasses.replace(ims[4], object_points=ims[4].object_points * [1.0, -1.0, 1.0])
    mixed = dataclasses.replace(corr, images=tuple(ims), metadata={})
    assert image_orientations(mixed).tolist() == [1, 1, 1, 1, -1, 1, 1, 1, 1, 1]
    cal = calibrate(mixed, model="central")
    assert not cal.success or ("BOARD_SIDES_MIXED" in cal.warnings and "[4]" in cal.diagnosis)


def test_orientation_is_unreadable_without_pixel_positions(fisheye):
    corr, _ = fisheye
    bare = dataclasses.replace(corr, pixel_positions=None, metadata={})
    assert (image_orientations(bare) == 0).all()
    cal = calibrate(bare, model="central")
    assert cal.board_side == "-z" and "by convention" in cal.diagnosis


def test_board_side_option_is_checked():
    with pytest.raises(ValueError, match="CalibrationOptions: board_side"):
        CalibrationOptions(board_side="left")
