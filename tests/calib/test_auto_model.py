"""calibrate(model="auto"), the default: both models, the one that predicts held-out images
clearly better (parsimony: central otherwise), both reported in the result."""

import numpy as np
import pytest

from raycam.calib.calibration import failed_calibration as _failed
from raycam.calib.pipeline import calibrate
from raycam.calib.selection import NONCENTRAL_MAX_HOLDOUT_RATIO, ModelChoice, choose_model
from raycam.experiments.evaluation import calibration_errors
from test_pipeline import _accuracy_session
from test_pipeline import session as _session


def session(name, n, noise, step, seed=0):
    return _session(name, n, noise, np.random.default_rng(seed), step=step)


def _check_report(cal):
    ch = cal.model_selection
    assert isinstance(ch, ModelChoice) and ch.chosen == cal.model
    assert set(ch.candidates) == {"central", "noncentral"} and ch.candidates[cal.model].model == cal.model
    assert f"model auto: {ch.reason}" in cal.diagnosis and "model auto" in cal.summary()
    d = ch.to_dict()
    assert d["chosen"] == cal.model and d["central"]["success"] and d["noncentral"]["success"]
    return ch


@pytest.fixture(scope="module")
def pinhole_auto():
    """0.2 px on a central pinhole, calibrated with the default (auto) once for the module, the
    calls of the central calibration counted (test_auto_calibrates_the_central_model_once)."""
    import raycam.calib.pipeline as pipeline

    dev, poses, corr = session("pinhole", 8, 0.2, 8)
    calls = []
    real = pipeline._central
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(pipeline, "_central", lambda inp: calls.append(1) or real(inp))
        cal = calibrate(corr)  # the default is auto
    return dev, poses, corr, cal, len(calls)


@pytest.fixture(scope="module")
def mirror_auto():
    """The seed's spherical mirror without noise, calibrated with model="auto" once for the module."""
    dev, poses, corr = session("seed-spherical-mirror", 10, 0.0, 8)
    return dev, poses, corr, calibrate(corr, model="auto")


def test_central_pinhole_chooses_central(pinhole_auto):
    """0.2 px on a central pinhole: non-central fits better yet predicts worse (measured 16x)."""
    dev, poses, corr, cal, _ = pinhole_auto
    ch = _check_report(cal)
    assert cal.success and cal.model == "central" and cal.centre is not None
    nc = ch.candidates["noncentral"]
    assert nc.statistics.rms < ch.candidates["central"].statistics.rms  # fits better ...
    assert ch.holdout_rms["noncentral"] > 2 * ch.holdout_rms["central"]  # ... predicts worse
    assert ch.selection.by_prediction == "central" and ch.reason.startswith("central: it predicts better")
    err = calibration_errors(cal, corr, dev, poses)
    assert err["ray_angle_deg"]["median"] < 0.1


def test_noncentral_mirror_noise_free_chooses_noncentral(mirror_auto):
    """The seed's spherical mirror without noise: the non-central model is exact (held-out RMS
    ~1e-14), the central one is not (~1e-4 of a 0.4 m scene)."""
    dev, poses, corr, cal = mirror_auto
    ch = _check_report(cal)
    assert cal.success and cal.model == "noncentral"
    assert ch.holdout_rms["noncentral"] < 1e-9 < 1e-5 < ch.holdout_rms["central"]
    assert ch.improvement_sigma > 1 and ch.reason.startswith("noncentral: it predicts clearly better")
    err = calibration_errors(cal, corr, dev, poses)
    assert err["ray_angle_deg"]["max"] < 1e-5 and err["rotation_deg"]["max"] < 1e-6  # measured 1.5e-6 deg


def test_explicit_noncentral_is_the_auto_candidate_unchanged(mirror_auto):
    """model="noncentral" behaves as before: no selection, the same calibration auto compares."""
    _, _, corr, cal = mirror_auto
    nc = calibrate(corr, model="noncentral")
    assert nc.model_selection is None and "model auto" not in nc.diagnosis
    auto = cal.model_selection.candidates["noncentral"]
    np.testing.assert_array_equal(nc.rays.directions, auto.rays.directions)
    np.testing.assert_array_equal(nc.ref_from_object.t, auto.ref_from_object.t)


def test_stereo_rig_chooses_noncentral():
    """A stereo rig with its per-camera start (rig_cameras go to the non-central candidate)."""
    run = _accuracy_session("stereo-rig", 6, 0.2, rig=True)
    cams = run.dev.camera_of(run.corr.pixel_positions)
    cal = calibrate(run.corr, rig_cameras=cams)
    assert cal.success and cal.model == "noncentral" and cal.rig is not None
    ch = cal.model_selection
    assert ch.chosen == "noncentral"
    c = ch.candidates["central"]
    if c.success:  # the comparison was made: non-central clearly better
        assert ch.holdout_rms["noncentral"] <= NONCENTRAL_MAX_HOLDOUT_RATIO * ch.holdout_rms["central"]
    else:
        assert "the other model failed" in ch.reason


def test_choose_model_when_a_model_failed():
    central = _failed("central", 3, 5, "TOO_FEW_POINTS", "nothing")
    noncentral = _failed("noncentral", 3, 5, "RANK_DEFICIENT", "nothing")
    both = choose_model(central, noncentral, None)
    assert both.chosen == "central" and both.selection is None and "neither model calibrated" in both.reason
    assert np.isnan(both.holdout_rms["central"]) and not both.to_dict()["success"]


def test_bad_model_names_the_choices():
    _, _, corr = session("pinhole", 4, 0.0, 20)
    with pytest.raises(ValueError, match="calibrate: model must be one of.*auto"):
        calibrate(corr, model="both")


def test_auto_calibrates_the_central_model_once(pinhole_auto):
    """The non-central candidate of a (nearly) central camera starts from the central
    calibration, which is the central candidate too: made once. Its diagnosis, quoted by the
    non-central one, states the side of the boards as the central candidate does (a copy made
    for a nested input said "(as given)")."""
    _, _, corr, cal, central_calls = pinhole_auto
    ch = _check_report(cal)
    assert central_calls == 1
    central, nc = ch.candidates["central"], ch.candidates["noncentral"]
    assert "initialised with the central model" in nc.diagnosis
    side = "camera on the -z side of the boards (as the correspondences state)"
    assert central.diagnosis.count(side) == 1 and nc.diagnosis.count(side) == 2  # its own, and the start's
    assert "(as given)" not in nc.diagnosis
    # an explicit central calibration is the same as auto's candidate
    alone = calibrate(corr, model="central")
    assert alone.diagnosis == central.diagnosis
    assert np.array_equal(alone.rays.directions, central.rays.directions, equal_nan=True)
