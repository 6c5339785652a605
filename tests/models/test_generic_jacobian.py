"""GenericCamera.project(return_jacobian=True): d pixel / d point of the native (C++) path
against central finite differences and the NumPy reference built from ``_residual``, for
central, axial and non-central grids; the NumPy paths (retry, scattered samples); NaN rows."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.models import GenericCamera, PinholeBrown
from raycam.models import generic as generic_module

W, H = 160, 120
PIN = PinholeBrown(W, H, 100.0, 104.0, 80.3, 59.6, dist=(-0.2, 0.05, 0.001, -0.002, 0.0))
STEP = 4


def _central():
    g = PIN.to_generic(step=STEP)
    return GenericCamera.central(np.array([0.1, -0.2, 0.05]), g.directions, width=W, height=H, grid=g.grid)


def _axial():
    g = PIN.to_generic(step=STEP)
    px = g.grid.pixels()
    s = 0.05 * np.sin(px[..., 0] / 40.0)
    return GenericCamera.axial([0, 0, 0], [1.0, 0.2, 0.0], s, g.directions, width=W, height=H, grid=g.grid)


def _noncentral():
    g = PIN.to_generic(step=STEP)
    px = g.grid.pixels()
    pts = np.stack([0.01 * px[..., 0], 0.002 * px[..., 1] ** 1.2, 0.001 * px[..., 0] * px[..., 1] / W], axis=-1)
    return GenericCamera.noncentral(pts, g.directions, width=W, height=H, grid=g.grid)


BUILD = {"central": _central, "axial": _axial, "noncentral": _noncentral}


def _cell_interior_pixels(rng, n):
    """Pixels well inside grid cells (0.25-0.75 of a step from the nodes), so that finite
    differences stay in one bilinear cell (the interpolant is not differentiable across edges)."""
    i, j = rng.integers(1, (W - 1) // STEP - 1, n), rng.integers(1, (H - 1) // STEP - 1, n)
    return np.c_[i, j] * float(STEP) + rng.uniform(0.25, 0.75, (n, 2)) * STEP


def _points_on_rays(cam, rng, n):
    q = _cell_interior_pixels(rng, n)
    rays, ok = cam.rays(q)
    assert ok.all()
    return q, rays.points_at(rng.uniform(0.5, 5.0, n))


def _numpy_reference(cam, X, p):
    """-(J^T J)^-1 J^T (I - d d^T) from the NumPy residual's pixel Jacobian J."""
    _, J, _, ok = cam._residual(X, p)
    assert ok.all()
    d = cam.rays(p)[0].directions
    P = np.eye(3) - d[:, :, None] * d[:, None, :]
    return np.stack([-np.linalg.solve(J[k].T @ J[k], J[k].T @ P[k]) for k in range(len(X))])


def _finite_differences(cam, X, h=1e-5):
    out = np.empty((len(X), 2, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = h
        pp, okp = cam.project(X + e)
        pm, okm = cam.project(X - e)
        assert okp.all() and okm.all()
        out[:, :, k] = (pp - pm) / (2 * h)
    return out


def _rel(a, b):
    return np.abs(a - b).max() / np.abs(b).max()


@pytest.mark.parametrize("kind", ["central", "axial", "noncentral"])
def test_native_jacobian_matches_finite_differences_and_numpy(kind, rng):
    cam = BUILD[kind]()
    q, X = _points_on_rays(cam, rng, 200)
    p, ok, J, dist = cam.project(X, return_jacobian=True, return_distance=True)
    assert ok.all() and J.shape == (200, 2, 3) and np.isfinite(J).all()
    np.testing.assert_allclose(p, q, atol=1e-9)
    p0, ok0, dist0 = cam.project(X, return_distance=True)  # the same projection with or without the Jacobian
    np.testing.assert_array_equal(p, p0)
    np.testing.assert_array_equal(dist, dist0)
    assert _rel(J, _numpy_reference(cam, X, p)) < 1e-6
    assert _rel(J, cam._pixel_jacobian(X, p)) < 1e-6
    assert _rel(J, _finite_differences(cam, X)) < 1e-6
    # a move along the ray does not move the pixel: central J d = 0
    if kind == "central":
        d = cam.rays(p)[0].directions
        assert np.abs(np.einsum("nij,nj->ni", J, d)).max() < 1e-9 * np.abs(J).max()


def test_pinhole_jacobian_in_closed_form(rng):
    """An undistorted pinhole sampled on a grid is interpolated exactly: J is the pinhole's."""
    pin = PinholeBrown(W, H, 100.0, 104.0, 80.3, 59.6)
    cam = pin.to_generic(step=STEP)
    _, X = _points_on_rays(cam, rng, 50)
    J = cam.project(X, return_jacobian=True)[2]
    x, y, z = X.T
    want = np.zeros((50, 2, 3))
    want[:, 0, 0], want[:, 0, 2] = pin.fx / z, -pin.fx * x / z**2
    want[:, 1, 1], want[:, 1, 2] = pin.fy / z, -pin.fy * y / z**2
    assert _rel(J, want) < 1e-9


def test_numpy_retry_path_gets_the_numpy_jacobian(rng, monkeypatch):
    """Points the native path leaves invalid are projected by the NumPy path; their Jacobian
    then comes from it, equal to the native one."""
    cam = _noncentral()
    _, X = _points_on_rays(cam, rng, 30)
    native = cam.project(X, return_jacobian=True)[2]
    real = generic_module._core.generic_grid_project

    def fail_half(*args):
        real(*args)
        valid, jac = args[-2], args[-1]
        valid[::2] = False  # as if the native refinement had failed there
        if len(jac):
            jac[::2] = np.nan

    monkeypatch.setattr(generic_module._core, "generic_grid_project", fail_half)
    p, ok, J = cam.project(X, return_jacobian=True)
    assert ok.all() and np.isfinite(J).all()
    assert _rel(J, native) < 1e-6


def test_scattered_samples_numpy_jacobian(rng):
    """Scattered samples (thin-plate RBF, derivatives by central differences of 1e-3 px)."""
    sp = np.c_[rng.uniform(0, W - 1, 300), rng.uniform(0, H - 1, 300)]
    cam = GenericCamera.central([0, 0, 0], PIN.unproject(sp)[0], width=W, height=H, pixels=sp)
    q = np.c_[rng.uniform(40, W - 41, 20), rng.uniform(30, H - 31, 20)]
    rays, ok = cam.rays(q)
    X = rays.points_at(rng.uniform(1.0, 3.0, len(q)))
    p, ok, J = cam.project(X, return_jacobian=True)
    assert ok.all()
    assert _rel(J, _finite_differences(cam, X, h=1e-4)) < 1e-4


def test_invalid_points_have_nan_rows_and_single_point_shapes():
    cam = _central()
    X = np.array([[0.1, -0.2, 5.0], [5.0, 0.0, 0.1], [0.0, 0.0, -5.0]])
    p, ok, J, dist = cam.project(X, return_jacobian=True, return_distance=True)
    np.testing.assert_array_equal(ok, [True, False, False])
    assert np.isfinite(J[0]).all() and np.isnan(J[1:]).all()
    p1, ok1, J1, d1 = cam.project(X[0], return_jacobian=True, return_distance=True)
    assert p1.shape == (2,) and ok1.shape == () and J1.shape == (2, 3)
    np.testing.assert_array_equal(J1, J[0])
    assert len(cam.project(X)) == 2  # without it: pixels, valid (the Camera protocol)


def test_return_jacobian_must_be_bool():
    with pytest.raises(TypeError, match="GenericCamera.project: return_jacobian must be a bool, got str"):
        _central().project([0.0, 0.0, 1.0], return_jacobian="yes")
