"""``calibrate_corners(model="auto")`` beyond the central models: the non-central splines and
the per-pixel model as candidates, their screens, and the report listing every candidate."""

from __future__ import annotations

import json

import numpy as np
import pytest

import raycam
import raycam.sim as sim
from raycam.calib.corners import AUTO_MODELS, CORNER_MODELS, DEFAULT_CANDIDATES, CornerOptions, calibrate_corners
from raycam.calib.selection import heldout_uncovered, views_covering
from raycam.capture.observations import CornerSet
from raycam.models import PinholeBrown, SplineAxial
from raycam.sim.corner_views import board_points, simulate_corner_views

PINHOLE = PinholeBrown(640, 480, 500.0, 505.0, 322.0, 238.0, dist=(-0.2, 0.05, 0.001, -0.001, 0.0))
#: a board larger than the small devices' field, so that every view covers the image
WIDE_BOARD = board_points(20, 15, 0.03)
#: corners this close to the image border are dropped (the non-central spline's support
#: needs neighbours in the other views' corners, which the very border lacks)
BORDER_PX = 10.0


def _axial_device(pupil_shift: float):
    """An axial camera (160 x 120, 100 deg) that a SplineAxial represents exactly: the spline
    fitted to a fisheye whose entrance pupil moves ``pupil_shift`` (m) along the axis; 0 makes
    it central."""
    dev = sim.device("fisheye-noncentral", width=160, height=120, fov_deg=100.0, pupil_shift=pupil_shift)
    return SplineAxial.from_camera(dev, np.zeros(3), np.array([0.0, 0.0, 1.0]), grid=4).with_support(None)


def _dense_views(device, n, rng, noise_px=0.2):
    cs, _ = simulate_corner_views(device, n, rng, board=WIDE_BOARD, distance=0.25, max_angle_rad=0.6,
                                  tilt_rad=0.6, noise_px=noise_px, min_corners=20)
    hi = np.array([device.width - 1.0, device.height - 1.0]) - BORDER_PX
    keep = [np.all((v.pixels >= BORDER_PX) & (v.pixels <= hi), axis=1) for v in cs.views]
    return CornerSet.from_arrays([v.pixels[k] for v, k in zip(cs.views, keep)],
                                 [v.points[k] for v, k in zip(cs.views, keep)], image_size=cs.image_size, units="m")


def _table(cs):
    px = np.concatenate([v.pixels for v in cs.views])
    view = np.concatenate([np.full(len(v.pixels), j) for j, v in enumerate(cs.views)])
    return px, view


# ------------------------------------------------------------------------------ screens

def test_views_covering_and_uncovered_are_exact():
    """Two square views and a third far away: which corners each view's hull covers, and which
    held-out corners fewer than two training views see."""
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    px = np.r_[sq, sq + [5, 0], sq + [100, 100], [[5.0, 5.0]]]
    view = np.r_[[0] * 4, [1] * 4, [2] * 4, [0]]
    cover = views_covering(px, view, 3)
    assert cover.shape == (3, 13)
    assert cover[0, 12] and cover[1, 12] and not cover[2, 12]  # (5, 5) inside views 0 and 1
    assert cover[2, 8:12].all() and not cover[:2, 8:12].any()  # the far view covers only itself
    # one view per fold: view 0's centre corner is seen by view 1 only (view 2 is elsewhere)
    un = heldout_uncovered(px, view, np.arange(3), min_views=1)
    assert not un[12] and un[8:12].all()
    assert heldout_uncovered(px, view, np.arange(3), min_views=2)[12]
    # collinear corners cover nothing (no hull), and raise nothing
    line = np.c_[np.arange(5.0), np.zeros(5)]
    assert not views_covering(line, np.zeros(5, int), 1).any()


# ------------------------------------------------------------------------------ auto

def test_options():
    assert CornerOptions().candidates == DEFAULT_CANDIDATES == AUTO_MODELS
    assert set(AUTO_MODELS) - set(CORNER_MODELS) == {"kannala-brandt-axial", "spline-axial", "spline-noncentral", "per-pixel"}
    with pytest.raises(ValueError, match="CornerOptions: candidates must name at least one central model"):
        CornerOptions(candidates=("spline-axial", "per-pixel"))
    with pytest.raises(ValueError, match="CornerOptions: candidates must name at least one central model"):
        CornerOptions(candidates=("kannala-brandt-axial",))
    with pytest.raises(ValueError, match="CornerOptions: candidates must be one of"):
        CornerOptions(candidates=("spline", "per-pixels"))


@pytest.fixture(scope="module")
def pinhole_auto():
    cs, _ = simulate_corner_views(PINHOLE, 12, np.random.default_rng(3), board=board_points(10, 10, 20.0),
                                  noise_px=0.2, min_corners=60, distance=450.0, max_angle_rad=0.35)
    return cs, calibrate_corners(cs, options=CornerOptions(candidates=AUTO_MODELS))


def test_auto_lists_every_candidate(pinhole_auto, tmp_path, capsys):
    """A central camera from sparse boards: the per-pixel candidate cannot project every
    held-out corner, and the non-central splines predict their first fold no better than the
    central model, so all three are screened (not fitted), each with its reason; the report,
    summary and CLI list every candidate with its fields."""
    cs, cal = pinhole_auto
    assert cal.success and cal.model in CORNER_MODELS
    models = [c.model for c in cal.candidates]
    assert set(models) == set(AUTO_MODELS) and models[-3:] == ["spline-axial", "spline-noncentral", "per-pixel"]
    total = cs.n_corners
    for c in cal.candidates:
        assert c.heldout_total == total and c.state in ("scored", "screened")
        assert c.chosen == (c.note == "")
        if c.state == "scored":
            assert c.heldout_scored == total - c.heldout_unscored and np.isfinite(c.heldout_se_px) and c.time_s > 0
    extra = {c.model: c for c in cal.candidates[-3:]}
    for c in extra.values():
        assert c.state == "screened" and c.time_s < 5
    pp = extra["per-pixel"]
    assert pp.heldout_unscored > 0 and pp.heldout_rms_px == np.inf and f"of {total} held-out corners" in pp.note
    assert "fewer than 2 training views" in pp.note
    for m in ("spline-axial", "spline-noncentral"):
        c = extra[m]
        assert c.heldout_unscored == 0 and np.isnan(c.heldout_rms_px) and c.setting == "grid=central"
        assert "predicts that fold's 3 held-out views no better than" in c.note, c.note
        assert "the other 4 folds not run" in c.note
    rep = json.loads(json.dumps(cal.report()))
    assert [r["label"] for r in rep["candidates"]] == [c.label for c in cal.candidates]
    r = rep["candidates"][-1]
    assert r["state"] == "screened" and r["heldout_total"] == total and r["heldout_scored"] == 0 and r["note"]
    assert all("time_s" in r and "heldout_se_px" in r for r in rep["candidates"])
    assert "spline-axial (grid=central) screened" in cal.summary()
    # the CLI (the default candidates: all of them) prints one line per candidate
    from raycam.cli import main
    from raycam.io.corners import save_corners

    save_corners(tmp_path / "c.json", cs)
    main(["calibrate", "--corners", str(tmp_path / "c.json"), "--out", str(tmp_path / "out")])
    text = capsys.readouterr().out
    for c in cal.candidates:
        assert c.model in text
    assert "screened (not calibrated)" in text and "not requested" not in text
    assert text.count("screened (not fitted on all views)") == 2
    assert "+-" in text and f"/{total}" in text
    rep = json.loads((tmp_path / "out" / "report.json").read_text())
    assert [r["model"] for r in rep["candidates"]][-3:] == ["spline-axial", "spline-noncentral", "per-pixel"]
    assert [r["state"] for r in rep["candidates"]][-3:] == ["screened"] * 3


def test_central_device_keeps_a_central_model():
    """A central device seen densely: the non-central splines are either screened by their
    first fold or cross-validated and refused by the paired rule; a central model is chosen and
    each non-central note says which, with its numbers."""
    dev = _axial_device(0.0)
    cs = _dense_views(dev, 8, np.random.default_rng(5))
    opts = CornerOptions(candidates=("kannala-brandt", "spline", "spline-axial", "spline-noncentral"))
    cal = calibrate_corners(cs, options=opts)
    assert cal.success and cal.model in ("kannala-brandt", "spline")
    for c in [c for c in cal.candidates if c.model in ("spline-axial", "spline-noncentral")]:
        assert c.state in ("screened", "scored") and c.heldout_unscored == 0, c.note
        assert ("no better than" in c.note if c.state == "screened" else
                "not clearly better than" in c.note and "paired standard errors" in c.note), c.note


def test_noncentral_device_chooses_the_axial_spline():
    """An axial device (its pupil moves 1 cm) seen densely with 0.2 px noise: the axial spline
    passes its one-fold screen, is fitted and cross-validated, predicts clearly better than the
    chosen central model (by more than one standard error paired over the held-out views), and
    is returned."""
    dev = _axial_device(0.01)
    cs = _dense_views(dev, 8, np.random.default_rng(5))
    cal = calibrate_corners(cs, options=CornerOptions(candidates=("kannala-brandt", "spline", "spline-axial")))
    assert cal.success, cal.diagnosis
    assert cal.model == "spline-axial" and isinstance(cal.camera, SplineAxial) and cal.posed.all()
    nc = next(c for c in cal.candidates if c.model == "spline-axial")
    assert cal.candidates[-1].model == "per-pixel" and cal.candidates[-1].state == "not requested"
    assert nc.chosen and nc.state == "scored" and nc.heldout_unscored == 0 and nc.heldout_total == cs.n_corners
    central = [c for c in cal.candidates if c.model in CORNER_MODELS]
    best = min(c.heldout_rms_px for c in central)
    assert best - nc.heldout_rms_px > nc.heldout_se_px  # clear even unpaired here
    assert all(not c.chosen and c.note for c in central) and sum(c.chosen for c in cal.candidates) == 1
    assert "chosen by cross-validated held-out error, clearly better than" in cal.diagnosis
    assert "paired standard errors" in cal.diagnosis
    # measured: 0.309 px held-out (Kannala-Brandt 0.365; the noise's share ~0.28)
    assert nc.heldout_rms_px < 0.33


def test_auto_starts_the_noncentral_splines_from_its_own_fits(monkeypatch):
    """``auto`` hands the non-central route the central spline calibration built from its own
    fits (not a second run of the central route): the same camera and poses as
    ``model="spline"`` with the central candidates, computed once for both splines."""
    import raycam.calib.corners_noncentral as cn

    dev = _axial_device(0.01)
    cs = _dense_views(dev, 8, np.random.default_rng(5))
    opts = CornerOptions(candidates=("kannala-brandt", "spline", "spline-axial", "spline-noncentral"))
    seen, run = [], cn.calibrate_corners_noncentral
    central_runs = []

    def spy(*a, central_calibration=None, **k):
        seen.append(central_calibration)
        return run(*a, central_calibration=central_calibration, **k)

    real_cc = cn.calibrate_corners

    def count(*a, **k):
        central_runs.append(k.get("model"))
        return real_cc(*a, **k)

    monkeypatch.setattr(cn, "calibrate_corners_noncentral", spy)
    monkeypatch.setattr(cn, "calibrate_corners", count)
    cal = calibrate_corners(cs, options=opts)
    assert cal.success and len(seen) == 2 and seen[0] is seen[1] and central_runs == []
    ref = calibrate_corners(cs, model="spline", options=CornerOptions(candidates=("kannala-brandt", "spline")))
    cen = seen[0]
    assert cen.model == ref.model == "spline" and cen.status == ref.status
    np.testing.assert_array_equal(cen.camera.params, ref.camera.params)
    np.testing.assert_array_equal(cen.cam_from_target.R, ref.cam_from_target.R)
    np.testing.assert_array_equal(cen.cam_from_target.t, ref.cam_from_target.t)
    assert cen.rms_px == ref.rms_px and cen.warnings == ref.warnings
    assert [c.label for c in cen.candidates if c.chosen] == [c.label for c in ref.candidates if c.chosen]

# ------------------------------------------------------------------------------ per-pixel scored

@pytest.fixture(scope="module")
def repeated_shots():
    """A static camera shooting each of 6 board poses 3 times (noise-free, so the shots' corners
    coincide; the second and third shots each miss one inner corner, since identical views are
    refused as one image given twice): every held-out corner lies in the corner hull of 2
    training views of its fold, so the per-pixel coverage screen passes."""
    cs0 = _dense_views(_axial_device(0.0), 6, np.random.default_rng(5), noise_px=0.0)
    pixels, points = [], []
    for shot in range(3):
        for v in cs0.views:
            keep = np.ones(len(v.pixels), bool)
            if shot:
                keep[len(v.pixels) // 2 + shot] = False
            pixels.append(v.pixels[keep])
            points.append(v.points[keep])
    return CornerSet.from_arrays(pixels, points, image_size=cs0.image_size, units="m")


def test_per_pixel_candidate_is_calibrated_and_scored(repeated_shots):
    """Where the screen passes the per-pixel model is calibrated per fold (from the fold's central
    fit) and scored on the held-out corners with the central candidates' protocol; the corners at
    the boards' edges lie outside its calibrated region (unprojectable), so it is not chosen."""
    cs = repeated_shots
    cal = calibrate_corners(cs, options=CornerOptions(candidates=("kannala-brandt", "per-pixel")))
    assert cal.success and cal.model == "kannala-brandt"
    pp = next(c for c in cal.candidates if c.model == "per-pixel")
    kb = next(c for c in cal.candidates if c.model == "kannala-brandt")
    assert pp.state == "scored" and pp.setting == "step=4" and pp.heldout_total == cs.n_corners
    assert 0 < pp.heldout_unscored < cs.n_corners / 2 and pp.heldout_rms_px == np.inf
    assert 0 < pp.heldout_scored_rms_px < 1.0 and np.isfinite(pp.heldout_se_px) and pp.time_s > 0
    assert pp.n_params > 500 and not pp.chosen
    assert pp.note == f"{pp.heldout_unscored} of {cs.n_corners} held-out corners unprojectable (held-out inf)"
    assert kb.chosen and kb.heldout_unscored == 0


def test_per_pixel_candidate_returned_when_it_wins(repeated_shots, monkeypatch):
    """Where it predicts best (forced here: the rule is the central candidates' own), the result
    is the per-pixel camera of all views, a GenericCamera in its start's frame, every view posed
    on pixel error with its rays fixed."""
    import raycam.calib.corners as corners
    from raycam.models import GenericCamera

    monkeypatch.setattr(corners, "_per_pixel_wins", lambda best, sc, parsimony: True)
    cs = repeated_shots
    cal = calibrate_corners(cs, options=CornerOptions(candidates=("kannala-brandt", "per-pixel")))
    assert cal.success and cal.model == "per-pixel" and isinstance(cal.camera, GenericCamera)
    assert cal.posed.all() and cal.camera.central
    pp = next(c for c in cal.candidates if c.model == "per-pixel")
    # the training corners at the boards' edges are outside the calibrated region too (inf)
    assert pp.chosen and pp.train_rms_px == np.inf and cal.rms_px == np.inf
    assert "the per-pixel camera's frame has the centre and axes of kannala-brandt" in cal.diagnosis
    # its poses reproject the corners it covers as the adjustment left them
    v = cs.views[0]
    q, ok = cal.camera.project(cal.cam_from_target[0].apply(v.points))
    e = np.linalg.norm(q[ok] - v.pixels[ok], axis=1)
    assert ok.mean() > 0.5 and np.sqrt(np.mean(e ** 2)) < 1.0


def test_per_pixel_candidate_leaves_out_the_rejected_corners(repeated_shots):
    """The per-pixel candidate is calibrated and scored without the gross outliers the central
    candidates leave out (it used to interpolate and score them: its held-out RMS then held 20 px
    errors the central one did not)."""
    pixels = [v.pixels.copy() for v in repeated_shots.views]
    for j in (0, 7, 14):  # one inner corner of three views, 20 px off
        pixels[j][len(pixels[j]) // 3] += [20.0, 0.0]
    cs = CornerSet.from_arrays(pixels, [v.points for v in repeated_shots.views], image_size=repeated_shots.image_size,
                               units="m")
    cal = calibrate_corners(cs, options=CornerOptions(candidates=("kannala-brandt", "per-pixel")))
    assert cal.success and "CORNERS_REJECTED" in cal.warnings
    n = int(sum(np.count_nonzero(m) for m in cal.rejected))
    assert all(cal.rejected[j][len(pixels[j]) // 3] for j in (0, 7, 14)) and n < 0.02 * cs.n_corners
    pp = next(c for c in cal.candidates if c.model == "per-pixel")
    kb = next(c for c in cal.candidates if c.model == "kannala-brandt")
    assert pp.state == "scored" and pp.heldout_rejected == kb.heldout_rejected == n
    assert pp.heldout_scored == cs.n_corners - pp.heldout_unscored - n
    assert 0 < pp.heldout_scored_rms_px < 1.0 and kb.heldout_scored_rms_px < 1.0
