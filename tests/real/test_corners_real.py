"""raycam.calibrate_corners on the seven real sets, scored with the shared protocol
(../shared/bench/realdata: intrinsics fixed, one pose per held-out view, RMS over ALL held-out
corners). Skipped cleanly without ../shared. Bounds: the measured figures of
benchmarks/RESULTS.md ("Corner calibration on real data") plus about 3 %."""

import importlib.util
import sys

import numpy as np
import pytest

import raycam

#: data set -> upper bound of the held-out RMS (px) with model="auto"
BOUNDS = {
    "bouguet_mono": 0.1779,  # at the best peer (3 % above 0.1736 is past it): 0.1736 (spline 10/5, one-standard-error rule; 0.1695 before); best peer 0.1779
    "bouguet_stereo_left": 0.223,  # 0.2163 (spline); best peer 0.2227
    "bouguet_stereo_right": 0.222,  # 0.2156 (spline); best peer 0.2170
    "ocam_vmr": 0.384,  # 0.3721 (unified)
    "mei_para": 3.16,  # 3.0667 (unified-nodist); best peer 3.3192
    "babel_ov_plane": 0.437,  # 0.4239 (spline); best peer 0.4884
    "babel_ov_cube": 0.302,  # 0.2931 (spline); best peer 0.3024
}


def _shared(real_data, name):
    path = real_data.parents[1] / "bench" / "realdata" / f"{name}.py"
    if not path.is_file():
        pytest.skip(f"{path} not present")
    key = f"realdata_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod
        spec.loader.exec_module(mod)
    return sys.modules[key]


class _Protocol:
    def __init__(self, cam):
        self.cam = cam

    def project(self, P):
        return self.cam.project(np.asarray(P, float))[0]

    def unproject(self, q):
        if not hasattr(self.cam, "unproject"):  # a non-central camera (auto's choice): its lines' directions
            return self.cam.rays(np.asarray(q, float))[0].directions
        return self.cam.unproject(np.asarray(q, float))[0]


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_every_held_out_corner_scored(real_data, name):
    ds = _shared(real_data, "datasets").load(name)
    views = [{"name": ds.views[i].name, "pixels": ds.views[i].corners, "points": ds.views[i].object_points}
             for i in ds.train]
    cal = raycam.calibrate_corners(views, tuple(ds.image_size))
    assert cal.success, cal.diagnosis
    assert cal.posed.all(), "every training image posed"
    h = _shared(real_data, "common").holdout(_Protocol(cal.camera), ds)
    assert h["test"]["n_points"] == sum(ds.views[i].n for i in ds.test)
    assert np.isfinite(h["test"]["max_px"]), "a held-out corner the camera cannot project"
    assert h["test"]["rms_px"] < BOUNDS[name]
    if hasattr(cal.camera, "frame_rotation"):  # a spline: in its best-fitting parametric model's frame
        from raycam.calib.corners import FIT_FAMILY
        from raycam.io.export import camera_samples
        from raycam.models.fit import fit_parametric

        family = next(f for f in sorted(set(FIT_FAMILY.values()), key=len, reverse=True)
                      if f"axes of its best-fitting {f} model" in cal.diagnosis)
        q, d, _ = camera_samples(cal.camera)
        fit = fit_parametric(q, d, family, cal.camera.width, cal.camera.height, fit_rotation=True)
        assert np.abs(fit.rotation - np.eye(3)).max() < 1e-6
    for c in cal.candidates:  # every family is listed; a failed one says why, never that it was chosen
        assert c.state in ("scored", "screened", "not applicable", "failed"), (c.label, c.state)
        if c.state == "failed":
            assert not c.chosen and "chosen" not in c.note, c.note


def test_noncentral_splines_start_at_the_central_fit(real_data):
    """BabelCalib plane: both non-central splines start from the central spline's rays exactly
    (the line field on its grid) and end at or below its training RMS (before: 0.516 / 0.494 px
    against 0.433, refused as NONCENTRAL_UNDETERMINED; measured now 0.3974 / 0.4105)."""
    from dataclasses import replace

    from raycam.calib.corners import CornerOptions, calibrate_corners
    from raycam.calib.corners_noncentral import calibrate_corners_noncentral

    ds = _shared(real_data, "datasets").load("babel_ov_plane")
    views = [{"name": ds.views[i].name, "pixels": ds.views[i].corners, "points": ds.views[i].object_points}
             for i in ds.train]
    cen = calibrate_corners(views, tuple(ds.image_size), model="spline",
                            options=replace(CornerOptions(), spline_rule="lowest"))
    assert cen.success
    for model in ("spline-noncentral", "spline-axial"):
        cal = calibrate_corners_noncentral(views, tuple(ds.image_size), model=model, central_calibration=cen)
        assert cal.success, cal.diagnosis
        assert cal.posed.all() and cal.rms_px <= cen.rms_px
        assert cal.rms_px < 0.97 * cen.rms_px  # it also goes down (measured 0.917x, 0.948x)
