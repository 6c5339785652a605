"""GenericCamera: exact interpolation where the scheme promises it, kind constraints after
interpolation, project(rays(p)) == p, the calibrated region, from_rays, errors."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import Rays, so3_exp
from raycam.models import GenericCamera, KannalaBrandt, PinholeBrown, PixelGrid

W, H = 160, 120
PIN = PinholeBrown(W, H, 100.0, 104.0, 80.3, 59.6)


def _subpixels(rng, n, margin=0.0):
    return np.c_[rng.uniform(margin, W - 1 - margin, n), rng.uniform(margin, H - 1 - margin, n)]


def _central(step=4, center=(0.1, -0.2, 0.05)):
    g = PIN.to_generic(step=step)
    return GenericCamera.central(np.array(center), g.directions, width=W, height=H, grid=g.grid)


def _pushbroom_like(step=4):
    """Non-central: the centre moves affinely with the pixel (exact for the interpolation)."""
    g = PIN.to_generic(step=step)
    px = g.grid.pixels()
    pts = np.stack([0.01 * px[..., 0], 0.002 * px[..., 1], np.zeros(px.shape[:2])], axis=-1)
    return GenericCamera.noncentral(pts, g.directions, width=W, height=H, grid=g.grid), \
        (lambda q: np.c_[0.01 * q[:, 0], 0.002 * q[:, 1], np.zeros(len(q))])


def _two_sided_rig(step=4):
    """Axial: camera A at z=+0.1 looking +z (left half), camera B at z=-0.1 looking -z (right
    half); the axis is the z axis. The column between the halves is left uncalibrated."""
    g = PIN.to_generic(step=step)
    px = g.grid.pixels()
    left = px[..., 0] < W / 2
    d = g.directions.copy()
    R = so3_exp([0.0, np.pi, 0.0])  # B's frame: looks along -z
    d[~left] = d[~left] @ R.T
    s = np.where(left, 0.1, -0.1)
    mask = g.mask.copy()
    mask[:, np.argmax(~left[0]) - 1] = False
    return GenericCamera.axial([0, 0, 0], [0, 0, 1], s, d, width=W, height=H, grid=g.grid, mask=mask)


class TestRays:
    def test_central_grid_exact_for_pinhole(self, rng):
        cam = _central()
        q = _subpixels(rng, 500)
        rays, valid = cam.rays(q)
        assert valid.all()
        np.testing.assert_allclose(rays.directions, PIN.unproject(q)[0], atol=1e-14)
        np.testing.assert_array_equal(rays.origins, np.broadcast_to(cam.center, (500, 3)))

    def test_rotated_pinhole_needs_its_axis_as_reference(self, rng):
        """Exactness holds for a pinhole whose axis is ref_direction (stated in the docs)."""
        R = so3_exp([0.2, -0.3, 0.1])
        g = PIN.to_generic(step=8)
        d = g.directions @ R.T
        q = _subpixels(rng, 300)
        truth = PIN.unproject(q)[0] @ R.T
        exact = GenericCamera.central(np.zeros(3), d, width=W, height=H, grid=g.grid, ref_direction=R[:, 2])
        assert np.abs(exact.rays(q)[0].directions - truth).max() < 1e-14
        approx = GenericCamera.central(np.zeros(3), d, width=W, height=H, grid=g.grid)
        err = np.abs(approx.rays(q)[0].directions - truth).max()
        assert 1e-8 < err < 1e-3

    def test_scattered_exact_for_pinhole(self, rng):
        sp = _subpixels(rng, 300)
        d, _ = PIN.unproject(sp)
        cam = GenericCamera.central([0.0, 0.0, 0.0], d, width=W, height=H, pixels=sp)
        q = _subpixels(rng, 200, margin=20)
        rays, valid = cam.rays(q)
        assert valid.all()
        assert np.abs(rays.directions - PIN.unproject(q)[0]).max() < 1e-10

    def test_scattered_outside_hull_invalid(self, rng):
        sp = np.c_[rng.uniform(40, 120, 200), rng.uniform(30, 90, 200)]
        cam = GenericCamera.central([0, 0, 0], PIN.unproject(sp)[0], width=W, height=H, pixels=sp)
        rays, valid = cam.rays([[80.0, 60.0], [5.0, 5.0], [150.0, 60.0]])
        np.testing.assert_array_equal(valid, [True, False, False])
        assert np.isnan(rays.directions[1:]).all() and np.isnan(rays.origins[1:]).all()

    def test_noncentral_exact_for_affine_centre(self, rng):
        cam, centre = _pushbroom_like()
        q = _subpixels(rng, 400)
        rays, valid = cam.rays(q)
        assert valid.all()
        d_true = PIN.unproject(q)[0]
        np.testing.assert_allclose(rays.directions, d_true, atol=1e-14)
        assert np.abs(np.cross(rays.origins - centre(q), d_true)).max() < 1e-14  # on the true line
        np.testing.assert_allclose(np.sum(rays.origins * rays.directions, axis=1), 0.0, atol=1e-15)

    def test_noncentral_representation_of_offset_pinhole_exact(self, rng):
        """A central camera off the origin, stored as free lines, still interpolates exactly."""
        c = np.array([0.3, -0.1, 0.5])
        g = PIN.to_generic(step=8)
        cam = GenericCamera.noncentral(np.broadcast_to(c, g.directions.shape), g.directions,
                                       width=W, height=H, grid=g.grid)
        q = _subpixels(rng, 300)
        rays, _ = cam.rays(q)
        assert np.abs(np.cross(c - rays.origins, rays.directions)).max() < 1e-14

    def test_axial_constraint_after_interpolation(self, rng):
        cam = _two_sided_rig()
        q = _subpixels(rng, 2000)
        rays, valid = cam.rays(q)
        assert valid.mean() > 0.9
        o, d = rays.origins[valid], rays.directions[valid]
        np.testing.assert_array_equal(o[:, :2], 0.0)  # on the z axis, by construction
        # and a smoothly varying axial camera: interpolated rays still meet the axis exactly
        g = PIN.to_generic(step=8)
        px = g.grid.pixels()
        a0, a = np.array([0.1, 0.2, 0.0]), np.array([1.0, 1.0, 0.2]) / np.linalg.norm([1, 1, 0.2])
        s = 0.05 * np.sin(px[..., 0] / 30.0) + 0.01 * px[..., 1] / H
        cam2 = GenericCamera.axial(a0, a, s, g.directions, width=W, height=H, grid=g.grid)
        rays, valid = cam2.rays(q)
        assert valid.all()
        assert np.linalg.norm(np.cross(rays.origins - a0, a), axis=1).max() < 1e-15

    def test_grid_region_and_mask(self):
        g = PIN.to_generic(step=10)
        mask = g.mask.copy()
        mask[3, 4] = False  # sample at pixel (40, 30)
        cam = GenericCamera.central([0, 0, 0], g.directions, width=W, height=H, grid=g.grid, mask=mask)
        q = [[35.0, 25.0], [45.0, 35.0], [50.0, 30.0], [55.0, 45.0], [-0.1, 0.0], [0.0, 0.0]]
        _, valid = cam.rays(q)
        # the four cells around (40,30) lose validity, (50,30) sits on the edge of an untouched cell
        np.testing.assert_array_equal(valid, [False, False, True, True, False, True])
        assert np.isnan(cam.directions[3, 4]).all()

    def test_one_dimensional_grid(self, rng):
        grid = PixelGrid(0.0, 0.0, 1.0, W, 1)
        d, _ = PIN.unproject(np.c_[np.arange(W), np.zeros(W)])
        cam = GenericCamera.central([0, 0, 0], d[None], width=W, height=1, grid=grid)
        u = rng.uniform(0, W - 1, 50)
        rays, valid = cam.rays(np.c_[u, np.zeros(50)])
        assert valid.all()
        np.testing.assert_allclose(rays.directions, PIN.unproject(np.c_[u, np.zeros(50)])[0], atol=1e-14)
        assert not cam.rays([10.0, 0.5])[1]
        X = rays.points_at(3.0)
        p, ok = cam.project(X)
        assert ok.all() and np.abs(p - np.c_[u, np.zeros(50)]).max() < 1e-9

    def test_single_pixel(self):
        cam = _central()
        rays, valid = cam.rays([10.5, 20.25])
        assert len(rays) == 1 and valid.shape == () and bool(valid)


class TestProject:
    @pytest.mark.parametrize("build", ["central", "noncentral", "axial", "kb-wide", "scattered",
                                       "scattered-axial"])
    def test_project_of_rays_is_identity(self, build, rng):
        q = _subpixels(rng, 300, margin=1.0)
        if build == "central":
            cam = _central()
        elif build == "noncentral":
            cam = _pushbroom_like()[0]
        elif build == "axial":
            cam = _two_sided_rig()
        elif build == "kb-wide":  # 200 degree equidistant fisheye, interpolation not exact
            kb = KannalaBrandt(W, H, 30.0, 30.0, 79.5, 59.5)
            cam = kb.to_generic(step=3)
        elif build == "scattered":
            sp = _subpixels(rng, 300)
            cam = GenericCamera.central([0, 0, 0], PIN.unproject(sp)[0], width=W, height=H, pixels=sp)
            q = _subpixels(rng, 100, margin=25.0)
        else:
            sp = _subpixels(rng, 300)
            s = 0.05 * np.sin(sp[:, 0] / 40.0)
            cam = GenericCamera.axial([0, 0, 0], [1.0, 0.2, 0.0], s, PIN.unproject(sp)[0],
                                      width=W, height=H, pixels=sp)
            q = _subpixels(rng, 100, margin=25.0)
        rays, valid = cam.rays(q)
        q, rays = q[valid], rays[valid]
        assert len(q) > 200 or build.startswith("scattered")
        X = rays.points_at(rng.uniform(0.5, 20.0, len(q)))
        p, ok, dist = cam.project(X, return_distance=True)
        assert ok.all()
        assert np.abs(p - q).max() < 1e-9
        assert dist.max() < 1e-9

    def test_wide_fisheye_covers_beyond_90_degrees(self, rng):
        kb = KannalaBrandt(W, H, 30.0, 30.0, 79.5, 59.5)
        cam = kb.to_generic(step=3)
        th = np.deg2rad(rng.uniform(95, 99, 50))
        ph = rng.uniform(-np.pi, np.pi, 50)
        X = np.c_[np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)] * 4.0
        p, ok = cam.project(X)
        assert ok.all()
        # the interpolated model is a close approximation of the fisheye there
        assert np.abs(p - kb.project(X)[0]).max() < 0.05

    def test_outside_field_of_view_invalid(self):
        cam = _central(center=(0.0, 0.0, 0.0))
        p, ok, dist = cam.project([[0.0, 0.0, 5.0], [5.0, 0.0, 0.1], [0.0, 0.0, -5.0]], return_distance=True)
        np.testing.assert_array_equal(ok, [True, False, False])
        assert np.isnan(p[1:]).all() and np.isnan(dist[1:]).all()
        np.testing.assert_allclose(p[0], [PIN.cx, PIN.cy], atol=1e-9)

    def test_axial_two_sided_rig_picks_the_camera_in_front(self):
        cam = _two_sided_rig()
        # in front of camera A (z > 0.1): a pixel in the left half; in front of B: right half
        p, ok = cam.project([[-1.0, 0.0, 3.0], [-1.0, 0.0, -3.0]])
        assert ok.all()
        # A looks along the reference direction +z: exact; B looks along -z, where the
        # interpolation falls back to normalised directions: close, not exact
        assert abs(p[0, 0] - (PIN.cx - PIN.fx / 2.9)) < 1e-9
        assert abs(p[1, 0] - (PIN.cx + PIN.fx / 2.9)) < 0.05

    def test_restart_after_a_failed_start(self, monkeypatch):
        """Where refinement from the best start fails, project retries from the next ones."""
        cam = _two_sided_rig()
        X = np.array([[-1.0, 0.0, 3.0], [-1.0, 0.5, -4.0]])
        p_true, ok_true = cam.project(X)
        assert ok_true.all()
        bad = np.array([-50.0, -50.0])  # outside the grid: refinement cannot start there
        assert not cam._refine(X[:1], bad[None].copy(), None)[2][0]
        real = cam._start_pixels
        monkeypatch.setattr(cam, "_start_pixels", lambda X, k: np.concatenate(
            [np.broadcast_to(bad, (len(X), 1, 2)), real(X, k - 1)], axis=1))
        p, ok = cam.project(X)
        assert ok.all() and np.abs(p - p_true).max() < 1e-9

    def test_max_distance(self):
        """Outside the field of view: rejected by default, the closest pixel with max_distance=inf."""
        cam = _central(center=(0.0, 0.0, 0.0))
        X = np.array([[5.0, 0.0, 0.5]])
        assert not cam.project(X)[1][0]
        p, ok, dist = cam.project(X, max_distance=np.inf, return_distance=True)
        assert ok[0] and dist[0] > 0.1
        assert abs(p[0, 0] - (cam.grid.nu - 1) * cam.grid.step) < 1e-6  # on the right border
        rays, _ = cam.rays(p)
        np.testing.assert_allclose(dist, rays.distance_to_points(X), rtol=1e-12)
        assert not cam.project(X, max_distance=0.5 * dist[0])[1][0]

    def test_single_point(self):
        cam = _central()
        p, ok, dist = cam.project([0.2, 0.1, 4.0], return_distance=True)
        assert p.shape == (2,) and ok.shape == () and bool(ok) and dist.shape == ()


class TestFromRays:
    def test_central_grid_round_trip(self, rng):
        cam = _central()
        q = cam.grid.pixels().reshape(-1, 2)
        rays, _ = cam.rays(q)
        rays_moved = Rays(rays.origins + 2.0 * rays.directions, rays.directions)  # other origins
        back = GenericCamera.from_rays(q, rays_moved, kind="central", width=W, height=H, grid=cam.grid)
        np.testing.assert_allclose(back.center, cam.center, atol=1e-12)
        np.testing.assert_allclose(back.directions, cam.directions, atol=1e-15)
        back2 = GenericCamera.from_rays(q, rays_moved, kind="central", width=W, height=H,
                                        grid=cam.grid, center=cam.center)
        np.testing.assert_array_equal(back2.center, cam.center)

    def test_axial(self, rng):
        cam = _two_sided_rig(step=8)
        q = cam.grid.pixels().reshape(-1, 2)
        rays, valid = cam.rays(q)
        rays = Rays(rays.origins[valid] + 0.5 * rays.directions[valid], rays.directions[valid])
        back = GenericCamera.from_rays(q[valid], rays, kind="axial", width=W, height=H, grid=cam.grid,
                                       axis=([0, 0, 5.0], [0, 0, -2.0]))
        probe = _subpixels(rng, 100)
        r1, v1 = cam.rays(probe)
        r2, v2 = back.rays(probe)
        np.testing.assert_array_equal(v1, v2)
        np.testing.assert_allclose(r2.origins[v2], r1.origins[v1], atol=1e-12)
        np.testing.assert_allclose(r2.directions[v2], r1.directions[v1], atol=1e-14)

    def test_noncentral_scattered_and_nan_rows(self, rng):
        cam, _ = _pushbroom_like()
        q = _subpixels(rng, 200)
        rays, _ = cam.rays(q)
        r = Rays(rays.origins, rays.directions)
        r.origins[5] = np.nan  # an invalid ray, as devices return them
        back = GenericCamera.from_rays(q, r, kind="noncentral", width=W, height=H)
        assert back.grid is None and len(back.sample_pixels) == 199
        np.testing.assert_array_equal(back.sample_pixels, np.delete(q, 5, axis=0))
        probe = _subpixels(rng, 50, margin=30)
        r1, r2 = cam.rays(probe)[0], back.rays(probe)[0]
        assert np.abs(np.cross(r2.origins - r1.origins, r1.directions)).max() < 1e-9

    def test_errors(self, rng):
        cam = _central()
        q = cam.grid.pixels().reshape(-1, 2)
        rays, _ = cam.rays(q)
        with pytest.raises(ValueError, match=r"GenericCamera.from_rays: the ray at row \d+ misses the centre by .* > max_offset=1e-06"):
            GenericCamera.from_rays(q, rays, kind="central", width=W, height=H, grid=cam.grid, center=[1.0, 0, 0])
        with pytest.raises(ValueError, match="axis=.* is required for kind 'axial'"):
            GenericCamera.from_rays(q, rays, kind="axial", width=W, height=H)
        with pytest.raises(ValueError, match="misses the axis"):
            GenericCamera.from_rays(q, rays, kind="axial", width=W, height=H, axis=([5, 5, 0], [1, 0, 0]))
        with pytest.raises(ValueError, match="parallel to the axis"):
            GenericCamera.from_rays(q, rays, kind="axial", width=W, height=H,
                                    axis=(cam.center, rays.directions[7]))
        with pytest.raises(ValueError, match="pixels row 1 is not a node of the grid"):
            GenericCamera.from_rays(q[:3] + [[0, 0], [0.5, 0], [0, 0]], rays[:3], kind="noncentral",
                                    width=W, height=H, grid=cam.grid)
        with pytest.raises(ValueError, match="holds a grid node more than once"):
            GenericCamera.from_rays(q[[0, 0]], rays[[0, 0]], kind="noncentral", width=W, height=H, grid=cam.grid)
        with pytest.raises(ValueError, match="kind must be one of 'central', 'axial', 'noncentral', got 'x-slit'"):
            GenericCamera.from_rays(q, rays, kind="x-slit", width=W, height=H)
        with pytest.raises(ValueError, match="pixels and rays must have the same length, got 3 and 2"):
            GenericCamera.from_rays(q[:3], rays[:2], kind="central", width=W, height=H)
        with pytest.raises(TypeError, match="rays must be Rays"):
            GenericCamera.from_rays(q, rays.directions, kind="central", width=W, height=H)
        par = Rays(np.c_[np.arange(4.0), np.zeros((4, 2))], np.tile([0.0, 0, 1], (4, 1)))
        with pytest.raises(ValueError, match="near\\) parallel, no closest point"):
            GenericCamera.from_rays(q[:4], par, kind="central", width=W, height=H)


class TestConstructionErrors:
    def test_errors(self):
        g = PIN.to_generic(step=10)
        d = g.directions
        kw = dict(width=W, height=H, grid=g.grid)
        with pytest.raises(ValueError, match=r"GenericCamera.central: directions must have shape \(13,17,3\)"):
            GenericCamera.central([0, 0, 0], d[:, :5], **kw)
        with pytest.raises(ValueError, match=r"GenericCamera.central: mask must have shape \(13,17\)"):
            GenericCamera.central([0, 0, 0], d, mask=np.ones((2, 2), bool), **kw)
        with pytest.raises(TypeError, match="GenericCamera.central: mask must be a bool array"):
            GenericCamera.central([0, 0, 0], d, mask=np.ones((13, 17)), **kw)
        bad = d.copy()
        bad[2, 3] = np.nan
        with pytest.raises(ValueError, match=r"directions must be finite where mask is True, got NaN or inf at sample \(2, 3\)"):
            GenericCamera.central([0, 0, 0], bad, mask=np.ones((13, 17), bool), **kw)
        with pytest.raises(ValueError, match="no sample is calibrated"):
            GenericCamera.central([0, 0, 0], d, mask=np.zeros((13, 17), bool), **kw)
        with pytest.raises(ValueError, match="give either grid or pixels"):
            GenericCamera.central([0, 0, 0], d, pixels=np.zeros((3, 2)), **kw)
        with pytest.raises(ValueError, match=r"GenericCamera.central: center must have shape \(3,\)"):
            GenericCamera.central([0, 0], d, **kw)
        with pytest.raises(ValueError, match="GenericCamera.axial: axis_direction must be non-zero"):
            GenericCamera.axial([0, 0, 0], [0, 0, 0], np.zeros((13, 17)), d, **kw)
        with pytest.raises(ValueError, match="GenericCamera.noncentral: width must be a positive integer"):
            GenericCamera.noncentral(np.zeros_like(d), d, width=0, height=H, grid=g.grid)
        with pytest.raises(ValueError, match="kind must be one of"):
            GenericCamera("pushbroom", width=W, height=H, directions=d)
        with pytest.raises(ValueError, match="scattered sample pixels must span an area"):
            GenericCamera.central([0, 0, 0], np.tile([0, 0, 1.0], (5, 1)), width=W, height=H,
                                  pixels=np.c_[np.arange(5.0), np.zeros(5)])
        with pytest.raises(ValueError, match="PixelGrid: step must be finite and positive"):
            PixelGrid(0, 0, 0, 3, 3)
        with pytest.raises(ValueError, match="PixelGrid: nu must be a positive integer"):
            PixelGrid(0, 0, 1, 0, 3)

    def test_call_errors(self):
        cam = _central()
        with pytest.raises(ValueError, match=r"GenericCamera.rays: pixels must have shape \(N,2\) or \(2,\), got \(3,3\)"):
            cam.rays(np.zeros((3, 3)))
        with pytest.raises(ValueError, match="GenericCamera.rays: pixels must be finite"):
            cam.rays([[np.nan, 1.0]])
        with pytest.raises(ValueError, match=r"GenericCamera.project: points must have shape \(N,3\) or \(3,\)"):
            cam.project(np.zeros((3, 2)))
        with pytest.raises(ValueError, match="GenericCamera.project: max_distance must be finite and non-negative"):
            cam.project(np.ones((1, 3)), max_distance=-1.0)


class TestInterpolantDerivatives:
    """The pixel derivatives that drive project's Gauss-Newton match finite differences."""

    @pytest.mark.parametrize("build", ["central", "noncentral", "axial", "distorted"])
    def test_finite_differences(self, build, rng):
        cam = {"central": _central, "noncentral": lambda: _pushbroom_like()[0], "axial": _two_sided_rig,
               "distorted": lambda: PinholeBrown(W, H, 90.0, 90.0, 80.0, 60.0,
                                                 dist=(-0.3, 0.1, 0.0, 0.0, 0.0)).to_generic(step=5)}[build]()
        # keep away from cell edges, where the bilinear interpolant has kinks
        step = cam.grid.step
        q = (np.floor(_subpixels(rng, 50, margin=5) / step) + rng.uniform(0.2, 0.8, (50, 2))) * step
        x, d, dx, dd, valid = cam._lines(q)
        assert valid.sum() > 40
        h = 1e-5
        for k in range(2):
            e = np.zeros(2)
            e[k] = h
            xp, dp, *_ = cam._lines(q + e)
            xm, dm, *_ = cam._lines(q - e)
            np.testing.assert_allclose(dd[valid, :, k], ((dp - dm) / (2 * h))[valid], atol=1e-8)
            np.testing.assert_allclose(dx[valid, :, k], ((xp - xm) / (2 * h))[valid], atol=1e-8)


def test_from_rays_max_offset_zero_accepts_rays_exactly_through_the_centre():
    """``max_offset`` is the largest allowed distance: 0 accepts rays through the centre
    exactly and refuses one that misses it by any amount."""
    rng = np.random.default_rng(5)
    q = np.c_[rng.uniform(0, 63, 20), rng.uniform(0, 47, 20)]
    d = rng.normal(size=(20, 3))
    d[:, 2] = np.abs(d[:, 2]) + 1
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    c = np.array([0.5, -0.25, 2.0])
    cam = GenericCamera.from_rays(q, Rays(np.tile(c, (20, 1)), d), kind="central", width=64, height=48,
                                  center=c, max_offset=0.0)
    assert np.array_equal(cam.center, c)
    o = np.tile(c, (20, 1))
    o[3] += 1e-3 * np.cross(d[3], [1.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="the ray at row 3 misses"):
        GenericCamera.from_rays(q, Rays(o, d), kind="central", width=64, height=48, center=c, max_offset=1e-6)
