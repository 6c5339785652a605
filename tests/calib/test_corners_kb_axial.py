"""calibrate_corners(model="kannala-brandt-axial"): the forced axial parametric candidate."""

import numpy as np
import pytest

import raycam
from raycam.calib.corners import AUTO_MODELS, CornerOptions
from raycam.models import KannalaBrandtAxial, load_camera
from raycam.sim.corner_views import simulate_corner_views

TRUTH = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, k=(0.01, -0.002, 0.0, 0.0), e=(20.0, -3.0))
OPTS = CornerOptions(reject_outliers=False)  # noise-free: the central start's systematic error is no outlier


@pytest.fixture(scope="module")
def views_mm():
    rng = np.random.default_rng(7)
    views = []
    for d in (250.0, 500.0):  # boards at two depths (mm): the pupil's motion is seen
        cs, _ = simulate_corner_views(TRUTH, 5, rng, max_angle_rad=0.9, distance=d)
        views += [(v.pixels, v.points) for v in cs.views]
    return views


@pytest.fixture(scope="module")
def cal_mm(views_mm):
    return raycam.calibrate_corners(views_mm, (640, 480), model="kannala-brandt-axial", options=OPTS)


def test_noise_free_exact(cal_mm):
    assert cal_mm.success and cal_mm.model == "kannala-brandt-axial"
    assert isinstance(cal_mm.camera, KannalaBrandtAxial) and cal_mm.camera.axial
    assert cal_mm.rms_px < 1e-9
    np.testing.assert_allclose(cal_mm.camera.params, TRUTH.params, rtol=1e-8, atol=1e-9)
    assert [c.model for c in cal_mm.candidates] == ["kannala-brandt-axial"]


def test_pupil_in_the_input_unit(views_mm, cal_mm):
    metres = [(q, X / 1000.0) for q, X in views_mm]
    cal = raycam.calibrate_corners(metres, (640, 480), model="kannala-brandt-axial", options=OPTS)
    assert cal.success
    np.testing.assert_allclose(cal.camera.e, np.array(cal_mm.camera.e) / 1000.0, rtol=1e-7)
    np.testing.assert_allclose(cal.cam_from_target.t, cal_mm.cam_from_target.t / 1000.0, rtol=1e-7, atol=1e-9)


def test_save_load(cal_mm, tmp_path):
    path = tmp_path / "camera.json"
    cal_mm.save(path)
    back = load_camera(path)
    assert isinstance(back, KannalaBrandtAxial)
    np.testing.assert_array_equal(back.params, cal_mm.camera.params)


def _noisy(views, rng, sigma=0.2):
    return [(q + rng.normal(0.0, sigma, q.shape), X) for q, X in views]


def test_auto_lists_it_and_its_choice_needs_a_clear_gain():
    assert "kannala-brandt-axial" in AUTO_MODELS
    assert CornerOptions(candidates=("kannala-brandt", "kannala-brandt-axial")).candidates[-1] == "kannala-brandt-axial"
    with pytest.raises(ValueError, match="calibrate_corners: model must be one of.*kannala-brandt-axial"):
        raycam.calibrate_corners([(np.zeros((6, 2)), np.zeros((6, 3)))], (640, 480), model="kb-axial")


def test_auto_chooses_it_where_the_pupil_moves(views_mm):
    """A lens whose pupil moves 20 mm over its field, boards at 250 and 500 mm, 0.2 px noise: every
    central model leaves a systematic error that the axial model fits, clearly (paired SE)."""
    cal = raycam.calibrate_corners(_noisy(views_mm, np.random.default_rng(3)), (640, 480))
    assert cal.success and cal.model == "kannala-brandt-axial" and isinstance(cal.camera, KannalaBrandtAxial)
    by = {c.label: c for c in cal.candidates}
    assert by["kannala-brandt-axial"].chosen and not by["kannala-brandt-axial"].note
    # the central model auto would have returned says why it was replaced, and only it
    replaced = [c for c in cal.candidates if c.note.startswith("kannala-brandt-axial predicts clearly better")]
    assert len(replaced) == 1 and replaced[0].model in ("opencv8", "opencv5", "kannala-brandt", "unified", "spline")
    assert "kannala-brandt-axial chosen: clearly better than" in cal.diagnosis
    np.testing.assert_allclose(cal.camera.e[0], TRUTH.e[0], rtol=0.1)


def test_auto_keeps_the_central_model_of_a_central_lens():
    """The same lens with a fixed pupil (e = 0): the axial model fits no better; auto keeps a
    central model and says why the axial one was not chosen."""
    central = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, k=(0.01, -0.002, 0.0, 0.0), e=(0.0, 0.0))
    rng = np.random.default_rng(11)
    views = []
    for d in (250.0, 500.0):
        cs, _ = simulate_corner_views(central, 5, rng, max_angle_rad=0.9, distance=d)
        views += [(v.pixels, v.points) for v in cs.views]
    cal = raycam.calibrate_corners(_noisy(views, rng), (640, 480))
    assert cal.success and cal.model != "kannala-brandt-axial" and getattr(cal.camera, "central", True)
    kb_ax = [c for c in cal.candidates if c.model == "kannala-brandt-axial"][0]
    assert kb_ax.state == "scored" and not kb_ax.chosen
    assert kb_ax.note.startswith("not clearly better than"), kb_ax.note


def test_auto_ignores_a_gain_no_detector_resolves():
    """Noise-free corners of a central fisheye: every model fits to ~1e-11 px and the axial one's
    "gain" (1 paired standard error of numerical noise here) is no information; auto keeps the
    central model and says why (without the floor it returned the axial model)."""
    from raycam.models import KannalaBrandt
    cam = KannalaBrandt(800, 800, 250.0, 250.0, 399.5, 399.5, k=(0.02, -0.01, 0.0, 0.0))
    cs, _ = simulate_corner_views(cam, 10, np.random.default_rng(1), noise_px=0.0, max_angle_rad=1.2)
    cal = raycam.calibrate_corners(cs)
    assert cal.success and cal.model == "kannala-brandt"
    kb_ax = [c for c in cal.candidates if c.model == "kannala-brandt-axial"][0]
    assert kb_ax.heldout_rms_px < 1e-6 and not kb_ax.chosen
    assert kb_ax.note.startswith("not chosen: its gain over kannala-brandt") and kb_ax.note.endswith("below 0.001 px")


def test_the_cli_reports_its_line_uncertainty(views_mm, tmp_path):
    """report.json holds the axial model's line uncertainty (direction and position at the corners'
    depth, the frame's rigid motion removed; it was a 1e5 deg nonsense grid from the central
    propagation, then "not computed"), and raycam show draws it."""
    import json

    from raycam.cli import main
    from raycam.io import save_corners

    rng = np.random.default_rng(3)
    cs = raycam.CornerSet.from_arrays([q + rng.normal(0, 0.2, q.shape) for q, _ in views_mm],
                                      [X for _, X in views_mm], (640, 480))
    save_corners(tmp_path / "c.json", cs)
    assert main(["calibrate", "--corners", str(tmp_path / "c.json"), "--model", "kannala-brandt-axial",
                 "--out", str(tmp_path / "cal"), "--quiet"]) == 0
    unc = json.loads((tmp_path / "cal" / "report.json").read_text())["ray_uncertainty"]
    assert unc["available"] and unc["model"] == "kannala-brandt-axial" and 0.18 < unc["sigma_px"] < 0.22
    assert "covariance of the intrinsics" in unc["method"] and 300 < unc["reference_depth"] < 500
    sig, pos = (np.array([[np.nan if x is None else x for x in row] for row in unc[k]], float)
                for k in ("sigma_deg", "position_sigma"))
    # 0.2 px at 250 px/rad is 0.05 deg per corner; the lines are known to a fraction of a mm at 460 mm
    assert 0.005 < np.nanmedian(sig) < 0.1 and 0.02 < np.nanmedian(pos) < 1.0 and np.nanmin(pos) > 0
    pytest.importorskip("matplotlib")
    assert main(["show", "uncertainty", str(tmp_path / "cal"), "--out", str(tmp_path / "u.png")]) == 0
    assert (tmp_path / "u.png").stat().st_size > 10_000
