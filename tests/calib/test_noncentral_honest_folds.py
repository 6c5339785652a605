"""The folds of the axial-started splines are honest: each fold starts from, and is anchored to,
the axial calibration of its own training views (AxialStart.folds), so no held-out view enters
its reference, and ``auto`` does not take a lens of the Kannala-Brandt axial family for a spline."""

import numpy as np
import pytest

import raycam
from raycam.calib.corners import CornerOptions
from raycam.calib.corners_noncentral import AxialStart, NoncentralOptions, first_fold_errors
from raycam.models import KannalaBrandtAxial
from raycam.sim.corner_views import simulate_corner_views

# tests/calib/test_corners_noncentral_axial_start.py's lens: the pupil moves 20 mm over its field (mm)
TRUTH = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, e=(20.0, -3.0), k=(0.01, -0.002, 0.0, 0.0))
FOLDS = 3
CENTRAL = CornerOptions(folds=FOLDS, candidates=("kannala-brandt", "spline"))
SIZE = (640, 480)


@pytest.fixture(scope="module")
def views():
    """0.2 px corners of 12 views of TRUTH, boards at 250 and 500 mm (the axial-start test's)."""
    rng = np.random.default_rng(11)
    out = []
    for d in (250.0, 500.0):
        cs, _ = simulate_corner_views(TRUTH, 6, rng, max_angle_rad=0.9, distance=d, noise_px=0.2)
        out += [(v.pixels, v.points) for v in cs.views]
    return out


def _calibration(views, model, only=None) -> AxialStart:
    """The ``model`` calibration of ``views`` (of the views ``only`` alone, the others' poses
    NaN), as an AxialStart (camera, poses) over all of them."""
    idx = np.arange(len(views)) if only is None else np.asarray(only)
    cal = raycam.calibrate_corners([views[j] for j in idx], SIZE, model=model, options=CENTRAL)
    assert cal.success, cal.diagnosis
    R, t = np.full((len(views), 3, 3), np.nan), np.full((len(views), 3), np.nan)
    R[idx], t[idx] = cal.cam_from_target.R, cal.cam_from_target.t
    return AxialStart(cal.camera, R, t)


def _axial(views, only=None) -> AxialStart:
    return _calibration(views, "kannala-brandt-axial", only)


@pytest.mark.parametrize("start", ["axial", "central"])
def test_a_folds_reference_does_not_see_its_heldout_views(views, start):
    """Moving the corners of one held-out view of fold 0 (view 0, by 1 px) leaves the fold's
    errors at its other held-out views unchanged with the fold's own start (the axial or the
    central spline calibration of its training views), where the start fitted on every view
    (the old folds) moves them: its reference saw the moved view."""
    fold_of = np.arange(len(views)) % FOLDS
    own = "kannala-brandt-axial" if start == "axial" else "spline"
    folds = {k: _calibration(views, own, np.flatnonzero(fold_of != k)) for k in range(FOLDS)}
    moved = list(views)
    moved[0] = (views[0][0] + np.array([1.0, -0.5]), views[0][1])
    opts = NoncentralOptions(start=start, smoothness=10.0, central=CENTRAL)
    others = np.isin(np.arange(len(views)), np.flatnonzero(fold_of == 0)[1:])

    def errors(corners, honest):
        # the central start (the axial start's samples) fitted on these corners, every view
        cen = raycam.calibrate_corners(corners, SIZE, model="spline", options=CENTRAL)
        ax = _axial(corners) if start == "axial" else None
        e, view = first_fold_errors(corners, SIZE, cen, model="spline-axial", options=opts, axial_start=ax,
                                    fold_starts=folds if honest else None)
        return e[others[view]]

    e0, e1 = errors(views, True), errors(moved, True)
    assert np.isfinite(e0).all() and len(e0) > 100
    # what is left moves with the central start refitted on the moved corners: the prior's units
    # (pixels per radian, depth) and the held-out poses' start (measured 2.5e-6 / 1.7e-5 px)
    np.testing.assert_allclose(e1, e0, rtol=0, atol=1e-4)
    # the test can fail: the start fitted on every view moves them (measured 0.011 / 0.028 px)
    assert np.abs(errors(moved, False) - errors(views, False)).max() > 3e-3


def test_a_fold_start_that_saw_its_heldout_views_is_refused(views):
    """A fold's calibration must pose exactly its training views: the calibration of every view
    given as a fold's is refused, naming axial_start."""
    cen = raycam.calibrate_corners(views, SIZE, model="spline", options=CENTRAL)
    ax = _axial(views)
    with pytest.raises(ValueError, match=r"fold_starts\[0\] must pose exactly the training views"):
        first_fold_errors(views, SIZE, cen, model="spline-axial", options=NoncentralOptions(start="axial", central=CENTRAL),
                          axial_start=ax, fold_starts={k: ax for k in range(FOLDS)})


def test_auto_keeps_the_axial_lens_parametric(views):
    """``auto`` on the lens of the Kannala-Brandt axial family chooses that model: its splines
    start from it (each fold from its own fold's fit) and are not clearly better than it (with
    the folds keeping the fit on every view, auto chose spline-axial "clearly better" by 4.2
    paired standard errors: benchmarks/RESULTS.md, section w-splkb)."""
    cal = raycam.calibrate_corners(views, SIZE)
    assert cal.success and cal.model == "kannala-brandt-axial", cal.diagnosis
    nc = [c for c in cal.candidates if c.model in ("spline-axial", "spline-noncentral")]
    assert len(nc) == 2 and all(c.setting.startswith("start=kannala-brandt-axial") for c in nc), nc
    assert all(not c.chosen and (c.state == "screened" or c.note.startswith("not clearly better than "
                                                                              "kannala-brandt-axial")) for c in nc), nc
