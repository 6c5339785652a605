"""GenericCamera's native (C++) ray lookup and projection on a grid against its NumPy
reference: same rays, same pixels, exact on calibrated rays, far and behind points."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import so3_exp
from raycam.models import GenericCamera, KannalaBrandt, PinholeBrown

W, H = 160, 120
PIN = PinholeBrown(W, H, 100.0, 104.0, 80.3, 59.6, dist=(-0.2, 0.05, 0.001, -0.002, 0.0))


def _central(step=1):
    g = PIN.to_generic(step=step)
    return GenericCamera.central(np.array([0.1, -0.2, 0.05]), g.directions, width=W, height=H, grid=g.grid)


def _noncentral(step=1):
    g = PIN.to_generic(step=step)
    px = g.grid.pixels()
    pts = np.stack([0.01 * px[..., 0], 0.002 * px[..., 1] ** 1.2, 0.001 * px[..., 0] * px[..., 1] / W], axis=-1)
    return GenericCamera.noncentral(pts, g.directions, width=W, height=H, grid=g.grid)


def _axial(step=2):
    g = PIN.to_generic(step=step)
    px = g.grid.pixels()
    s = 0.05 * np.sin(px[..., 0] / 40.0)
    return GenericCamera.axial([0, 0, 0], [1.0, 0.2, 0.0], s, g.directions, width=W, height=H, grid=g.grid)


def _holed(step=2):
    cam = _central(step)
    mask = cam.mask.copy()
    mask[20:30, 30:45] = False
    return GenericCamera.central(cam.center, np.where(mask[..., None], cam.directions, np.nan), width=W,
                                 height=H, grid=cam.grid, mask=mask)


BUILDS = {"central": _central, "central-step4": lambda: _central(4), "noncentral": _noncentral,
          "noncentral-step4": lambda: _noncentral(4), "axial": _axial, "holed": _holed}


def _pixels(rng, n):
    q = np.c_[rng.uniform(-0.5, W - 0.5, n), rng.uniform(-0.5, H - 0.5, n)]
    q[:10] = np.round(q[:10])  # nodes
    q[10:20, 0] = np.round(q[10:20, 0])  # edges
    return q


@pytest.mark.parametrize("build", list(BUILDS))
def test_rays_match_numpy_reference(build, rng):
    cam = BUILDS[build]()
    q = _pixels(rng, 2000)
    rays, valid = cam.rays(q)
    x, d, valid_ref = cam._rays_numpy(q)
    np.testing.assert_array_equal(valid, valid_ref)
    assert (~valid).any() or build != "holed"
    np.testing.assert_allclose(rays.directions[valid], d[valid], rtol=0, atol=1e-15)
    np.testing.assert_allclose(rays.origins[valid], x[valid], rtol=0, atol=1e-15)
    assert np.isnan(rays.directions[~valid]).all() and np.isnan(rays.origins[~valid]).all()


@pytest.mark.parametrize("build", list(BUILDS))
def test_project_matches_numpy_reference_and_is_exact_on_rays(build, rng):
    cam = BUILDS[build]()
    q = _pixels(rng, 1500)
    rays, valid = cam.rays(q)
    q, rays = q[valid], rays[valid]
    X = rays.points_at(rng.uniform(0.3, 50.0, len(q)))
    p, ok, dist = cam.project(X, return_distance=True)
    p_ref, ok_ref, dist_ref = cam._project_numpy(X, None)
    assert ok.all() and ok_ref.all()
    assert np.abs(p - q).max() < 1e-9
    assert np.abs(p - p_ref).max() < 1e-9
    assert dist.max() < 1e-9 * 50


@pytest.mark.parametrize("build", ["central", "noncentral", "axial"])
def test_random_points_agree_with_numpy_reference(build, rng):
    """Points anywhere (in and out of the field of view, behind): same validity, same pixels."""
    cam = BUILDS[build]()
    X = rng.normal(size=(800, 3)) * [2.0, 2.0, 3.0] + [0.0, 0.0, 2.0]
    p, ok, dist = cam.project(X, return_distance=True)
    p_ref, ok_ref, dist_ref = cam._project_numpy(X, None)
    np.testing.assert_array_equal(ok, ok_ref)
    assert 0.2 < ok.mean() < 0.9
    assert np.abs(p[ok] - p_ref[ok]).max() < 1e-9
    np.testing.assert_allclose(dist[ok], dist_ref[ok], rtol=0, atol=1e-12)
    assert np.isnan(p[~ok]).all() and np.isnan(dist[~ok]).all()


@pytest.mark.parametrize("build", ["central", "noncentral", "axial"])
@pytest.mark.parametrize("far", [1e20, 1e150, 1e200, 1e300])
def test_far_points_project_by_direction_never_a_wrong_pixel(build, far, rng):
    cam = BUILDS[build]()
    q = np.c_[rng.uniform(5, W - 5, 200), rng.uniform(5, H - 5, 200)]
    rays, valid = cam.rays(q)
    X = rays.points_at(np.full(len(q), far))
    p, ok = cam.project(X)
    assert ok.all()
    assert np.abs(p - q).max() < 1e-6
    # behind the camera (central and axial: not valid; non-central lines see both ways)
    p, ok = cam.project(rays.origins - far * rays.directions)
    if build != "noncentral":
        assert not ok.any() and np.isnan(p).all()


def test_holes_and_outside_are_invalid():
    cam = _holed()
    q = np.array([[20.0, 10.0], [140.0, 100.0], [cam.grid.step * 37, cam.grid.step * 25]])
    g = PIN.to_generic(step=2)
    full = GenericCamera.central(cam.center, g.directions, width=W, height=H, grid=g.grid)
    X = full.rays(q)[0].points_at(np.full(3, 4.0))
    p, ok = cam.project(X)
    np.testing.assert_array_equal(ok, [True, True, False])  # the third ray is in the hole
    assert not cam.project([[0.0, 0.0, -4.0]])[1][0]


def test_wide_fisheye_and_rotated_reference(rng):
    kb = KannalaBrandt(W, H, 30.0, 30.0, 79.5, 59.5)
    cam = kb.to_generic(step=3)
    R = so3_exp([0.3, -0.2, 0.1])
    rot = GenericCamera.central(np.zeros(3), cam.directions @ R.T, width=W, height=H, grid=cam.grid)
    for c in (cam, rot):
        q = np.c_[rng.uniform(1, W - 2, 500), rng.uniform(1, H - 2, 500)]
        rays, valid = c.rays(q)
        X = rays.points_at(rng.uniform(0.5, 10, len(q)))[valid]
        p, ok = c.project(X)
        assert ok.all() and np.abs(p - q[valid]).max() < 1e-9


def test_start_table_covers_the_calibrated_directions():
    cam = _central(4)
    table, n, c = cam._start_table()
    assert table.shape == (6 * n * n,) and (table >= -1).all() and table.max() < cam.mask.size
    np.testing.assert_array_equal(c, cam.center)
    assert (table[4 * n * n : 5 * n * n] >= 0).mean() > 0.3  # the +z face holds the field of view
