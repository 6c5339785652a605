"""The first-order line uncertainty of non-central and axial splines and of the axial
Kannala-Brandt: the line Jacobian against finite differences, and the predicted spread of the
aligned lines against a seeded Monte Carlo of the corner bundle adjustment (re-noised corners
refitted)."""

from __future__ import annotations

import numpy as np
import pytest

import raycam.sim as sim
from raycam.calib.corner_bundle import ILL_CONDITIONED_DAMPING, CornerTable, adjust
from raycam.calib.ray_uncertainty import (_with_prior, intrinsics_covariance, line_difference, line_sigma,
                                         ray_uncertainty_grid)
from raycam.geometry import hat
from raycam.models import KannalaBrandt, KannalaBrandtAxial, SplineAxial, SplineCentral, SplineNoncentral
from raycam.sim.corner_views import board_points, simulate_corner_views

BOARD = board_points(8, 6, 0.03)
DEVICE = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.01)
Q = np.stack(np.meshgrid(np.arange(8.0, 160.0, 12.0), np.arange(8.0, 120.0, 12.0)), -1).reshape(-1, 2)
Q = Q[np.linalg.norm(Q - [79.5, 59.5], axis=1) < 45.0]  # where the corners are
#: a lens whose entrance pupil moves 20 mm over its field (tests/calib/test_corners_kb_axial.py)
KB_AXIAL = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, k=(0.01, -0.002, 0.0, 0.0), e=(20.0, -3.0))


def _truth(kind):
    if kind == "axial":
        return SplineAxial.from_camera(DEVICE, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=4)
    return SplineNoncentral.from_camera(DEVICE, grid=4)


def _base_mode(rng):
    kb = KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0, (0.0, 0.0, 0.0, 0.0))
    cam = SplineNoncentral.from_central(SplineCentral.from_camera(kb, 6))
    return cam.with_params(cam.params + 1e-3 * rng.normal(size=cam.params.size))


@pytest.mark.parametrize("kind", ["axial", "noncentral", "base", "kb-axial"])
def test_line_jacobian_matches_finite_differences(kind, rng):
    if kind == "kb-axial":  # the axis pixel included: the pupil's derivative is finite there
        cam = KB_AXIAL
    else:
        cam = _base_mode(rng) if kind == "base" else _truth(kind).with_support(None)
    W, H = cam.width, cam.height
    U, V = np.meshgrid(np.linspace(30, W - 30, 5), np.linspace(30, H - 30, 4))
    q = np.c_[U.ravel(), V.ravel()]
    if kind == "kb-axial":
        q = np.r_[q, [[cam.cx, cam.cy]]]
    d, X, J, ok = cam.line_jacobian(q, 0.25)
    assert ok.all() and J.shape == (len(q), 6, len(cam.params))
    r, _ = cam.rays(q)
    np.testing.assert_allclose(d, r.directions, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(X - r.origins - np.sum((X - r.origins) * d, 1)[:, None] * d, axis=1),
                               0.0, atol=1e-12)  # X is on the line
    p0 = cam.params

    def line_change(p):  # direction, and the line's displacement at X perpendicular to it
        rr, _ = cam.with_params(p).rays(q)
        v = X - rr.origins
        return np.c_[rr.directions, -(v - np.sum(v * rr.directions, 1)[:, None] * rr.directions)]

    for k in rng.choice(len(p0), 10, replace=False):
        e = np.zeros_like(p0)
        e[k] = 1e-6
        fd = (line_change(p0 + e) - line_change(p0 - e)) / 2e-6
        np.testing.assert_allclose(J[:, :, k], fd, atol=1e-7 * max(1.0, np.abs(fd).max()))


def _rigid_basis(d, X):
    """(N,6,6): a rigid motion (w, tau) of the frame moves direction and line at X by G @ [w, tau]."""
    Pd = np.eye(3) - d[:, :, None] * d[:, None, :]
    G = np.zeros((len(d), 6, 6))
    G[:, :3, :3], G[:, 3:, :3], G[:, 3:, 3:] = -hat(d), -Pd @ hat(X), Pd
    return G


@pytest.mark.parametrize("kind", ["axial", "noncentral"])
def test_prediction_matches_monte_carlo(kind):
    """20 seeded re-noised (0.2 px) corner sets of a device of the model's class, each refitted
    with the route's prior from the truth: the RMS change of each line after the best-fitting
    rigid motion of the frame (direction angle; displacement at the corners' median depth)
    against the first-order sigma with the gauge removed. Measured (medians over the pixels):
    the prediction is 0.98-1.07 times the sampled spread, every pixel within 0.75-1.53 (the
    covariance the data's information between two inverses of the whole, the noise over the
    parameters the data fit; counting every control and sigma^2 S^+ gave 1.22-1.50). Without
    the gauge removal the prediction is several times larger (the test then fails)."""
    rng = np.random.default_rng(3)
    truth = _truth(kind)
    cs, poses = simulate_corner_views(truth.with_support(None), 10, rng, board=BOARD, distance=0.25,
                                      max_angle_rad=0.6, tilt_rad=0.6, noise_px=0.0, min_corners=20)
    P = [np.asarray(v.pixels) for v in cs.views]
    X = [np.asarray(v.points) for v in cs.views]
    truth = truth.with_support(np.concatenate(P))
    table = CornerTable.from_views(P, X)
    Xc = np.einsum("mab,mb->ma", poses.R[table.view], table.points) + poses.t[table.view]
    depth = float(np.median(np.linalg.norm(Xc, axis=1)))
    prior = _with_prior(truth, table, Xc, depth, 0.1)
    d0, X0, _, ok = truth.line_jacobian(Q, depth)
    assert ok.all()
    G = _rigid_basis(d0, X0)
    wt = np.r_[np.full(3, depth), np.ones(3)][:, None]
    aligned, pred = [], None
    for it in range(20):
        noisy = [p + rng.normal(0, 0.2, p.shape) for p in P]
        tab = CornerTable.from_views(noisy, X)
        res = adjust(prior.with_observed(tab.pixels), tab, poses.R, poses.t, loss="squared", max_iterations=100,
                     tolerance=1e-12, min_damping=ILL_CONDITIONED_DAMPING)
        r, _ = res.model.model.rays(Q)
        v = X0 - r.origins
        delta = np.c_[r.directions - d0, -(v - np.sum(v * r.directions, 1)[:, None] * r.directions)]
        g = np.linalg.lstsq((wt * G).reshape(-1, 6), (wt[:, 0] * delta).ravel(), rcond=None)[0]
        aligned.append(delta - G @ g)
        if it == 0:
            c = intrinsics_covariance(res.model.model, noisy, X, res.R, res.t, smoothness=0.1)
            assert abs(c.depth - depth) < 0.05 * depth and 0.18 < c.sigma_px < 0.22  # noise 0.2 px
            everywhere = np.ones(len(Q), bool)
            pred = line_sigma(res.model.model, Q, c.covariance, c.depth, align=everywhere)
            frame = line_sigma(res.model.model, Q, c.covariance, c.depth)
    aligned = np.array(aligned)
    mc_dir = np.sqrt(np.mean(np.sum(aligned[:, :, :3] ** 2, axis=2), axis=0))
    mc_pos = np.sqrt(np.mean(np.sum(aligned[:, :, 3:] ** 2, axis=2), axis=0))
    for p, mc in ((pred[0], mc_dir), (pred[1], mc_pos)):  # without the gauge removal: 5-17 times
        ratio = p / mc
        assert 0.75 < np.median(ratio) < 1.33 and np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    assert np.median(frame[0]) > 2 * np.median(pred[0]) and np.median(frame[1]) > 10 * np.median(pred[1])


def test_grid_and_degenerate_inputs(rng):
    truth = _truth("axial")
    cs, poses = simulate_corner_views(truth.with_support(None), 4, rng, board=BOARD, distance=0.25,
                                      max_angle_rad=0.6, tilt_rad=0.6, noise_px=0.2, min_corners=20)
    P = [np.asarray(v.pixels) for v in cs.views]
    X = [np.asarray(v.points) for v in cs.views]
    c = intrinsics_covariance(truth, P, X, poses.R, poses.t)
    g = ray_uncertainty_grid(truth, c.covariance, observed=np.concatenate(P), columns=8, depth=c.depth)
    assert np.shape(g["sigma_deg"]) == (6, 8) and np.shape(g["position_sigma"]) == (6, 8)
    assert g["reference_depth"] == c.depth
    s, x, ok = line_sigma(truth, Q, c.covariance, c.depth, align=np.ones(len(Q), bool))
    s0, x0, _ = line_sigma(truth, Q, c.covariance, c.depth)
    assert ok.all() and np.all(s > 0) and np.all(x > 0)
    assert np.median(s) < np.median(s0) and np.median(x) < np.median(x0)  # the frame's motion removed
    one = truth.ray_uncertainty(Q[3], c.covariance, depth=c.depth, align=None)
    np.testing.assert_allclose(one[:2], [s0[3], x0[3]])
    with pytest.raises(ValueError, match="ray_uncertainty_grid: depth must be a positive distance"):
        ray_uncertainty_grid(truth, c.covariance)
    with pytest.raises(ValueError, match="line_sigma: align selects 2 valid pixels, need 3"):
        line_sigma(truth, Q, c.covariance, c.depth, align=np.arange(len(Q)) < 2)
    with pytest.raises(ValueError, match="SplineAxial.ray_uncertainty: param_covariance must have shape"):
        truth.ray_uncertainty(Q, np.eye(3), depth=1.0)
    with pytest.raises(ValueError, match="SplineAxial.line_jacobian: depth"):
        truth.line_jacobian(Q, -1.0)
    with pytest.raises(ValueError, match="line_sigma: camera must be non-central.*KannalaBrandt"):
        line_sigma(KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0, (0.0,) * 4), Q, np.eye(8), 1.0)


def _kb_axial_views(rng, distances=(250.0, 500.0)):
    """Noise-free corner views of :data:`KB_AXIAL`, five boards at each distance (mm): pixels,
    points, poses R, t."""
    P, X, R, t = [], [], [], []
    for dist in distances:
        cs, poses = simulate_corner_views(KB_AXIAL, 5, rng, max_angle_rad=0.9, distance=dist)
        P += [np.asarray(v.pixels) for v in cs.views]
        X += [np.asarray(v.points) for v in cs.views]
        R.append(poses.R)
        t.append(poses.t)
    return P, X, np.concatenate(R), np.concatenate(t)


def _kb_axial_fit(P, X, R, t, rng, noise_px):
    """The corner bundle adjustment of the axial Kannala-Brandt on re-noised corners, from the
    truth, and its intrinsics' covariance."""
    noisy = [p + rng.normal(0, noise_px, p.shape) for p in P]
    res = adjust(KB_AXIAL, CornerTable.from_views(noisy, X), R, t, loss="squared", max_iterations=100,
                 tolerance=1e-12)
    return res, intrinsics_covariance(res.model, noisy, X, res.R, res.t)


def test_kb_axial_prediction_matches_monte_carlo():
    """40 seeded re-noised (0.2 px) corner sets of the 20 mm pupil lens (boards at 250 and 500
    mm), each refitted from the truth: the RMS change of each line, after the best-fitting rigid
    motion of the frame and without it (the model's own frame: the axis ray's pupil at the
    origin), against the first-order sigma over the grid pixels near the corners. Measured:
    predicted / sampled medians 1.05 (direction) and 0.98 (position at 366 mm) with the motion
    removed, every pixel 0.84-1.17; 0.97 and 0.98 in the camera frame."""
    rng = np.random.default_rng(5)
    P, X, R, t = _kb_axial_views(rng)
    obs = np.concatenate(P)
    q = np.stack(np.meshgrid(np.arange(20.0, 640, 40), np.arange(20.0, 480, 40)), -1).reshape(-1, 2)
    q = q[np.min(np.linalg.norm(q[:, None] - obs[None], axis=2), axis=1) < 15]
    assert len(q) > 100
    res, c = _kb_axial_fit(P, X, R, t, rng, 0.2)
    assert 0.18 < c.sigma_px < 0.22 and 300 < c.depth < 450
    everywhere = np.ones(len(q), bool)
    pred = line_sigma(res.model, q, c.covariance, c.depth, align=everywhere)
    frame = line_sigma(res.model, q, c.covariance, c.depth)
    d0, X0, _, ok = KB_AXIAL.line_jacobian(q, c.depth)
    assert ok.all()
    G = _rigid_basis(d0, X0)
    wt = np.r_[np.full(3, c.depth), np.ones(3)][:, None]
    aligned, raw = [], []
    for it in range(40):
        refit = _kb_axial_fit(P, X, R, t, rng, 0.2)[0].model
        r, _ = refit.rays(q)
        v = X0 - r.origins
        delta = np.c_[r.directions - d0, -(v - np.sum(v * r.directions, 1)[:, None] * r.directions)]
        g = np.linalg.lstsq((wt * G).reshape(-1, 6), (wt[:, 0] * delta).ravel(), rcond=None)[0]
        aligned.append(delta - G @ g)
        raw.append(delta)
        if it == 0:  # the library's sample of the same (benchmarks/bench_line_uncertainty.py uses it)
            change, ok = line_difference(KB_AXIAL, refit, q, c.depth, align=everywhere)
            assert ok.all()
            np.testing.assert_allclose(change, aligned[0], atol=1e-12 * c.depth)
    for sig, spread in ((pred, np.array(aligned)), (frame, np.array(raw))):
        for p, mc in ((sig[0], spread[:, :, :3]), (sig[1], spread[:, :, 3:])):
            ratio = p / np.sqrt(np.mean(np.sum(mc**2, axis=2), axis=0))
            assert 0.8 < np.median(ratio) < 1.25 and np.all((ratio > 0.65) & (ratio < 1.5)), ratio
    assert np.median(frame[1]) > 3 * np.median(pred[1])  # the frame's motion is most of the camera-frame number


def test_kb_axial_noise_free_and_weak_geometry():
    """Noise-free corners: the fit is exact and the predicted spread vanishes with the noise
    (it scales with the residuals). Boards at one distance only: the pupil's shift is weakly
    seen, and the covariance says so (e1's sigma several times that of two distances)."""
    P, X, R, t = _kb_axial_views(np.random.default_rng(5))
    res, c = _kb_axial_fit(P, X, R, t, np.random.default_rng(1), 0.0)
    np.testing.assert_allclose(res.model.params, KB_AXIAL.params, rtol=1e-10, atol=1e-12)
    s = line_sigma(res.model, Q * 4, c.covariance, c.depth, align=np.ones(len(Q), bool))
    assert c.sigma_px < 1e-10 and np.all(s[0] < 1e-12) and np.all(s[1] < 1e-9)
    e_sd = {}
    for dists in ((250.0, 500.0), (400.0, 400.0)):
        rng = np.random.default_rng(5)
        e_sd[dists] = np.sqrt(_kb_axial_fit(*_kb_axial_views(rng, dists), rng, 0.2)[1].covariance[8, 8])
    assert e_sd[(400.0, 400.0)] > 2.5 * e_sd[(250.0, 500.0)], e_sd
    # a pixel beyond Kannala-Brandt's fold has no line; a bad depth is named
    d, Xr, J, ok = KB_AXIAL.line_jacobian(np.array([[320.0, 240.0], [5000.0, 240.0]]), 300.0)
    assert ok.tolist() == [True, False] and np.isnan(J[1]).all() and np.isfinite(J[0]).all()
    with pytest.raises(ValueError, match="KannalaBrandtAxial.line_jacobian: depth"):
        KB_AXIAL.line_jacobian(Q, 0.0)
