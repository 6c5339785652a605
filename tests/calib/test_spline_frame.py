"""The camera frame of a calibrated central spline (issue 10): the axes of its best-fitting
parametric model, the poses re-expressed with it, every pixel unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib.corner_bundle import AdjustResult
from raycam.calib.corners import anchor_frame
from raycam.geometry import so3_exp, so3_log
from raycam.io.export import camera_samples, export_camera
from raycam.models import PinholeBrown, load_camera
from raycam.models.fit import fit_parametric
from raycam.models.spline import SplineCentral
from raycam.sim.corner_views import simulate_corner_views

PINHOLE = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


def _rotation_of(camera, family):
    q, d, _ = camera_samples(camera)
    return fit_parametric(q, d, family, camera.width, camera.height, fit_rotation=True).rotation


@pytest.fixture(scope="module")
def rolled():
    """A spline of the pinhole in a frame rolled 12 degrees (and tilted 3) from the pinhole's,
    with the poses of simulated views in that frame: what a free bundle-adjustment gauge leaves."""
    rng = np.random.default_rng(7)
    cs, poses = simulate_corner_views(PINHOLE, 5, rng)
    spline = SplineCentral.from_camera(PINHOLE, 8)
    Q = so3_exp([0.05, -0.02, np.radians(12.0)])  # rolled_from_pinhole
    cam = spline.rotated(Q)
    return cs, AdjustResult(cam, Q @ poses.R, poses.t @ Q.T, np.zeros(0), 0.0, 0, True), Q


def test_rotated_keeps_pixels_and_rotates_rays(rolled):
    cs, fit, Q = rolled
    base = SplineCentral.from_camera(PINHOLE, 8)
    P = np.concatenate([v.points for v in cs.views])[:50] * 1e-3 + [0.01, -0.02, 1.0]
    np.testing.assert_allclose(fit.model.project(P @ Q.T)[0], base.project(P)[0], atol=1e-9, rtol=0)
    q = np.array([[10.0, 20.0], [320.0, 240.0], [630.0, 470.0]])
    np.testing.assert_allclose(fit.model.unproject(q)[0], base.unproject(q)[0] @ Q.T, atol=1e-12)
    # Jacobian with respect to the point, through the frame rotation: finite differences
    _, _, dp, _ = fit.model.project(P[:5], return_jacobian=True)
    h = 1e-6
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        num = (fit.model.project(P[:5] + e)[0] - fit.model.project(P[:5] - e)[0]) / (2 * h)
        np.testing.assert_allclose(dp[:, :, k], num, atol=1e-5)
    with pytest.raises(ValueError, match="SplineCentral.rotated: new_from_old must be a rotation matrix"):
        base.rotated(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="SplineCentral: frame_rotation must be a rotation matrix"):
        SplineCentral(base.width, base.height, base.grid, base.control, base.fx, base.fy, base.cx, base.cy,
                      frame_rotation=2 * np.eye(3))


def test_anchor_frame(rolled, tmp_path):
    cs, fit, Q = rolled
    assert np.degrees(np.linalg.norm(so3_log(_rotation_of(fit.model, "opencv8")))) > 10
    out, angle = anchor_frame(fit, "opencv8")
    assert 11.0 < angle < 14.0
    # every corner's pixel unchanged
    for j, v in enumerate(cs.views):
        before = fit.model.project(v.points @ fit.R[j].T + fit.t[j])[0]
        after = out.model.project(v.points @ out.R[j].T + out.t[j])[0]
        np.testing.assert_allclose(after, before, atol=1e-9, rtol=0)
    # the frame is now the parametric model's: its fitted rotation is the identity, and the
    # pinhole's own frame is recovered (the spline was fitted to the pinhole)
    assert np.abs(_rotation_of(out.model, "opencv8") - np.eye(3)).max() < 1e-6
    assert np.abs(out.model.frame_rotation - np.eye(3)).max() < 1e-3
    res = export_camera(out.model, "opencv", tmp_path / "cam.yaml")
    assert not any("rotated" in w for w in res.warnings)
    with pytest.warns(UserWarning, match="frame is rotated 12.39 deg"):
        export_camera(fit.model, "opencv", tmp_path / "rolled.yaml")
    # the file keeps the frame
    out.model.save(tmp_path / "s.json")
    back = load_camera(tmp_path / "s.json")
    np.testing.assert_allclose(back.frame_rotation, out.model.frame_rotation, atol=1e-15)
    q = np.concatenate([v.pixels for v in cs.views])
    np.testing.assert_allclose(back.unproject(q)[0], out.model.unproject(q)[0], atol=1e-14)


def test_anchor_frame_without_a_fit_keeps_the_frame(rolled):
    _, fit, _ = rolled
    tiny = fit.model.with_support(np.array([[320.0, 240.0]]), min_support=1e9)  # no pixel in its domain
    out, angle = anchor_frame(AdjustResult(tiny, fit.R, fit.t, np.zeros(0), 0.0, 0, True), "opencv8")
    assert np.isnan(angle) and out.model is tiny
