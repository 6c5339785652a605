"""Parametric models: OpenCV oracles, round trips, Jacobians, validity regions, errors."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from raycam.models import GenericCamera, KannalaBrandt, PinholeBrown, UnifiedOmni

W, H = 640, 480

MODELS = {
    "pinhole5": PinholeBrown(W, H, 500.0, 510.0, 320.5, 240.2, dist=(-0.2, 0.05, 0.001, -0.002, 0.01)),
    "pinhole8": PinholeBrown(W, H, 500.0, 510.0, 320.5, 240.2,
                             dist=(-0.2, 0.05, 0.001, -0.002, 0.01, 0.05, 0.01, 0.002)),
    "kb": KannalaBrandt(W, H, 250.0, 255.0, 319.0, 241.0, k=(0.05, -0.01, 0.002, -0.0005)),
    "mei": UnifiedOmni(W, H, 0.9, 300.0, 305.0, 320.0, 240.0),
    "mei-dist": UnifiedOmni(W, H, 0.9, 300.0, 305.0, 320.0, 240.0, dist=(-0.1, 0.01, 0.001, 0.001)),
    "mei-xi2": UnifiedOmni(W, H, 2.0, 600.0, 600.0, 320.0, 240.0),
}


def _points_in_view(model, rng, n=200):
    """Points whose pixels are inside the image (drawn as pixels, then unprojected)."""
    q = np.c_[rng.uniform(0, W - 1, 4 * n), rng.uniform(0, H - 1, 4 * n)]
    d, ok = model.unproject(q)
    d = d[ok][:n]
    assert len(d) == n
    return d * rng.uniform(0.5, 20.0, (n, 1))


@pytest.mark.parametrize("name", MODELS)
class TestProjectUnproject:
    def test_round_trip_points(self, name, rng):
        m = MODELS[name]
        P = _points_in_view(m, rng)
        px, valid = m.project(P)
        assert valid.all()
        d, ok = m.unproject(px)
        assert ok.all()
        np.testing.assert_allclose(d, P / np.linalg.norm(P, axis=1, keepdims=True), atol=1e-12)
        px2, _ = m.project(d)
        assert np.abs(px2 - px).max() < 1e-9

    def test_round_trip_pixels(self, name, rng):
        m = MODELS[name]
        q = np.c_[rng.uniform(0, W - 1, 500), rng.uniform(0, H - 1, 500)]
        d, ok = m.unproject(q)
        assert ok.mean() > 0.9
        np.testing.assert_allclose(np.linalg.norm(d[ok], axis=1), 1.0, atol=1e-14)
        px, valid = m.project(d[ok])
        assert valid.all()
        assert np.abs(px - q[ok]).max() < 1e-9

    def test_jacobians_finite_differences(self, name, rng):
        m = MODELS[name]
        P = _points_in_view(m, rng, 20)
        _, _, dp, dk = m.project(P, return_jacobian=True)
        assert dp.shape == (20, 2, 3) and dk.shape == (20, 2, len(m.params))
        h = 1e-6
        for j in range(3):
            e = np.zeros(3)
            e[j] = h * np.linalg.norm(P, axis=1).mean()
            fd = (m.project(P + e)[0] - m.project(P - e)[0]) / (2 * e[j])
            np.testing.assert_allclose(dp[:, :, j], fd, rtol=1e-6, atol=1e-5)
        p0 = m.params
        for j in range(len(p0)):
            step = h * max(1.0, abs(p0[j]))
            pp, pm = p0.copy(), p0.copy()
            pp[j] += step
            pm[j] -= step
            fd = (type(m).from_params(pp, W, H).project(P)[0] - type(m).from_params(pm, W, H).project(P)[0]) / (2 * step)
            np.testing.assert_allclose(dk[:, :, j], fd, rtol=1e-6, atol=1e-5, err_msg=m.param_names[j])

    def test_shapes_single_point(self, name, rng):
        m = MODELS[name]
        P = _points_in_view(m, rng, 3)
        px, valid = m.project(P[0])
        assert px.shape == (2,) and valid.shape == ()
        np.testing.assert_array_equal(px, m.project(P)[0][0])
        d, ok = m.unproject(px)
        assert d.shape == (3,) and bool(ok)
        px1, v1, dp1, dk1 = m.project(P[0], return_jacobian=True)
        assert dp1.shape == (2, 3) and dk1.shape == (2, len(m.params))

    def test_params_round_trip(self, name):
        m = MODELS[name]
        assert type(m).from_params(m.params, W, H) == m
        assert len(m.param_names) == len(m.params)


class TestOpenCVOracle:
    @pytest.mark.parametrize("name", ["pinhole5", "pinhole8"])
    def test_project_points(self, name, rng):
        cv2 = pytest.importorskip("cv2")
        m = MODELS[name]
        P = _points_in_view(m, rng, 100)
        ref, J = cv2.projectPoints(P, np.zeros(3), np.zeros(3), m.camera_matrix(), np.array(m.dist))
        px, valid, dp, dk = m.project(P, return_jacobian=True)
        assert valid.all()
        assert np.abs(px - ref[:, 0]).max() < 1e-9
        # OpenCV's columns: rvec(3), tvec(3) (= d/dpoint at t = 0), fx, fy, cx, cy, dist...
        np.testing.assert_allclose(dp, J[:, 3:6].reshape(-1, 2, 3), rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(dk, J[:, 6:].reshape(-1, 2, dk.shape[2]), rtol=1e-10, atol=1e-9)

    def test_fisheye_project_points(self, rng):
        cv2 = pytest.importorskip("cv2")
        m = MODELS["kb"]
        P = _points_in_view(m, rng, 100)
        P = P[P[:, 2] > 0]  # OpenCV's fisheye uses atan(r), defined in front only
        K = np.array([[m.fx, 0, m.cx], [0, m.fy, m.cy], [0, 0, 1.0]])
        ref, J = cv2.fisheye.projectPoints(P[:, None], np.zeros(3), np.zeros(3), K, np.array(m.k))
        px, valid, dp, dk = m.project(P, return_jacobian=True)
        assert valid.all()
        assert np.abs(px - ref[:, 0]).max() < 1e-9
        # OpenCV's columns: f(2), c(2), k(4), rvec(3), tvec(3), alpha
        np.testing.assert_allclose(dk, J[:, :8].reshape(-1, 2, 8), rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(dp, J[:, 11:14].reshape(-1, 2, 3), rtol=1e-9, atol=1e-9)


class TestValidity:
    def test_behind_pinhole_invalid(self):
        m = MODELS["pinhole5"]
        px, valid = m.project([[0.1, 0.2, -1.0], [0.0, 0.0, 0.0], [0.1, 0.2, 1.0]])
        np.testing.assert_array_equal(valid, [False, False, True])
        assert np.isnan(px[:2]).all() and np.isfinite(px[2]).all()

    def test_brown_fold_radius(self):
        # r * (1 + k1 r^2) stops increasing at r^2 = -1 / (3 k1)
        m = PinholeBrown(W, H, 400.0, 400.0, 320.0, 240.0, dist=(-0.5, 0.0, 0.0, 0.0, 0.0))
        r_fold = np.sqrt(1 / 1.5)
        _, valid = m.project([[0.99 * r_fold, 0, 1], [1.01 * r_fold, 0, 1]])
        np.testing.assert_array_equal(valid, [True, False])
        # the pixel of the folding radius's image is the edge: beyond it nothing unprojects
        u_fold = 320.0 + 400.0 * r_fold * (1 - 0.5 * r_fold**2)
        _, ok = m.unproject([[u_fold - 1.0, 240.0], [u_fold + 1.0, 240.0]])
        np.testing.assert_array_equal(ok, [True, False])

    def test_fold_below_the_scan_resolution(self):
        # a fold at r^2 = 1/3e6, far below the first scan sample, is still found
        m = PinholeBrown(W, H, 400.0, 400.0, 320.0, 240.0, dist=(-1e6, 0.0, 0.0, 0.0, 0.0))
        r_fold = np.sqrt(1 / 3e6)
        np.testing.assert_array_equal(m.project([[0.99 * r_fold, 0, 1], [1.01 * r_fold, 0, 1]])[1], [True, False])

    def test_fisheye_fold(self):
        # theta (1 + k1 theta^2) stops increasing at theta^2 = -1 / (3 k1)
        m = KannalaBrandt(W, H, 150.0, 150.0, 320.0, 240.0, k=(-0.3, 0.0, 0.0, 0.0))
        t_fold = np.sqrt(1 / 0.9)
        th = np.array([0.99, 1.01]) * t_fold
        np.testing.assert_array_equal(m.project(np.c_[np.sin(th), np.zeros(2), np.cos(th)])[1], [True, False])
        td_fold = t_fold * (1 - 0.3 * t_fold**2)
        _, ok = m.unproject([[320.0 + 150.0 * 0.99 * td_fold, 240.0], [320.0 + 150.0 * 1.01 * td_fold, 240.0]])
        np.testing.assert_array_equal(ok, [True, False])

    def test_fisheye_beyond_180_degrees(self):
        m = KannalaBrandt(W, H, 150.0, 150.0, 320.0, 240.0)  # equidistant, theta_max = pi
        th = np.deg2rad([100.0, 170.0])
        P = np.c_[np.sin(th), np.zeros(2), np.cos(th)]
        px, valid = m.project(P)
        assert valid.all()
        np.testing.assert_allclose(px[:, 0], 320.0 + 150.0 * th, atol=1e-9)
        d, ok = m.unproject(px)
        np.testing.assert_allclose(d, P, atol=1e-12)
        assert not m.project([0.0, 0.0, -1.0])[1]

    def test_fisheye_on_axis(self):
        m = MODELS["kb"]
        px, valid, dp, _ = m.project([0.0, 0.0, 2.0], return_jacobian=True)
        assert valid and np.allclose(px, [m.cx, m.cy])
        np.testing.assert_allclose(dp, [[m.fx / 2, 0, 0], [0, m.fy / 2, 0]])
        d, ok = m.unproject([m.cx, m.cy])
        assert ok and np.allclose(d, [0, 0, 1])

    def test_unified_injective_region(self):
        # xi > 1: one-to-one only for s_z > -1/xi
        m = MODELS["mei-xi2"]
        zs = np.array([-0.4, -0.6])  # -1/xi = -0.5
        P = np.c_[np.sqrt(1 - zs**2), np.zeros(2), zs]
        np.testing.assert_array_equal(m.project(P)[1], [True, False])

    def test_unified_xi0_is_pinhole(self, rng):
        m = UnifiedOmni(W, H, 0.0, 300.0, 305.0, 320.0, 240.0)
        p = PinholeBrown(W, H, 300.0, 305.0, 320.0, 240.0)
        P = _points_in_view(p, rng, 50)
        np.testing.assert_allclose(m.project(P)[0], p.project(P)[0], atol=1e-10)

    def test_pixel_origin_convention(self):
        # (0,0) is the centre of the top-left pixel: the principal point maps to (cx, cy) exactly
        m = PinholeBrown(W, H, 500.0, 500.0, 0.0, 0.0)
        np.testing.assert_array_equal(m.project([0.0, 0.0, 1.0])[0], [0.0, 0.0])
        np.testing.assert_allclose(m.project([1.0, 2.0, 10.0])[0], [50.0, 100.0])  # x right, y down


class TestToGeneric:
    def test_pinhole_exact(self, rng):
        m = PinholeBrown(W, H, 500.0, 510.0, 320.5, 240.2)
        g = m.to_generic(step=16)
        assert isinstance(g, GenericCamera) and g.kind == "central"
        q = np.c_[rng.uniform(0, W - 1, 300), rng.uniform(0, H - 1, 300)]
        rays, valid = g.rays(q)
        assert valid.all()
        np.testing.assert_allclose(rays.directions, m.unproject(q)[0], atol=1e-14)
        np.testing.assert_array_equal(rays.origins, 0.0)

    def test_distorted_second_order(self, rng):
        """Bilinear interpolation of h is second order: halving the step quarters the error."""
        m = MODELS["pinhole5"]
        q = np.c_[rng.uniform(0, W - 1, 2000), rng.uniform(0, H - 1, 2000)]
        truth = m.unproject(q)[0]
        err = []
        for step in (16, 8, 4):
            rays, valid = m.to_generic(step=step).rays(q)
            assert valid.all()
            err.append(np.abs(rays.directions - truth).max())
        assert 3.0 < err[0] / err[1] < 5.0 and 3.0 < err[1] / err[2] < 5.0
        assert err[2] < 2e-5

    def test_grid_covers_image_and_mask(self):
        m = MODELS["kb"]
        mask = np.zeros((H, W), dtype=bool)
        mask[:, : W // 2] = True
        g = m.to_generic(step=7, mask=mask)
        assert (g.grid.nu - 1) * 7 >= W - 1 and (g.grid.nv - 1) * 7 >= H - 1
        _, valid = g.rays([[W - 1.0, H - 1.0], [10.0, 10.0], [0.0, 0.0]])
        np.testing.assert_array_equal(valid, [False, True, True])

    def test_exceptions(self):
        m = MODELS["kb"]
        with pytest.raises(ValueError, match="KannalaBrandt.to_generic: step must be a positive integer"):
            m.to_generic(step=0)
        with pytest.raises(ValueError, match=r"KannalaBrandt.to_generic: mask must have shape \(480,640\)"):
            m.to_generic(mask=np.ones((4, 4), dtype=bool))
        with pytest.raises(TypeError, match="mask must be a bool array"):
            m.to_generic(mask=np.ones((H, W)))


class TestExceptions:
    def test_construction(self):
        with pytest.raises(ValueError, match=r"PinholeBrown: dist must have shape \(5,\) or \(8,\), got \(6,\)"):
            PinholeBrown(W, H, 500, 500, 320, 240, dist=(0,) * 6)
        with pytest.raises(ValueError, match="PinholeBrown: fx must be finite and positive"):
            PinholeBrown(W, H, -500, 500, 320, 240)
        with pytest.raises(ValueError, match="PinholeBrown: width must be a positive integer"):
            PinholeBrown(0, H, 500, 500, 320, 240)
        with pytest.raises(ValueError, match="PinholeBrown: cx must be a finite number"):
            PinholeBrown(W, H, 500, 500, np.nan, 240)
        with pytest.raises(ValueError, match=r"KannalaBrandt: k must have shape \(4,\)"):
            KannalaBrandt(W, H, 300, 300, 320, 240, k=(0.1,))
        with pytest.raises(ValueError, match="UnifiedOmni: xi must be finite and non-negative"):
            UnifiedOmni(W, H, -0.5, 300, 300, 320, 240)
        with pytest.raises(ValueError, match=r"UnifiedOmni: dist must have shape \(0,\) or \(4,\)"):
            UnifiedOmni(W, H, 0.5, 300, 300, 320, 240, dist=(0.1, 0.0, 0.0, 0.0, 0.0))
        with pytest.raises(ValueError, match=r"PinholeBrown.from_params: params must have shape \(9,\) or \(12,\)"):
            PinholeBrown.from_params(np.ones(7), W, H)

    def test_inputs(self):
        m = MODELS["pinhole5"]
        with pytest.raises(ValueError, match=r"PinholeBrown.project: points_cam must have shape \(N,3\) or \(3,\), got \(4,2\)"):
            m.project(np.ones((4, 2)))
        with pytest.raises(ValueError, match="PinholeBrown.project: points_cam must be finite, got NaN or inf at row 1"):
            m.project([[0, 0, 1], [np.nan, 0, 1]])
        with pytest.raises(ValueError, match=r"UnifiedOmni.unproject: pixels must have shape \(N,2\) or \(2,\)"):
            MODELS["mei"].unproject(np.ones((3, 3)))
        with pytest.raises(TypeError, match="KannalaBrandt.unproject: pixels must be a numeric array"):
            MODELS["kb"].unproject("pixels")


class TestPropertyRoundTrip:
    """Random coefficients (hypothesis, derandomised): unproject then project returns the pixel."""

    coef = st.floats(-0.3, 0.3)

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(k1=coef, k2=coef, p1=st.floats(-0.01, 0.01), p2=st.floats(-0.01, 0.01), k3=coef,
           k4=st.floats(0, 0.3), k5=st.floats(0, 0.3), k6=st.floats(0, 0.3))
    def test_pinhole_brown(self, k1, k2, p1, p2, k3, k4, k5, k6):
        m = PinholeBrown(W, H, 400.0, 410.0, 320.0, 240.0, dist=(k1, k2, p1, p2, k3, k4, k5, k6))
        self._check(m)

    @settings(max_examples=40, deadline=None, derandomize=True)
    @given(k1=coef, k2=st.floats(-0.05, 0.05), k3=st.floats(-0.01, 0.01), k4=st.floats(-0.002, 0.002),
           xi=st.floats(0.0, 3.0))
    def test_fisheye_and_unified(self, k1, k2, k3, k4, xi):
        self._check(KannalaBrandt(W, H, 200.0, 200.0, 320.0, 240.0, k=(k1, k2, k3, k4)))
        self._check(UnifiedOmni(W, H, xi, 300.0, 300.0, 320.0, 240.0, dist=(k1 / 3, k2, 0.001, -0.001)))

    @staticmethod
    def _check(m):
        g = np.stack(np.meshgrid(np.linspace(0, W - 1, 17), np.linspace(0, H - 1, 13)), -1).reshape(-1, 2)
        d, ok = m.unproject(g)
        assert np.isnan(d[~ok]).all()
        if ok.any():
            px, valid = m.project(d[ok])
            assert valid.all()
            assert np.abs(px - g[ok]).max() < 1e-9


def test_unified_with_four_coefficients_is_opencv_omnidir():
    """Mei's model with (k1, k2, p1, p2) has no k3: the Brown part must pad it with 0 (a
    mutant padding 1 survived the suite); cv2.omnidir is the reference."""
    cv2 = pytest.importorskip("cv2")
    if not hasattr(cv2, "omnidir"):
        pytest.skip("opencv-contrib (cv2.omnidir) not installed")
    D = (-0.1, 0.01, 0.001, 0.002)
    m = UnifiedOmni(W, H, 0.9, 300.0, 305.0, 320.0, 240.0, dist=D)
    rng = np.random.default_rng(0)
    X = rng.normal(size=(50, 3))
    X[:, 2] = np.abs(X[:, 2]) + 0.5
    uv, ok = m.project(X)
    K = np.array([[300.0, 0.0, 320.0], [0.0, 305.0, 240.0], [0.0, 0.0, 1.0]])
    ref, _ = cv2.omnidir.projectPoints(X.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), K, 0.9, np.array([D]))
    assert ok.all()
    np.testing.assert_allclose(uv, ref.reshape(-1, 2), atol=1e-9)


def test_brown_projection_is_invalid_where_the_distortion_folds():
    """Tangential distortion alone (k = 0) folds where det J <= 0, inside the radial domain:
    J = [[1 + 2 p1 y + 6 p2 x, 2 p1 x + 2 p2 y], [same, 1 + 6 p1 y + 2 p2 x]]. A projection
    there is not one-to-one and must be invalid; elsewhere valid."""
    p1, p2 = 0.3, 0.1
    m = PinholeBrown(W, H, 300.0, 300.0, 320.0, 240.0, dist=(0.0, 0.0, p1, p2, 0.0))
    rng = np.random.default_rng(0)
    x, y = rng.uniform(-2.5, 2.5, (2, 4000))
    _, ok = m.project(np.c_[x, y, np.ones_like(x)])
    j00, j11, j01 = 1 + 2 * p1 * y + 6 * p2 * x, 1 + 6 * p1 * y + 2 * p2 * x, 2 * p1 * x + 2 * p2 * y
    det = j00 * j11 - j01 * j01
    sure = np.abs(det) > 1e-6
    assert (det < 0).sum() > 500 and (det > 0).sum() > 500
    np.testing.assert_array_equal(ok[sure], det[sure] > 0)


def test_brown_fold_equals_the_plain_scan_and_bisection():
    """The chunked scan and the scalar bisection give the fold of the plain full scan exactly."""
    from raycam.models.parametric import _SCAN, _brown_max_r2

    def plain(k):
        k1, k2, _, _, k3, k4, k5, k6 = k

        def g(r2):
            A = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            B = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
            dA = k1 + r2 * (2 * k2 + 3 * k3 * r2)
            dB = k4 + r2 * (2 * k5 + 3 * k6 * r2)
            Bs = np.where(B > 0, B, 1.0)
            return np.where(B > 0, A / Bs + 2 * r2 * (dA * Bs - A * dB) / (Bs * Bs), -1.0)

        t = np.linspace(0.0, 400.0, _SCAN + 1)
        bad = np.flatnonzero(~(g(t[1:]) > 0))
        if not bad.size:
            return 400.0
        lo, up = float(t[bad[0]]), float(t[bad[0] + 1])
        for _ in range(60):
            mid = 0.5 * (lo + up)
            lo, up = (mid, up) if g(mid) > 0 else (lo, mid)
        return lo

    rng = np.random.default_rng(5)
    folds = 0
    for _ in range(300):
        k = rng.normal(0, [0.5, 0.3, 0.01, 0.01, 0.1, 0.3, 0.1, 0.05]) * rng.choice([0.01, 0.1, 1, 3])
        got = _brown_max_r2(k)
        assert got == plain(k)
        folds += got < 400.0
    assert 50 < folds < 300  # both branches exercised
