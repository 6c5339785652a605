"""The cross-validation's fold budget (raycam.calib.corners.FOLD_ITERATIONS): the training
adjustment of each fold gets at most that many iterations, and a fold that stops early scores
the same held-out errors as one run to convergence within the noise."""

from __future__ import annotations

import numpy as np

import raycam.calib.corners as corners
from raycam.calib.corner_bundle import CornerTable
from raycam.calib.corners import FOLD_ITERATIONS, CornerOptions, _cross_validate, _fit_model, equidistant_start
from raycam.models import PinholeBrown
from raycam.sim.corner_views import board_points, simulate_corner_views

PINHOLE = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))


def _fit(seed=3, views=8):
    cs, _ = simulate_corner_views(PINHOLE, views, np.random.default_rng(seed), board=board_points(8, 6, 20.0),
                                  noise_px=0.3, min_corners=40, distance=400.0, max_angle_rad=0.35)
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points / 100.0 for v in cs.views])
    kb, R, t = equidistant_start(table, 640, 480)
    assert np.all(np.isfinite(R))
    opts = CornerOptions()
    return table, _fit_model(corners._start_for("opencv5", kb), table, R, t, opts), opts


def test_fold_budget_reaches_the_training_adjustment(monkeypatch):
    table, fit, opts = _fit()
    budgets = []
    real = corners.adjust

    def recording(model, tab, R, t, **kw):
        if kw.get("free_poses", True) and kw.get("free_intrinsics", True):
            budgets.append(kw["max_iterations"])
        return real(model, tab, R, t, **kw)

    monkeypatch.setattr(corners, "adjust", recording)
    fold_of = np.arange(table.n_views) % 4
    _cross_validate(fit, table, fold_of, opts, 7)
    assert budgets == [7] * 4
    budgets.clear()
    _cross_validate(fit, table, fold_of, opts)  # the non-central route's call: its own budget
    assert budgets == [opts.max_iterations] * 4
    budgets.clear()
    _cross_validate(fit, table, fold_of, opts, 10 * opts.max_iterations)  # never above the option
    assert budgets == [opts.max_iterations] * 4


def test_fold_budget_leaves_the_heldout_errors():
    """Warm-started from the fit on all views, FOLD_ITERATIONS are enough: the held-out errors of
    a 0.3 px set agree with the unlimited folds far below their noise."""
    table, fit, opts = _fit()
    fold_of = np.arange(table.n_views) % 4
    e_cap = _cross_validate(fit, table, fold_of, opts, FOLD_ITERATIONS)
    e_full = _cross_validate(fit, table, fold_of, opts)
    assert np.all(np.isfinite(e_cap)) and 0.2 < np.sqrt(np.mean(e_full ** 2)) < 1.0
    assert abs(np.sqrt(np.mean(e_cap ** 2)) - np.sqrt(np.mean(e_full ** 2))) < 1e-3
    # a budget of one iteration is not enough: the check above can fail
    e_one = _cross_validate(fit, table, fold_of, opts, 0)
    assert np.abs(e_one - e_full).max() > 1e-6
