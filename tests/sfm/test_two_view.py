"""Hybrid two-camera SfM: the seed's Figs. 5 (pinhole + fisheye) and 6 (stereo rig + fisheye)."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Pose, rotation_angle
from raycam.sfm import reconstruct_two_view
from raycam.sim.two_view import ToyFisheye, ToyPinhole, ToyRig, hybrid_scene, observe

GT = Pose.from_rotvec([0.05, -0.35, 0.02], [1.2, 0.1, 0.3])  # cam2_from_cam1: fisheye beside


def _run(rng, cam1, noise_px):
    X = hybrid_scene(rng, 200)
    cam2 = ToyFisheye()
    q1, id1 = observe(cam1, X, rng, noise_px)
    q2, id2 = observe(cam2, GT.apply(X), rng, noise_px)
    return X, id1, reconstruct_two_view(cam1, cam2, q1, id1, q2, id2)


def test_fig6_stereo_rig_and_fisheye_metric(rng):
    X, id1, rec = _run(rng, ToyRig(baseline=0.4), 0.25)
    assert rec.success and rec.scale_observable and rec.degeneracy == "axial"
    assert np.bincount(id1).max() == 2  # points seen twice by the rig: three rays
    assert np.rad2deg(rotation_angle(rec.cam2_from_cam1.R @ GT.R.T)) < 0.5
    assert np.linalg.norm(rec.cam2_from_cam1.t - GT.t) < 0.1 * np.linalg.norm(GT.t)
    err = np.linalg.norm(rec.points[rec.valid] - X[rec.valid], axis=1)
    assert rec.valid.sum() > 150 and np.median(err) < 0.1
    assert rec.rms_angle_rad < 2e-3


def test_fig6_noise_free_exact(rng):
    X, _, rec = _run(rng, ToyRig(baseline=0.4), 0.0)
    assert np.linalg.norm(rec.cam2_from_cam1.t - GT.t) < 1e-7
    assert np.abs(rec.points[rec.valid] - X[rec.valid]).max() < 1e-6


def test_fig5_pinhole_and_fisheye_up_to_scale(rng):
    X, _, rec = _run(rng, ToyPinhole(), 0.25)
    assert rec.success and not rec.scale_observable and rec.degeneracy == "central"
    assert np.rad2deg(rotation_angle(rec.cam2_from_cam1.R @ GT.R.T)) < 0.5
    # baseline direction right, length one by convention; structure right up to that scale
    b = rec.cam2_from_cam1.t
    assert np.isclose(np.linalg.norm(b), 1.0)
    assert np.arccos(b @ GT.t / np.linalg.norm(GT.t)) < np.deg2rad(2)
    s = np.linalg.norm(GT.t)
    err = np.linalg.norm(s * rec.points[rec.valid] - X[rec.valid], axis=1)
    assert np.median(err) < 0.25  # ~3 % of the depth


def test_bad_input():
    cam = ToyPinhole()
    with pytest.raises(ValueError, match="reconstruct_two_view: pixels1 must have shape"):
        reconstruct_two_view(cam, cam, np.zeros((5, 3)), np.arange(5), np.zeros((5, 2)), np.arange(5))
    with pytest.raises(ValueError, match="needs at least 8 ray pairs"):
        reconstruct_two_view(cam, cam, np.zeros((5, 2)) + 300, np.arange(5), np.zeros((5, 2)) + 300, np.arange(5))
    with pytest.raises(ValueError, match="one id per pixel"):
        reconstruct_two_view(cam, cam, np.zeros((5, 2)), np.arange(4), np.zeros((5, 2)), np.arange(5))


# the stereo rig + fisheye (the seed's Fig. 6) with 800 points at 0.25 px has a scale standard
# deviation of ~0.07-0.10 (errors 0.5-8 % over 8 seeds): metric when the caller accepts 0.1, not
# under the default 0.06 (a 20 % error at 3.3 sigma); with 200 points sigma is ~0.12-0.19 and the
# scale came out up to 15 % off, which the relative pose reports as not determined
# (test_sparse_hybrid_scene_does_not_claim_its_scale)
@pytest.mark.parametrize("first, n, scale", [("stereo-rig", 800, True), ("pinhole", 200, False)])
def test_with_raycam_sim_devices(rng, first, n, scale):
    from raycam.pose.relative import RelativePoseOptions

    sim = pytest.importorskip("raycam.sim")
    cam1, cam2 = sim.device(first), sim.device("fisheye")
    X = hybrid_scene(rng, n)
    q1, id1 = observe(cam1, X, rng, 0.25)
    q2, id2 = observe(cam2, GT.apply(X), rng, 0.25)
    rec = reconstruct_two_view(cam1, cam2, q1, id1, q2, id2, options=RelativePoseOptions(max_error_rad=5e-3, max_scale_sigma=0.1))
    assert rec.success and rec.scale_observable is scale
    assert np.rad2deg(rotation_angle(rec.cam2_from_cam1.R @ GT.R.T)) < 1.0
    s = 1.0 if scale else np.linalg.norm(GT.t)
    assert np.linalg.norm(s * rec.cam2_from_cam1.t - GT.t) < 0.15 * np.linalg.norm(GT.t)


def test_sparse_hybrid_scene_does_not_claim_its_scale():
    sim = pytest.importorskip("raycam.sim")
    for seed in range(3):
        rng = np.random.default_rng(seed)
        cam1, cam2 = sim.device("stereo-rig"), sim.device("fisheye")
        X = hybrid_scene(rng, 200)
        q1, id1 = observe(cam1, X, rng, 0.25)
        q2, id2 = observe(cam2, GT.apply(X), rng, 0.25)
        rec = reconstruct_two_view(cam1, cam2, q1, id1, q2, id2)
        sigma = rec.relative_pose.scale_sigma
        assert rec.success and not rec.scale_observable and 0.1 < sigma < 0.5
        # the direction of the motion is still right
        assert np.rad2deg(rotation_angle(rec.cam2_from_cam1.R @ GT.R.T)) < 1.0
