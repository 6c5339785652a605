"""The corner calibration's first-order ray uncertainty: the direction Jacobian against finite
differences, the spline against its own independent ray_uncertainty, and the predicted spread
against a seeded Monte Carlo of the bundle adjustment."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.calib.corner_bundle import CornerTable, adjust
from raycam.calib.ray_uncertainty import intrinsics_covariance, ray_jacobian, ray_sigma, ray_uncertainty_grid
from raycam.geometry import hat
from raycam.models import KannalaBrandt, PinholeBrown, SplineCentral
from raycam.sim.corner_views import simulate_corner_views

TRUTH = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
U, V = np.meshgrid(np.linspace(20, 620, 7), np.linspace(20, 460, 5))
PIX = np.c_[U.ravel(), V.ravel()]


def _unit(d):
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("camera", [TRUTH, KannalaBrandt(640, 480, 250.0, 251.0, 320.0, 240.0, k=(0.01, -0.005, 0.0, 0.0)),
                                    SplineCentral.from_camera(TRUTH, 4)], ids=["pinhole", "kb", "spline"])
def test_direction_jacobian_matches_finite_differences(camera):
    d, J, ok = ray_jacobian(camera, PIX)
    assert ok.all() and J.shape == (len(PIX), 3, len(camera.params))
    np.testing.assert_allclose(d, _unit(camera.unproject(PIX)[0]), atol=1e-12)
    p0 = np.asarray(camera.params, float)
    for k in np.linspace(0, len(p0) - 1, 4).astype(int):
        h = 1e-5 * max(abs(p0[k]), 1.0)
        e = np.zeros_like(p0)
        e[k] = h
        fd = (_unit(camera.with_params(p0 + e).unproject(PIX)[0]) - _unit(camera.with_params(p0 - e).unproject(PIX)[0])) / (2 * h)
        np.testing.assert_allclose(J[:, :, k], fd, atol=2e-5 * max(1.0, np.abs(fd).max()))


def test_spline_agrees_with_its_own_ray_uncertainty(rng):
    sp = SplineCentral.from_camera(TRUTH, 4)
    A = rng.normal(size=(len(sp.params), len(sp.params)))
    cov = 1e-4 * A @ A.T / len(A)
    mine, ok = ray_sigma(sp, PIX, cov)
    theirs, ok2 = sp.ray_uncertainty(PIX, cov)
    np.testing.assert_array_equal(ok, ok2)
    np.testing.assert_allclose(mine, theirs, rtol=1e-6)


def test_prediction_matches_monte_carlo():
    """40 seeded noisy calibrations (0.3 px): the RMS angle of each ray from the truth, in the
    camera frame and with the best common rotation removed, against the first-order sigma."""
    rng = np.random.default_rng(1)
    cs, poses = simulate_corner_views(TRUTH, 8, rng, noise_px=0.0)
    P = [np.asarray(v.pixels) for v in cs.views]
    X = [np.asarray(v.points) for v in cs.views]
    d_true = _unit(TRUTH.unproject(PIX)[0])
    Bm = -hat(d_true)
    absolute, relative, pred = [], [], None
    for it in range(40):
        noisy = [p + rng.normal(0, 0.3, p.shape) for p in P]
        res = adjust(TRUTH, CornerTable.from_views(noisy, X), poses.R, poses.t)
        delta = _unit(res.model.unproject(PIX)[0]) - d_true
        absolute.append(np.linalg.norm(delta, axis=1))
        w = np.linalg.lstsq(Bm.reshape(-1, 3), delta.ravel(), rcond=None)[0]
        relative.append(np.linalg.norm(delta - Bm @ w, axis=1))
        if it == 0:
            c = intrinsics_covariance(res.model, noisy, X, res.R, res.t)
            assert abs(c.sigma_px - 0.3) < 0.03 and abs(c.dof - (2 * c.n_corners - 9 - 6 * 8)) < 1e-6
            pred = (ray_sigma(res.model, PIX, c.covariance)[0],
                    ray_sigma(res.model, PIX, c.covariance, align=np.ones(len(PIX), bool))[0])
    for mc, p in zip((absolute, relative), pred):
        ratio = p / np.sqrt(np.mean(np.array(mc) ** 2, axis=0))
        assert 0.85 < np.median(ratio) < 1.3, ratio
    assert np.median(pred[1]) < 0.5 * np.median(pred[0])  # most of it is a rotation of the whole frame


def test_grid_and_degenerate_inputs(rng):
    cs, poses = simulate_corner_views(TRUTH, 3, rng, noise_px=0.2)
    P = [np.asarray(v.pixels) for v in cs.views]
    X = [np.asarray(v.points) for v in cs.views]
    c = intrinsics_covariance(TRUTH, P, X, poses.R, poses.t)
    g = ray_uncertainty_grid(TRUTH, c.covariance, observed=np.concatenate(P), columns=8)
    assert len(g["u"]) == 8 and len(g["v"]) == 6 and np.shape(g["sigma_deg"]) == (6, 8)
    assert g["u"][0] == 0 and g["u"][-1] == 639 and g["v"][-1] == 479
    assert np.all(np.array(g["sigma_deg"]) <= np.array(g["sigma_camera_frame_deg"]) + 1e-12)
    with pytest.raises(ValueError, match="intrinsics_covariance: 4 corners in 1 views .* no residual degree of freedom"):
        intrinsics_covariance(TRUTH, [P[0][:4]], [X[0][:4]], poses.R[:1], poses.t[:1])
    with pytest.raises(ValueError, match="ray_sigma: align selects 2 valid pixels, need 3"):
        ray_sigma(TRUTH, PIX, c.covariance, align=np.arange(len(PIX)) < 2)
    # a view whose pose is NaN (not posed) is left out
    R, t = poses.R.copy(), poses.t.copy()
    R[1] = np.nan
    assert intrinsics_covariance(TRUTH, P, X, R, t).n_views == 2


def test_a_noncentral_camera_is_refused_by_name():
    """A non-central camera has a line per pixel, not a direction: the ray-direction uncertainty
    refuses it by name (before, an AttributeError traceback on BabelCalib plane, where auto
    chooses spline-noncentral); the grid takes its lines' route, which needs a reference depth
    (tests/calib/test_ray_uncertainty_lines.py)."""
    from raycam.models import SplineNoncentral

    kb = KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0, (0.0, 0.0, 0.0, 0.0))
    cam = SplineNoncentral.from_central(SplineCentral.from_camera(kb, 6))
    with pytest.raises(ValueError, match="ray_jacobian: camera must be central.*SplineNoncentral"):
        ray_jacobian(cam, [[320.0, 240.0]])
    with pytest.raises(ValueError, match="ray_uncertainty_grid: depth must be a positive distance for a non-central"):
        ray_uncertainty_grid(cam, np.eye(cam.params.size))


def test_a_nearly_redundant_model_has_a_covariance_stable_to_rounding():
    """OpenCV's rational model fitted to a lens of little distortion (its numerator and denominator
    nearly cancel: the column-scaled Jacobian's condition ~1e11; the corners of the CLI test that
    found it). The intrinsics' information from the normal equations (U - W V^-1 W^T cancels to
    ~1e-6 of U) was indefinite, so was the covariance (eigenvalues to -1e-2 of its largest), and a
    ray along a negative direction had a negative variance, clipped to an exact 0: one-ulp changes
    of the parameters put 0.0 cells into the grid (raycam show refuses them) in 8 of 10 tries and
    moved others by up to 160 %. Now: positive semi-definite to rounding, no zero cell, one ulp
    moves the grid by < 1e-4 (measured 4e-6)."""
    import raycam

    rng = np.random.default_rng(5966728501280261310)
    cs, _ = simulate_corner_views(TRUTH, 5, rng, noise_px=0.3)
    cal = raycam.calibrate_corners(cs, model="opencv8")
    P = [np.asarray(v.pixels) for v in cs.views]
    X = [np.asarray(v.points) for v in cs.views]

    def grid(camera):
        c = intrinsics_covariance(camera, P, X, cal.cam_from_target.R, cal.cam_from_target.t)
        g = ray_uncertainty_grid(camera, c.covariance, observed=np.concatenate(P), columns=20)
        return c.covariance, np.array([[np.nan if x is None else x for x in row] for row in g["sigma_deg"]], float)

    cov, sig = grid(cal.camera)
    ev = np.linalg.eigvalsh(cov)
    assert ev[0] > -1e-12 * ev[-1] and np.nanmin(sig) > 0.05 * np.nanmedian(sig)
    ulp = np.random.default_rng(0)
    for _ in range(5):
        p = cal.camera.params.copy()
        p = np.nextafter(p, np.where(ulp.random(len(p)) < 0.5, np.inf, -np.inf))
        _, s1 = grid(cal.camera.with_params(p))
        assert np.nanmax(np.abs(s1 - sig) / sig) < 1e-4


def test_the_covariance_is_the_jacobians_own():
    """The intrinsics' covariance against an independent route: the SVD of the whole column-scaled
    corner Jacobian (intrinsics and every pose), sigma^2 times the intrinsics' block of its
    pseudo-inverse, for a well-posed model (Kannala-Brandt, nothing cut)."""
    from raycam.calib.corner_bundle import _pose_jacobian

    kb = KannalaBrandt(640, 480, 250.0, 251.0, 320.0, 240.0, k=(0.01, -0.005, 0.0, 0.0))
    rng = np.random.default_rng(2)
    cs, poses = simulate_corner_views(kb, 6, rng, noise_px=0.0)
    P = [np.asarray(v.pixels) + rng.normal(0, 0.2, np.shape(v.pixels)) for v in cs.views]
    X = [np.asarray(v.points) for v in cs.views]
    table = CornerTable.from_views(P, X)
    res = adjust(kb, table, poses.R, poses.t, tolerance=1e-14)
    c = intrinsics_covariance(res.model, P, X, res.R, res.t)
    RX = np.einsum("mab,mb->ma", res.R[table.view], table.points)
    _, ok, dX, dk = res.model.project(RX + res.t[table.view], return_jacobian=True)
    assert ok.all()
    n = len(kb.params)
    J = np.zeros((2 * len(RX), n + 6 * len(P)))
    J[:, :n] = dk.reshape(-1, n)
    Jp = _pose_jacobian(RX, dX)
    for m, j in enumerate(table.view):
        J[2 * m:2 * m + 2, n + 6 * j:n + 6 * j + 6] = Jp[m]
    s = 1.0 / np.linalg.norm(J, axis=0)
    _, sv, Vt = np.linalg.svd(J * s, full_matrices=False)
    ref = ((Vt.T / sv**2) @ Vt)[:n, :n] * s[:n, None] * s[None, :n] * c.sigma_px**2
    np.testing.assert_allclose(c.covariance, ref, rtol=1e-7, atol=1e-9 * np.abs(ref).max())
