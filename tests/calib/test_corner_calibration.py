"""Corner calibration (raycam.calibrate_corners): exactness, noise, units, sides, failures."""

from __future__ import annotations

import json

import numpy as np
import pytest

import raycam
from raycam.calib.corner_bundle import CornerTable, adjust, pose_from_rays
from raycam.calib.corners import CornerOptions, calibrate_corners
from raycam.capture.observations import CornerSet
from raycam.geometry import Pose, so3_exp
from raycam.models import KannalaBrandt, PinholeBrown, UnifiedOmni
from raycam.sim.corner_views import board_points, simulate_corner_views

PINHOLE = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
# a 200 degree fisheye: theta_d(100 deg) = 1.72 -> 1.72 * 250 = 430 px from the centre
FISHEYE = KannalaBrandt(1000, 1000, 250.0, 251.0, 501.0, 498.0, k=(0.01, -0.002, 0.0003, 0.0))
OMNI = UnifiedOmni(800, 800, 0.9, 300.0, 302.0, 401.0, 399.0, dist=(-0.05, 0.01, 0.0005, -0.0003))
SPHERE = UnifiedOmni(800, 800, 1.0, 300.0, 302.0, 401.0, 399.0)  # a parabolic mirror, no distortion


def _rays_error(cam, truth, q=None, n=2000, seed=1, align=False):
    """Largest angle (rad) between the rays of two cameras at pixels q (default random pixels
    of the whole image) where both are defined."""
    if q is None:
        rng = np.random.default_rng(seed)
        q = rng.uniform([0, 0], [truth.width - 1, truth.height - 1], size=(n, 2))
    d1, ok1 = cam.unproject(q)
    d2, ok2 = truth.unproject(q)
    ok = ok1 & ok2
    assert ok.mean() > 0.5
    a, b = d1[ok], d2[ok]
    if align:  # up to the best rotation: a small rotation trades with the principal point
        U, _, Vt = np.linalg.svd(b.T @ a)
        a = a @ (U @ np.diag([1, 1, np.linalg.det(U @ Vt)]) @ Vt).T
    return float(np.max(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1), np.sum(a * b, axis=1))))


class TestPoseFromRays:
    @pytest.mark.parametrize("planar", [True, False])
    def test_noise_free(self, rng, planar):
        X = rng.uniform(-100, 100, size=(30, 3))
        if planar:
            X[:, 2] = 0.0
        R, t = so3_exp(rng.normal(size=3)), np.array([10.0, -20.0, 400.0])
        d = X @ R.T + t
        Rh, th = pose_from_rays(X, d / np.linalg.norm(d, axis=1, keepdims=True))
        assert np.abs(Rh - R).max() < 1e-9 and np.abs(th - t).max() < 1e-7

    def test_wide_angle_rays(self, rng):
        """Rays beyond 90 degrees from the optical axis (no division by z)."""
        X = board_points(6, 5, 20.0)
        R, t = so3_exp([0.0, 2.0, 0.0]), np.array([-300.0, 0.0, -100.0])
        d = X @ R.T + t
        assert np.all(d[:, 2] < 0)
        Rh, th = pose_from_rays(X, d)
        assert np.abs(Rh - R).max() < 1e-9 and np.abs(th - t).max() < 1e-7

    def test_degenerate(self):
        X = np.c_[np.arange(10.0), np.zeros(10), np.zeros(10)]  # collinear
        assert pose_from_rays(X, X + [0, 0, 100]) is None
        assert pose_from_rays(X[:4], X[:4] + [0, 0, 100]) is None


class TestAdjust:
    def test_recovers_perturbed_start(self, rng):
        cs, poses = simulate_corner_views(PINHOLE, 6, rng)
        table = CornerTable.from_views([v.pixels for v in cs.views], [v.points / 100 for v in cs.views])
        start = PINHOLE.with_params(PINHOLE.params * (1 + 0.01 * rng.normal(size=9)) + [0, 0, 0, 0, 0, 0, 0, 0, 0])
        R = so3_exp(rng.normal(size=(6, 3)) * 0.01) @ poses.R
        res = adjust(start, table, R, poses.t / 100 * 1.01)
        assert res.converged and res.errors_px.max() < 1e-8
        assert np.abs(res.model.params - PINHOLE.params).max() < 1e-6

    @pytest.mark.parametrize("loss", ["squared", "huber", "cauchy"])
    def test_native_spline_blocks_equal_numpy(self, rng, loss):
        """The C++ pass of a spline (cost, errors, normal-equation blocks) equals the NumPy
        route on the dense Jacobian: a frame rotation, an empty view, corners outside the
        domain and behind the camera included, every combination of free blocks."""
        from raycam.calib.corner_bundle import _evaluate
        from raycam.models import SplineCentral

        cs, poses = simulate_corner_views(PINHOLE, 5, rng, noise_px=0.3)
        sp = SplineCentral.from_camera(PINHOLE, 6)
        sp = sp.with_params(sp.params + rng.normal(scale=0.5, size=len(sp.params))).rotated(so3_exp([0.02, -0.01, 0.03]))
        pix = [v.pixels for v in cs.views]
        pts = [v.points / 100 for v in cs.views]
        pix.insert(2, np.zeros((0, 2)))
        pts.insert(2, np.zeros((0, 3)))
        pix[0] = pix[0] + rng.normal(scale=5.0, size=pix[0].shape)  # large errors: the robust branches
        pts[1] = pts[1] * [1.0, 1.0, 1.0] + [0.0, 0.0, -20.0]  # behind the camera
        pts[3] = pts[3] * 30.0  # beyond the spline's domain (some of them)
        table = CornerTable.from_views(pix, pts)
        R = np.insert(poses.R, 2, np.eye(3), axis=0)
        t = np.insert(poses.t / 100, 2, np.zeros(3), axis=0)
        for fi, fp in ((True, True), (True, False), (False, True)):
            a = _evaluate(sp, table, R, t, loss, 2.0, True, free_intrinsics=fi, free_poses=fp)
            d = _evaluate(sp, table, R, t, loss, 2.0, True, free_intrinsics=fi, free_poses=fp, native=False)
            assert np.isinf(d[1]).sum() > 10 and np.isfinite(d[1]).sum() > 100
            np.testing.assert_array_equal(np.isinf(a[1]), np.isinf(d[1]))
            ok = np.isfinite(d[1])
            np.testing.assert_allclose(a[1][ok], d[1][ok], rtol=0, atol=1e-9)
            assert abs(a[0] - d[0]) <= 1e-12 * abs(d[0])
            for x, y in zip(a[2], d[2]):
                if y is None:
                    assert x is None
                    continue
                if not (fi and fp) and y.ndim == 3 and y.shape[1] > 6:
                    continue  # W: not used unless both blocks are free
                np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * max(np.abs(y).max(), 1.0))
            assert not fi or np.abs(d[2][0]).max() > 0
        cost, errors = _evaluate(sp, table, R, t, loss, 2.0, False)
        assert cost == a[0] and np.array_equal(errors, a[1])

    @pytest.mark.parametrize("free_poses", [True, False])
    def test_paired_elimination_equals_schur_over_poses(self, rng, free_poses):
        """A spline's intrinsics come in (u, v) pairs (U = A kron I_2): eliminating them instead
        of the poses gives the same steps to rounding, so the same adjustment."""
        from raycam.calib.corner_bundle import _evaluate, _paired
        from raycam.models import SplineCentral

        cs, poses = simulate_corner_views(PINHOLE, 4, rng, noise_px=0.2)
        table = CornerTable.from_views([v.pixels for v in cs.views], [v.points / 100 for v in cs.views])
        sp = SplineCentral.from_camera(PinholeBrown(640, 480, 490.0, 500.0, 320.0, 240.0, dist=(-0.15, 0.03, 0, 0, 0)),
                                       8, smoothness=0.5)
        U = _evaluate(sp, table, poses.R, poses.t / 100, "squared", 2.0, True)[2][0]
        assert len(U) >= 12 * 4 and _paired(U) is not None
        U2 = U.copy()
        U2[0, 1] = U2[1, 0] = 1e-3
        assert _paired(U2) is None and _paired(U[:40, :40] * 0 + np.eye(40)) is None  # coupled; too small
        R, t = so3_exp(rng.normal(size=(4, 3)) * 0.01) @ poses.R, poses.t / 100 * 1.01
        a, b = (adjust(sp, table, R, t, pairs=pairs, free_poses=free_poses, max_iterations=30, tolerance=1e-12)
                for pairs in (True, False))
        assert a.iterations == b.iterations > 2
        assert abs(a.cost - b.cost) <= 1e-10 * b.cost
        np.testing.assert_allclose(a.model.params, b.model.params, rtol=0, atol=1e-6)
        np.testing.assert_allclose(a.t, b.t, rtol=0, atol=1e-9)

    def test_bad_loss(self, rng):
        cs, poses = simulate_corner_views(PINHOLE, 2, rng)
        table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
        with pytest.raises(ValueError, match="adjust: loss must be one of"):
            adjust(PINHOLE, table, poses.R, poses.t, loss="l1")


@pytest.mark.parametrize("truth,model,angle", [(PINHOLE, "opencv8", 0.6), (FISHEYE, "kannala-brandt", 1.7),
                                               (OMNI, "unified", 1.6), (PINHOLE, "opencv5", 0.6),
                                               (SPHERE, "unified-nodist", 1.6)])
def test_noise_free_exact(rng, truth, model, angle):
    """The model that fits the device recovers it exactly, from ordinary boards, no options."""
    cs, poses = simulate_corner_views(truth, 10, rng, max_angle_rad=angle, distance=400.0)
    cal = calibrate_corners(cs, model=model)
    assert cal.success and cal.model == model and cal.posed.all()
    assert cal.rms_px < 1e-7
    # the rays of every observed corner (the rational model is nearly redundant beyond the data)
    assert _rays_error(cal.camera, truth, np.concatenate([v.pixels for v in cs.views])) < 1e-9
    assert np.abs(cal.cam_from_target.t - poses.t).max() < 1e-6
    assert np.abs(cal.cam_from_target.R - poses.R).max() < 1e-9
    assert all(s == "-z" for s in cal.camera_side)


def test_auto_selects_the_device_model_and_reports_all(rng):
    cs, _ = simulate_corner_views(FISHEYE, 8, rng, max_angle_rad=1.7, noise_px=0.2)
    cal = raycam.calibrate_corners(cs)
    from raycam.calib.corners import SPLINE_KNOTS, SPLINE_SMOOTHNESS

    names = [c.model for c in cal.candidates]
    # the spline's grid (knot spacing x smoothness) is cross-validated like the models
    assert names == ["opencv8", "opencv5", "kannala-brandt", "unified", "unified-nodist", "kannala-brandt-axial"] + \
        ["spline"] * (len(SPLINE_KNOTS) * len(SPLINE_SMOOTHNESS)) + ["spline-axial", "spline-noncentral", "per-pixel"]
    labels = [c.label for c in cal.candidates]
    assert len(set(labels)) == len(labels) and "spline (knots=6 smoothness=0.5)" in labels
    # a Kannala-Brandt device: the spline's ~200 parameters do not beat the model that made the data
    assert cal.success and cal.model in ("kannala-brandt", "unified")
    scores = {c.label: c.heldout_rms_px for c in cal.candidates}
    # a pinhole cannot project the points beyond 90 degrees: infinite held-out error
    assert scores["opencv8"] == scores["opencv5"] == np.inf
    assert sum(c.chosen for c in cal.candidates) == 1
    assert 0.15 < scores[cal.model] < 0.35
    rep = cal.report()
    assert rep["model"] == cal.model and len(rep["views"]) == 8
    # strict JSON: the infinite held-out RMS is null, told apart from "not run" by heldout_unscored
    first = rep["candidates"][0]
    assert first["heldout_rms_px"] is None and first["heldout_unscored"] > 0
    json.loads(json.dumps(rep, allow_nan=False))  # no NaN, no inf, no "inf" string left
    assert '"inf"' not in json.dumps(rep) and '"-inf"' not in json.dumps(rep)


def test_noisy_statistics(rng):
    """0.2 px noise: the training RMS matches sigma * sqrt(2 (1 - dof / n)); rays within 1 px."""
    cs, _ = simulate_corner_views(PINHOLE, 12, rng, noise_px=0.2)
    cal = calibrate_corners(cs, model="opencv8")
    n = cs.n_corners
    expect = 0.2 * np.sqrt(2 * (1 - (12 + 6 * 12) / (2 * n)))
    assert abs(cal.rms_px / expect - 1) < 0.1
    # within the observed region (the rational model extrapolates freely beyond it)
    q = np.concatenate([v.pixels for v in cs.views])
    assert _rays_error(cal.camera, PINHOLE, q, align=True) < 2e-3


@pytest.mark.parametrize("factor", [1e-3, 1e6])
def test_units_do_not_matter(rng, factor):
    cs, _ = simulate_corner_views(PINHOLE, 6, rng, noise_px=0.3)
    scaled = CornerSet.from_arrays([v.pixels for v in cs.views], [v.points * factor for v in cs.views],
                                   cs.image_size)
    a = calibrate_corners(cs, model="opencv8")
    b = calibrate_corners(scaled, model="opencv8")
    assert np.abs(a.camera.params - b.camera.params).max() < 1e-6 * np.abs(a.camera.params).max()
    assert np.abs(b.cam_from_target.t / factor - a.cam_from_target.t).max() < 1e-6 * np.abs(a.cam_from_target.t).max()


def test_board_side_and_mirrored_coordinates(rng):
    """(x, -y, 0) coordinates are the board seen from its other side: same camera, side stated."""
    cs, _ = simulate_corner_views(PINHOLE, 6, rng)
    flip = np.array([1.0, -1.0, 1.0])
    mirrored = CornerSet.from_arrays([v.pixels for v in cs.views], [v.points * flip for v in cs.views],
                                     cs.image_size)
    a = calibrate_corners(cs, model="opencv8")
    b = calibrate_corners(mirrored, model="opencv8")
    assert np.abs(a.camera.params - b.camera.params).max() < 1e-6
    assert set(a.camera_side) == {"-z"} and set(b.camera_side) == {"+z"}
    assert "BOARD_SIDES_MIXED" not in a.warnings + b.warnings
    mixed = CornerSet.from_arrays([v.pixels for v in cs.views],
                                  [v.points * (flip if k % 2 else 1.0) for k, v in enumerate(cs.views)], cs.image_size)
    c = calibrate_corners(mixed, model="opencv8")
    assert c.success and "BOARD_SIDES_MIXED" in c.warnings
    assert np.abs(c.camera.params - a.camera.params).max() < 1e-6


def test_mirrored_3d_target_is_named(rng):
    """A 3D target given in a left-handed frame fits only mirrored: warned, never silent."""
    X = np.r_[board_points(6, 5, 20.0), board_points(6, 5, 20.0) @ so3_exp([np.pi / 2, 0, 0]).T + [0, 50, 50]]
    cs, _ = simulate_corner_views(PINHOLE, 6, rng, board=X, max_angle_rad=0.3, tilt_rad=0.2, distance=600.0)
    good = calibrate_corners(cs, model="opencv8")
    assert good.success and "TARGET_MIRRORED" not in good.warnings and set(good.camera_side) == {"3d"}
    flip = np.array([1.0, -1.0, 1.0])
    bad = CornerSet.from_arrays([v.pixels for v in cs.views], [v.points * flip for v in cs.views], cs.image_size)
    cal = calibrate_corners(bad, model="opencv8")
    assert "TARGET_MIRRORED" in cal.warnings
    assert cal.success and np.abs(cal.camera.params - good.camera.params).max() < 1e-6


def test_too_sparse_is_a_failed_status(rng):
    cs, _ = simulate_corner_views(PINHOLE, 1, rng)
    one = CornerSet.from_arrays([cs.views[0].pixels[:8]], [cs.views[0].points[:8]], cs.image_size)
    cal = calibrate_corners(one)
    assert not cal.success and cal.status == "TOO_SPARSE" and cal.camera is None
    assert "needs at least" in cal.diagnosis
    with pytest.raises(ValueError, match="CornerCalibration.save: the calibration failed"):
        cal.save("never.json")


def test_save_writes_the_camera_with_its_poses(rng, tmp_path):
    cs, poses = simulate_corner_views(PINHOLE, 6, rng, distance=400.0)
    cal = calibrate_corners(cs, model="opencv5")
    cal.save(tmp_path / "camera.json", generated_by="test")
    back = raycam.load_calibration(tmp_path / "camera.json")
    assert back.image_names == tuple(cal.view_names) and back.posed.all()
    assert np.abs(back.cam_from_target.R - cal.cam_from_target.R).max() < 1e-12
    assert np.abs(back.cam_from_target.t - cal.cam_from_target.t).max() < 1e-9
    assert back.metadata["chosen_model"] == "opencv5" and back.metadata["generated_by"] == "test"
    q = cs.views[0].pixels
    assert np.abs(back.camera.unproject(q)[0] - cal.camera.unproject(q)[0]).max() < 1e-12


def test_random_corners_are_not_a_success(rng):
    cs, _ = simulate_corner_views(PINHOLE, 6, rng)
    shuffled = CornerSet.from_arrays([rng.permutation(v.pixels) for v in cs.views], [v.points for v in cs.views],
                                     cs.image_size)
    cal = calibrate_corners(shuffled, model="opencv8")
    assert not cal.success and cal.status == "POOR_FIT"


def test_input_forms_and_errors(rng):
    cs, _ = simulate_corner_views(PINHOLE, 4, rng)
    pairs = [(v.pixels, v.points) for v in cs.views]
    with pytest.warns(UserWarning, match="could not be posed"):
        cal = calibrate_corners(pairs + [(cs.views[0].pixels[:3], cs.views[0].points[:3])], model="opencv8")
    assert "IMAGE_SIZE_GUESSED" in cal.warnings and "VIEWS_NOT_POSED" in cal.warnings
    assert list(cal.posed) == [True] * 4 + [False] and np.isnan(cal.cam_from_target.t[4]).all()
    with pytest.raises(ValueError, match="calibrate_corners: model must be one of"):
        calibrate_corners(cs, model="pinhole")
    with pytest.raises(TypeError, match="calibrate_corners: options must be a CornerOptions"):
        calibrate_corners(cs, options={"folds": 3})
    with pytest.raises(ValueError, match=r"corners\[0\].pixels must have shape"):
        calibrate_corners([(np.zeros((5, 3)), np.zeros((5, 3)))], (640, 480))
    with pytest.raises(ValueError, match=r"corners\[0\] has 5 pixels but 4 points"):
        calibrate_corners([(np.zeros((5, 2)), np.zeros((4, 3)))], (640, 480))
    with pytest.raises(ValueError, match="CornerOptions: folds must be an integer >= 2"):
        CornerOptions(folds=1)
    with pytest.raises(ValueError, match="CornerOptions: candidates must be one of"):
        CornerOptions(candidates=("opencv8", "spline9"))


def test_a_badly_fitting_view_is_named(rng):
    cs, _ = simulate_corner_views(PINHOLE, 6, rng, noise_px=0.2)
    px = [v.pixels for v in cs.views]
    px[3] = px[3] + rng.normal(size=px[3].shape) * 8.0  # one view's corners 8 px off
    cal = calibrate_corners(CornerSet.from_arrays(px, [v.points for v in cs.views], cs.image_size),
                            model="kannala-brandt")
    assert cal.success and "VIEWS_POORLY_FIT" in cal.warnings and "view3" in cal.diagnosis
    assert cal.view_rms_px[3] > 5 * np.median(cal.view_rms_px)
    clean = calibrate_corners(cs, model="kannala-brandt")
    assert "VIEWS_POORLY_FIT" not in clean.warnings


def test_spline_candidate(rng):
    """model="spline": the central B-spline started from the best parametric fit, jointly
    adjusted with the poses (sparse Jacobian, smoothness prior); noise-level residuals."""
    from raycam.models.spline import SplineCentral

    cs, _ = simulate_corner_views(FISHEYE, 8, rng, max_angle_rad=1.5, noise_px=0.2)
    cal = calibrate_corners(cs, model="spline", options=CornerOptions(candidates=("kannala-brandt",)))
    assert cal.success and cal.model == "spline" and isinstance(cal.camera, SplineCentral)
    splines = [c for c in cal.candidates if c.model == "spline"]
    assert [c.model for c in cal.candidates] == ["kannala-brandt"] + ["spline"] * len(splines)
    # the forced spline's setting is the cross-validated best one (fewest parameters within 1 %)
    best = min(c.heldout_rms_px for c in splines)
    chosen = next(c for c in cal.candidates if c.chosen)
    assert chosen.model == "spline" and chosen.heldout_rms_px <= 1.01 * best
    assert all(c.n_params <= chosen.n_params for c in splines if c.heldout_rms_px <= 1.01 * best)
    # 0.2 px per coordinate: a Euclidean RMS near 0.28 px. The rays: measured 9e-3 rad at the
    # corners, far worse than the Kannala-Brandt model that generated the data (knots and
    # smoothness not yet tuned)
    assert 0.2 < cal.rms_px < 0.35
    q = np.concatenate([v.pixels for v in cs.views])
    assert _rays_error(cal.camera, FISHEYE, q, align=True) < 2e-2
    kb = next(c for c in cal.candidates if c.model == "kannala-brandt")
    # started from it and held towards it by the smoothness prior: its training fit within 1 % of
    # the generating model's (not below: the prior costs a little), its held-out error below
    assert cal.rms_px <= 1.01 * kb.train_rms_px
    assert chosen.heldout_rms_px < kb.heldout_rms_px
    # the camera frame is its best-fitting Kannala-Brandt model's (the bundle adjustment's
    # rotation gauge removed), and the poses went with it: every corner's error is unchanged
    from raycam.io.export import camera_samples
    from raycam.models.fit import fit_parametric

    qs, ds, _ = camera_samples(cal.camera)
    fit = fit_parametric(qs, ds, "kannala-brandt", cal.camera.width, cal.camera.height, fit_rotation=True)
    assert np.abs(fit.rotation - np.eye(3)).max() < 1e-6
    assert "axes of its best-fitting kannala-brandt model" in cal.diagnosis
    for j, v in enumerate(cs.views):
        p, _ = cal.camera.project(v.points @ cal.cam_from_target.R[j].T + cal.cam_from_target.t[j])
        np.testing.assert_allclose(np.linalg.norm(p - v.pixels, axis=1), cal.view_errors_px[j], atol=1e-9)


def test_centre_on_board_plane_is_a_failed_status(rng, monkeypatch):
    """The collapse check of the corner route (a pixel-error fit cannot reach it from real
    views, so the threshold is raised above every view's distance to trigger it)."""
    import raycam.calib.corners as corners

    cs, _ = simulate_corner_views(PINHOLE, 4, rng)
    assert calibrate_corners(cs, model="opencv8").status == "OK"
    monkeypatch.setattr(corners, "MIN_PLANE_DISTANCE", 1e9)
    cal = calibrate_corners(cs, model="opencv8")
    assert not cal.success and cal.status == "CENTRE_ON_BOARD_PLANE" and "board plane" in cal.diagnosis


def test_heldout_standard_error_and_selection_rule():
    """The standard error of a held-out RMS with views as units, and the selection rule:
    the lowest held-out RMS wins by default; a parsimony margin prefers fewer parameters."""
    from raycam.calib.corners import CandidateScore, _rms_standard_error, _select

    view = np.repeat(np.arange(4), 10)
    assert _rms_standard_error(np.ones(40), view) == 0.0  # every view the same error
    e = np.repeat([1.0, 1.0, 3.0, 3.0], 10)  # mse per view 1, 1, 9, 9: mean 5
    # var of the weighted mean of mse: 4/3 * sum((1/4)^2 (mse - 5)^2) = 4/3 * 4 = 16/3
    assert np.isclose(_rms_standard_error(e, view), np.sqrt(16 / 3) / (2 * np.sqrt(5)))
    assert np.isnan(_rms_standard_error(np.ones(10), np.zeros(10, np.int64)))
    scores = [CandidateScore("kannala-brandt", 8, 0.3, 0.300, 0, 0.300),
              CandidateScore("spline", 200, 0.28, 0.297, 0, 0.297, setting="knots=6 smoothness=0.5")]
    assert _select(scores, 0.0) == "spline (knots=6 smoothness=0.5)"
    assert _select(scores, 0.02) == "kannala-brandt"


@pytest.mark.parametrize("seed", [0, 1])
def test_two_posed_planar_views_warn_few_views_and_three_do_not(seed):
    """Two board orientations barely fix a zero-skew pinhole (f came out up to 18 % off with
    status OK and no warning): FEW_VIEWS names it; three posed views do not warn."""
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 8, np.random.default_rng(seed), noise_px=0.2)
    for n_full, expect in ((2, True), (3, False)):
        px = [v.pixels if i < n_full else v.pixels[:2] for i, v in enumerate(cs.views)]
        pts = [v.points if i < n_full else v.points[:2] for i, v in enumerate(cs.views)]
        with pytest.warns(UserWarning, match="could not be posed"):
            cal = calibrate_corners(CornerSet.from_arrays(px, pts, cs.image_size), model="opencv5")
        assert int(cal.posed.sum()) == n_full
        assert ("FEW_VIEWS" in cal.warnings) == expect
        if expect:
            assert "only 2 planar view(s) posed" in cal.diagnosis


def test_corners_in_one_quadrant_warn_cover_part_and_full_boards_do_not():
    """Boards seen only in the top-left quadrant calibrate (status OK) but say the camera beyond
    them is extrapolated (CORNERS_COVER_PART); the same views' full boards do not warn."""
    truth = PinholeBrown(640, 480, 500.0, 500.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.0, 0.0, 0.0))
    cs, _ = simulate_corner_views(truth, 12, np.random.default_rng(3), noise_px=0.2)
    full = calibrate_corners(cs, model="opencv5")
    assert full.success and "CORNERS_COVER_PART" not in full.warnings
    keep = [(v.pixels[:, 0] < 320) & (v.pixels[:, 1] < 240) for v in cs.views]
    views = [(v.pixels[k], v.points[k]) for v, k in zip(cs.views, keep) if k.sum() >= 8]
    assert len(views) >= 6
    part = calibrate_corners(CornerSet.from_arrays([p for p, _ in views], [x for _, x in views], cs.image_size),
                             model="opencv5")
    assert "CORNERS_COVER_PART" in part.warnings
    assert "of the image (their convex hull)" in part.diagnosis
