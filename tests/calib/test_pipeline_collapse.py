"""The collapse of issue 10: a central calibration whose optical centre ends on the boards' plane
is a failed status (CENTRE_ON_BOARD_PLANE), never a success."""

import numpy as np
import pytest

from raycam import sim
from raycam.calib import engine
from raycam.calib.pipeline import calibrate, centre_plane_distances
from raycam.capture.simulated import correspondences_from_observations
from raycam.experiments.sessions import calibration_session
from raycam.geometry import so3_exp


def test_centre_plane_distances(rng):
    R = so3_exp(rng.normal(size=(4, 3)))
    t = rng.normal(size=(4, 3))
    c = rng.normal(size=3)
    # a point of each plane: t_j + R_j (a, b, 0); the centre's distance along the normal R_j e_z
    d = centre_plane_distances(c, R, t)
    for j in range(4):
        a, b = rng.normal(size=2)
        on = t[j] + R[j] @ [a, b, 0.0]
        assert abs(d[j] - abs(R[j][:, 2] @ (c - on))) < 1e-12
    assert np.allclose(centre_plane_distances(t[0] + R[0] @ [1.0, 2.0, 0.0], R[:1], t[:1]), 0.0, atol=1e-12)


@pytest.fixture(scope="module")
def fisheye_corr():
    rng = np.random.default_rng(3)
    dev = sim.device("fisheye")
    target = sim.PlanarGrid(12, 9, 0.03)
    poses = calibration_session(dev, target, 6, rng)
    obs = sim.observe(dev, target, poses, rng, dense=True, step=16, pixel_noise_px=0.5)
    return correspondences_from_observations(obs, dev.width, planar=True)


def test_healthy_calibration_is_far_from_the_planes(fisheye_corr):
    cal = calibrate(fisheye_corr, model="central")
    assert cal.success and cal.status == "OK"
    d = centre_plane_distances(cal.centre, cal.ref_from_object.R[list(cal.order)],
                               cal.ref_from_object.t[list(cal.order)])
    assert np.all(d > 10 * engine.MIN_CENTRE_PLANE_DISTANCE * cal.statistics.scene_size)


def test_collapse_is_a_failed_status(fisheye_corr, monkeypatch):
    """With the threshold above every distance, the same session must come out failed."""
    monkeypatch.setattr(engine, "MIN_CENTRE_PLANE_DISTANCE", 10.0)
    cal = calibrate(fisheye_corr, model="central")
    assert not cal.success and cal.status == "CENTRE_ON_BOARD_PLANE"
    assert "optical centre lies on the grid planes" in cal.diagnosis
    # the non-central route built on that central start fails with it
    nc = calibrate(fisheye_corr, model="noncentral")
    assert not nc.success
