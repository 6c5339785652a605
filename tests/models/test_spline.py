"""SplineCentral: Jacobians, round trips, fits to parametric models, files, uncertainty, a small BA."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.models import KannalaBrandt, PinholeBrown, SplineCentral, SplineGrid, UnifiedOmni, load_camera
from raycam.models.spline import stereographic, stereographic_inverse

W, H = 640, 480
KB = KannalaBrandt(W, H, 250.0, 255.0, 319.0, 241.0, k=(0.05, -0.01, 0.002, -0.0005))
PARAMETRIC = {
    "kannala-brandt": KB,
    "unified": UnifiedOmni(W, H, 0.9, 300.0, 305.0, 320.0, 240.0, dist=(-0.1, 0.01, 0.001, 0.001)),
    "pinhole-brown": PinholeBrown(W, H, 500.0, 510.0, 320.5, 240.2, dist=(-0.2, 0.05, 0.001, -0.002, 0.01)),
}


@pytest.fixture(scope="module")
def spline():
    """A fit of KB with its controls perturbed, so the spline is far from any parametric model."""
    base = SplineCentral.from_camera(KB, grid=10)
    wobble = np.random.default_rng(7).normal(0.0, 0.5, base.params.shape)
    return base.with_params(base.params + wobble)


def _pixels(rng, n, margin=0.0):
    return np.c_[rng.uniform(margin, W - 1 - margin, n), rng.uniform(margin, H - 1 - margin, n)]


def _points_in_view(cam, rng, n):
    d, ok = cam.unproject(_pixels(rng, 2 * n))
    d = d[ok][:n]
    assert len(d) == n
    return d * rng.uniform(0.5, 20.0, (n, 1))


class TestStereographic:
    def test_inverse_and_jacobians(self, rng):
        P = rng.normal(size=(50, 3))
        q, ok, J = stereographic(P)
        assert ok.all()
        d, Jd = stereographic_inverse(q, True)
        np.testing.assert_allclose(d, P / np.linalg.norm(P, axis=1, keepdims=True), atol=1e-14)
        h = 1e-6
        for j in range(3):
            e = np.zeros(3)
            e[j] = h
            fd = (stereographic(P + e, False)[0] - stereographic(P - e, False)[0]) / (2 * h)
            np.testing.assert_allclose(J[:, :, j], fd, rtol=1e-6, atol=1e-8)
        for j in range(2):
            e = np.zeros(2)
            e[j] = h
            fd = (stereographic_inverse(q + e)[0] - stereographic_inverse(q - e)[0]) / (2 * h)
            np.testing.assert_allclose(Jd[:, :, j], fd, rtol=1e-6, atol=1e-8)

    def test_degenerate(self):
        _, ok, _ = stereographic(np.array([[0.0, 0, 0], [0, 0, -1.0], [1e-12, 0, -1.0], [0, 0, 1.0]]))
        assert ok.tolist() == [False, False, False, True]


class TestGrid:
    def test_covering(self, rng):
        d = rng.normal(size=(300, 3))
        d[:, 2] = np.abs(d[:, 2]) + 0.5
        g = SplineGrid.covering(d, count=10)
        q = stereographic(d, False)[0]
        x0, x1, y0, y1 = g.domain
        lo, hi = q.min(0), q.max(0)
        # half a spacing of margin on every side, at most one interval more in total
        assert x0 <= lo[0] - 0.5 * g.hx + 1e-12 and x1 >= hi[0] + 0.5 * g.hx - 1e-12
        assert y0 <= lo[1] - 0.5 * g.hy + 1e-12 and y1 >= hi[1] + 0.5 * g.hy - 1e-12
        assert (x1 - x0) - (hi[0] - lo[0]) <= 2 * g.hx + 1e-12
        assert g.hx == g.hy == pytest.approx((hi - lo).max() / 10)
        g2 = SplineGrid.covering(d, spacing=0.25)
        assert g2.hx == 0.25 and g2.nx == int(np.ceil((hi[0] - lo[0]) / 0.25 + 1 - 1e-9)) + 3

    def test_partition_of_unity(self, rng):
        g = SplineGrid(-1.0, -0.5, 0.2, 0.25, 13, 7)
        q = np.c_[rng.uniform(-1, 1, 100), rng.uniform(-0.5, 0.5, 100)]
        idx, w, dw, inside = g.weights(q, True)
        assert inside.all() and idx.min() >= 0 and idx.max() < g.n_controls
        np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-14)
        np.testing.assert_allclose(dw.sum(1), 0.0, atol=1e-12)
        # beyond the domain the weights continue linearly and still sum to one
        idx, w, _, inside = g.weights(np.array([[1.5, 0.0], [0.0, -0.9]]))
        assert not inside.any()
        np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-14)

    def test_exceptions(self):
        with pytest.raises(ValueError, match="SplineGrid: nx must be >= 4"):
            SplineGrid(0.0, 0.0, 0.1, 0.1, 3, 5)
        with pytest.raises(ValueError, match="SplineGrid: hy must be finite and positive"):
            SplineGrid(0.0, 0.0, 0.1, 0.0, 5, 5)
        with pytest.raises(ValueError, match="give count or spacing, not both"):
            SplineGrid.covering(np.eye(3), count=3, spacing=0.1)
        with pytest.raises(ValueError, match="no usable direction"):
            SplineGrid.covering([[0.0, 0.0, -1.0]])


class TestProject:
    def test_jacobians_finite_differences(self, spline, rng):
        P = _points_in_view(spline, rng, 30)
        px, valid, dp, dk = spline.project(P, return_jacobian=True)
        assert valid.all() and dp.shape == (30, 2, 3) and dk.shape == (30, 2, len(spline.params))
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1e-6 * np.linalg.norm(P, axis=1).mean()
            fd = (spline.project(P + e)[0] - spline.project(P - e)[0]) / (2 * e[j])
            np.testing.assert_allclose(dp[:, :, j], fd, rtol=1e-6, atol=1e-5)
        # the projection is linear in the parameters: a difference quotient is exact up to rounding
        p0 = spline.params
        cols = np.unique(np.r_[np.flatnonzero(np.abs(dk).sum((0, 1)) > 0)[:40], rng.integers(0, len(p0), 20)])
        for j in cols:
            pp = p0.copy()
            pp[j] += 1.0
            fd = spline.with_params(pp).project(P)[0] - px
            np.testing.assert_allclose(dk[:, :, j], fd, atol=1e-9, err_msg=spline.param_names[j])

    def test_compact_equals_dense(self, spline, rng):
        P = _points_in_view(spline, rng, 25)
        px, valid, dp, dk = spline.project(P, return_jacobian=True)
        pc, vc, dpc, idx, w = spline.project_compact(P)
        np.testing.assert_array_equal(pc, px)
        np.testing.assert_array_equal(dpc, dp)
        assert idx.shape == w.shape == (25, 16)
        np.testing.assert_array_equal(spline.dense_param_jacobian(idx, w), dk)
        assert (np.count_nonzero(dk, axis=2) <= 16).all()

    def test_shapes_single_point(self, spline, rng):
        P = _points_in_view(spline, rng, 2)
        px, valid = spline.project(P[0])
        assert px.shape == (2,) and valid.shape == ()
        np.testing.assert_array_equal(px, spline.project(P)[0][0])
        _, _, dp, dk = spline.project(P[0], return_jacobian=True)
        assert dp.shape == (2, 3) and dk.shape == (2, len(spline.params))
        d, ok = spline.unproject(px)
        assert d.shape == (3,) and bool(ok)

    def test_invalid_points_are_nan(self, spline):
        x_max = spline.grid.domain[1]
        far = stereographic_inverse(np.array([[x_max + 0.3, 0.0]]))[0][0]  # beyond the spline domain
        P = np.array([[0.0, 0, 0], [0, 0, -1.0], far, [0.1, 0.2, 1.0]])
        px, valid, dp, dk = spline.project(P, return_jacobian=True)
        assert valid.tolist() == [False, False, False, True]
        assert np.isnan(px[:3]).all() and np.isnan(dp[:3]).all() and np.isnan(dk[:3]).all()
        assert np.isfinite(px[3]).all()
        _, vc, _, idx, _ = spline.project_compact(P)
        assert (idx[:3] == -1).all() and (idx[3] >= 0).all()

    def test_past_180_degrees(self):
        fish = KannalaBrandt(W, H, 140.0, 140.0, 319.5, 239.5)  # equidistant, r(95 deg) = 232 px
        cam = SplineCentral.from_camera(fish, grid=12, mask=_disk(238.0))
        theta = np.radians(np.array([0.0, 45.0, 89.0, 92.0, 94.0]))
        P = np.c_[np.sin(theta), np.zeros(5), np.cos(theta)]
        px, valid = cam.project(P)
        assert valid.all()
        np.testing.assert_allclose(px, fish.project(P)[0], atol=2e-3)


def _disk(radius, cx=319.5, cy=239.5):
    v, u = np.mgrid[0:H, 0:W]
    return np.hypot(u - cx, v - cy) <= radius


class TestUnproject:
    def test_round_trip_pixels(self, spline, rng):
        q = _pixels(rng, 2000)
        d, ok = spline.unproject(q)
        assert ok.mean() > 0.99
        np.testing.assert_allclose(np.linalg.norm(d[ok], axis=1), 1.0, atol=1e-14)
        px, valid = spline.project(d[ok])
        assert valid.all()
        assert np.abs(px - q[ok]).max() < 1e-9

    def test_round_trip_points(self, spline, rng):
        P = _points_in_view(spline, rng, 300)
        px, _ = spline.project(P)
        d, ok = spline.unproject(px)
        assert ok.all()
        np.testing.assert_allclose(d, P / np.linalg.norm(P, axis=1, keepdims=True), atol=1e-11)

    def test_rays(self, spline, rng):
        q = _pixels(rng, 50)
        rays, valid = spline.rays(np.r_[q, [[1e5, 1e5]]])
        d, ok = spline.unproject(q)
        assert valid[:-1].all() and not valid[-1]
        np.testing.assert_array_equal(rays.directions[:-1], d)
        np.testing.assert_array_equal(rays.origins[:-1], 0.0)
        assert np.isnan(rays.origins[-1]).all() and np.isnan(rays.directions[-1]).all()
        assert SplineCentral.central and not SplineCentral.axial

    def test_exceptions(self, spline):
        with pytest.raises(ValueError, match=r"SplineCentral.unproject: pixels must have shape \(N,2\) or \(2,\), got \(4,3\)"):
            spline.unproject(np.zeros((4, 3)))
        with pytest.raises(ValueError, match=r"SplineCentral.project: points_cam must have shape"):
            spline.project(np.zeros((4, 2)))
        with pytest.raises(ValueError, match="SplineCentral.project: points_cam must be finite, got NaN or inf at row 1"):
            spline.project([[0, 0, 1.0], [np.nan, 0, 1]])
        with pytest.raises(ValueError, match=r"SplineCentral.with_params: params must have shape \(%d,\)" % len(spline.params)):
            spline.with_params(np.zeros(5))


class TestFit:
    @pytest.mark.parametrize("name", PARAMETRIC)
    def test_error_falls_with_density(self, name, rng):
        cam = PARAMETRIC[name]
        d, ok = cam.unproject(_pixels(rng, 3000))
        d, truth = d[ok], cam.project(d[ok])[0]
        errs = []
        for count in (6, 12, 24):
            fit = SplineCentral.from_camera(cam, grid=count)
            px, valid = fit.project(d)
            assert valid.all()
            errs.append(np.abs(px - truth).max())
        # documented in docs/models.md: below 0.05 / 5e-3 / 5e-4 px, falling about as h^3.5
        assert errs[0] < 0.05 and errs[1] < 5e-3 and errs[2] < 5e-4, errs
        assert errs[1] < errs[0] / 4 and errs[2] < errs[1] / 4, errs

    def test_spline_reproduces_itself(self, spline, rng):
        """Noise-free data from a spline on the same grid: recovered to rounding."""
        refit = SplineCentral.from_camera(spline, grid=spline.grid, fit_smoothness=1e-8)
        q = _pixels(rng, 500, margin=2.0)
        d, ok = spline.unproject(q)
        px, valid = refit.project(d[ok])
        assert valid.all() and np.abs(px - q[ok]).max() < 1e-8

    def test_support_and_in_domain(self, rng):
        fish = KannalaBrandt(W, H, 140.0, 140.0, 319.5, 239.5)
        cam = SplineCentral.from_camera(fish, grid=12, mask=_disk(150.0))
        assert cam.support is not None and cam.support.shape == (cam.grid.ny, cam.grid.nx)
        inner = np.array([[319.5, 239.5], [400.0, 300.0], [319.5 + 140, 239.5]])
        # beyond the data: inside the grid's domain (a square in q) but unsupported, and beyond it
        outer = np.array([[319.5 + 127.3, 239.5 + 127.3], [319.5 + 200, 239.5], [5.0, 5.0]])
        assert cam.in_domain(inner).all()
        assert not cam.in_domain(outer).any()
        assert bool(cam.in_domain(inner[0])) and cam.in_domain(inner[0]).shape == ()
        # without recorded support, everything that unprojects counts
        free = cam.with_support(None)
        assert free.support is None and free.in_domain(outer).tolist() == [True, False, False]
        # support from observations
        seen = cam.with_support(inner[0] + rng.normal(0.0, 10.0, (200, 2)))
        assert seen.in_domain(inner[:1]).all() and not seen.in_domain(inner[2:]).any()

    def test_exceptions(self):
        with pytest.raises(ValueError, match="SplineCentral.fit: grid must cover the data"):
            SplineCentral.fit([[0, 0], [1, 0], [0, 1.0]], [[0, 0, 1], [1, 0, 1], [0, 1, 1.0]], W, H,
                              grid=SplineGrid(5.0, 5.0, 0.1, 0.1, 5, 5))
        with pytest.raises(ValueError, match="SplineCentral.fit: directions must be non-zero and not straight backwards"):
            SplineCentral.fit([[0, 0], [1, 0], [0, 1.0]], [[0, 0, 1], [1, 0, 1], [0, 0, -1.0]], W, H)
        with pytest.raises(ValueError, match="pixels must increase with q"):
            SplineCentral.fit([[2, 0], [1, 0], [0, 1.0], [3, 3]], [[0, 0, 1], [1, 0, 1], [0, 1, 1.0], [-1, 1, 1]], W, H)
        with pytest.raises(ValueError, match=r"SplineCentral.from_camera: mask must have shape \(480,640\)"):
            SplineCentral.from_camera(KB, mask=np.ones((3, 3), bool))
        with pytest.raises(TypeError, match="SplineCentral.from_camera: camera must have width, height and unproject"):
            SplineCentral.from_camera(object())
        with pytest.raises(ValueError, match=r"SplineCentral: control must have shape \(5,5,2\)"):
            SplineCentral(W, H, SplineGrid(0.0, 0.0, 0.1, 0.1, 5, 5), np.zeros((5, 5)), 1.0, 1.0, 0.0, 0.0)
        with pytest.raises(TypeError, match="SplineCentral: grid must be a SplineGrid"):
            SplineCentral(W, H, {"nx": 5}, np.zeros((5, 5, 2)), 1.0, 1.0, 0.0, 0.0)


class TestRegularisation:
    def test_second_differences(self, spline):
        r, J = spline.regularisation()
        g = spline.grid
        assert J.shape == (2 * (g.ny * (g.nx - 2) + g.nx * (g.ny - 2)), len(spline.params))
        np.testing.assert_allclose(r, J @ spline.params, atol=1e-12)
        C = spline.control
        dx = (C[:, :-2] - 2 * C[:, 1:-1] + C[:, 2:]).reshape(-1)
        dy = (C[:-2] - 2 * C[1:-1] + C[2:]).reshape(-1)
        np.testing.assert_allclose(r, spline.smoothness * np.r_[dx, dy], atol=1e-12)
        Js = spline.regularisation(sparse=True)[1]
        np.testing.assert_array_equal(Js.toarray(), J)

    def test_zero_for_affine_field(self, spline, rng):
        g = spline.grid
        b, a = np.mgrid[0:g.ny, 0:g.nx]
        A = rng.normal(size=(3, 2))
        control = a[..., None] * A[0] + b[..., None] * A[1] + A[2]
        r, _ = spline.with_params(control.ravel()).regularisation()
        assert np.abs(r).max() < 1e-12


class TestFiles:
    def test_round_trip(self, spline, tmp_path):
        cam = spline.with_support(_pixels(np.random.default_rng(1), 400))
        path = tmp_path / "cam.json"
        cam.save(path)
        back = load_camera(path)
        assert isinstance(back, SplineCentral)
        np.testing.assert_array_equal(back.params, cam.params)
        np.testing.assert_array_equal(back.support, cam.support)
        assert (back.grid, back.fx, back.fy, back.cx, back.cy, back.smoothness, back.min_support) == \
            (cam.grid, cam.fx, cam.fy, cam.cx, cam.cy, cam.smoothness, cam.min_support)
        q = _pixels(np.random.default_rng(2), 50)
        np.testing.assert_array_equal(back.unproject(q)[0], cam.unproject(q)[0])
        spline.with_support(None).save(tmp_path / "free.json")
        assert SplineCentral.load(tmp_path / "free.json").support is None

    def test_bad_files(self, spline, tmp_path):
        from raycam.io.camera_file import read_camera_file, write_camera_file

        KB.save(tmp_path / "kb.json")
        with pytest.raises(ValueError, match="SplineCentral.load: model must be 'spline-central', got 'kannala-brandt'"):
            SplineCentral.load(tmp_path / "kb.json")
        spline.save(tmp_path / "s.json")
        header, arrays = read_camera_file(tmp_path / "s.json")
        keep = {k: header[k] for k in ("model", "width", "height", "grid", "params")}
        write_camera_file(tmp_path / "p.json", {**keep, "params": {**header["params"], "k9": 1.0}}, arrays)
        with pytest.raises(ValueError, match="SplineCentral.load: params must have the keys"):
            load_camera(tmp_path / "p.json")
        write_camera_file(tmp_path / "g.json", {**keep, "grid": {**header["grid"], "nz": 3}}, arrays)
        with pytest.raises(ValueError, match="SplineCentral.load: grid must have type 'spline'"):
            load_camera(tmp_path / "g.json")
        write_camera_file(tmp_path / "a.json", keep, {**arrays, "extra": np.zeros(2)})
        with pytest.raises(ValueError, match="SplineCentral.load: arrays must be 'control'"):
            load_camera(tmp_path / "a.json")


class TestRayUncertainty:
    def test_monte_carlo(self, spline, rng):
        """First-order sigma against the RMS angle of rays under sampled parameters."""
        n_par = len(spline.params)
        L = rng.normal(size=(n_par, n_par)) * 0.02 / np.sqrt(n_par)
        cov = L @ L.T + 0.01**2 * np.eye(n_par)
        q = _pixels(rng, 40, margin=5.0)
        sigma, valid = spline.ray_uncertainty(q, cov)
        assert valid.all() and (sigma > 0).all()
        d0, _ = spline.unproject(q)
        draws = rng.multivariate_normal(spline.params, cov, size=400)
        ang2 = np.zeros(len(q))
        for p in draws:
            d, ok = spline.with_params(p).unproject(q)
            assert ok.all()
            ang2 += np.arccos(np.clip(np.sum(d * d0, axis=1), -1, 1)) ** 2
        mc = np.sqrt(ang2 / len(draws))
        np.testing.assert_allclose(sigma, mc, rtol=0.15)
        s1, v1 = spline.ray_uncertainty(q[0], cov)
        assert s1.shape == () and s1 == pytest.approx(sigma[0])

    def test_exceptions(self, spline):
        with pytest.raises(ValueError, match=r"SplineCentral.ray_uncertainty: param_covariance must have shape"):
            spline.ray_uncertainty(np.zeros((1, 2)), np.eye(3))
        sigma, valid = spline.ray_uncertainty(np.array([[1e5, 0.0]]), np.eye(len(spline.params)))
        assert not valid[0] and np.isnan(sigma[0])
