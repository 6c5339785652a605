"""SplineNoncentral / SplineAxial: the C++ ray lookup and projection (``spline_noncentral.h``)
against their NumPy references (``_rays_numpy``, ``_project_numpy``): the same rays, pixels,
valid flags and Jacobians; exact on calibrated lines; outside the domain, behind the line's
point, unsupported cells and degenerate controls included."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.models import SplineAxial, SplineNoncentral


@pytest.fixture(scope="module")
def noncentral():
    from raycam.sim.registry import fisheye_noncentral

    dev = fisheye_noncentral(320, 240, fov_deg=160.0)  # entrance pupil moving 5 mm along the axis
    cam = SplineNoncentral.from_camera(dev, grid=8)
    wobble = np.random.default_rng(5).normal(0.0, 1e-3, cam.params.shape)  # off any symmetric device
    return cam.with_params(cam.params + wobble)


@pytest.fixture(scope="module")
def axial():
    from raycam.sim.registry import spherical_mirror

    return SplineAxial.from_camera(spherical_mirror(240, 240), [0.0, 0.0, 0.0], [0.0, 0.0, 1.0], grid=8)


@pytest.fixture(params=["noncentral", "axial"])
def cam(request, noncentral, axial):
    return noncentral if request.param == "noncentral" else axial


def _pixels(cam, rng, n, margin):
    """Pixels over the image grown by ``margin`` on every side (the grid's domain has half a
    knot spacing of margin, so some are outside it)."""
    return np.c_[rng.uniform(-margin, cam.width - 1 + margin, n), rng.uniform(-margin, cam.height - 1 + margin, n)]


def _seen(cam, rng, n):
    """Pixels whose lines are valid and supported, and points 0.5-5 along them."""
    q = _pixels(cam, rng, 3 * n, 0.0)
    q = q[cam.in_domain(q) & cam.rays(q)[1]]
    if cam.axial:  # the spherical mirror's rim is grazing: within 0.6 of the image radius
        q = q[np.hypot(q[:, 0] - 119.5, q[:, 1] - 119.5) < 0.6 * 117.5]
    q = q[:n]
    rays, _ = cam.rays(q)
    return q, rays.points_at(rng.uniform(0.5, 5.0, len(q)))


class TestRays:
    def test_equal_numpy(self, cam, rng):
        q = _pixels(cam, rng, 2000, 60.0)
        rays, valid = cam.rays(q)
        ref, valid_ref = cam._rays_numpy(q)
        np.testing.assert_array_equal(valid, valid_ref)
        assert 0.5 < valid.mean() < 1.0  # outside the domain included
        np.testing.assert_allclose(rays.directions[valid], ref.directions[valid], rtol=0, atol=1e-12)
        np.testing.assert_allclose(rays.origins[valid], ref.origins[valid], rtol=0, atol=1e-12)
        assert np.isnan(rays.directions[~valid]).all() and np.isnan(rays.origins[~valid]).all()
        np.testing.assert_allclose(np.linalg.norm(rays.directions[valid], axis=1), 1.0, atol=1e-15)

    def test_conventions(self, noncentral, axial, rng):
        q = _pixels(noncentral, rng, 200, 0.0)
        r, ok = noncentral.rays(q)
        # the feet of the perpendiculars from the frame origin
        np.testing.assert_allclose(np.sum(r.origins[ok] * r.directions[ok], axis=1), 0.0, atol=1e-15)
        r, ok = axial.rays(q[:, :] * 0.75)
        np.testing.assert_array_equal(r.origins[ok][:, :2], 0.0)  # on the axis (z)

    def test_shapes(self, cam):
        r, ok = cam.rays([100.0, 80.0])
        assert r.origins.shape == r.directions.shape == (3,) or len(r) == 1
        assert np.ndim(ok) == 0 and bool(ok)
        r, ok = cam.rays(np.zeros((0, 2)))
        assert ok.shape == (0,)

    def test_zero_direction_is_invalid(self, noncentral):
        control = noncentral.control.copy()
        control[..., :3] = 0.0
        r, ok = noncentral.with_params(control.ravel()).rays([[100.0, 80.0]])
        assert not ok.any() and np.isnan(r.directions).all()

    def test_exceptions(self, cam):
        with pytest.raises(ValueError, match=r"SplineNoncentral.rays: pixels must have shape"):
            cam.rays(np.zeros((3, 3)))
        with pytest.raises(ValueError, match=r"SplineNoncentral.rays: pixels .*(finite|NaN)"):
            cam.rays([[np.nan, 1.0]])


class TestProject:
    def test_exact_on_calibrated_lines(self, cam, rng):
        """From a start near the pixel: that pixel to 1e-9 px. From the table: a pixel whose line
        passes through the point (the lines of a non-central camera can cross: ~1 % of these
        points also lie on another pixel's line, and the nearest table line may lead there)."""
        q, X = _seen(cam, rng, 400)
        assert len(q) > 200
        px, valid = cam.project(X, start=q + rng.normal(0, 0.05, q.shape))
        assert valid.all() and np.abs(px - q).max() < 1e-9
        px, valid = cam.project(X)
        assert valid.all() and np.mean(np.abs(px - q).max(axis=1) < 1e-9) > 0.97
        rays, ok = cam.rays(px)
        assert ok.all() and rays.distance_to_points(X).max() < 1e-12 * (1 + np.linalg.norm(X, axis=1).max())

    @pytest.mark.parametrize("with_start", [False, True])
    def test_equal_numpy(self, cam, rng, with_start):
        """Points on lines, random points (some outside the domain or behind), far points."""
        q, X = _seen(cam, rng, 200)
        P = np.r_[X, rng.normal(size=(200, 3)) * [1.5, 1.5, 1.0] + [0, 0, 0.5], X[:20] * 1e6, [[0.0, 0, -1.0]]]
        start = None
        if with_start:
            start = np.r_[q + rng.normal(0, 1.0, q.shape), _pixels(cam, rng, len(P) - len(q), 0.0)]
        px, valid, dp, dk = cam.project(P, return_jacobian=True, start=start)
        ref = cam._project_numpy(P, return_jacobian=True, start=start)
        np.testing.assert_array_equal(valid, ref[1])
        assert 0.3 < valid.mean() < 1.0
        np.testing.assert_allclose(px[valid], ref[0][valid], rtol=0, atol=1e-9)
        scale_dp, scale_dk = np.abs(ref[2][valid]).max(), np.abs(ref[3][valid]).max()
        np.testing.assert_allclose(dp[valid], ref[2][valid], rtol=0, atol=1e-9 * scale_dp)
        np.testing.assert_allclose(dk[valid], ref[3][valid], rtol=0, atol=1e-9 * scale_dk)
        for a in (px, dp, dk):
            assert np.isnan(a[~valid]).all()
        px2, valid2 = cam.project(P, start=start)  # without the Jacobian: the same
        np.testing.assert_array_equal(valid2, valid)
        np.testing.assert_array_equal(px2[valid], px[valid])

    def test_table_start_equals_numpy(self, cam, rng):
        """The pruned search of the start table (blocks of one knot interval) finds the same line
        as NumPy's brute force: points on lines, near and far, random, on no line (all behind:
        the first line)."""
        from raycam import _core

        q, X = _seen(cam, rng, 300)
        P = np.r_[X, X[:50] * 100.0, X[:50] * 0.01, rng.normal(size=(300, 3)) * [2, 2, 1], [_NO_LINE[cam.axial]],
                  [[0.0, 0.0, -5.0]]]
        tp, to, td = cam._start_table()
        out = np.empty((len(P), 2))
        _core.spline_noncentral_table_start(cam.grid.hx, cam.grid.hy, tp, to, td, P, out)
        np.testing.assert_array_equal(out, cam._start(P))
        with pytest.raises(ValueError, match="spline_noncentral_table_start: needs a table"):
            _core.spline_noncentral_table_start(1.0, 1.0, tp[:0], to[:0], td[:0], P, out)

    def test_support_flags_equal_numpy(self, cam, rng):
        """With a support recorded from few pixels: the unsupported cells are invalid, as NumPy."""
        q, X = _seen(cam, rng, 300)
        part = cam.with_support(q[q[:, 0] < np.median(q[:, 0])])
        px, valid = part.project(X)
        ref_px, ref_valid = part._project_numpy(X)
        np.testing.assert_array_equal(valid, ref_valid)
        assert 0.2 < valid.mean() < 0.9
        np.testing.assert_allclose(px[valid], ref_px[valid], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(valid, part.in_domain(np.where(np.isnan(px), 0, px)) & valid)

    def test_jacobians_finite_differences(self, cam, rng):
        q, X = _seen(cam, rng, 40)
        _, valid, dp, dk = cam.project(X, return_jacobian=True, start=q)
        assert valid.all()
        for j in range(3):
            e = np.zeros(3)
            e[j] = 1e-6
            fd = (cam.project(X + e, start=q)[0] - cam.project(X - e, start=q)[0]) / 2e-6
            np.testing.assert_allclose(dp[:, :, j], fd, rtol=1e-5, atol=1e-4)
        p0 = cam.params
        for c in np.flatnonzero(np.abs(dk).sum((0, 1)) > 0)[::5][:20]:
            pp, pm = p0.copy(), p0.copy()
            pp[c] += 1e-7
            pm[c] -= 1e-7
            fd = (cam.with_params(pp).project(X, start=q)[0] - cam.with_params(pm).project(X, start=q)[0]) / 2e-7
            np.testing.assert_allclose(dk[:, :, c], fd, rtol=1e-5, atol=1e-3, err_msg=cam.param_names[c])

    def test_compact_equals_dense(self, cam, rng):
        q, X = _seen(cam, rng, 50)
        P = np.r_[X, [[0.0, 0.0, -1.0]]]
        px, valid, dp, dk = cam.project(P, return_jacobian=True)
        pc, vc, dpc, idx, w, A = cam.project_compact(P)
        np.testing.assert_array_equal(vc, valid)
        np.testing.assert_array_equal(pc[valid], px[valid])
        np.testing.assert_array_equal(dpc[valid], dp[valid])
        assert (idx[~valid] == -1).all() and np.isnan(A[~valid]).all()
        k = cam.N_OUT
        dense = np.zeros_like(dk)
        for n in np.flatnonzero(valid):
            for j in range(16):
                dense[n, :, k * idx[n, j]:k * idx[n, j] + k] += w[n, j] * A[n]
        np.testing.assert_allclose(dense[valid], dk[valid], rtol=0, atol=1e-12 * np.abs(dk[valid]).max())

    def test_shapes_and_invalid(self, cam):
        rays, _ = cam.rays([[100.0, 90.0]])
        seen = rays.points_at(np.array([2.0]))[0]
        px, valid = cam.project(np.array([_NO_LINE[cam.axial], seen]))
        assert valid.tolist() == [False, True] and np.isnan(px[0]).all()
        p1, v1, dp1, dk1 = cam.project(seen, return_jacobian=True)
        assert p1.shape == (2,) and bool(v1) and dp1.shape == (2, 3) and dk1.shape == (2, len(cam.params))
        px, valid = cam.project(np.zeros((0, 3)))
        assert px.shape == (0, 2) and valid.shape == (0,)

    def test_degenerate_controls(self, noncentral):
        """All directions zero: no line, nothing projects (no crash, NaN)."""
        control = noncentral.control.copy()
        control[..., :3] = 0.0
        px, valid, dp, dk = noncentral.with_params(control.ravel()).project([[0.0, 0.0, 1.0]], return_jacobian=True)
        assert not valid.any() and np.isnan(px).all() and np.isnan(dp).all() and np.isnan(dk).all()

    def test_exceptions(self, cam):
        with pytest.raises(ValueError, match=r"SplineNoncentral.project: points_cam must have shape"):
            cam.project(np.zeros((3, 2)))
        with pytest.raises(ValueError, match=r"SplineNoncentral.project: start must have shape"):
            cam.project(np.zeros((3, 3)), start=np.zeros((2, 2)))
        with pytest.raises(ValueError, match=r"SplineNoncentral.project_compact: points_cam must have shape"):
            cam.project_compact(np.zeros(3))

    def test_native_checks_sizes(self, noncentral):
        from raycam import _core

        args = noncentral._native()
        z2, z3 = np.zeros((0, 2)), np.zeros((0, 3))
        P = np.zeros((3, 3)) + [0, 0, 1.0]
        out = (np.empty((3, 2)), np.empty(3, bool), np.zeros(0), np.zeros(0), np.zeros(0),
               np.empty((3, 16), np.int64), np.empty((3, 16)))
        with pytest.raises(ValueError, match="spline_noncentral_project: control must hold 6 nx ny values"):
            _core.spline_noncentral_project(*args[:6], args[6][:-1], *args[7:], np.zeros(0), 0.0, z2, z3, z3, P, z2,
                                            *out)
        with pytest.raises(ValueError, match="spline_noncentral_rays: axis must be empty or hold"):
            _core.spline_noncentral_rays(*args[:7], np.zeros(3), args[8], np.zeros((1, 2)), np.empty((1, 3)),
                                         np.empty((1, 3)), np.empty(1, bool))
        with pytest.raises(ValueError, match="spline_noncentral_rays: base must be empty or hold fx, fy, cx, cy"):
            _core.spline_noncentral_rays(*args[:8], np.zeros(13), np.zeros((1, 2)), np.empty((1, 3)),
                                         np.empty((1, 3)), np.empty(1, bool))
        with pytest.raises(ValueError, match="spline_noncentral_project: inconsistent array sizes"):
            _core.spline_noncentral_project(*args, np.zeros(0), 0.0, z2, z3, z3, P, np.zeros((2, 2)), *out)
        with pytest.raises(ValueError, match="spline_noncentral_project: support must be empty"):
            _core.spline_noncentral_project(*args, np.zeros(5), 0.0, z2, z3, z3, P, z2, *out)
        # an empty table and no start: nothing converges (no crash)
        _core.spline_noncentral_project(*args, np.zeros(0), 0.0, z2, z3, z3, P, z2, *out)
        assert not out[1].any()


#: points on no line: straight behind the fisheye; in the spherical mirror's blind cone in front
_NO_LINE = {False: [0.0, 0.0, -2.0], True: [0.3, -0.3, 1.8]}


def _corner_table(cam, rng, n_views=4, per_view=60):
    """Views of points on the camera's lines (target frame = a random pose away), with pixel
    noise (large in one view: the robust losses' branches), an empty view, points on no line."""
    from raycam.calib.corner_bundle import CornerTable
    from raycam.geometry import so3_exp

    pix, pts, Rs, ts = [], [], [], []
    for j in range(n_views):
        q, Xc = _seen(cam, rng, per_view)
        R, t = so3_exp(rng.normal(0, 0.3, 3)), rng.normal(0, 0.5, 3)
        if j == 1:
            Xc[:10] = rng.normal(0, 0.01, (10, 3)) + _NO_LINE[cam.axial]
        pix.append(q + rng.normal(0, 0.5 if j != 3 else 4.0, q.shape))
        pts.append((Xc - t) @ R)  # target = R^T (cam - t)
        Rs.append(R)
        ts.append(t)
    pix.insert(2, np.zeros((0, 2)))
    pts.insert(2, np.zeros((0, 3)))
    Rs.insert(2, np.eye(3))
    ts.insert(2, np.zeros(3))
    return CornerTable.from_views(pix, pts), np.array(Rs), np.array(ts)


def _assert_blocks_equal(a, d):
    np.testing.assert_array_equal(np.isinf(a[1]), np.isinf(d[1]))
    ok = np.isfinite(d[1])
    assert np.isinf(d[1]).sum() >= 10 and ok.sum() > 100
    np.testing.assert_allclose(a[1][ok], d[1][ok], rtol=0, atol=1e-9)
    assert abs(a[0] - d[0]) <= 1e-10 * abs(d[0])
    if len(a) == 2:
        return
    for x, y in zip(a[2], d[2]):
        if y is None:
            assert x is None
            continue
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * max(np.abs(y).max(), 1.0))


class TestCornerBlocks:
    @pytest.mark.parametrize("loss", ["squared", "huber", "cauchy"])
    def test_equal_numpy_route(self, cam, rng, loss):
        """The C++ pass (cost, errors, normal-equation blocks) equals corner_bundle's NumPy route
        through project(return_jacobian=True) on the dense Jacobian."""
        from raycam.calib.corner_bundle import _evaluate

        table, R, t = _corner_table(cam, rng)
        for fi, fp in ((True, True), (False, True)):
            a = _evaluate(cam, table, R, t, loss, 2.0, True, free_intrinsics=fi, free_poses=fp)
            d = _evaluate(cam, table, R, t, loss, 2.0, True, free_intrinsics=fi, free_poses=fp, native=False)
            _assert_blocks_equal(a, d)
            assert not fi or np.abs(d[2][0]).max() > 0
        _assert_blocks_equal(_evaluate(cam, table, R, t, loss, 2.0, False),
                             _evaluate(cam, table, R, t, loss, 2.0, False, native=False))

    def test_started_from_the_observed_pixels(self, cam, rng):
        """With start (the observed pixels): equal to project(start=...), the route of
        calib.corners_noncentral.PixelPrior; a PixelPrior that forwards native_corner_blocks
        with start=observed gives the NumPy route's blocks."""
        from raycam.calib.corner_bundle import _evaluate
        from raycam.calib.corners_noncentral import PixelPrior

        class NativePrior(PixelPrior):
            def native_corner_blocks(self, points, pixels, view, R, t, loss, loss_scale, jacobian, intrinsics):
                obs = self.observed
                start = obs if obs is not None and len(obs) == len(points) else None
                return self.model.native_corner_blocks(points, pixels, view, R, t, loss, loss_scale, jacobian,
                                                       intrinsics, start=start)

        table, R, t = _corner_table(cam, rng)
        prior = PixelPrior(cam, 300.0, 2.0, 0.1, observed=table.pixels)
        native = NativePrior(cam, 300.0, 2.0, 0.1, observed=table.pixels)
        _assert_blocks_equal(_evaluate(native, table, R, t, "huber", 2.0, True),
                             _evaluate(prior, table, R, t, "huber", 2.0, True))

    def test_exceptions(self, noncentral, rng):
        table, R, t = _corner_table(noncentral, rng, 2, 20)
        with pytest.raises(ValueError, match=r"SplineNoncentral.native_corner_blocks: start must have shape"):
            noncentral.native_corner_blocks(table.points, table.pixels, table.view, R, t, 0, 1.0, True, True,
                                            start=np.zeros((3, 2)))
        with pytest.raises(ValueError, match="spline_noncentral_corner_blocks: view out of range"):
            noncentral.native_corner_blocks(table.points, table.pixels, table.view + 5, R, t, 0, 1.0, True, True)
        with pytest.raises(ValueError, match="spline_noncentral_corner_blocks: loss must be 0, 1 or 2"):
            noncentral.native_corner_blocks(table.points, table.pixels, table.view, R, t, 3, 1.0, True, True)


@pytest.fixture(scope="module")
def central():
    """A Kannala-Brandt fit with its controls perturbed, support from 300 pixels."""
    from raycam.models import KannalaBrandt, SplineCentral

    kb = KannalaBrandt(640, 480, 250.0, 255.0, 319.0, 241.0, k=(0.05, -0.01, 0.002, -0.0005))
    base = SplineCentral.from_camera(kb, grid=10)
    wobble = np.random.default_rng(7).normal(0.0, 0.5, base.params.shape)
    return base.with_params(base.params + wobble).with_support(_pixels(base, np.random.default_rng(2), 300, 0))


class TestSplineCentralInverse:
    """SplineCentral's ray lookup (rays, unproject, in_domain through ``_pixels_to_q``) in C++
    against its NumPy reference: the same q and flags, beyond the image and the domain too."""

    def test_equal_numpy(self, central, rng):
        p = _pixels(central, rng, 3000, 400.0)
        q, valid = central._pixels_to_q(p, "test")
        q_ref, valid_ref = central._pixels_to_q_numpy(p)
        np.testing.assert_array_equal(valid, valid_ref)
        assert 0.2 < valid.mean() < 0.95
        np.testing.assert_allclose(q[valid], q_ref[valid], rtol=0, atol=1e-12)
        # and the round trip: the pixel of the ray is the pixel, to 1e-9 px
        d, ok = central.unproject(p[valid])
        assert ok.all()
        np.testing.assert_allclose(central.project(d)[0], p[valid], rtol=0, atol=1e-9)
        np.testing.assert_array_equal(central.in_domain(p), central.in_domain(p) & valid)

    def test_restarts_from_the_table(self, central):
        """A pixel far from (pixel - c) / f's basin (strong warp) still converges where NumPy's
        restart does; outside the domain it is invalid in both."""
        p = np.array([[0.0, 0.0], [639.0, 479.0], [5000.0, 5000.0], [-3000.0, 10.0]])
        q, valid = central._pixels_to_q(p, "test")
        q_ref, valid_ref = central._pixels_to_q_numpy(p)
        np.testing.assert_array_equal(valid, valid_ref)
        assert not valid[2:].any()
        np.testing.assert_allclose(q[valid], q_ref[valid], rtol=0, atol=1e-12)

    def test_exceptions(self, central):
        with pytest.raises(ValueError, match=r"SplineCentral.unproject: pixels must have shape"):
            central.unproject(np.zeros((2, 3)))
        from raycam import _core

        with pytest.raises(ValueError, match="spline_central_pixels_to_q: inconsistent array sizes"):
            _core.spline_central_pixels_to_q(*central._native(), np.zeros((2, 2)), np.zeros((1, 2)), np.zeros((1, 2)),
                                             np.empty((1, 2)), np.empty(1, bool))
