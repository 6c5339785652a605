"""The non-central corner route: an axial / non-central spline with the poses from corners."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import raycam.sim as sim
from _align import board_alignment, line_errors
from raycam.calib.corners import CornerOptions
from raycam.calib.corners_noncentral import (AXIS_PARAMS, NULL_RTOL, NoncentralOptions, PixelPrior, axis_frame,
                                             calibrate_corners_noncentral, scaled_lengths)
from raycam.capture.observations import CornerSet
from raycam.models import SplineAxial
from raycam.sim.corner_views import board_points, simulate_corner_views

BOARD = board_points(8, 6, 0.03)
CENTRAL = CornerOptions(candidates=("kannala-brandt", "spline"), folds=2)
#: measured noise-free ray errors are below these (see test_noise_free)
RAY_RAD, RAY_M = 1e-3, 1e-4  # measured 5.6e-4 rad, 1.1e-5 m (100 iterations)
NOISY_RAD = 1e-2  # measured 5.0e-3 rad
#: the fisheye's image circle has a radius of 58 px; rays are compared inside this radius
EVAL_RADIUS_PX = 45.0


@pytest.fixture(scope="module")
def device():
    """An axial camera that a coarse SplineAxial represents exactly: the spline fitted to a
    non-central fisheye (its entrance pupil moves 1 cm along the axis) is the device."""
    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.01)
    return SplineAxial.from_camera(dev, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=4).with_support(None)


def _views(device, rng, noise_px=0.0, n=10):
    return simulate_corner_views(device, n, rng, board=BOARD, distance=0.25, max_angle_rad=0.6, tilt_rad=0.6,
                                 noise_px=noise_px, min_corners=20)


def _ray_errors(cal, device, poses):
    """Angles (rad) and distances at 0.25 m between the device's rays and the calibrated
    ones, after the rigid motion mapping the calibrated board corners onto the true ones."""
    posed = np.flatnonzero(cal.posed)
    A, b = board_alignment(BOARD, cal.cam_from_target.R[posed], cal.cam_from_target.t[posed], poses.R[posed], poses.t[posed])
    q = np.stack(np.meshgrid(np.arange(0.0, 160.0, 4.0), np.arange(0.0, 120.0, 4.0)), -1).reshape(-1, 2)
    q = q[np.linalg.norm(q - [79.5, 59.5], axis=1) < EVAL_RADIUS_PX]  # where the corners are
    return line_errors(cal.camera, device, q, A, b, 0.25)


#: the device is a 4-knot pixel-grid spline: the "refit" start's family (start="central" puts the
#: line field on the central spline's grid, which represents it only to ~1.2 px: TestBaseStart)
NOISE_FREE = NoncentralOptions(knots=4, start="refit", smoothness=0.0, central=CENTRAL, heldout=False,
                               max_iterations=100)
NOISY = NoncentralOptions(knots=4, start="refit", central=CENTRAL, max_iterations=60)


@pytest.fixture(scope="module")
def noise_free(device):
    cs, poses = _views(device, np.random.default_rng(5))
    return cs, poses, calibrate_corners_noncentral(cs, model="spline-axial", options=NOISE_FREE)


@pytest.fixture(scope="module")
def noisy(device):
    cs, poses = _views(device, np.random.default_rng(6), noise_px=0.2)
    return cs, poses, calibrate_corners_noncentral(cs, model="spline-axial", options=NOISY)


class TestCalibrateCornersNoncentral:
    def test_noise_free(self, device, noise_free):
        """A device of the model's class, noise-free corners: the central start reprojects
        at ~1 px, the axial spline recovers the rays (within the crawl of its adjustment)."""
        cs, poses, cal = noise_free
        assert cal.success, cal.diagnosis
        assert cal.model == "spline-axial" and isinstance(cal.camera, SplineAxial)
        ang, dist, ok = _ray_errors(cal, device, poses)
        assert ok.mean() > 0.8
        central = min(c.train_rms_px for c in cal.candidates if c.model == "spline")
        assert central > 0.5 and cal.rms_px < 0.01 * central
        assert np.sqrt(np.mean(ang ** 2)) < RAY_RAD and np.sqrt(np.mean(dist ** 2)) < RAY_M

    def test_object_unit(self, device, noise_free):
        """The object in millimetres instead of metres: the same camera, lengths x 1000.

        Compared after 10 iterations per pass: the adjustment then still descends (0.0034 px)
        and the two runs agree to rounding. Run to its 100 iterations it crawls along the line
        field's near-gauge directions, which amplify rounding: measured 8e-4 rad apart with the
        C++ corner pass (2e-5 with the NumPy one), both 5.6e-4 rad from the true rays."""
        cs, _, _ = noise_free
        short = replace(NOISE_FREE, max_iterations=10)
        a = calibrate_corners_noncentral(cs, model="spline-axial", options=short)
        mm = CornerSet.from_arrays([v.pixels for v in cs.views], [1e3 * v.points for v in cs.views], cs.image_size)
        b = calibrate_corners_noncentral(mm, model="spline-axial", options=short)
        assert a.success and b.success
        q = np.stack(np.meshgrid(np.arange(20.0, 140.0, 10.0), np.arange(20.0, 100.0, 10.0)), -1).reshape(-1, 2)
        ra, oka = a.camera.rays(q)
        rb, okb = b.camera.rays(q)
        assert np.array_equal(oka, okb) and oka.any()
        np.testing.assert_allclose(rb.directions[oka], ra.directions[oka], atol=1e-6)  # measured 2.1e-8
        np.testing.assert_allclose(rb.origins[oka], 1e3 * ra.origins[oka], atol=1e-3)
        np.testing.assert_allclose(b.cam_from_target.t, 1e3 * a.cam_from_target.t, rtol=0, atol=1e-3)
        assert abs(a.rms_px - b.rms_px) < 1e-5 * a.rms_px + 1e-12

    def test_noisy(self, device, noisy):
        """0.2 px noise: the training error near the noise's (less the fitted share), the
        rays recovered to a few milliradians."""
        cs, poses, cal = noisy
        assert cal.success, cal.diagnosis
        M = sum(len(v.pixels) for v in cs.views)
        P = len(cal.camera.params) + 6 * len(cs.views)
        expected = 0.2 * np.sqrt(2.0 * (2 * M - P) / (2 * M))
        # measured 1.15x: the adjustment stops short of the least-squares minimum (slow
        # convergence along the line field's nearly free directions)
        assert 0.8 * expected < cal.rms_px < 1.25 * expected
        ang, _, _ = _ray_errors(cal, device, poses)
        assert np.sqrt(np.mean(ang ** 2)) < NOISY_RAD
        own = next(c for c in cal.candidates if c.chosen)
        assert own.model == "spline-axial" and own.train_rms_px == cal.rms_px

    def test_too_few_views(self, device, rng):
        cs, _ = _views(device, rng, n=1)
        cal = calibrate_corners_noncentral(cs, model="spline-axial", options=NoncentralOptions(central=CENTRAL))
        assert not cal.success and cal.status == "TOO_SPARSE" and cal.camera is None

    def test_calibrate_corners_entry(self, device, rng):
        """``raycam.calibrate_corners(model="spline-noncentral")`` is this route."""
        import raycam

        cs, _ = _views(device, rng, n=1)
        cal = raycam.calibrate_corners(cs, model="spline-noncentral", options=CENTRAL)
        assert not cal.success and cal.status == "TOO_SPARSE"
        with pytest.raises(ValueError, match="calibrate_corners: model must be one of .*spline-axial"):
            raycam.calibrate_corners(cs, model="spline-axal")

    def test_exceptions(self, device, rng):
        cs, _ = _views(device, rng, n=2)
        with pytest.raises(ValueError, match="calibrate_corners_noncentral: model must be one of"):
            calibrate_corners_noncentral(cs, model="spline")
        with pytest.raises(TypeError, match="calibrate_corners_noncentral: options must be a NoncentralOptions"):
            calibrate_corners_noncentral(cs, options=CENTRAL)
        with pytest.raises(ValueError, match="NoncentralOptions: knots must be"):
            NoncentralOptions(knots=1)
        with pytest.raises(ValueError, match="NoncentralOptions: smoothness"):
            NoncentralOptions(smoothness=-1.0)


class TestPixelPrior:
    def test_units(self, device):
        """The prior of a length change scales with 1 / length unit; a direction's does not."""
        p = PixelPrior(device, 100.0, 0.5, 1.0, free_axis=False)
        big = PixelPrior(scaled_lengths(device, 1e3), 100.0, 500.0, 1.0, free_axis=False)
        rng = np.random.default_rng(0)
        dp = 1e-3 * rng.normal(size=len(device.params))
        r1 = p.with_params(p.params + dp).regularisation()[0]
        dp2 = dp.reshape(-1, 4).copy()
        dp2[:, 3] *= 1e3
        r2 = big.with_params(big.params + dp2.ravel()).regularisation()[0]
        np.testing.assert_allclose(r2, r1, rtol=1e-9, atol=1e-12)

    def test_gauge(self, device):
        """A rotation about the axis and a shift along it (a gauge: no pixel changes) are
        charged by the gauge residuals; the Jacobian is the residuals' (linear)."""
        p = PixelPrior(device, 100.0, 0.5, 0.0, free_axis=False)
        c = device.control.copy()
        c[..., 3] += 0.01
        r, J = p.with_params(c.ravel()).regularisation()
        assert np.linalg.norm(r) > 1e-3
        np.testing.assert_allclose(J @ (c.ravel() - device.params), r, atol=1e-12)


def test_save_states_the_start_frame_and_reads_back(noise_free, tmp_path):
    """A non-central camera has no centre: the file names the central start's frame, and the
    camera and every view's pose come back from load_calibration."""
    from raycam import load_calibration

    cs, poses, cal = noise_free
    cal.save(tmp_path / "cam.json")
    back = load_calibration(tmp_path / "cam.json")
    assert "central calibration it started from" in back.frame and "its centre at the origin" not in back.frame
    q = np.array([[80.0, 60.0], [60.0, 50.0]])
    r0, ok0 = cal.camera.rays(q)
    r1, ok1 = back.camera.rays(q)
    assert ok0.all() and ok1.all()
    np.testing.assert_allclose(r1.directions, r0.directions, atol=1e-12)
    np.testing.assert_allclose(r1.origins, r0.origins, atol=1e-12)
    j = int(np.flatnonzero(cal.posed)[0])
    pose = back.pose(cal.view_names[j])
    np.testing.assert_allclose(pose.R, cal.cam_from_target.R[j], atol=1e-12)


class TestFreeAxis:
    """The axial spline's axis as 4 parameters of the adjustment (its tilt and offset)."""

    def test_axis_jacobian(self, device):
        """The 4 axis columns of the projection's Jacobian against central differences."""
        p = PixelPrior(device, 100.0, 0.5, 0.0, free_axis=True)
        assert p.free_axis and len(p.params) == len(device.params) + AXIS_PARAMS
        a = p.with_params(np.r_[device.params, 0.01, -0.02, 0.003, 0.002])  # off the reference axis
        q = np.array([[70.0, 50.0], [90.0, 65.0], [100.0, 40.0]])
        r, _ = a.rays(q)
        X = r.origins + 0.3 * r.directions
        pix, ok, _, J = a.project(X, return_jacobian=True)
        assert ok.all()
        np.testing.assert_allclose(pix, q, atol=1e-8)
        n = len(device.params)
        for i in range(AXIS_PARAMS):
            h = np.zeros(len(a.params))
            h[n + i] = 1e-6
            up = a.with_params(a.params + h).model.project(X, start=pix)[0]
            lo = a.with_params(a.params - h).model.project(X, start=pix)[0]
            np.testing.assert_allclose(J[:, :, n + i], (up - lo) / 2e-6, rtol=1e-5, atol=1e-5)

    def test_gauge_rows_are_rigid_motions(self, device):
        """The gauge rows charge the 6 rigid motions of lines and axis (full rank on them)."""
        p = PixelPrior(device, 100.0, 0.5, 0.0, free_axis=True)
        G = p._gauge_rows()[-6:]
        assert G.shape[1] == len(p.params) and np.linalg.matrix_rank(G, tol=1e-9 * np.abs(G).max()) == 6

    def test_axis_frame(self, device):
        """Re-expressed with its (tilted, offset) axis as z: the same lines and the same
        pixels, the poses moved with the frame."""
        a = PixelPrior(device, 100.0, 0.5, 0.0, free_axis=True).with_params(np.r_[device.params, 0.02, -0.01, 0.004, 0.001]).model
        R = np.eye(3)[None]
        t = np.array([[0.01, -0.02, 0.3]])
        b, Rb, tb = axis_frame(a, R, t)
        np.testing.assert_allclose(b.axis_direction, [0.0, 0.0, 1.0], atol=1e-15)
        np.testing.assert_allclose(b.axis_point, 0.0, atol=1e-15)
        q = np.array([[60.0, 50.0], [95.0, 70.0]])
        ra, _ = a.rays(q)
        rb, _ = b.rays(q)
        X = np.array([[0.02, 0.01, 0.0], [-0.03, 0.02, 0.0]])  # target points
        pa = a.project(X @ R[0].T + t[0])[0]
        pb = b.project(X @ Rb[0].T + tb[0])[0]
        np.testing.assert_allclose(pb, pa, atol=1e-8)
        Q = Rb[0] @ R[0].T
        np.testing.assert_allclose(rb.directions, ra.directions @ Q.T, atol=1e-12)
        # a line's points: b's origin is a's line point moved into the new frame
        o = ra.origins @ Q.T + (tb[0] - Q @ t[0])
        v = rb.origins - o
        np.testing.assert_allclose(v - np.sum(v * rb.directions, axis=1, keepdims=True) * rb.directions, 0.0,
                                   atol=1e-12)


def test_damping_floor_converges_near_the_truth(device):
    """Noise-free corners, the adjustment started near the truth (a smooth perturbation of the
    controls, 1e-3 in direction and 2e-4 in axis position, and of the poses): the line field's
    weakest directions have curvatures ~1e-11 of the diagonal's mean, which the default damping
    floors (Marquardt factor >= 1e-9, 1e-12 of the mean on the diagonal) turn into a linear
    crawl (measured 7.3e-10 px after 30 steps); ILL_CONDITIONED_DAMPING converges (1.8e-11 px
    in 25 steps) onto the exact rays."""
    from raycam.calib.corner_bundle import ILL_CONDITIONED_DAMPING, MIN_DAMPING, CornerTable, adjust
    from raycam.calib.corners_noncentral import with_corner_support

    cs, poses = _views(device, np.random.default_rng(5))
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    truth = with_corner_support(device, table.pixels)  # every corner in its domain
    rng = np.random.default_rng(1)
    # a smooth perturbation of the controls (a low-order field) and of the poses
    c = truth.control.copy()
    yy, xx = np.mgrid[0:c.shape[0], 0:c.shape[1]] / max(c.shape)
    for k in range(4):
        c[..., k] += (1e-3 if k < 3 else 2e-4) * (rng.normal() * xx + rng.normal() * yy + rng.normal() * xx * yy)
    prior = PixelPrior(truth, 60.0, 0.25, 0.0, observed=table.pixels).with_params(c.ravel())
    t = poses.t + 2e-4 * rng.normal(size=poses.t.shape)
    runs = {}
    for name, floor in (("default", MIN_DAMPING), ("ill", ILL_CONDITIONED_DAMPING)):
        runs[name] = adjust(prior, table, poses.R, t, max_iterations=30, tolerance=1e-15, min_damping=floor)
    rms = {k: float(np.sqrt(np.mean(r.errors_px ** 2))) for k, r in runs.items()}
    assert rms["ill"] < 1e-9 and rms["ill"] < 0.1 * rms["default"], rms
    # the exact rays, after the rigid motion of the board corners
    fit = runs["ill"]
    A, b = board_alignment(BOARD, fit.R, fit.t, poses.R, poses.t)
    q = np.stack(np.meshgrid(np.arange(40.0, 120.0, 8.0), np.arange(30.0, 90.0, 8.0)), -1).reshape(-1, 2)
    ang, dist, ok = line_errors(fit.model.model, device, q, A, b, 0.25)
    assert ok.all() and np.max(ang) < 1e-7 and np.max(dist) < 1e-8
    with pytest.raises(ValueError, match="adjust: min_damping must be in"):
        adjust(prior, table, poses.R, t, min_damping=0.0)


def test_smoothness_by_cross_validation(device):
    """The prior weight chosen by cross-validation over views: noise-free corners of a device
    the spline represents, a heavy weight (10 px per second difference, towards the ~1 px
    central start) holds out worse than none, and the setting names both scores."""
    cs, _ = _views(device, np.random.default_rng(5))
    opts = NoncentralOptions(knots=4, start="refit", smoothness_grid=(10.0, 0.0), central=CENTRAL, max_iterations=15)
    cal = calibrate_corners_noncentral(cs, model="spline-axial", options=opts)
    assert cal.success, cal.diagnosis
    own = next(c for c in cal.candidates if c.chosen)
    assert "smoothness=0 (cross-validated: 10: " in own.setting and ", 0: " in own.setting, own.setting
    assert own.smoothness == 0.0  # the field the CLI's line uncertainty and auto's refit read
    from raycam.cli.cmd_calibrate import _prior_weight

    assert _prior_weight(cal) == 0.0
    scores = dict(part.split(": ") for part in own.setting.split("(cross-validated: ")[1].rstrip(")").split(", "))
    assert float(scores["0"].split()[0]) < 0.5 * float(scores["10"].split()[0])
    assert np.isfinite(own.heldout_scored_rms_px) and own.heldout_unscored <= 0.05 * sum(len(v.pixels) for v in cs.views)
    with pytest.raises(ValueError, match="NoncentralOptions: smoothness_grid must be a non-empty tuple"):
        NoncentralOptions(smoothness_grid=())
    with pytest.raises(ValueError, match="NoncentralOptions: smoothness_grid"):
        NoncentralOptions(smoothness_grid=(0.1, -1.0))


@pytest.fixture(scope="module")
def pupil():
    """A physical axial device (its entrance pupil moves 1 cm along the axis), noise-free
    corners inside its image circle, and the central spline calibration of them."""
    from raycam.calib.corners import calibrate_corners

    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.01)
    cs, _ = _views(dev, np.random.default_rng(5))
    cen = calibrate_corners(cs, model="spline", options=replace(CENTRAL, spline_rule="lowest"))
    assert cen.success
    return cs, cen


class TestBaseStart:
    """start="central" (the default): the line field on the central spline's grid, on top of its
    rays (SplineNoncentral.from_central), so the adjustment begins at the central cost."""

    @pytest.mark.parametrize("model", ["spline-axial", "spline-noncentral"])
    def test_starts_at_the_central_fit_and_goes_down(self, pupil, model, tmp_path):
        """The start's reprojection equals the central fit's (the same rays, every line through
        the origin); the noise-free fit goes far below it (measured axial 0.0532 -> 6.9e-5 px)."""
        from raycam.calib.corners_noncentral import START_CHOICES, spline_start, with_corner_support

        cs, cen = pupil
        assert START_CHOICES[0] == NoncentralOptions().start == "central"
        start = with_corner_support(spline_start(cen.camera, model, 8, start="central"),
                                    np.concatenate([v.pixels for v in cs.views]))
        q = np.concatenate([v.pixels for v in cs.views])
        # its domain is the central spline's: the same grid and support
        assert start.grid == cen.camera.grid and np.array_equal(start.support, cen.camera.support)
        assert start.min_support <= cen.camera.min_support and start.in_domain(q).all()
        r, ok = start.rays(q)
        d, okc = cen.camera.unproject(q)
        assert ok.all() and okc.all()
        assert np.linalg.norm(np.cross(r.directions, d), axis=1).max() < 1e-9
        np.testing.assert_allclose(r.origins, 0.0, atol=1e-15)
        opts = NoncentralOptions(smoothness=0.0, central=CENTRAL, max_iterations=100)
        cal = calibrate_corners_noncentral(cs, model=model, options=opts, central_calibration=cen)
        assert cal.success, cal.diagnosis
        assert cal.camera.base is not None and "grid=central" in cal.candidates[-1].setting
        assert cal.rms_px < 0.01 * cen.rms_px, (cal.rms_px, cen.rms_px)
        from raycam import load_calibration

        cal.save(tmp_path / "cam.json")  # the base travels with the camera
        back = load_calibration(tmp_path / "cam.json")
        r0, ok0 = cal.camera.rays(q)
        r1, ok1 = back.camera.rays(q)
        assert back.camera.base is not None and np.array_equal(ok0, ok1) and ok0.all()
        np.testing.assert_allclose(r1.directions, r0.directions, atol=1e-12)
        np.testing.assert_allclose(r1.origins, r0.origins, atol=1e-12)

    def test_never_worse_than_the_start(self, device):
        """The pixel-grid device of this module is represented on the central grid only to
        ~1.2 px (its 4-knot field continued into the fisheye's dark corners, where the corners
        are), yet the fit does not end above its central start (measured 1.284 -> 1.242 px),
        while the "refit" start reaches 0.0025 px (test_noise_free)."""
        from raycam.calib.corners import calibrate_corners

        cs, _ = _views(device, np.random.default_rng(5))
        cen = calibrate_corners(cs, model="spline", options=replace(CENTRAL, spline_rule="lowest"))
        opts = NoncentralOptions(smoothness=0.0, central=CENTRAL, max_iterations=20)
        cal = calibrate_corners_noncentral(cs, model="spline-axial", options=opts, central_calibration=cen)
        assert cal.success and cal.rms_px <= cen.rms_px

    def test_options(self):
        with pytest.raises(ValueError, match="NoncentralOptions: start must be one of"):
            NoncentralOptions(start="pixels")


# ------------------------------------------------------------------ the null space (docs/noncentral_gauge.md)

def _base_device(kind):
    """A device the base mode holds exactly (benchmarks/bench_noncentral_start.py --exact): a
    Kannala-Brandt central spline's grid, its lines moved off it (directions by ~1e-2, the
    points by up to 5 cm x |q|^2), and that central spline (the route's start: zero controls)."""
    from raycam.models import KannalaBrandt, SplineCentral, SplineNoncentral

    base = SplineCentral.from_camera(KannalaBrandt(160, 120, 55.0, 55.0, 79.5, 59.5, k=(0.02, -0.01, 0.002, 0.0)), 6)
    g = base.grid
    a, b = np.meshgrid(np.arange(g.nx), np.arange(g.ny))
    qc = np.c_[g.x0 + (a.ravel() - 1) * g.hx, g.y0 + (b.ravel() - 1) * g.hy]
    r2 = np.sum(qc ** 2, axis=1)
    dh = 0.01 * np.c_[qc[:, 0] * qc[:, 1], 0.5 * r2, 0 * r2]
    if kind == "axial":
        start = SplineAxial.from_central(base, np.zeros(3), np.array([0.0, 0.0, 1.0]))
        c = np.c_[dh, 0.05 * r2]
    else:
        start = SplineNoncentral.from_central(base)
        c = np.c_[dh, 0.01 * np.c_[qc[:, 1], -qc[:, 0], 5 * r2]]
    return start.with_params(c.ravel()).with_support(None), start, base


def _depth_views(device, distances=(0.15, 0.25, 0.5), tilt_rad=0.6):
    """Noise-free corners of 10 views per board distance, the table and the true poses."""
    from raycam.calib.corner_bundle import CornerTable

    views, R, t = [], [], []
    for i, d in enumerate(distances):
        cs, poses = simulate_corner_views(device, 10, np.random.default_rng(5 + i), board=BOARD, distance=d,
                                          max_angle_rad=0.6, tilt_rad=tilt_rad, noise_px=0.0, min_corners=20)
        views += list(cs.views)
        R.append(poses.R)
        t.append(poses.t)
    table = CornerTable.from_views([v.pixels for v in views], [v.points for v in views])
    return table, np.concatenate(R), np.concatenate(t)


def _pixel_noncentral():
    from raycam.models import SplineNoncentral

    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=0.01)
    return SplineNoncentral.from_camera(dev, grid=4).with_support(None)


#: the exact gauges derived in docs/noncentral_gauge.md, by model and mode
GAUGES = {("axial", "base"): 1, ("noncentral", "base"): 3, ("axial", "pixel"): 3, ("noncentral", "pixel"): 8}


@pytest.mark.parametrize("kind,mode", list(GAUGES))
def test_null_space_at_the_truth(device, kind, mode):
    """At the truth, noise-free, boards at three distances: the derived exact gauges are null
    directions of the data Jacobian (controls and poses; no prior), the null space holds
    exactly them besides the directions of controls the corners barely touch (the rank drops
    by exactly their count when the gauge rows are appended, and the gap below the null space
    is clean), and what was tied before as if it were a gauge is seen by the data: in base mode
    the rotation of the camera frame, on any grid a single control's direction length."""
    if mode == "base":
        dev = _base_device(kind)[0]
    else:
        dev = device if kind == "axial" else _pixel_noncentral()
    table, R, t = _depth_views(dev)
    prior = PixelPrior(dev, 60.0, 0.25, 0.0, observed=table.pixels)
    J = prior.data_jacobian(table, R, t)
    Gd = prior.gauge_directions(R, t)
    assert len(Gd) == GAUGES[kind, mode]
    sv_max = np.linalg.norm(J, 2)
    assert np.linalg.norm(J @ Gd.T, axis=0).max() < 1e-11 * sv_max
    touched = np.any(J != 0.0, axis=0)
    s = np.linalg.svd(J[:, touched], compute_uv=False) / sv_max
    null = int(np.sum(s < NULL_RTOL))  # measured: the null space at <= 2.3e-16, the next at >= 2.9e-14
    assert null >= len(Gd) and s[len(s) - null - 1] > 10 * NULL_RTOL, s[len(s) - null - 2:len(s) - null + 1]
    rows = prior._global_gauge_rows()[:, :J.shape[1]]  # the rows that fix the exact gauges
    rows = np.c_[rows / np.tile(prior.output_scale(), dev.grid.n_controls), np.zeros((len(rows), J.shape[1] - rows.shape[1]))]
    s2 = np.linalg.svd(np.r_[J, rows][:, touched], compute_uv=False) / sv_max
    assert int(np.sum(s2 < NULL_RTOL)) == null - len(Gd)
    # not gauges: one control's direction along itself (a well-supported one), and in base mode a rotation
    k, n = dev.N_OUT, dev.grid.n_controls
    i = int(np.argmax(prior.model.with_support(table.pixels).support.ravel()))
    v = np.zeros(J.shape[1])
    v[k * i:k * i + 3] = dev.control_directions()[i] * prior.output_scale()[:3]
    assert np.linalg.norm(J @ v) > 1e-6 * sv_max * np.linalg.norm(v)
    if mode == "base":
        a = np.array([0.0, 0.0, 1.0])
        w = np.zeros((n, k))
        w[:, :3] = np.cross(a, dev.control_directions())
        if k == 6:
            w[:, 3:] = np.cross(a, dev.control[..., 3:].reshape(n, 3))
        v = np.r_[(w * prior.output_scale()).ravel(), np.c_[np.tile(a, (len(R), 1)), np.cross(a, t) / 0.25].ravel()]
        assert np.linalg.norm(J @ v) > 1e-6 * sv_max * np.linalg.norm(v)


def _determined_pixels(model, table, threshold=0.5):
    """Image pixels (every 3 px) all 16 of whose controls the corners support (B-spline weight
    sums >= threshold): where the data determine the lines (docs/noncentral_gauge.md)."""
    q = np.stack(np.meshgrid(np.arange(2.0, 160.0, 3.0), np.arange(2.0, 120.0, 3.0)), -1).reshape(-1, 2)
    m = model.with_support(table.pixels)
    g, ok = m.grid_coords(q)
    idx, _, _, inside = m.grid.weights(np.where(ok[:, None], g, [m.grid.x0, m.grid.y0]))
    return q[ok & inside & (m.support.ravel()[idx] >= threshold).all(axis=1)]


def _angles(camera, device, q, A, b):
    """Angles (rad, by atan2: arccos loses everything below 1.5e-8) between the device's rays
    and the camera's mapped by (A, b), and distances of the true rays' points at 0.25 m."""
    rt, okt = device.rays(q)
    re, oke = camera.rays(q)
    assert okt.all() and oke.all()
    de, oe = re.directions @ A.T, re.origins @ A.T + b
    ang = np.arctan2(np.linalg.norm(np.cross(de, rt.directions), axis=1), np.sum(de * rt.directions, axis=1))
    v = rt.origins + 0.25 * rt.directions - oe
    return ang, np.linalg.norm(v - np.sum(v * de, axis=1, keepdims=True) * de, axis=1)


@pytest.mark.parametrize("start", ["near", "route"])
def test_exact_rays_where_the_data_determine_the_lines(start):
    """Noise-free corners at three board distances of a device in the model's own family (base
    mode): the route's adjustment (no smoothness: the exact gauge fixed by its row, the data's
    null space tied where it is, corners_noncentral._fit) recovers the rays exactly where every
    control of a pixel is supported, from a start near the truth and from the route's start
    (zero controls on the central spline, the central spline's best poses). Measured: 9.6e-12 px,
    rays 1.0e-12 rad (max 2.8e-12) from the route's start; with the per-control rows of before,
    4.0e-6 px and 1.8e-7 rad."""
    from raycam.calib.corner_bundle import adjust
    from raycam.calib.corners_noncentral import _fit, _pixels_per_radian, with_corner_support

    dev, start_model, base = _base_device("axial")
    table, Rt, tt = _depth_views(dev)
    s0 = with_corner_support(start_model, table.pixels)
    central = adjust(base, table, Rt, tt, free_intrinsics=False, max_iterations=50)
    f_px, depth = _pixels_per_radian(base, table, central.R, central.t)
    R, t = central.R, central.t
    if start == "near":
        rng = np.random.default_rng(1)
        s0, R, t = s0.with_params(dev.params + 1e-4 * rng.normal(size=dev.params.size)), Rt, tt + 1e-5 * rng.normal(size=tt.shape)
    prior = PixelPrior(s0, f_px, depth, 0.0, observed=table.pixels)
    fit = _fit(prior, table, R, t, NoncentralOptions(smoothness=0.0, max_iterations=400))
    assert fit.model.null_dimension > 0  # the corners leave some border controls undetermined
    assert np.sqrt(np.mean(fit.errors_px ** 2)) < 1e-10
    q = _determined_pixels(s0, table)
    assert len(q) > 300
    A, b = board_alignment(BOARD, fit.R, fit.t, Rt, tt)
    ang, dist = _angles(fit.model.model, dev, q, A, b)
    assert ang.max() < 1e-9 and dist.max() < 1e-10, (ang.max(), dist.max())
