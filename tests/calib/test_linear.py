"""Linear calibration (note sections 2-4): algebra, noise-free exactness, noise behaviour,
conventions."""

from __future__ import annotations

import numpy as np
import pytest
from _calib_sim import cloud_data, corner_data, planar_data, pose_errors, ray_errors, with_noise, single_blas_thread  # noqa: F401 (autouse fixture)

from raycam.calib import (
    calibrate_axial_3d,
    calibrate_central_3d,
    calibrate_central_planar,
    calibrate_noncentral_3d,
    calibrate_noncentral_planar,
)
from raycam.calib.linear import central_3d_design, noncentral_3d_design, noncentral_planar_design

EXACT = 1e-9


def _run(fn, data):
    return fn(list(data.points), data.valid)


def _assert_exact(res, data, scale=5.0):
    assert res.ok, res.diagnosis
    rot, tr = pose_errors(res, data)
    ang, dist = ray_errors(res, data)
    assert rot < EXACT and tr < EXACT * scale, (rot, tr)
    assert ang < EXACT and dist < EXACT * scale, (ang, dist)
    assert np.nanmax(res.residuals) < EXACT * scale
    np.testing.assert_allclose(res.ref_from_object.R[0], np.eye(3), atol=1e-15)
    np.testing.assert_allclose(res.ref_from_object.t[0], 0, atol=1e-15)


# ---------------------------------------------------------------------------------- algebra

def test_true_coefficients_annihilate_the_design_matrices(rng):
    d = cloud_data(rng, "noncentral", 40)
    T1, T2 = d.ref_from_object.matrix4()[1], d.ref_from_object.matrix4()[2]
    a = [np.concatenate([T1[m, :3], -T2[m, :3], [T1[m, 3] - T2[m, 3]]]) for m in range(3)]
    F = {(m, n): np.outer(T1[m], T2[n]) - np.outer(T1[n], T2[m]) for m, n in ((0, 1), (0, 2), (1, 2))}
    x = np.concatenate(a + [F[0, 1].ravel(), F[0, 2].ravel(), F[1, 2].ravel()])
    M = noncentral_3d_design(*d.points)
    assert np.abs(M @ x).max() < 1e-12 * np.abs(M).max() * np.abs(x).max()
    assert np.abs(M @ rng.normal(size=69)).max() > 1e-3  # and the test can fail

    dc = cloud_data(rng, "central", 30, 2)
    T, O = dc.ref_from_object.matrix()[1], dc.center
    dvec = [np.concatenate([T[m, :3], [T[m, 3] - O[m]]]) for m in range(3)]
    c = {(m, n): O[m] * T[n] - O[n] * T[m] for m, n in ((0, 1), (0, 2), (1, 2))}
    x = np.concatenate(dvec + [c[0, 1], c[0, 2], c[1, 2]])
    M = central_3d_design(*dc.points)
    assert np.abs(M @ x).max() < 1e-12 * np.abs(M).max() * np.abs(x).max()

    dp = planar_data(rng, "noncentral", 30)
    T1, T2 = dp.ref_from_object.matrix4()[1], dp.ref_from_object.matrix4()[2]
    idx = np.ix_([0, 1, 3], [0, 1, 3])
    a3 = np.array([T1[2, 0], T1[2, 1], -T2[2, 0], -T2[2, 1], T1[2, 3] - T2[2, 3]])
    b = [(np.outer(T1[m], T2[2]) - np.outer(T1[2], T2[m]))[idx].ravel() for m in (0, 1)]
    x = np.concatenate([a3] + b)
    M = noncentral_planar_design(*dp.points)
    assert np.abs(M @ x).max() < 1e-12 * np.abs(M).max() * np.abs(x).max()


# ------------------------------------------------------------------------ noise-free exactness

@pytest.mark.parametrize("kind", ["noncentral", "rig3"])
@pytest.mark.parametrize("obj", ["cloud", "corner"])
def test_noncentral_3d_exact(rng, kind, obj):
    data = cloud_data(rng, kind) if obj == "cloud" else corner_data(rng, kind)
    res = _run(calibrate_noncentral_3d, data)
    _assert_exact(res, data)
    assert res.nullity == 1 and res.gap_ratio < 1e-10
    assert res.method == "noncentral_3d" and res.center is None


def test_noncentral_3d_exact_at_the_minimum_of_23_pixels(rng):
    data = cloud_data(rng, "noncentral", 23)
    _assert_exact(_run(calibrate_noncentral_3d, data), data)


def test_central_3d_exact(rng):
    data = cloud_data(rng, "central", 200, 2)
    res = _run(calibrate_central_3d, data)
    _assert_exact(res, data)
    np.testing.assert_allclose(res.center, data.center, atol=EXACT)
    np.testing.assert_allclose(res.rays.origins[res.valid], np.broadcast_to(data.center, (200, 3)), atol=EXACT)
    # rays are half-rays: every observed point is in front of the centre
    lam = np.einsum("jna,na->jn", np.einsum("jab,jnb->jna", res.ref_from_object.R, data.points)
                    + res.ref_from_object.t[:, None] - res.center, res.rays.directions)
    assert (lam > 0).all()


def test_central_3d_exact_at_8_pixels(rng):
    data = cloud_data(rng, "central", 8, 2)
    _assert_exact(_run(calibrate_central_3d, data), data)


@pytest.mark.parametrize("kind", ["noncentral", "rig3"])
def test_noncentral_planar_exact_and_mirror_resolved(rng, kind):
    for _ in range(5):  # the mirror choice must be right every time
        data = planar_data(rng, kind, 200)
        res = _run(calibrate_noncentral_planar, data)
        _assert_exact(res, data)
        assert "AMBIGUOUS_SIDE" not in res.warnings
        mrot, _ = res.mirror_ref_from_object.distance_to(data.ref_from_object)
        assert np.max(mrot) > 1e-3  # the rejected solution is genuinely different


def test_noncentral_planar_exact_at_11_pixels(rng):
    data = planar_data(rng, "noncentral", 11)
    _assert_exact(_run(calibrate_noncentral_planar, data), data)


@pytest.mark.parametrize("n_images", [3, 6])
def test_central_planar_exact(rng, n_images):
    data = planar_data(rng, "central", 150, n_images)
    res = _run(calibrate_central_planar, data)
    _assert_exact(res, data)
    np.testing.assert_allclose(res.center, data.center, atol=EXACT)
    assert res.center[2] < 0  # side convention: the camera looks at the -z side of grid 0


def test_central_planar_pixels_need_only_grid_0_and_j(rng):
    data = planar_data(rng, "central", 200, 3)
    valid = data.valid.copy()
    valid[1, :100] = False  # grid 1 sees the second half, grid 2 the first half only
    valid[2, 100:] = False
    data.valid = valid
    data.points = np.where(valid[..., None], data.points, np.nan)
    res = _run(calibrate_central_planar, data)
    _assert_exact(res, data)


def test_axial_3d_exact_on_every_class(rng):
    for kind in ["axial", "rig2", "central", "noncentral", "rig3"]:
        data = cloud_data(rng, kind)
        res = _run(calibrate_axial_3d, data)
        _assert_exact(res, data)


# --------------------------------------------------------------------------------- noise

CASES = [
    (calibrate_noncentral_3d, lambda r: cloud_data(r, "noncentral", 200), 1e-5),
    (calibrate_central_3d, lambda r: cloud_data(r, "central", 200, 2), 1e-5),
    (calibrate_noncentral_planar, lambda r: planar_data(r, "noncentral", 300), 1e-6),
    (calibrate_central_planar, lambda r: planar_data(r, "central", 200, 4), 1e-5),
    (calibrate_axial_3d, lambda r: cloud_data(r, "axial", 200), 1e-5),
]


@pytest.mark.parametrize("fn,make,sigma", CASES, ids=[c[0].__name__ for c in CASES])
def test_error_is_linear_in_the_noise(rng, fn, make, sigma):
    data = make(rng)
    noise = rng.normal(size=data.points.shape)
    if fn in (calibrate_noncentral_planar, calibrate_central_planar):
        noise[..., 2] = 0.0
    errs = []
    for k in (1.0, 2.0):
        res = _run(fn, with_noise(data, noise, k * sigma))
        assert res.ok, res.diagnosis
        rot, tr = pose_errors(res, data)
        errs.append(np.array([rot, tr, *ray_errors(res, data)]))
    ratio = errs[1] / errs[0]
    assert np.all(errs[0] > 1e-12)  # the noise does show
    assert np.all((ratio > 1.7) & (ratio < 2.3)), ratio


def test_noncentral_3d_noise_statistics(rng):
    """Median errors at sigma = 1e-3 (0.02 % of the scene) are of the order of the note's (§9)."""
    rot, tr = [], []
    for _ in range(8):
        data = cloud_data(rng, "rig3", 200, sigma=1e-3)
        res = _run(calibrate_noncentral_3d, data)
        assert res.ok
        r, t = pose_errors(res, data)
        rot.append(r), tr.append(t)
        assert res.gap_ratio < 0.2
    assert np.degrees(np.median(rot)) < 0.1
    assert np.median(tr) < 0.02
