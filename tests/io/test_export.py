"""Exports to OpenCV / COLMAP / mrcal files, checked against the peers' own projection."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from raycam.io.export import export_camera, import_camera  # noqa: E402
from raycam.models import GenericCamera, KannalaBrandt, PinholeBrown, UnifiedOmni  # noqa: E402

PB = PinholeBrown(640, 480, 500.0, 505.0, 320.5, 238.2,
                  dist=(-0.25, 0.1, 0.001, -0.0005, -0.02, 0.01, 0.002, 0.001))
KB = KannalaBrandt(640, 480, 300.0, 301.0, 322.0, 241.0, k=(0.05, -0.01, 0.002, -0.0003))
UO = UnifiedOmni(640, 480, 0.8, 400.0, 402.0, 318.0, 243.0, dist=(-0.1, 0.02, 0.001, -0.0005))


def _points(rng, n=300, spread=0.6):
    X = np.c_[rng.uniform(-spread, spread, (n, 2)), np.ones(n)]
    return X * rng.uniform(0.5, 3.0, (n, 1))


def _opencv_file(path):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    assert fs.isOpened()
    out = {k: fs.getNode(k).mat() for k in ("camera_matrix", "distortion_coefficients", "xi")}
    out["size"] = (int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real()))
    fs.release()
    return out


def _peer_project(fmt, f, X):
    K, D, z = f["camera_matrix"], f["distortion_coefficients"], np.zeros(3)
    if fmt == "opencv":
        return cv2.projectPoints(X, z, z, K, D)[0].reshape(-1, 2)
    if fmt == "opencv-fisheye":
        return cv2.fisheye.projectPoints(X.reshape(-1, 1, 3), z, z, K, D)[0].reshape(-1, 2)
    return cv2.omnidir.projectPoints(X.reshape(-1, 1, 3), z, z, K, float(f["xi"].ravel()[0]), D)[0].reshape(-1, 2)


class TestExportOpenCV:
    @pytest.mark.parametrize("fmt, cam, ext", [("opencv", PB, "yaml"), ("opencv-fisheye", KB, "yml"),
                                               ("omnidir", UO, "json")])
    def test_exact_model(self, tmp_path, rng, fmt, cam, ext):
        path = tmp_path / f"cam.{ext}"
        res = export_camera(cam, fmt, path)
        assert res.rms_px == 0.0 and res.warnings == ()
        f = _opencv_file(path)
        assert f["size"] == (640, 480)
        X = _points(rng)
        mine, ok = cam.project(X)
        assert ok.all()
        np.testing.assert_allclose(_peer_project(fmt, f, X), mine, atol=1e-9)
        back = import_camera(path)
        assert type(back) is type(cam) and np.allclose(back.params, res.camera.params, rtol=0, atol=1e-12)

    @pytest.mark.parametrize("fmt, cam", [("opencv", PB), ("opencv-fisheye", KB), ("omnidir", UO)])
    def test_fitted_generic(self, tmp_path, rng, fmt, cam):
        """A GenericCamera (rays sampled from a model) is fitted; the peer's projection of the
        export agrees with the true camera within the reported fit error."""
        g = cam.to_generic(step=16)
        res = export_camera(g, fmt, tmp_path / "cam.yaml")
        assert res.rms_px < 0.02 and res.n > 500
        X = _points(rng, spread=0.5)
        true, ok = cam.project(X)
        inside = ok & (true[:, 0] > 0) & (true[:, 0] < 639) & (true[:, 1] > 0) & (true[:, 1] < 479)
        peer = _peer_project(fmt, _opencv_file(tmp_path / "cam.yaml"), X[inside])
        assert np.abs(peer - true[inside]).max() <= max(2 * res.max_px, 1e-6)

    def test_cross_model_fit_is_reported(self, tmp_path):
        """A fisheye written as OpenCV's pinhole: the fit is poor, said and warned."""
        wide = KannalaBrandt(640, 480, 200.0, 200.0, 320.0, 240.0, k=(0.0, 0.0, 0.0, 0.0))
        with pytest.warns(UserWarning) as record:
            res = export_camera(wide, "opencv", tmp_path / "cam.yaml", warn_rms_px=0.01)
        assert any("fits the camera poorly" in str(w.message) for w in record)
        # rays beyond 90 degrees cannot be a pinhole's: counted and said
        assert any("outside the opencv8 model's domain" in str(w.message) for w in record)
        assert res.rms_px > 0.01 and any("poorly" in w for w in res.warnings)


class TestExportColmap:
    @pytest.mark.parametrize("model, cam", [("FULL_OPENCV", PB), ("OPENCV_FISHEYE", KB), ("OPENCV", PB)])
    def test_pycolmap_agrees(self, tmp_path, rng, model, cam):
        pycolmap = pytest.importorskip("pycolmap")
        path = tmp_path / "cameras.txt"
        res = export_camera(cam.to_generic(step=16), "colmap", path, colmap_model=model)
        line = [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]
        assert len(line) == 1
        parts = line[0].split()
        pc = pycolmap.Camera(model=parts[1], width=int(parts[2]), height=int(parts[3]),
                             params=[float(x) for x in parts[4:]])
        X = _points(rng, spread=0.4)
        true, ok = cam.project(X)
        # COLMAP's pixel origin is the corner of the top-left pixel: its pixels are ours + 0.5
        theirs = pc.img_from_cam(X[ok]) - 0.5
        assert np.abs(theirs - true[ok]).max() <= max(2 * res.max_px, 1e-6)
        back = import_camera(path)
        assert np.allclose(back.project(X[ok])[0], res.camera.project(X[ok])[0], atol=1e-9)

    def test_opencv_has_no_k3(self, tmp_path):
        res = export_camera(PB, "colmap", tmp_path / "cameras.txt", colmap_model="OPENCV")
        assert res.camera.dist[4] == 0.0 and res.rms_px > 0  # PB has k3..k6, OPENCV cannot hold them
        assert len((tmp_path / "cameras.txt").read_text().splitlines()[-1].split()) == 4 + 8


class TestExportMrcal:
    def test_round_trip(self, tmp_path, rng):
        path = tmp_path / "cam.cameramodel"
        res = export_camera(PB, "mrcal", path)
        text = path.read_text()
        assert text.startswith("# generated by raycam") and "'lensmodel': 'LENSMODEL_OPENCV8'" in text
        import ast
        import re
        d = ast.literal_eval(re.sub(r"#[^\n]*", "", text))
        assert d["imagersize"] == [640, 480] and len(d["intrinsics"]) == 12 and d["rt_cam_ref"] == [0.0] * 6
        back = import_camera(path)
        X = _points(rng)
        np.testing.assert_allclose(back.project(X)[0], PB.project(X)[0], atol=1e-9)
        assert res.rms_px == 0.0

    def test_mrcal_peer(self, tmp_path, rng):
        mrcal = pytest.importorskip("mrcal")
        path = tmp_path / "cam.cameramodel"
        export_camera(PB, "mrcal", path)
        m = mrcal.cameramodel(str(path))
        X = _points(rng)
        np.testing.assert_allclose(mrcal.project(X, *m.intrinsics()), PB.project(X)[0], atol=1e-6)


class TestExportErrors:
    def test_noncentral_refused(self, tmp_path, rng):
        q = np.c_[rng.uniform(0, 639, 200), rng.uniform(0, 479, 200)]
        d, _ = PB.unproject(q)
        o = np.c_[rng.normal(0, 0.01, (200, 2)), np.zeros(200)]
        cam = GenericCamera.noncentral(o, d, width=640, height=480, pixels=q)
        with pytest.raises(ValueError, match="the camera is noncentral.*central_approximation=True"):
            export_camera(cam, "opencv", tmp_path / "c.yaml")
        with pytest.warns(UserWarning, match="central approximation"):
            res = export_camera(cam, "opencv", tmp_path / "c.yaml", central_approximation=True)
        assert any("RMS" in w for w in res.warnings) and (tmp_path / "c.yaml").exists()

    def test_an_axial_model_is_exported_as_its_central_approximation_when_asked(self, tmp_path):
        from raycam.models import KannalaBrandtAxial
        cam = KannalaBrandtAxial(640, 480, 250.0, 252.0, 321.0, 239.0, k=(0.01, -0.002, 0.0, 0.0), e=(20.0, -3.0))
        with pytest.raises(ValueError, match="the camera is axial, and kannala-brandt describes central cameras only"):
            export_camera(cam, "opencv-fisheye", tmp_path / "c.yaml")
        assert not (tmp_path / "c.yaml").exists()
        with pytest.warns(UserWarning, match="central approximation"):
            res = export_camera(cam, "opencv-fisheye", tmp_path / "c.yaml", central_approximation=True)
        # its directions are Kannala-Brandt's (the pupil moves only the origins): fitted exactly, and
        # the origins' spread about their best common point is stated (up to e1 theta^2 + e2 theta^4)
        assert res.rms_px < 1e-6
        spread = [w for w in res.warnings if "best common point" in w]
        assert len(spread) == 1 and float(spread[0].split("point by ")[1].split(" RMS")[0]) > 0.5

    def test_bad_options(self, tmp_path):
        with pytest.raises(ValueError, match="format must be one of"):
            export_camera(PB, "kalibr", tmp_path / "c.yaml")
        with pytest.raises(ValueError, match="colmap_model must be one of"):
            export_camera(PB, "colmap", tmp_path / "c.txt", colmap_model="RADIAL")
        with pytest.raises(TypeError, match="camera must be a GenericCamera, a central camera"):
            export_camera("cam", "opencv", tmp_path / "c.yaml")

    @pytest.mark.parametrize("name, text, match", [
        ("cameras.txt", "1 RADIAL 640 480 500 320 240 0 0\n", "COLMAP model must be one of"),
        ("cameras.txt", "1 OPENCV 640 480 500 500 320 240 0 0\n", "OPENCV needs 8 parameters, got 6"),
        ("c.cameramodel", "{'lensmodel': 'LENSMODEL_SPLINED_STEREOGRAPHIC', 'intrinsics': [1], 'imagersize': [2, 2]}",
         "lensmodel must be one of"),
        ("c.yaml", "%YAML:1.0\n---\nimage_width: 640\n", "no 3x3 camera_matrix"),
    ])
    def test_bad_imports(self, tmp_path, name, text, match):
        with pytest.raises(FileNotFoundError, match="No such file"):
            import_camera(tmp_path / "none.yaml")
        (tmp_path / name).write_text(text)
        with pytest.raises(ValueError, match=match):
            import_camera(tmp_path / name)


def test_a_rotated_generic_camera_exports_in_the_model_frame(tmp_path):
    """A camera calibrated in another frame (a board's, or a spline's free roll) exports the
    intrinsics of its model's own frame, exactly, and states the rotation."""
    import warnings as w

    from raycam.geometry.poses import so3_exp
    from raycam.io.export import export_camera
    from raycam.models import GenericCamera, PinholeBrown

    truth = PinholeBrown(640, 480, 500.0, 505.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.001, -0.001, 0.0))
    gen = truth.to_generic(step=16)
    R = so3_exp([0.02, -0.01, 0.2])  # camera_from_model
    rotated = GenericCamera.central(np.zeros(3), gen.directions @ R.T, width=640, height=480, grid=gen.grid,
                                    mask=gen.mask)
    with w.catch_warnings(record=True) as caught:
        w.simplefilter("always")
        res = export_camera(rotated, "opencv", tmp_path / "cam.yaml")
    assert any("rotated 11.5" in str(c.message) for c in caught)
    assert res.rms_px < 1e-6
    np.testing.assert_allclose([res.camera.fx, res.camera.fy, res.camera.cx, res.camera.cy], [500, 505, 320, 240],
                               atol=1e-5)


def test_the_files_record_the_model_frame_rotation(tmp_path):
    """The exported model's frame differs from the camera's; the rotation was only printed, so
    the calibration's poses (in the camera's frame) did not reproject with the file (Bouguet mono:
    0.60 px instead of 0.16). Each format now records model_from_camera_rvec, exactly."""
    import re
    import warnings as w

    from raycam.geometry.poses import so3_exp, so3_log

    truth = PinholeBrown(640, 480, 500.0, 505.0, 320.0, 240.0, dist=(-0.1, 0.02, 0.001, -0.001, 0.0))
    gen = truth.to_generic(step=16)
    R = so3_exp([0.02, -0.01, 0.2])  # camera_from_model
    rotated = GenericCamera.central(np.zeros(3), gen.directions @ R.T, width=640, height=480, grid=gen.grid,
                                    mask=gen.mask)
    want = so3_log(R.T)  # model_from_camera
    with w.catch_warnings():
        w.simplefilter("ignore")
        export_camera(rotated, "opencv", tmp_path / "cam.yaml")
        export_camera(rotated, "colmap", tmp_path / "cameras.txt")
        export_camera(rotated, "mrcal", tmp_path / "cam.cameramodel")
    fs = cv2.FileStorage(str(tmp_path / "cam.yaml"), cv2.FILE_STORAGE_READ)
    np.testing.assert_allclose(fs.getNode("model_from_camera_rvec").mat().ravel(), want, atol=1e-9)
    fs.release()
    for name in ("cameras.txt", "cam.cameramodel"):
        m = re.search(r"model_from_camera_rvec (\S+) (\S+) (\S+)\n", (tmp_path / name).read_text())
        np.testing.assert_allclose([float(x) for x in m.groups()], want, atol=1e-9)
    # a target point seen by the camera reprojects through the file with the pose rotated by it
    cam_yaml = import_camera(tmp_path / "cam.yaml")
    X_cam = np.array([[0.3, -0.2, 2.0], [-0.5, 0.1, 1.5]])
    px_file, ok = cam_yaml.project(X_cam @ so3_exp(want).T)  # x_model = exp(rvec) x_cam
    px_direct, _ = truth.project(X_cam @ R)  # the truth, in its own (the model's) frame: R^T x_cam
    np.testing.assert_allclose(px_file, px_direct, atol=1e-6)
    assert ok.all()
    # an unrotated camera records a zero rotation
    with w.catch_warnings():
        w.simplefilter("ignore")
        export_camera(truth, "opencv", tmp_path / "plain.yaml")
    fs = cv2.FileStorage(str(tmp_path / "plain.yaml"), cv2.FILE_STORAGE_READ)
    assert not np.any(fs.getNode("model_from_camera_rvec").mat())
    fs.release()
    assert import_camera(tmp_path / "cameras.txt").fx == pytest.approx(500.0, abs=1e-5)
