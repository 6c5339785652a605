"""KannalaBrandtAxial: Kannala-Brandt with an entrance pupil moving along the optical axis."""

import numpy as np
import pytest

from raycam.classify import classify
from raycam.geometry import Rays
from raycam.models import KannalaBrandt, KannalaBrandtAxial, load_camera

W, H = 640, 480
K = (0.02, -0.004, 0.0005, 0.0)


def _cam(e=(0.04, -0.008)):
    return KannalaBrandtAxial(W, H, 300.0, 305.0, 321.0, 238.5, k=K, e=e)


def _points_on_rays(cam, rng, n=500, near=0.3):
    q = rng.uniform(0, [W - 1, H - 1], (n, 2))
    r, ok = cam.rays(q)
    assert ok.all()
    return q, r.origins + rng.uniform(near, 4.0, (n, 1)) * r.directions


class TestCentralLimit:
    def test_equals_kannala_brandt(self, rng):
        kb = KannalaBrandt(W, H, 300.0, 305.0, 321.0, 238.5, k=K)
        ax = _cam(e=(0.0, 0.0))
        X = rng.normal(size=(400, 3)) + [0, 0, 0.5]
        X[0] = [0.0, 0.0, 2.0]  # on the axis
        p_kb, v_kb, dp_kb, dk_kb = kb.project(X, return_jacobian=True)
        p_ax, v_ax, dp_ax, dk_ax = ax.project(X, return_jacobian=True)
        assert v_kb.sum() > 300 and np.array_equal(v_kb, v_ax)
        assert np.array_equal(p_kb[v_kb], p_ax[v_ax])  # bit for bit
        # the Jacobians by the implicit function theorem: the same to rounding
        np.testing.assert_allclose(dp_ax[v_ax], dp_kb[v_kb], rtol=1e-12, atol=1e-12 * np.abs(dp_kb[v_kb]).max())
        assert np.array_equal(dk_kb[v_kb], dk_ax[v_ax][:, :, :8])
        q = rng.uniform(0, [W - 1, H - 1], (200, 2))
        r, ok = ax.rays(q)
        d, ok_kb = kb.unproject(q)
        assert np.array_equal(ok, ok_kb) and not np.any(r.origins)
        np.testing.assert_allclose(r.directions, d, rtol=0, atol=1e-15)

    def test_flags(self):
        assert not KannalaBrandtAxial.central and KannalaBrandtAxial.axial
        assert KannalaBrandt.central and not KannalaBrandt.axial


class TestProject:
    def test_round_trip(self, rng):
        cam = _cam()
        q, X = _points_on_rays(cam, rng)
        p, ok = cam.project(X)
        assert ok.all()
        np.testing.assert_allclose(p, q, atol=1e-9, rtol=0)

    def test_round_trip_wide(self, rng):
        # beyond 90 degrees (points behind the z = 0 plane), the pupil moving by 0.3 at the
        # image corners (closer points lie on more than one ray of the family: not one-to-one)
        cam = KannalaBrandtAxial(W, H, 140.0, 140.0, 320.0, 240.0, k=(0.0, 0.0, 0.0, 0.0), e=(0.02, 0.002))
        q, X = _points_on_rays(cam, rng, near=1.0)
        th = np.arctan2(np.hypot(X[:, 0], X[:, 1]), X[:, 2])
        assert th.max() > np.pi / 2
        p, ok = cam.project(X)
        assert ok.all()
        np.testing.assert_allclose(p, q, atol=1e-9, rtol=0)

    def test_single_point(self):
        cam = _cam()
        p, ok = cam.project([0.0, 0.0, 1.0])
        assert p.shape == (2,) and ok
        np.testing.assert_allclose(p, [cam.cx, cam.cy], atol=1e-12)

    def test_rays_meet_the_axis(self, rng):
        cam = _cam()
        r, ok = cam.rays(rng.uniform(0, [W - 1, H - 1], (50, 2)))
        assert ok.all() and np.all(r.origins[:, :2] == 0.0)
        assert np.ptp(r.origins[:, 2]) > 1e-3  # not central
        np.testing.assert_allclose(np.linalg.norm(r.directions, axis=1), 1.0, atol=1e-14)

    def test_classified_axial(self, rng):
        cam = _cam(e=(0.05, -0.01))
        u, v = np.meshgrid(np.arange(0, W, 40.0), np.arange(0, H, 40.0))
        r, ok = cam.rays(np.c_[u.ravel(), v.ravel()])
        res = classify(Rays(r.origins[ok], r.directions[ok]), 1e-9, scene_scale=1.0)
        assert res.name == "axial"

    def test_invalid_points(self):
        cam = _cam(e=(0.3, 0.0))
        X = np.array([[0.0, 0.0, 0.0],       # the pupil of the axis ray itself
                      [0.0, 0.0, -1.0],      # straight behind
                      [1.0, 0.0, 1.0]])      # a valid one
        p, ok, dp, dk = cam.project(X, return_jacobian=True)
        assert ok.tolist() == [False, False, True]
        assert np.all(np.isnan(p[~ok])) and np.all(np.isnan(dp[~ok])) and np.all(np.isnan(dk[~ok]))
        assert np.all(np.isfinite(p[ok]))

    def test_never_nan_when_valid(self, rng):
        cam = KannalaBrandtAxial(W, H, 200.0, 200.0, 320.0, 240.0, e=(0.5, -0.2))
        X = rng.normal(size=(5000, 3)) * [1.0, 1.0, 0.5]
        p, ok, dp, dk = cam.project(X, return_jacobian=True)
        assert 0 < ok.sum() < len(X)
        assert np.all(np.isfinite(p[ok])) and np.all(np.isfinite(dp[ok])) and np.all(np.isfinite(dk[ok]))
        assert np.all(np.isnan(p[~ok]))
        # every valid projection is the point's pixel: its ray passes through the point
        r, okr = cam.rays(p[ok])
        v = X[ok] - r.origins
        off = v - np.sum(v * r.directions, axis=1, keepdims=True) * r.directions
        assert okr.all() and np.abs(off).max() < 1e-9 * np.abs(X).max()


class TestJacobian:
    def test_finite_differences(self, rng):
        cam = _cam()
        q, X = _points_on_rays(cam, rng, 200)
        p, ok, dp, dk = cam.project(X, return_jacobian=True)
        assert ok.all() and dp.shape == (200, 2, 3) and dk.shape == (200, 2, 10)
        h = 1e-6
        fd = np.stack([(cam.project(X + h * e)[0] - cam.project(X - h * e)[0]) / (2 * h) for e in np.eye(3)], 2)
        np.testing.assert_allclose(dp, fd, atol=1e-5 * np.abs(dp).max())
        P = cam.params
        for i, name in enumerate(cam.param_names):
            s = 1e-6 * max(abs(P[i]), 1e-2)
            hi, lo = cam.with_params(P + s * np.eye(10)[i]), cam.with_params(P - s * np.eye(10)[i])
            col = (hi.project(X)[0] - lo.project(X)[0]) / (2 * s)
            np.testing.assert_allclose(dk[:, :, i], col, atol=1e-6 * max(np.abs(col).max(), 1.0), err_msg=name)

    def test_on_axis(self):
        cam = _cam()
        X = np.array([[0.0, 0.0, 1.5]])
        _, ok, dp, _ = cam.project(X, return_jacobian=True)
        h = 1e-7
        fd = np.stack([(cam.project(X + h * e)[0] - cam.project(X - h * e)[0]) / (2 * h) for e in np.eye(3)], 2)
        assert ok[0]
        np.testing.assert_allclose(dp, fd, atol=1e-5)


class TestParams:
    def test_params_round_trip(self):
        cam = _cam()
        assert cam.param_names[-2:] == ("e1", "e2") and len(cam.params) == 10
        assert cam.with_params(cam.params) == cam

    def test_scaled_lengths(self, rng):
        cam = _cam()
        big = cam.scaled_lengths(1000.0)  # metres -> millimetres
        _, X = _points_on_rays(cam, rng, 50)
        np.testing.assert_allclose(big.project(1000.0 * X)[0], cam.project(X)[0], atol=1e-9)

    def test_save_load(self, tmp_path):
        cam = _cam()
        path = tmp_path / "cam.json"
        cam.save(path)
        back = load_camera(path)
        assert isinstance(back, KannalaBrandtAxial) and back == cam
        assert np.array_equal(back.params, cam.params)

    def test_load_wrong_model(self, tmp_path):
        path = tmp_path / "kb.json"
        KannalaBrandt(W, H, 300.0, 300.0, 320.0, 240.0).save(path)
        with pytest.raises(ValueError, match="KannalaBrandtAxial.load: model must be 'kannala-brandt-axial'"):
            KannalaBrandtAxial.load(path)

    def test_bad_parameters(self):
        with pytest.raises(ValueError, match="KannalaBrandtAxial.from_params: params must have shape"):
            KannalaBrandtAxial.from_params(np.ones(8), W, H)
        with pytest.raises(ValueError, match="KannalaBrandtAxial: e must have shape"):
            KannalaBrandtAxial(W, H, 300.0, 300.0, 320.0, 240.0, e=(0.1,))
        with pytest.raises(ValueError, match="KannalaBrandt.*fx"):
            KannalaBrandtAxial(W, H, -1.0, 300.0, 320.0, 240.0)
        with pytest.raises(ValueError, match="e"):
            KannalaBrandtAxial(W, H, 300.0, 300.0, 320.0, 240.0, e=(np.nan, 0.0))
        with pytest.raises(ValueError, match="scaled_lengths: factor"):
            _cam().scaled_lengths(0.0)
        with pytest.raises(ValueError, match="KannalaBrandtAxial.project: points_cam"):
            _cam().project(np.ones((3, 2)))

    def test_to_generic_axial(self, rng):
        cam = _cam()
        g = cam.to_generic(step=8)
        assert g.kind == "axial"
        q = rng.uniform(10, [W - 10, H - 10], (20, 2))
        r, ok = g.rays(q)
        r0, _ = cam.rays(q)
        assert ok.all()
        np.testing.assert_allclose(r.directions, r0.directions, atol=2e-3)
