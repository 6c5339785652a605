"""SplineNoncentral / SplineAxial in base mode (``from_central``): the line field over a central
spline's stereographic plane, on top of its rays. Zero controls are the central camera exactly;
the C++ ray lookup and projection agree with the NumPy references; the Jacobians with central
differences; the camera file round trip keeps the base."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.geometry import so3_exp
from raycam.models import KannalaBrandt, SplineAxial, SplineCentral, SplineNoncentral

AXIS = (np.zeros(3), np.array([0.0, 0.0, 1.0]))


@pytest.fixture(scope="module")
def central():
    """A Kannala-Brandt fit with its controls perturbed (far from any parametric model) and a
    frame rotation (as a corner calibration sets)."""
    kb = KannalaBrandt(320, 240, 125.0, 127.0, 159.0, 121.0, k=(0.05, -0.01, 0.002, -0.0005))
    base = SplineCentral.from_camera(kb, 8)
    wobble = np.random.default_rng(7).normal(0.0, 0.5, base.params.shape)
    return base.with_params(base.params + wobble).rotated(so3_exp([0.02, -0.03, 0.01]))


@pytest.fixture(params=["noncentral", "axial"])
def start(request, central):
    if request.param == "noncentral":
        return SplineNoncentral.from_central(central)
    return SplineAxial.from_central(central, *AXIS)


def _pixels(rng, n, margin=20.0):
    return np.c_[rng.uniform(-margin, 319 + margin, n), rng.uniform(-margin, 239 + margin, n)]


def _wobbled(model, rng, scale=1e-3):
    return model.with_params(model.params + rng.normal(0.0, scale, model.params.shape))


def test_start_is_the_central_camera(central, start, rng):
    """Noise-free: the start's rays are the central camera's, to 1e-9 rad, every line through
    the origin; the same pixels valid; projection gives the central pixels."""
    q = _pixels(rng, 2000)
    d, ok = central.unproject(q)
    rays, valid = start.rays(q)
    assert 0.5 < ok.mean() < 1.0  # outside the domain included
    np.testing.assert_array_equal(valid, ok)
    ang = np.linalg.norm(np.cross(rays.directions[ok], d[ok]), axis=1)  # sin of the angle (arccos: 1e-8 rounding)
    assert ang.max() < 1e-9  # measured 2e-16
    np.testing.assert_allclose(rays.origins[ok], 0.0, atol=1e-15)
    X = d[ok] * rng.uniform(0.5, 5.0, (ok.sum(), 1))
    pix, pv = start.project(X)[:2]
    cp, cv = central.project(X)[:2]
    np.testing.assert_array_equal(pv, cv)
    np.testing.assert_allclose(pix[pv], cp[pv], rtol=0, atol=1e-8)
    np.testing.assert_allclose(pix[pv], q[ok][pv], rtol=0, atol=1e-8)


def test_native_equals_numpy(start, rng):
    """Controls off zero: C++ rays, pixels, valid flags and Jacobians equal the NumPy references."""
    m = _wobbled(start, rng)
    q = _pixels(rng, 1500)
    r, ok = m.rays(q)
    rn, okn = m._rays_numpy(q)
    np.testing.assert_array_equal(ok, okn)
    np.testing.assert_allclose(r.directions[ok], rn.directions[ok], atol=1e-12)
    np.testing.assert_allclose(r.origins[ok], rn.origins[ok], atol=1e-12)
    X = r.points_at(rng.uniform(0.5, 5.0, len(q)))[ok]
    pix, v, dX, dk = m.project(X, return_jacobian=True)
    pn, vn, dXn, dkn = m._project_numpy(X, return_jacobian=True)
    np.testing.assert_array_equal(v, vn)
    assert v.mean() > 0.95
    np.testing.assert_allclose(pix[v], q[ok][v], atol=1e-8)  # exact on a calibrated line
    np.testing.assert_allclose(pix[v], pn[v], atol=1e-9)
    np.testing.assert_allclose(dX[v], dXn[v], atol=1e-9)
    np.testing.assert_allclose(dk[v], dkn[v], atol=1e-9)


def test_jacobians_central_differences(start, rng):
    m = _wobbled(start, rng)
    q = np.array([[40.0, 30.0], [160.0, 120.0], [290.0, 200.0]])
    r, ok = m.rays(q)
    assert ok.all()
    X = r.points_at(np.array([0.7, 2.0, 4.0]))
    pix, v, dX, dk = m.project(X, return_jacobian=True)
    assert v.all()
    for c in range(3):
        e = np.zeros(3)
        e[c] = 1e-6
        fd = (m.project(X + e)[0] - m.project(X - e)[0]) / 2e-6
        np.testing.assert_allclose(dX[:, :, c], fd, rtol=1e-5, atol=1e-4)
    P = m.params
    for c in rng.choice(np.flatnonzero(np.abs(dk).sum(axis=(0, 1)) > 0), 12, replace=False):
        e = np.zeros_like(P)
        e[c] = 1e-7
        fd = (m.with_params(P + e).project(X)[0] - m.with_params(P - e).project(X)[0]) / 2e-7
        np.testing.assert_allclose(dk[:, :, c], fd, rtol=1e-5, atol=1e-4)


def test_corner_blocks_match_the_dense_jacobian(start, rng):
    """The C++ corner pass of a base-mode model: cost, errors and blocks from project's
    dense Jacobian (the NumPy route's)."""
    m = _wobbled(start, rng)
    q = _pixels(rng, 60, margin=-30.0)
    r, ok = m.rays(q)
    X = r.points_at(rng.uniform(0.5, 3.0, len(q)))[ok]
    R = np.stack([np.eye(3), so3_exp([0.1, 0.0, -0.05])])
    t = np.array([[0.0, 0.0, 0.0], [0.01, 0.02, 0.0]])
    view = (np.arange(len(X)) % 2).astype(np.int64)
    view.sort()
    pts = np.einsum("nba,nb->na", R[view], X - t[view])  # target points seen at X
    obs = q[ok] + rng.normal(0.0, 0.3, (len(X), 2))
    cost, err, U, gk, W, Vb, gp = m.native_corner_blocks(pts, obs, view, R, t, 0, 1.0, True, True)
    pix, v, dXp, dk = m.project(X, return_jacobian=True)
    assert v.all()
    res = pix - obs
    np.testing.assert_allclose(err, np.linalg.norm(res, axis=1), atol=1e-9)
    np.testing.assert_allclose(cost, np.sum(res ** 2), rtol=1e-9)
    J = dk.reshape(-1, dk.shape[2])
    np.testing.assert_allclose(U, J.T @ J, atol=1e-8 * np.abs(U).max())
    np.testing.assert_allclose(gk, J.T @ res.ravel(), atol=1e-8 * np.abs(gk).max())


def test_save_load_keeps_the_base(start, tmp_path, rng):
    from raycam import load_camera

    m = _wobbled(start, rng).with_support(_pixels(rng, 400, margin=0.0))
    m.save(tmp_path / "nc.json")
    back = load_camera(tmp_path / "nc.json")
    assert type(back) is type(m) and back.base is not None
    np.testing.assert_array_equal(back.base.control, m.base.control)
    np.testing.assert_array_equal(back.base.frame_rotation, m.base.frame_rotation)
    q = _pixels(rng, 300, margin=0.0)
    r0, ok0 = m.rays(q)
    r1, ok1 = back.rays(q)
    np.testing.assert_array_equal(ok0, ok1)
    np.testing.assert_array_equal(r0.directions[ok0], r1.directions[ok0])
    assert "in the base's q" in repr(back)


def test_control_directions(central):
    """Base mode: a control's direction is the base's at its grid position plus its h."""
    m = SplineNoncentral.from_central(central)
    g = central.grid
    d = m.control_directions()
    assert d.shape == (g.n_controls, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-12)
    q = np.array([[g.x0 + 2 * g.hx, g.y0 + 3 * g.hy]])  # control (a, b) = (3, 4)
    from raycam.models.spline import stereographic_inverse

    np.testing.assert_allclose(d[4 * g.nx + 3], stereographic_inverse(q)[0][0] @ central.frame_rotation, atol=1e-15)


def test_exceptions(central):
    with pytest.raises(TypeError, match="SplineNoncentral.from_central: central must be a SplineCentral"):
        SplineNoncentral.from_central(object())
    with pytest.raises(ValueError, match="SplineAxial.from_central: the axis must pass through the frame origin"):
        SplineAxial.from_central(central, np.array([0.1, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]))
    m = SplineNoncentral.from_central(central)
    with pytest.raises(TypeError, match="SplineNoncentral: base must be a SplineCentral or None"):
        SplineNoncentral(m.width, m.height, m.grid, m.control, base="central")
    other = SplineCentral.from_camera(KannalaBrandt(320, 240, 125.0, 127.0, 159.0, 121.0), 6)
    with pytest.raises(ValueError, match="SplineNoncentral: base must have the model's grid and image size"):
        SplineNoncentral(m.width, m.height, m.grid, m.control, base=other)
