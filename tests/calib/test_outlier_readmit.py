"""A corner the start fit flags is a gross outlier only if the candidate that predicts best,
fitted without it, does not fit it either (:func:`raycam.calib.corners.readmitted`): the central
start's systematic misfit of a lens whose pupil moves is no outlier; shifted corners still are."""

from __future__ import annotations

import numpy as np
import pytest

import raycam
from raycam.calib.corner_bundle import CornerTable
from raycam.calib.corners import gross_outliers, readmitted
from raycam.sim.corner_views import simulate_corner_views
from test_corners_kb_axial import TRUTH, _noisy, views_mm  # noqa: F401 (fixture)
from test_unseen_outliers import _shifted

READMITTED = "corner(s) the start flagged as gross outliers fit kannala-brandt-axial"


@pytest.fixture(scope="module")
def noisy(views_mm):
    """The 20 mm pupil capture (boards at 250 and 500 mm) with 0.2 px noise, as named views."""
    return [{"name": f"view{j}", "pixels": q, "points": X}
            for j, (q, X) in enumerate(_noisy(views_mm, np.random.default_rng(3)))]


def test_the_misfit_is_kept_and_used_by_the_winner(noisy):
    """Clean corners: the central start flagged an edge corner (the note says it was re-judged,
    so this test fails if nothing was flagged); kannala-brandt-axial fits it, so auto warns nothing
    and every candidate, the winner too, is fitted and scored on every corner."""
    cal = raycam.calibrate_corners(noisy, (640, 480))
    assert cal.success and cal.model == "kannala-brandt-axial", cal.diagnosis
    assert READMITTED in cal.diagnosis, cal.diagnosis
    assert "CORNERS_REJECTED" not in cal.warnings and cal.rejected == ()
    total = sum(len(v["pixels"]) for v in noisy)
    scored = [c for c in cal.candidates if c.state == "scored"]
    assert all(c.heldout_rejected == 0 and c.heldout_total == total for c in scored)
    won = next(c for c in cal.candidates if c.chosen)
    assert won.heldout_scored == total
    # every corner in the winner's training fit: its residuals are those of a fit to all of them
    assert np.isfinite(cal.rms_px) and cal.rms_px < 0.35


def test_shifted_corners_on_it_are_still_rejected(noisy):
    """3 % of the corners shifted 5-50 px: no model fits them, so they stay out (and named), and
    only they: the clean edge corner is still kept; every candidate leaves out the same corners."""
    bad_views, bad = _shifted(noisy, 0.03, np.random.default_rng(7))
    cal = raycam.calibrate_corners(bad_views, (640, 480))
    assert cal.success and cal.model == "kannala-brandt-axial", cal.diagnosis
    assert "CORNERS_REJECTED" in cal.warnings
    n = int(sum(np.count_nonzero(m) for m in cal.rejected))
    total_bad = sum(len(i) for i in bad.values())
    assert 0.9 * total_bad <= n <= total_bad
    for v, m in zip(bad_views, cal.rejected):
        assert set(np.flatnonzero(m).tolist()) <= set(bad[v["name"]].tolist()), v["name"]
    assert all(c.heldout_rejected == n for c in cal.candidates if c.state == "scored")
    np.testing.assert_allclose(cal.camera.e[0], TRUTH.e[0], rtol=0.1)


def test_readmitted_keeps_only_what_the_model_fits():
    """Under the true camera (its poses), the corners a central model's misfit flagged are
    re-admitted and the shifted ones are not; the share limit does not apply (every flagged
    corner is judged: with it, an eighth of them high would re-admit them all)."""
    rng = np.random.default_rng(5)
    cs, poses = simulate_corner_views(TRUTH, 6, rng, noise_px=0.2, max_angle_rad=0.9, distance=300.0)
    table = CornerTable.from_views([v.pixels for v in cs.views], [v.points for v in cs.views])
    q = table.pixels.copy()
    shifted = rng.choice(len(q), len(q) // 8, replace=False)  # more than GROSS_MAX_SHARE
    a = rng.uniform(0, 2 * np.pi, len(shifted))
    q[shifted] += rng.uniform(5, 50, (len(shifted), 1)) * np.c_[np.cos(a), np.sin(a)]
    table = CornerTable(q, table.points, table.view, table.n_views)
    gross = np.zeros(len(q), bool)
    gross[shifted] = True
    gross[rng.choice(np.setdiff1d(np.arange(len(q)), shifted), 10, replace=False)] = True  # clean but flagged
    back = readmitted(gross, TRUTH, table, poses.R, poses.t, 2.0)
    assert not back[shifted].any()
    assert back[gross].sum() == 10 and not back[~gross].any()
    # the start's own rule with its share limit flags none of these (an eighth is too many)
    _, _, e = raycam.calib.corners._pose_views(TRUTH, table, poses.R, poses.t, loss="huber")
    assert not gross_outliers(e, table.pixels, table.view).any()
