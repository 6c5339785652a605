"""raycam.maps.remap: C++ maps against the models' NumPy projection and against OpenCV's own maps."""

from __future__ import annotations

import numpy as np
import pytest

from raycam.maps import output_directions, remap
from raycam.models import KannalaBrandt, PinholeBrown, UnifiedOmni

PB = PinholeBrown(640, 480, 500.0, 505.0, 320.5, 238.2,
                  dist=(-0.25, 0.1, 0.001, -0.0005, -0.02, 0.01, 0.002, 0.001))
PB5 = PinholeBrown(640, 480, 657.3, 657.8, 302.8, 242.4, dist=(-0.254, 0.121, -0.0002, 0.00002, 0.0))
KB = KannalaBrandt(640, 480, 200.0, 201.0, 322.0, 241.0, k=(0.05, -0.01, 0.002, -0.0003))
UO = UnifiedOmni(640, 480, 0.9, 300.0, 302.0, 318.0, 243.0, dist=(-0.1, 0.02, 0.001, -0.0005))


def _turn(deg_y: float, deg_x: float) -> np.ndarray:
    a, b = np.radians(deg_y), np.radians(deg_x)
    Ry = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    Rx = np.array([[1, 0, 0], [0, np.cos(b), -np.sin(b)], [0, np.sin(b), np.cos(b)]])
    return Ry @ Rx


class TestRemapReference:
    """The C++ kernel equals the model's NumPy project() on the output directions."""

    @pytest.mark.parametrize("cam", [PB, KB, UO], ids=["brown", "kb", "unified"])
    @pytest.mark.parametrize("to, fov", [("pinhole", 80.0), ("equirectangular", (200.0, 120.0)),
                                         ("cylindrical", 160.0)])
    def test_matches_numpy(self, cam, to, fov):
        R = _turn(10.0, -5.0)
        mx, my = remap(cam, to, size=(96, 64), fov=fov, rotation=R)
        assert mx.dtype == np.float32 and mx.shape == (64, 96)
        from raycam.maps import _view
        _, out = _view("t", cam, to, (96, 64), fov, None)
        d = output_directions(to, out, 96, 64).reshape(-1, 3) @ R
        ref, ok = cam.project(d)
        got = np.c_[mx.ravel(), my.ravel()].astype(np.float64)
        assert np.array_equal(np.isfinite(got[:, 0]), ok) and ok.sum() > 100
        # float32 storage: relative 6e-8 of a ~1000 px value
        assert np.abs(got[ok] - ref[ok]).max() < 1e-4

    def test_cubemap_faces(self):
        s = 32
        mx, my = remap(KB, "cubemap", size=s)
        assert mx.shape == (s, 6 * s)
        # the front face is a 90 degree pinhole on the optical axis
        f, _ = remap(KB, "pinhole", size=(s, s), fov=90.0)
        assert np.array_equal(mx[:, :s], f, equal_nan=True)
        # the centre of the right face looks along +x
        u, v = KB.project(np.array([1.0, 0.0, 1e-9]))[0]
        c = (s - 1) / 2
        assert abs(np.interp(c, np.arange(s), mx[s // 2, s:2 * s]) - u) < 5  # near the image edge
        # the back face (at least 125 degrees off the axis) falls outside this fisheye's image
        bx, by = mx[:, 2 * s:3 * s], my[:, 2 * s:3 * s]
        inside = (bx > -0.5) & (bx < 639.5) & (by > -0.5) & (by < 479.5)
        assert not inside.any()

    def test_generic_source(self):
        g = PB5.to_generic(step=8)
        mx, my = remap(g, "pinhole", size=(64, 48), fov=40.0, progress=False)
        ref_x, ref_y = remap(PB5, "pinhole", size=(64, 48), fov=40.0)
        ok = np.isfinite(mx)
        assert ok.mean() > 0.95
        # bilinear ray interpolation on an 8 px grid: within a few hundredths of a pixel
        assert np.abs(mx[ok] - ref_x[ok]).max() < 0.05 and np.abs(my[ok] - ref_y[ok]).max() < 0.05

    def test_generic_source_retries_only_next_to_the_projected_region(self):
        """A wide output view of a generic camera: most output directions lie outside its
        calibrated region. The map equals the one that retries every native failure with the
        NumPy path (which recovers pixels here, so dropping the retry fails this test), while
        retrying a small share of the failures."""
        g = PB5.to_generic(step=8)
        retried = []
        numpy_path = g._project_numpy

        def counted(X, max_distance):
            out = numpy_path(X, max_distance)
            retried.append((len(X), int(out[1].sum())))
            return out

        g._project_numpy = counted
        mx, my = remap(g, "pinhole", size=(160, 120), fov=120.0, progress=False)
        grown = list(retried)
        retried.clear()
        g.project = lambda X, **kwargs: type(g).project(g, X)  # every failure retried
        ref_x, ref_y = remap(g, "pinhole", size=(160, 120), fov=120.0, progress=False)
        assert np.array_equal(mx, ref_x, equal_nan=True) and np.array_equal(my, ref_y, equal_nan=True)
        assert sum(k for _, k in retried) > 0  # the retry matters on this camera
        assert sum(n for n, _ in grown) < 0.05 * sum(n for n, _ in retried)

    def test_exceptions(self, rng):
        with pytest.raises(ValueError, match="to must be one of"):
            remap(PB, "mercator")
        with pytest.raises(ValueError, match="size must be \\(width, height\\)"):
            remap(PB, "pinhole", size=(0, 10))
        with pytest.raises(ValueError, match="pinhole view needs fov below 180"):
            remap(PB, "pinhole", fov=190.0)
        with pytest.raises(ValueError, match="rotation must be a rotation matrix"):
            remap(PB, "pinhole", rotation=2 * np.eye(3))
        with pytest.raises(ValueError, match="camera_matrix is for to='pinhole' only"):
            remap(PB, "cylindrical", camera_matrix=np.eye(3))
        with pytest.raises(TypeError, match="camera must be a camera model"):
            remap("cam")
        from raycam.models import GenericCamera
        q = np.c_[rng.uniform(0, 639, 50), rng.uniform(0, 479, 50)]
        d, _ = PB.unproject(q)
        nc = GenericCamera.noncentral(np.c_[q / 1000, np.zeros(50)], d, width=640, height=480, pixels=q)
        with pytest.raises(ValueError, match="the camera is noncentral"):
            remap(nc, "pinhole", size=(8, 8), fov=30.0)


class TestAgainstOpenCV:
    """An imported OpenCV camera's map equals OpenCV's within 1e-3 px."""

    @pytest.mark.parametrize("cam", [PB, PB5], ids=["rational8", "bouguet5"])
    def test_init_undistort_rectify_map(self, cam):
        cv2 = pytest.importorskip("cv2")
        K = cam.camera_matrix()
        D = np.asarray(cam.dist)
        newK = np.array([[420.0, 0, 319.5], [0, 420.0, 239.5], [0, 0, 1]])
        R = _turn(3.0, 2.0)
        cx, cy = cv2.initUndistortRectifyMap(K, D, R, newK, (640, 480), cv2.CV_32FC1)
        mx, my = remap(cam, "pinhole", camera_matrix=newK, rotation=R)
        ok = np.isfinite(mx)
        assert ok.mean() > 0.99
        assert np.abs(mx[ok] - cx[ok]).max() < 1e-3 and np.abs(my[ok] - cy[ok]).max() < 1e-3

    @pytest.mark.parametrize("cam, f, deg", [(KB, 150.0, (-4.0, 3.0)), (UO, 200.0, (5.0, -3.0))],
                             ids=["fisheye", "omnidir"])
    def test_fisheye_and_omnidir_maps(self, cam, f, deg):
        """cv2.fisheye.initUndistortRectifyMap and cv2.omnidir's (RECTIFY_PERSPECTIVE)."""
        cv2 = pytest.importorskip("cv2")
        K = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
        newK = np.array([[f, 0, 319.5], [0, f, 239.5], [0, 0, 1]])
        R = _turn(*deg)
        if cam is KB:
            cx, cy = cv2.fisheye.initUndistortRectifyMap(K, np.asarray(KB.k), R, newK, (640, 480), cv2.CV_32FC1)
        else:
            cx, cy = cv2.omnidir.initUndistortRectifyMap(K, np.asarray(UO.dist).reshape(1, 4), np.array([[UO.xi]]), R,
                                                         newK, (640, 480), cv2.CV_32FC1,
                                                         cv2.omnidir.RECTIFY_PERSPECTIVE)
        mx, my = remap(cam, "pinhole", camera_matrix=newK, rotation=R)
        assert np.isfinite(mx).all()
        assert np.abs(mx - cx).max() < 1e-3 and np.abs(my - cy).max() < 1e-3

    def test_cv2_remap_border_for_nan(self):
        cv2 = pytest.importorskip("cv2")
        img = np.full((480, 640), 200, np.uint8)
        mx, my = remap(PB, "cubemap", size=16)
        assert np.isnan(mx[:, 32:48]).all()  # a pinhole does not see behind it
        out = cv2.remap(img, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        assert (out[:, 32:48] == 0).all() and (out[4:12, 4:12] == 200).all()  # back face: border


def test_undistorted_bouguet_boards_are_flat(real_data):
    """Calibrate (OpenCV) on our detections of Bouguet's images 1-20, undistort the held-out
    images 21-25 with remap: their boards become homographies of the board (straight lines)."""
    cv2 = pytest.importorskip("cv2")
    from raycam.capture.boards import detect_board, detect_corners

    folder = real_data / "bouguet_calib_example_mono"
    spec = "chessboard:12x13:30mm"
    cs, _ = detect_corners([folder / f"Image{i}.tif" for i in range(1, 21)], spec, progress=False)
    _, K, D, _, _ = cv2.calibrateCamera([v.points.astype(np.float32) for v in cs.views],
                                        [v.pixels.astype(np.float32) for v in cs.views], (640, 480), None, None,
                                        flags=cv2.CALIB_FIX_K3)
    cam = PinholeBrown(640, 480, K[0, 0], K[1, 1], K[0, 2], K[1, 2], dist=tuple(D.ravel()[:5]))
    mx, my = remap(cam, "pinhole")
    board = np.c_[np.tile(np.arange(12.0), 13), np.repeat(np.arange(13.0), 12)]

    def flatness(img):
        px, ids, reason = detect_board(img, spec)
        assert reason == ""
        H, _ = cv2.findHomography(board[ids], px, 0)
        q = cv2.perspectiveTransform(board[ids].reshape(-1, 1, 2), H).reshape(-1, 2)
        return np.sqrt(np.mean(np.sum((q - px) ** 2, axis=1)))

    raw, und = [], []
    for i in range(21, 26):
        img = cv2.imread(str(folder / f"Image{i}.tif"), cv2.IMREAD_GRAYSCALE)
        raw.append(flatness(img))
        und.append(flatness(cv2.remap(img, mx, my, cv2.INTER_LINEAR)))
    # measured: raw median 1.09 px, undistorted median 0.18 px
    assert np.median(und) < 0.3 and np.median(raw) > 3 * np.median(und)


class TestDefaultPinholeView:
    """With no fov, a non-pinhole source is shown at its own scale on its optical axis."""

    @pytest.mark.parametrize("cam, f", [(KB, (200.0, 201.0)), (UO, (300.0 / 1.9, 302.0 / 1.9))], ids=["kb", "unified"])
    def test_focal_is_the_cameras_on_its_axis(self, cam, f):
        from raycam.maps import _view

        (w, h), out = _view("t", cam, "pinhole", None, None, None)
        assert (w, h) == (cam.width, cam.height)
        # Kannala-Brandt: r = f theta near the axis; unified (xi = 0.9): x = X / (Z + xi |X|)
        # = theta / (1 + xi) there, so f / (1 + xi) pixels per radian
        np.testing.assert_allclose(out[:2], f, rtol=1e-5)
        np.testing.assert_allclose(out[2:], ((w - 1) / 2, (h - 1) / 2))
        # the output's centre shows the source's axis pixel
        mx, my = remap(cam, "pinhole")
        c = np.array([[0.0, 0.0, 1.0]])
        p = cam.project(c)[0][0]
        assert abs(mx[(h - 1) // 2, (w - 1) // 2] - p[0]) < 1.0 and abs(my[(h - 1) // 2, (w - 1) // 2] - p[1]) < 1.0

    def test_scaled_with_the_output_size(self):
        from raycam.maps import _view

        _, out = _view("t", KB, "pinhole", (1280, 960), None, None)
        np.testing.assert_allclose(out[:2], (400.0, 402.0), rtol=1e-5)

    def test_an_explicit_fov_wins(self):
        from raycam.maps import _view

        _, out = _view("t", KB, "pinhole", None, 90.0, None)
        np.testing.assert_allclose(out[0], 320.0)


def test_spline_repr_states_the_focal_length_on_its_axis():
    """A spline's linear scale is about twice the focal length (stereographic q ~ theta / 2) and
    its deviation adds to it: the printout states the pixels per radian the model has on its axis."""
    from raycam.models import SplineCentral

    kb = KannalaBrandt(640, 480, 300.0, 300.0, 320.0, 240.0, k=(0.0, 0.0, 0.0, 0.0))
    text = repr(SplineCentral.from_camera(kb, grid=6))
    f = [float(x) for x in text.split("focal length on the axis (")[1].split(")")[0].split(",")]
    np.testing.assert_allclose(f, (300.0, 300.0), rtol=1e-3)
