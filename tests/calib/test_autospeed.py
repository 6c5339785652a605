"""Work ``model="auto"`` no longer does (issue 10, "Speed"; w-autospeed, session 14), each shown to
change no answer: the adjustment's returned errors are those of a fresh pass at its result, and a
capture whose central spline fails does not screen the non-central splines that start from it."""

from __future__ import annotations

import numpy as np
import pytest

import raycam
from raycam.calib import corner_bundle as cb
from raycam.calib.corners import CornerOptions
from raycam.models import KannalaBrandt, PinholeBrown
from raycam.sim.corner_views import simulate_corner_views, simulate_shifted_corner_views

PINHOLE = PinholeBrown(640, 480, 500.0, 500.0, 319.5, 239.5, dist=(0.0,) * 5)


def _table(camera, n, noise, seed=0):
    cs, poses = simulate_corner_views(camera, n, np.random.default_rng(seed), noise_px=noise, max_angle_rad=0.35)
    return cb.CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views]), poses


@pytest.mark.parametrize("loss", ["squared", "huber", "cauchy"])
@pytest.mark.parametrize("iterations", [1, 3, 100])
def test_adjust_errors_are_a_fresh_pass_at_its_result(loss, iterations):
    # the errors come from the accepted step's cost-only pass (no pass after the last step): the
    # same numbers, bit for bit, as a new pass at the returned model and poses, whatever the loss
    table, poses = _table(PINHOLE, 6, 0.5)
    start = PinholeBrown(640, 480, 520.0, 490.0, 310.0, 250.0, dist=(0.05, 0.0, 0.0, 0.0, 0.0))
    res = cb.adjust(start, table, poses.R, poses.t, loss=loss, max_iterations=iterations)
    assert res.iterations >= 1 and (iterations == 100) == res.converged
    fresh = cb._evaluate(res.model, table, res.R, res.t, "squared", 2.0, False)
    assert np.array_equal(res.errors_px, fresh[1])
    if loss == "squared":
        assert res.cost == fresh[0]


def test_adjust_without_iterations_and_without_a_step_returns_the_start():
    table, poses = _table(KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0), 4, 0.0)
    cam = KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0)
    zero = cb.adjust(cam, table, poses.R, poses.t, max_iterations=0)
    assert zero.iterations == 0 and not zero.converged and zero.model is cam
    assert np.array_equal(zero.errors_px, cb._evaluate(cam, table, poses.R, poses.t, "squared", 2.0, False)[1])
    # nothing free: no step lowers the cost, none is accepted, the start's errors are returned
    fixed = cb.adjust(cam, table, poses.R, poses.t, free_intrinsics=False, free_poses=False, max_iterations=5)
    assert fixed.iterations == 0 and fixed.converged and fixed.errors_px.max() < 1e-9
    assert np.array_equal(fixed.errors_px, zero.errors_px) and np.isclose(fixed.cost, zero.cost, rtol=1e-9, atol=1e-18)


def test_a_failed_central_spline_skips_the_noncentral_screens():
    # boards rotated 0.4 rad and only shifted: the central geometry fails (BOARD_PLANES_PARALLEL), and
    # the non-central splines, which start from the central spline's calibration, would return
    # that failure: they are not screened (before: 30 s of one-fold screens for the same status)
    cs, _ = simulate_shifted_corner_views(PINHOLE, 10, np.random.default_rng(0), noise_px=0.2,
                                          rotvec_rad=(0.0, -0.4, 0.1), max_angle_rad=0.35)
    opts = CornerOptions(candidates=("unified-nodist", "spline", "spline-axial", "spline-noncentral"))
    cal = raycam.calibrate_corners(cs, options=opts)
    assert cal.status == "BOARD_PLANES_PARALLEL", cal.diagnosis
    nc = {sc.model: sc for sc in cal.candidates if sc.model in ("spline-axial", "spline-noncentral")}
    assert set(nc) == {"spline-axial", "spline-noncentral"}
    for sc in nc.values():
        assert sc.state == "not applicable" and "central spline it starts from failed (BOARD_PLANES_PARALLEL)" \
            in sc.note, sc.note


def test_an_ordinary_capture_still_screens_them():
    cs, _ = simulate_corner_views(PINHOLE, 8, np.random.default_rng(1), noise_px=0.2, max_angle_rad=0.35)
    cal = raycam.calibrate_corners(cs, options=CornerOptions(candidates=("opencv5", "spline", "spline-axial")))
    assert cal.success
    ax = next(sc for sc in cal.candidates if sc.model == "spline-axial")
    assert ax.state in ("screened", "scored"), (ax.state, ax.note)
