"""SplineCentral, SplineNoncentral, SplineAxial: Jacobians, round trips, fits, files, uncertainty, a BA."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from raycam.models import (KannalaBrandt, PinholeBrown, SplineAxial, SplineCentral, SplineGrid, SplineNoncentral,
                           UnifiedOmni, load_camera)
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

    @pytest.mark.parametrize("rotated", [False, True])
    def test_native_equals_numpy(self, spline, rng, rotated):
        """The C++ projection equals the NumPy map (stereographic, B-spline warp) to 1e-9 px,
        with its point Jacobian, compact weights and validity; beyond the domain and behind the
        camera included."""
        cam = spline.rotated(Rotation.from_rotvec([0.1, -0.2, 0.05]).as_matrix()) if rotated else spline
        P = np.r_[_points_in_view(spline, rng, 500), rng.normal(size=(200, 3)) * [3, 3, 1], [[0.0, 0, 0], [0, 0, -1]]]
        Rf = np.eye(3) if cam.frame_rotation is None else cam.frame_rotation
        q, ok, dq_dP = stereographic(P @ Rf.T, True)
        pix, inside, J, idx, w = cam._warp(q, True)
        valid = ok & inside & (J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0] > 0)
        assert 0 < valid.sum() < len(P) - 20
        px, vc, dpc, idc, wc = cam.project_compact(P)
        np.testing.assert_array_equal(vc, valid)
        np.testing.assert_allclose(px[valid], pix[valid], rtol=0, atol=1e-9)
        np.testing.assert_allclose(dpc[valid], (J @ dq_dP @ Rf)[valid], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(idc[valid], idx[valid])
        np.testing.assert_allclose(wc[valid], w[valid], rtol=0, atol=1e-12)

    def test_native_checks_sizes(self, spline):
        from raycam import _core

        args = list(spline._native())
        P, out = np.zeros((3, 3)), (np.empty((3, 2)), np.empty(3, bool), np.zeros(0), np.empty((3, 16), np.int64),
                                    np.empty((3, 16)))
        with pytest.raises(ValueError, match="control must hold 2 nx ny values"):
            _core.spline_central_project(*args[:-1], args[-1][:-2], P, *out)
        with pytest.raises(ValueError, match="frame must be empty or a 3x3"):
            _core.spline_central_project(*args[:10], np.eye(2).ravel(), args[11], P, *out)
        with pytest.raises(ValueError, match="spline_central_project: inconsistent array sizes"):
            _core.spline_central_project(*args, P[:2], *out)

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

    def test_border_is_c1(self, spline):
        """Beyond the domain the spline continues linearly: value and slope match at the edge."""
        x0, x1, y0, y1 = spline.grid.domain
        ys = np.linspace(y0, y1, 7)
        for x in (x0, x1):
            eps = 1e-9  # the mixed second derivative (~2e3 px per unit q^2) keeps the slope gap ~eps
            inside, outside = np.c_[np.full(7, x), ys], np.c_[np.full(7, x + (eps if x == x1 else -eps)), ys]
            pi, ini, Ji, _, _ = spline._warp(inside, True)
            po, ino, Jo, _, _ = spline._warp(outside, True)
            assert ini.all() and not ino.any()
            np.testing.assert_allclose(po, pi + (Ji @ (outside - inside)[:, :, None])[:, :, 0], atol=1e-9)
            np.testing.assert_allclose(Jo, Ji, atol=1e-4)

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
        assert rays.origins.shape == rays.directions.shape == (51, 3)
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

    def test_strong_distortion_restarts(self, rng):
        """A fold near the corners: Newton from the linear guess fails there and restarts from
        the table of grid pixels; every supported pixel still unprojects, to the camera's ray."""
        cam = PinholeBrown(W, H, 300.0, 300.0, 320.0, 240.0, dist=(-0.35, 0.12, 0.0, 0.0, -0.02))
        fit = SplineCentral.from_camera(cam, grid=24)
        q = _pixels(rng, 3000)
        d_cam, ok_cam = cam.unproject(q)
        d, ok = fit.unproject(q)
        inside = fit.in_domain(q)
        assert 0.5 < inside.mean() < 1.0 and (ok_cam & inside).sum() > 1000
        assert ok[inside].all() and (~inside[~ok_cam]).mean() > 0.9  # beyond the data: flagged
        sel = ok_cam & inside
        # the fit's error, not the solver's: largest near the fold (0.076 px measured, median 1e-4)
        err = np.linalg.norm(fit.project(d_cam[sel])[0] - q[sel], axis=1)
        assert err.max() < 0.15 and np.median(err) < 1e-3
        assert np.abs(fit.project(d[ok])[0] - q[ok]).max() < 1e-9

    def test_max_angle(self):
        fish = KannalaBrandt(W, H, 140.0, 140.0, 319.5, 239.5)  # unprojects the image corners at ~160 deg
        cam = SplineCentral.from_camera(fish, grid=12, max_angle_rad=np.radians(95.0))
        q_max = np.tan(np.radians(95.0) / 2)
        x0, x1, y0, y1 = cam.grid.domain
        assert -q_max - cam.grid.hx < x0 < -q_max and q_max < x1 < q_max + cam.grid.hx
        wide = SplineCentral.from_camera(fish, grid=12)
        assert wide.grid.domain[1] > 3 * q_max
        with pytest.raises(ValueError, match="SplineCentral.from_camera: max_angle_rad must be finite and positive"):
            SplineCentral.from_camera(fish, max_angle_rad=-1.0)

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
        assert spline.reference is not None  # the fit's result, kept by with_params
        np.testing.assert_allclose(r, J @ (spline.params - spline.reference.ravel()), atol=1e-12)
        C = spline.control - spline.reference
        dx = (C[:, :-2] - 2 * C[:, 1:-1] + C[:, 2:]).reshape(-1)
        dy = (C[:-2] - 2 * C[1:-1] + C[2:]).reshape(-1)
        np.testing.assert_allclose(r, spline.smoothness * np.r_[dx, dy], atol=1e-12)
        Js = spline.regularisation(sparse=True)[1]
        np.testing.assert_array_equal(Js.toarray(), J)
        # without a reference the raw control values are penalised
        raw = spline._replace(reference=None)
        np.testing.assert_allclose(raw.regularisation()[0], J @ spline.params, atol=1e-9)

    def test_zero_for_affine_deviation(self, spline, rng):
        g = spline.grid
        b, a = np.mgrid[0:g.ny, 0:g.nx]
        A = rng.normal(size=(3, 2))
        control = spline.reference + a[..., None] * A[0] + b[..., None] * A[1] + A[2]
        r, _ = spline.with_params(control.ravel()).regularisation()
        assert np.abs(r).max() < 1e-10
        assert np.abs(spline.regularisation()[0]).max() > 0.01


class TestFiles:
    def test_round_trip(self, spline, tmp_path):
        cam = spline.with_support(_pixels(np.random.default_rng(1), 400))
        path = tmp_path / "cam.json"
        cam.save(path)
        back = load_camera(path)
        assert isinstance(back, SplineCentral)
        np.testing.assert_array_equal(back.params, cam.params)
        np.testing.assert_array_equal(back.support, cam.support)
        np.testing.assert_array_equal(back.reference, cam.reference)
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


# ---------------------------------------------------------------- a small bundle adjustment

_CX, _CY, _R_IMG, _TH_MAX = 319.5, 239.5, 238.0, np.radians(95.0)


class _Fisheye190:
    """The simulated lens: a 190 deg Kannala-Brandt fisheye plus a smooth non-radial warp of
    3 px at the image circle (decentering-like), which no Kannala-Brandt model can follow."""

    width, height = W, H

    def __init__(self):
        k = (0.02, -0.005, 0.0, 0.0)
        f = _R_IMG / (_TH_MAX * (1 + k[0] * _TH_MAX**2 + k[1] * _TH_MAX**4))
        self.kb = KannalaBrandt(W, H, f, f, _CX, _CY, k=k)

    @staticmethod
    def _warp(p):
        x, y = (p[:, 0] - _CX) / _R_IMG, (p[:, 1] - _CY) / _R_IMG
        return 3.0 * np.c_[x * y, 0.5 * x * x - 0.3 * y * y * x]

    def project(self, P):
        p, ok = self.kb.project(P)
        return p + self._warp(p), ok & (np.arctan2(np.hypot(P[:, 0], P[:, 1]), P[:, 2]) <= _TH_MAX)

    def unproject(self, pixels):
        p = pixels.copy()
        for _ in range(60):  # the warp is a contraction: fixed-point iteration
            p = pixels - self._warp(p)
        return self.kb.unproject(p)


def _rot(rotvec):
    return Rotation.from_rotvec(rotvec)


def _board_views(rng, lens, n_views):
    """Poses of a 12 x 9 board (30 mm squares) 200-350 mm away in random directions up to
    75 deg off axis, each facing the camera up to a random tilt; corners seen with 0.2 px noise."""
    X = np.stack(np.meshgrid(np.arange(12) * 30.0, np.arange(9) * 30.0), -1).reshape(-1, 2)
    X = np.c_[X - X.mean(0), np.zeros(len(X))]
    views = []
    while len(views) < n_views:
        th, ph = rng.uniform(0, np.radians(75)), rng.uniform(0, 2 * np.pi)
        z = np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])
        a = np.cross(z, [0, 1.0, 0])
        a /= np.linalg.norm(a)
        R = np.c_[a, np.cross(z, a), z] @ _rot(rng.normal(0, 0.3, 3) * [1, 1, 0.5]).as_matrix()
        t = z * rng.uniform(200, 350)
        px, ok = lens.project(X @ R.T + t)
        if ok.sum() >= 30:
            views.append((R, t, X[ok], px[ok] + rng.normal(0, 0.2, (ok.sum(), 2))))
    return views


def _bundle_adjust(cam0, views, x_poses):
    """scipy least squares over the control values and one (rotation vector, t) per view."""
    from scipy.optimize import least_squares

    n_par, n_obs = len(cam0.params), sum(len(v[2]) for v in views)

    def split(x):
        return cam0.with_params(x[:n_par]), x[n_par:].reshape(-1, 6)

    def fun(x):
        cam, poses = split(x)
        r = [np.where(ok[:, None], p - px, 100.0).ravel()
             for pose, (_, _, X, px) in zip(poses, views)
             for p, ok in [cam.project(_rot(pose[:3]).apply(X) + pose[3:])]]
        return np.concatenate(r + [cam.regularisation()[0]])

    def jac(x):
        cam, poses = split(x)
        reg = cam.regularisation()[1]
        J = np.zeros((2 * n_obs + len(reg), len(x)))
        row = 0
        for i, (pose, (_, _, X, _)) in enumerate(zip(poses, views)):
            _, ok, dp, idx, w = cam.project_compact(_rot(pose[:3]).apply(X) + pose[3:])
            n = len(X)
            J[row:row + 2 * n, :n_par] = cam.dense_param_jacobian(idx, np.nan_to_num(w)).reshape(2 * n, n_par)
            dP = np.empty((n, 3, 6))
            for j in range(3):  # d point / d rotation vector by central differences, d / dt = I
                e = np.zeros(3)
                e[j] = 1e-6
                dP[:, :, j] = (_rot(pose[:3] + e).apply(X) - _rot(pose[:3] - e).apply(X)) / 2e-6
            dP[:, :, 3:] = np.eye(3)
            J[row:row + 2 * n, n_par + 6 * i:n_par + 6 * i + 6] = (np.nan_to_num(dp) @ dP).reshape(2 * n, 6)
            row += 2 * n
        J[row:, :n_par] = reg
        return J

    sol = least_squares(fun, np.r_[cam0.params, x_poses.ravel()], jac=jac, method="lm")
    cam, poses = split(sol.x)
    return cam, poses, np.sqrt(np.mean(sol.fun[:2 * n_obs] ** 2))


def _ray_error_rad(dirs, truth):
    """RMS angle between directions and the truth after the best rotation (the gauge)."""
    rot = Rotation.align_vectors(truth, dirs)[0]
    return float(np.sqrt(np.mean(np.arccos(np.clip(np.sum(rot.apply(dirs) * truth, 1), -1, 1)) ** 2)))


def test_bundle_adjustment_beats_best_kannala_brandt(rng):
    """Spline + poses from 0.2 px corners recover the rays of a 190 deg lens better than the
    best Kannala-Brandt fitted noise-free to the lens itself (with a free rotation)."""
    from scipy.optimize import least_squares

    lens = _Fisheye190()
    views = _board_views(rng, lens, 16)
    # start: an equidistant lens of the nominal field of view, poses 1 deg / 3 mm off
    start = KannalaBrandt(W, H, _R_IMG / _TH_MAX, _R_IMG / _TH_MAX, _CX, _CY)
    cam0 = SplineCentral.from_camera(start, grid=8, mask=_disk(_R_IMG))
    x_poses = np.array([np.r_[(_rot(rng.normal(0, np.radians(1), 3)) * Rotation.from_matrix(R)).as_rotvec(),
                              t + rng.normal(0, 3.0, 3)] for R, t, _, _ in views])
    cam, poses, rms_px = _bundle_adjust(cam0.with_support(np.concatenate([v[3] for v in views])), views, x_poses)
    assert 0.17 < rms_px < 0.21

    q = np.stack(np.meshgrid(np.linspace(0, W - 1, 48), np.linspace(0, H - 1, 36)), -1).reshape(-1, 2)
    q = q[np.hypot(q[:, 0] - _CX, q[:, 1] - _CY) < _R_IMG - 5]
    truth, ok = lens.unproject(q)
    d, valid = cam.unproject(q)
    inside = cam.in_domain(q)
    assert ok.all() and valid.all() and inside.mean() > 0.8
    spline_err = _ray_error_rad(d[inside], truth[inside])

    def kb_residuals(y):
        px, kb_ok = KannalaBrandt.from_params(y[:8], W, H).project(_rot(y[8:]).apply(truth))
        return np.where(kb_ok[:, None], px - q, 100.0).ravel()

    best = least_squares(kb_residuals, np.r_[lens.kb.params, 0.0, 0.0, 0.0]).x
    kb_d, kb_ok = KannalaBrandt.from_params(best[:8], W, H).unproject(q[inside])
    assert kb_ok.all()
    kb_err = _ray_error_rad(kb_d, truth[inside])
    # measured on 4 other seeds: spline 1.2-1.6e-3 rad, best Kannala-Brandt 3.8-4.1e-3 rad (docs/models.md)
    assert spline_err < 0.5 * kb_err, (spline_err, kb_err)


# ---------------------------------------------------------------- the non-central spline

@pytest.fixture(scope="module")
def noncentral():
    from raycam.sim.registry import fisheye_noncentral

    dev = fisheye_noncentral(320, 240, fov_deg=160.0)  # entrance pupil moving 5 mm along the axis
    return dev, SplineNoncentral.from_camera(dev, grid=8)


class TestSplineNoncentral:
    def _seen(self, noncentral, rng, n=200):
        dev, cam = noncentral
        q = np.c_[rng.uniform(0, 319, n), rng.uniform(0, 239, n)]
        rays, ok = cam.rays(q)
        keep = ok & cam.in_domain(q) & dev.rays(q)[1]
        return q[keep], rays[np.flatnonzero(keep)]

    def test_fit_recovers_the_device(self, noncentral, rng):
        dev, cam = noncentral
        q, rays = self._seen(noncentral, rng)
        truth, _ = dev.rays(q)
        assert len(q) > 100 and not SplineNoncentral.central
        cos = np.clip(np.sum(truth.directions * rays.directions, axis=1), -1, 1)
        assert np.arccos(cos).max() < 3e-4  # measured 1.1e-4 rad at 8 knot intervals
        foot = truth.origins - np.sum(truth.origins * truth.directions, 1, keepdims=True) * truth.directions
        assert np.abs(foot - rays.origins).max() < 5e-5  # m; measured 1.1e-5 (the pupil moves 5e-3)
        np.testing.assert_allclose(np.sum(rays.origins * rays.directions, axis=1), 0.0, atol=1e-14)

    def test_project_round_trip_and_jacobians(self, noncentral, rng):
        _, cam = noncentral
        q, rays = self._seen(noncentral, rng, 60)
        _check_line_projection(cam, q, rays.points_at(rng.uniform(0.5, 5.0, len(q))))

    def test_project_invalid(self, noncentral):
        _, cam = noncentral
        px, valid = cam.project(np.array([[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]))
        assert valid.tolist() == [False, True] and np.isnan(px[0]).all()
        p1, v1 = cam.project([0.0, 0.0, 1.0])
        assert p1.shape == (2,) and bool(v1)

    def test_regularisation_and_files(self, noncentral, tmp_path):
        _, cam = noncentral
        r, J = cam.regularisation()
        g = cam.grid
        assert J.shape == (6 * (g.ny * (g.nx - 2) + g.nx * (g.ny - 2)), len(cam.params))
        assert np.abs(r).max() == 0.0  # at its own reference
        moved = cam.with_params(cam.params + np.random.default_rng(3).normal(size=len(cam.params)))
        np.testing.assert_allclose(moved.regularisation()[0], J @ (moved.params - cam.params), atol=1e-9)
        moved.save(tmp_path / "nc.json")
        back = load_camera(tmp_path / "nc.json")
        assert isinstance(back, SplineNoncentral) and back.grid == cam.grid
        for nm in ("control", "support", "reference"):
            np.testing.assert_array_equal(getattr(back, nm), getattr(moved, nm))
        with pytest.raises(ValueError, match="SplineNoncentral.load: model must be 'spline-noncentral'"):
            SplineNoncentral.load(_save_kb(tmp_path))

    def test_exceptions(self, noncentral):
        _, cam = noncentral
        with pytest.raises(ValueError, match=r"SplineNoncentral.with_params: params must have shape"):
            cam.with_params(np.zeros(3))
        with pytest.raises(ValueError, match="SplineNoncentral.fit: rays must be Rays with one ray per pixel"):
            SplineNoncentral.fit(np.zeros((4, 2)), np.zeros((4, 3)), 320, 240)
        with pytest.raises(TypeError, match="SplineNoncentral.from_camera: camera must have width, height and rays"):
            SplineNoncentral.from_camera(SimpleNamespace(width=320, height=240))  # no rays()


def _check_line_projection(cam, q, X):
    """Points on the lines of pixels q project back to q; both Jacobians match finite differences."""
    px, valid, dp, dk = cam.project(X, return_jacobian=True)
    assert valid.all() and np.abs(px - q).max() < 1e-9
    assert dp.shape == (len(q), 2, 3) and dk.shape == (len(q), 2, len(cam.params))
    for j in range(3):
        e = np.zeros(3)
        e[j] = 1e-6
        np.testing.assert_allclose(dp[:, :, j], (cam.project(X + e)[0] - cam.project(X - e)[0]) / 2e-6,
                                   rtol=1e-5, atol=1e-3)
    p0 = cam.params
    for c in np.flatnonzero(np.abs(dk).sum((0, 1)) > 0)[::6][:25]:
        pp, pm = p0.copy(), p0.copy()
        pp[c] += 1e-6
        pm[c] -= 1e-6
        fd = (cam.with_params(pp).project(X)[0] - cam.with_params(pm).project(X)[0]) / 2e-6
        np.testing.assert_allclose(dk[:, :, c], fd, rtol=1e-5, atol=1e-3, err_msg=cam.param_names[c])


def _save_kb(tmp_path):
    KB.save(tmp_path / "kb.json")
    return tmp_path / "kb.json"


@pytest.fixture(scope="module")
def axial():
    from raycam.sim.registry import spherical_mirror

    dev = spherical_mirror(240, 240)  # a pinhole on the axis (z) of a mirror sphere
    return dev, SplineAxial.from_camera(dev, [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], grid=8)


class TestSplineAxial:
    def _seen(self, axial, rng, n=200):
        """Pixels within 0.6 of the mirror's image radius (the rim is grazing and singular)."""
        dev, cam = axial
        r, t = rng.uniform(0, 0.6 * 117.5, n), rng.uniform(0, 2 * np.pi, n)
        q = np.c_[119.5 + r * np.cos(t), 119.5 + r * np.sin(t)]
        rays, ok = cam.rays(q)
        assert ok.all() and cam.in_domain(q).all() and dev.rays(q)[1].all()
        return q, rays

    def test_fit_recovers_the_device(self, axial, rng):
        dev, cam = axial
        q, rays = self._seen(axial, rng)
        truth, _ = dev.rays(q)
        assert SplineAxial.axial and not SplineAxial.central
        np.testing.assert_array_equal(rays.origins[:, :2], 0.0)  # on the axis by construction
        cos = np.clip(np.sum(truth.directions * rays.directions, axis=1), -1, 1)
        assert np.arccos(cos).max() < 4e-3  # measured 1.8e-3 rad at 8 knot intervals
        assert truth.distance_to_points(rays.origins).max() < 1.5e-3  # m; measured 5.7e-4

    def test_project_round_trip_and_jacobians(self, axial, rng):
        _, cam = axial
        q, rays = self._seen(axial, rng, 40)
        # beyond the mirror, where the lines do not cross
        _check_line_projection(cam, q, rays.points_at(rng.uniform(1.0, 10.0, len(q))))
        assert cam.project(np.zeros((1, 3)) + [0, 0, 5.0], return_jacobian=True)[3].shape[2] == 4 * cam.grid.n_controls

    def test_files_and_exceptions(self, axial, tmp_path):
        _, cam = axial
        cam.save(tmp_path / "ax.json")
        back = load_camera(tmp_path / "ax.json")
        assert isinstance(back, SplineAxial) and repr(back) == repr(cam)
        np.testing.assert_array_equal(back.params, cam.params)
        np.testing.assert_array_equal(back.axis_direction, cam.axis_direction)
        with pytest.raises(ValueError, match="SplineAxial: axis_direction must be non-zero"):
            SplineAxial(cam.width, cam.height, cam.grid, cam.control, [0, 0, 0], [0, 0, 0])
        from raycam.geometry import Rays

        with pytest.raises(ValueError, match="SplineAxial.fit: a ray is parallel to the axis"):
            SplineAxial.fit(np.c_[np.arange(5.0) * 10, np.zeros(5)], Rays(np.zeros((5, 3)), np.tile([0, 0, 1.0], (5, 1))),
                            240, 240, [0, 0, 0], [0, 0, 1.0])
