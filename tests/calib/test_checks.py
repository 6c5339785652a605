"""``success`` means usable (raycam.calib.checks; issues 10 and 12): the sessions that ended
with success but NaN statistics, or in the collapse where every grid plane passes through the
camera, fail with a named status; good sessions stay successful."""

import argparse
from types import SimpleNamespace

import numpy as np
import pytest

from raycam.calib.checks import IN_PLANE_SHARE, collapse_share, refinement_drift_deg, usable
from raycam.calib.pipeline import calibrate
from raycam.cli.cmd_calibrate import _simulate
from raycam.experiments.common import simulate_calibration
from raycam.experiments.evaluation import calibration_errors
from raycam.geometry import Pose, Rays


def _session(device, images, step, seed, noise_px=0.2):
    args = argparse.Namespace(device=device, images=images, step=step, noise_px=noise_px, target="grid", seed=seed)
    corr, dev, poses, w, h = _simulate(args)
    return corr, dev, poses, w, h


def test_no_bundle_adjustment_is_a_failed_status_not_a_nan_success(tmp_path):
    # raycam calibrate --device hyperbolic-mirror-misaligned --images 6 --step 16 --seed 1: every image but
    # the reference was held out of the adjustment; success with RMS NaN could not be saved
    corr, *_ = _session("hyperbolic-mirror-misaligned", 6, 16, 1)
    cal = calibrate(corr, model="central")
    assert not cal.success
    assert cal.status == "TOO_FEW_POINTS"
    assert "no ray to adjust" in cal.diagnosis


def test_collapse_of_a_noisy_sparse_session_fails():
    # the previous note: 1 px noise, 16 images, every 6th pixel: the central planar start is ~10 deg off,
    # the bundle adjustment then turns every grid plane through the centre (poses 125-150 deg off)
    run = simulate_calibration("hyperbolic-mirror", 16, 1.0, np.random.default_rng(1), step=6)
    P, V = run.corr.dense()
    for model in ("central", "noncentral"):
        cal = calibrate(run.corr, model=model)
        assert not cal.success and cal.status == "CENTRE_ON_BOARD_PLANE", (model, cal.status)
        assert cal.model == model
        assert "collapsed" in cal.diagnosis
    # the rays are kept for inspection: they are the wrong answer the status names
    central = calibrate(run.corr, model="central")
    assert collapse_share(central, P, V) > 0.95
    from dataclasses import replace

    err = calibration_errors(replace(central, success=True), run.corr, run.dev, run.poses)
    assert err["ray_angle_deg"]["median"] > 30


def test_central_start_of_a_three_camera_rig_collapse_fails():
    # raycam calibrate --device three-camera-rig --images 5 --seed 2 (default step 4 too): the central model
    # does not fit a rig, its start is 20-50 deg off and ended at 72 deg ray errors with success
    corr, *_ = _session("three-camera-rig", 5, 8, 2)
    cal = calibrate(corr, model="central")
    assert not cal.success and cal.status == "CENTRE_ON_BOARD_PLANE"


@pytest.mark.parametrize("device,seed", [("fisheye", 1), ("spherical-mirror", 2)])
def test_good_sessions_stay_successful(device, seed, tmp_path):
    corr, dev, poses, w, h = _session(device, 8, 8, seed)
    P, V = corr.dense()
    for model in ("central", "noncentral"):
        cal = calibrate(corr, model=model)
        assert cal.success, (model, cal.status, cal.diagnosis)
        assert collapse_share(cal, P, V) < 0.05
        assert calibration_errors(cal, corr, dev, poses)["ray_angle_deg"]["median"] < 3.0
        cal.to_camera(corr, w, h).save(str(tmp_path / f"{model}.json"))  # success means savable


def _plane_world(tilt_deg: float):
    """Two grids through the origin (the centre) with rays in their planes when tilt is 0; a tilt
    turns the rays out of the planes."""
    a = np.deg2rad(tilt_deg)
    R = np.stack([np.eye(3), np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], float)])  # grid z=0 and grid y=0
    t = np.zeros((2, 3))
    pts = np.array([[1.0, 0.2, 0.0], [0.3, 1.0, 0.0], [-0.5, 0.7, 0.0], [0.8, -0.4, 0.0]])
    P = np.stack([pts, pts])
    V = np.ones((2, 4), bool)
    X = np.einsum("jab,jnb->jna", R, P)
    tilt = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    d = np.concatenate([X[0] @ tilt.T, X[1]])  # 8 pixels: 4 seen by grid 0, 4 by grid 1
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    Pd = np.zeros((2, 8, 3))
    Pd[0, :4], Pd[1, 4:] = P[0], P[1]
    Vd = np.zeros((2, 8), bool)
    Vd[0, :4], Vd[1, 4:] = True, True
    rays = Rays.__new__(Rays)
    rays.origins, rays.directions = np.zeros((8, 3)), d
    cal = SimpleNamespace(posed=np.ones(2, bool), valid=np.ones(8, bool), rays=rays,
                          ref_from_object=Pose(R, t, check=False))
    return cal, Pd, Vd


def test_collapse_share_noise_free():
    cal, P, V = _plane_world(0.0)
    assert collapse_share(cal, P, V) == 1.0
    cal, P, V = _plane_world(5.0)  # grid 0's rays leave its plane by 5 deg
    assert collapse_share(cal, P, V) == 0.5
    assert IN_PLANE_SHARE <= 0.5  # half the observations in their planes is a collapse


def test_usable_names_non_finite_results():
    corr, *_ = _session("fisheye", 6, 10, 0)
    P, V = corr.dense()
    cal = calibrate(corr, model="central")
    assert cal.success and usable(cal, P, V, True) is cal
    from dataclasses import replace

    bad = replace(cal, centre=np.array([np.nan, 0.0, 0.0]))
    out = usable(bad, P, V, True)
    assert not out.success and out.status == "NOT_FINITE" and "optical centre" in out.diagnosis


def test_noncentral_refinement_that_turns_the_poses_fails():
    # raycam calibrate --device spherical-mirror --images 4 --seed 2: the central start posed the images
    # within 1.3 deg; the non-central refinement turned them by 129-163 deg and ended with success
    corr, dev, poses, w, h = _session("spherical-mirror", 4, 4, 2)
    central = calibrate(corr, model="central")
    assert central.success
    cal = calibrate(corr, model="noncentral")
    assert not cal.success and cal.status == "REFINEMENT_DRIFTED"
    assert refinement_drift_deg(central, cal) > 100
    from dataclasses import replace

    assert calibration_errors(replace(cal, success=True), corr, dev, poses)["rotation_deg"]["median"] > 100


def test_refinement_drift_noise_free():
    from raycam.geometry import so3_exp

    R = np.stack([np.eye(3), so3_exp(np.array([0.0, 0.3, 0.0])), so3_exp(np.array([0.2, 0.0, 0.0]))])
    start = SimpleNamespace(posed=np.ones(3, bool), reference_image=0, success=True,
                            ref_from_object=Pose(R, np.zeros((3, 3)), check=False))
    turn = so3_exp(np.array([0.0, 0.0, np.deg2rad(30.0)]))
    moved = SimpleNamespace(posed=np.ones(3, bool), reference_image=0, success=True,
                            ref_from_object=Pose(turn @ R, np.zeros((3, 3)), check=False))
    assert refinement_drift_deg(start, moved) == pytest.approx(30.0, abs=1e-9)
    assert refinement_drift_deg(start, start) == pytest.approx(0.0, abs=1e-9)
    moved.posed[1:] = False  # only the reference in common
    assert np.isnan(refinement_drift_deg(start, moved))


@pytest.mark.parametrize("k", [1e-3, 1.0, 1e3])
def test_collapse_share_does_not_depend_on_the_unit(k):
    """Rays in their grid planes but with origins lifted off the plane: 0.5 % of the scene
    size still counts as in the plane, 3 % does not, in any unit."""
    for lift, want in ((0.005, 1.0), (0.03, 0.5)):
        cal, P, V = _plane_world(0.0)
        size = float(np.linalg.norm(np.ptp(np.einsum("jab,jnb->jna", cal.ref_from_object.R, P)[V], axis=0)))
        o = cal.rays.origins.copy()
        o[:4, 2] += lift * size  # grid 0 (z = 0): its rays' origins leave the plane along z
        rays = Rays.__new__(Rays)
        rays.origins, rays.directions = k * o, cal.rays.directions
        scaled = SimpleNamespace(posed=cal.posed, valid=cal.valid, rays=rays,
                                 ref_from_object=Pose(cal.ref_from_object.R, k * cal.ref_from_object.t, check=False))
        assert collapse_share(scaled, k * P, V) == want


def test_refinement_kept_compares_only_two_successes_in_one_frame():
    """A 30 deg turn is a drift only between two successful calibrations with the same
    reference image (the poses share a frame); otherwise the result is returned as it is."""
    from dataclasses import dataclass, replace

    from raycam.calib.checks import refinement_kept
    from raycam.geometry import so3_exp

    @dataclass(frozen=True)
    class Cal:
        posed: np.ndarray
        reference_image: int
        success: bool
        ref_from_object: Pose
        status: str = "OK"
        diagnosis: str = ""

    R = np.stack([np.eye(3), so3_exp(np.array([0.0, 0.3, 0.0])), so3_exp(np.array([0.2, 0.0, 0.0]))])
    turn = so3_exp(np.array([0.0, 0.0, np.deg2rad(30.0)]))
    start = Cal(np.ones(3, bool), 0, True, Pose(R, np.zeros((3, 3)), check=False))
    moved = Cal(np.ones(3, bool), 0, True, Pose(turn @ R, np.zeros((3, 3)), check=False))
    assert refinement_kept(start, moved).status == "REFINEMENT_DRIFTED"
    assert refinement_kept(replace(start, success=False), moved) is moved
    assert refinement_kept(replace(start, reference_image=1), moved) is moved
    assert refinement_kept(start, start) is start
