"""Non-central splines started from an axial parametric calibration (NoncentralOptions start="axial")."""

import numpy as np
import pytest

import raycam
from raycam.calib.corners import CornerOptions
from raycam.calib.corners_noncentral import (AxialStart, NoncentralOptions, PixelPrior, _start_samples,
                                             axial_spline_start, calibrate_corners_noncentral, first_fold_errors,
                                             spline_start)
from raycam.models import KannalaBrandt, KannalaBrandtAxial, SplineCentral
from raycam.sim.corner_views import simulate_corner_views

from _align import board_alignment, line_errors

# a lens whose pupil moves 20 mm over its field (mm), as tests/calib/test_corners_kb_axial.py's
K = dict(k=(0.01, -0.002, 0.0, 0.0))
TRUTH = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, e=(20.0, -3.0), **K)
CENTRAL = SplineCentral.from_camera(KannalaBrandt(640, 480, 250.0, 252.0, 321.0, 239.0, **K))


def _line_errors(camera, pixels):
    """(angles (rad), distances of TRUTH's origins from the camera's lines (mm)) at pixels both project."""
    r1, ok1 = camera.rays(pixels)
    r2, ok2 = TRUTH.rays(pixels)
    ok = ok1 & ok2
    d = r1.directions[ok]
    ang = np.arccos(np.clip(np.sum(d * r2.directions[ok], axis=1), -1.0, 1.0))
    v = r2.origins[ok] - r1.origins[ok]
    return ang, np.linalg.norm(v - np.sum(v * d, axis=1)[:, None] * d, axis=1), ok


@pytest.mark.parametrize("model", ["spline-axial", "spline-noncentral"])
def test_the_start_is_the_axial_camera(model):
    """The start's lines are the axial camera's to its B-spline representation (measured 2.1e-6 rad
    RMS, 4.6e-6 max, 8e-4 mm), where the central start's are the central camera's (the pupil's
    motion missing: 2 mm and more of a line's position)."""
    q = _start_samples(CENTRAL, None)[0]
    m = axial_spline_start(CENTRAL, TRUTH, model)
    assert m.axial == (model == "spline-axial") and m.base is not None
    np.testing.assert_array_equal(m.reference, m.control)  # the prior's reference is the start
    ang, dist, ok = _line_errors(m, q)
    assert ok.mean() > 0.99
    assert np.sqrt(np.mean(ang ** 2)) < 1e-5 and ang.max() < 3e-5 and dist.max() < 5e-3
    _, dist_c, _ = _line_errors(spline_start(CENTRAL, model, 8, start="central"), q)
    assert dist_c.max() > 2.0


def test_anchored_prior_charges_affine_changes():
    """The second differences leave an affine change of the controls free; the anchored prior
    (start="axial") charges it, so a large weight holds the start."""
    m = axial_spline_start(CENTRAL, TRUTH, "spline-axial")
    g = m.grid
    a, b = np.meshgrid(np.arange(g.nx), np.arange(g.ny))
    shift = np.zeros(m.control.shape)
    shift[..., 0] = 1e-3 * (a - b + 2.0)  # affine in the grid: no second difference
    moved = m.with_params(m.params + shift.ravel())
    r_free = PixelPrior(moved, 250.0, 500.0, 10.0, reference=m.params).regularisation()[0]
    r_anch = PixelPrior(moved, 250.0, 500.0, 10.0, reference=m.params, anchored=True).regularisation()[0]
    n_d2 = len(r_free) - len(PixelPrior(m, 250.0, 500.0, 10.0)._gauge_rows())
    assert np.abs(r_free[:n_d2]).max() < 1e-9
    np.testing.assert_allclose(r_anch[n_d2:n_d2 + shift.size], 10.0 * 250.0 * shift.ravel(), rtol=1e-12)


@pytest.fixture(scope="module")
def noisy():
    """0.2 px corners of 12 views, boards at 250 and 500 mm, and their true poses (R (V,3,3), t (V,3))."""
    rng = np.random.default_rng(11)
    views, R, t = [], [], []
    for d in (250.0, 500.0):
        cs, poses = simulate_corner_views(TRUTH, 6, rng, max_angle_rad=0.9, distance=d, noise_px=0.2)
        views += [(v.pixels, v.points) for v in cs.views]
        R.append(poses.R)
        t.append(poses.t)
    return views, np.concatenate(R), np.concatenate(t)


def _ray_error(cal, noisy) -> float:
    """RMS angle (rad) between the calibrated rays and the truth's on a 16 px grid, after the
    rigid motion mapping the calibrated board corners onto the true ones."""
    views, R, t = noisy
    posed = np.flatnonzero(cal.posed)
    A, b = board_alignment([views[j][1] for j in posed], cal.cam_from_target.R[posed], cal.cam_from_target.t[posed],
                           R[posed], t[posed])
    q = np.stack(np.meshgrid(np.arange(0.0, 640, 16.0), np.arange(0.0, 480, 16.0)), -1).reshape(-1, 2)
    ang, _, ok = line_errors(cal.camera, TRUTH, q, A, b, 500.0)
    assert ok.mean() > 0.5
    return float(np.sqrt(np.mean(ang ** 2)))


def test_axial_start_keeps_the_axial_fit(noisy):
    """The spline started from the Kannala-Brandt axial fit, its weight cross-validated, is as
    accurate as that fit (rays within 1.5x of its error against the truth; measured 2.15 against
    2.87 mrad), where the spline started from the central camera is several times worse
    (measured 9.25 mrad)."""
    views = noisy[0]
    central = CornerOptions(folds=3, candidates=("kannala-brandt", "spline"))
    ax = raycam.calibrate_corners(views, (640, 480), model="kannala-brandt-axial", options=central)
    assert ax.success
    opts = NoncentralOptions(start="axial", smoothness_grid=(1.0, 100.0), central=central)
    cal = calibrate_corners_noncentral(views, (640, 480), model="spline-axial", options=opts,
                                       axial_start=AxialStart(ax.camera, ax.cam_from_target.R, ax.cam_from_target.t))
    assert cal.success and cal.model == "spline-axial", cal.diagnosis
    assert cal.candidates[-1].setting.startswith("start=kannala-brandt-axial")
    e_ax, e_sp = _ray_error(ax, noisy), _ray_error(cal, noisy)
    e_cen = _ray_error(calibrate_corners_noncentral(views, (640, 480), model="spline-axial", options=NoncentralOptions(
        central=central)), noisy)
    assert e_sp < 1.5 * e_ax and e_cen > 2.0 * e_sp


def test_axial_start_needs_its_calibration(noisy):
    views = noisy[0]
    central = CornerOptions(folds=3, candidates=("kannala-brandt", "spline"))
    cen = raycam.calibrate_corners(views, (640, 480), model="spline", options=central)
    with pytest.raises(ValueError, match="first_fold_errors: start='axial' needs an axial_start"):
        first_fold_errors(views, (640, 480), cen, model="spline-axial", options=NoncentralOptions(start="axial"))
    with pytest.raises(ValueError, match="NoncentralOptions: start must be one of"):
        NoncentralOptions(start="kb")

