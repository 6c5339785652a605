"""Board specs and detection: rendered boards with exact corners, and Bouguet's real images."""

from __future__ import annotations

import json

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")

from raycam.capture.boards import BoardSpec, detect_board, detect_corners, parse_board  # noqa: E402
from raycam.sim.board_images import board_homography, render_board  # noqa: E402

CHESS = "chessboard:9x6:25mm"
CHARUCO = "charuco:11x8:20mm:15mm:DICT_5X5_100"


class TestParseBoard:
    def test_smoke(self):
        b = parse_board(CHESS)
        assert (b.kind, b.cols, b.rows, b.square_mm) == ("chessboard", 9, 6, 25.0)
        c = parse_board(CHARUCO)
        assert (c.cols, c.rows, c.square_mm, c.marker_mm, c.dictionary) == (11, 8, 20.0, 15.0, "DICT_5X5_100")
        assert parse_board("circles:4x11:2cm").square_mm == 20.0
        assert parse_board("acircles:4x11:0.02m").kind == "acircles"

    def test_round_trip(self):
        for spec in (CHESS, CHARUCO, "circles:4x5:10mm"):
            assert parse_board(parse_board(spec).spec) == parse_board(spec)

    def test_points(self):
        b = parse_board(CHESS)
        P = b.points()
        assert P.shape == (54, 3) and np.allclose(P[10], [25.0, 25.0, 0.0])
        c = parse_board(CHARUCO)
        # the ids are OpenCV's ChArUco corner ids
        assert np.allclose(c.points(), np.asarray(c.charuco_board().getChessboardCorners()))
        a = parse_board("acircles:4x3:10mm").points()
        assert np.allclose(a[4], [10.0, 10.0, 0.0]) and np.allclose(a[1], [20.0, 0.0, 0.0])

    @pytest.mark.parametrize("spec, match", [
        ("square:9x6:25mm", "board kind must be one of"),
        ("chessboard:9x6", r"expected chessboard:COLSxROWS:SQUARE"),
        ("chessboard:9by6:25mm", "size must be COLSxROWS"),
        ("chessboard:9x6:25in", "square size must be a positive length"),
        ("chessboard:9x6:-2mm", "square size must be a positive length"),
        ("chessboard:1x6:25mm", "cols must be an integer > 1"),
        ("charuco:11x8:20mm:25mm:DICT_5X5_100", "marker must be smaller than its square"),
        ("charuco:11x8:20mm:15mm:DICT_9X9_1", "dictionary must be one of"),
        ("charuco:11x8:20mm:15mm:DICT_5X5_100:old", "last part of a charuco spec must be 'legacy'"),
    ])
    def test_exceptions(self, spec, match):
        with pytest.raises(ValueError, match=match):
            parse_board(spec)
        with pytest.raises(TypeError, match="spec must be a str"):
            parse_board(3)


class TestDetectBoard:
    @pytest.mark.parametrize("tilt, roll", [(0.0, 0.0), (25.0, 10.0), (40.0, -30.0), (15.0, 170.0)])
    def test_chessboard_exact(self, tilt, roll):
        b = parse_board(CHESS)
        H = board_homography(b, 640, 480, tilt_deg=tilt, roll_deg=roll)
        img, truth = render_board(b, H, 640, 480, supersample=3)
        px, ids, reason = detect_board(img, b)
        assert reason == ""
        # the ids follow board.points() (mirror and 180-degree turn undone: 9 + 6 is odd)
        err = np.linalg.norm(px - truth[ids], axis=1)
        assert np.array_equal(ids, np.arange(54)) and err.max() < 0.25 and np.median(err) < 0.08

    @pytest.mark.parametrize("tilt", [0.0, 35.0])
    def test_charuco_exact(self, tilt):
        b = parse_board(CHARUCO)
        img, truth = render_board(b, board_homography(b, 640, 480, tilt_deg=tilt), 640, 480, supersample=3)
        px, ids, reason = detect_board(img, b)
        assert reason == "" and len(ids) >= 60
        err = np.linalg.norm(px - truth[ids], axis=1)
        assert err.max() < 0.3 and np.median(err) < 0.1

    def test_charuco_legacy(self):
        """A board of OpenCV < 4.6 (even rows): found only with the legacy spec."""
        spec = "charuco:7x6:20mm:15mm:DICT_4X4_50:legacy"
        b = parse_board(spec)
        assert b.legacy and parse_board(b.spec) == b
        img, truth = render_board(b, board_homography(b, 640, 480, tilt_deg=20.0), 640, 480, supersample=2)
        px, ids, reason = detect_board(img, b)
        assert reason == "" and len(ids) >= 26  # of 30
        assert np.linalg.norm(px - truth[ids], axis=1).max() < 0.3
        _, ids_new, reason_new = detect_board(img, spec.rsplit(":", 1)[0])
        assert len(ids_new) == 0 and "0 ChArUco corners" in reason_new

    def test_charuco_partial(self):
        b = parse_board(CHARUCO)
        img, truth = render_board(b, board_homography(b, 640, 480, fill=0.9), 640, 480, supersample=2)
        img[:, :260] = 235  # hide the left part of the board
        px, ids, reason = detect_board(img, b)
        assert reason == "" and 10 <= len(ids) < 60
        assert np.all(truth[ids, 0] > 255)
        assert np.linalg.norm(px - truth[ids], axis=1).max() < 0.5  # corners at the cut see its edge

    def test_not_found(self):
        blank = np.full((120, 160), 200, np.uint8)
        for spec in (CHESS, CHARUCO, "circles:4x5:10mm"):
            px, ids, reason = detect_board(blank, spec)
            assert px.shape == (0, 2) and ids.shape == (0,) and reason

    def test_wrong_board_size_is_not_found(self):
        b = parse_board(CHESS)
        img, _ = render_board(b, board_homography(b, 640, 480), 640, 480, supersample=2)
        _, _, reason = detect_board(img, "chessboard:7x5:25mm")
        assert "no 7x5 chessboard found" in reason

    @pytest.mark.parametrize("spec", ["circles:5x4:20mm", "acircles:4x5:15mm"])
    def test_circles(self, spec):
        b = parse_board(spec)
        H = board_homography(b, 640, 480, tilt_deg=20.0, fill=0.5)
        img = np.full((480, 640), 235, np.uint8)
        P = b.points()
        q = np.c_[P[:, :2], np.ones(len(P))] @ H.T
        truth = q[:, :2] / q[:, 2:]
        for u, v in truth:
            cv2.circle(img, (int(round(u * 16)), int(round(v * 16))), 16 * 12, 20, -1, cv2.LINE_AA, shift=4)
        px, ids, reason = detect_board(img, b)
        assert reason == ""
        assert np.linalg.norm(px - truth[ids], axis=1).max() < 0.5


class TestDetectCorners:
    def test_arrays_and_reports(self):
        b = parse_board(CHESS)
        img, truth = render_board(b, board_homography(b, 320, 240), 320, 240, supersample=2)
        blank = np.full_like(img, 200)
        small = np.zeros((100, 100), np.uint8)
        corners, report = detect_corners([img, blank, small], CHESS, progress=False)
        assert [r.found for r in report] == [True, False, False]
        assert "chessboard found" in report[1].reason and "differs from 320x240" in report[2].reason
        assert corners.image_size == (320, 240) and len(corners) == 1
        v = corners.views[0]
        assert v.name == "image0" and np.allclose(v.points, b.points()[v.ids])
        assert np.linalg.norm(v.pixels - truth[v.ids], axis=1).max() < 0.25

    def test_exceptions(self, tmp_path):
        with pytest.raises(ValueError, match="images must not be empty"):
            detect_corners([], CHESS)
        with pytest.raises(ValueError, match="names must have 1 entries"):
            detect_corners([np.zeros((10, 10), np.uint8)], CHESS, names=["a", "b"])
        with pytest.raises(ValueError, match="found in none of 1 images.*cannot read"):
            detect_corners([tmp_path / "missing.png"], CHESS, progress=False)


def test_bouguet_images(real_data):
    """All 25 of Bouguet's boards are found, and the corners are the toolbox's to sub-pixel,
    with no shift of the pixel origin (both put (0,0) at the centre of the top-left pixel)."""
    folder = real_data / "bouguet_calib_example_mono"
    ref = json.loads((folder / "corners.json").read_text())
    names = [v["image"] for v in ref["views"]]
    corners, report = detect_corners([folder / n for n in names], "chessboard:12x13:30mm", progress=False)
    assert all(r.found for r in report) and len(corners) == 25
    offsets, dists = [], []
    for view, raw in zip(corners.views, ref["views"]):
        theirs = np.asarray(raw["corners_px"])
        j = np.linalg.norm(view.pixels[:, None] - theirs[None], axis=2).argmin(axis=1)
        assert len(np.unique(j)) == 156  # one-to-one
        e = view.pixels - theirs[j]
        offsets.append(e.mean(axis=0))
        dists.append(np.linalg.norm(e, axis=1))
        # the board geometry matches: the same point distances (30 mm squares)
        Pt = np.asarray(raw["object_points_mm"])[j]
        dP = np.linalg.norm(np.diff(view.points, axis=0), axis=1)
        assert np.allclose(dP, np.linalg.norm(np.diff(Pt, axis=0), axis=1), atol=1e-9)
    d = np.concatenate(dists)
    assert np.abs(np.mean(offsets, axis=0)).max() < 0.05  # a 0.5 or 1 px origin shift would show
    assert np.median(d) < 0.08 and np.percentile(d, 99) < 0.5


def test_bouguet_detections_calibrate_to_the_reference(real_data):
    """OpenCV's calibrateCamera on our detections of images 1-20 (k3 fixed, as Bouguet's kc(5) = 0)
    lands within 2 sigma of Bouguet's reference fc and cc (his *_error are 3 sigma)."""
    folder = real_data / "bouguet_calib_example_mono"
    ref = json.loads((folder / "reference_calibration.json").read_text())["20img"]
    corners, _ = detect_corners([folder / f"Image{i}.tif" for i in range(1, 21)], "chessboard:12x13:30mm",
                                progress=False)
    obj = [v.points.astype(np.float32) for v in corners.views]
    img = [v.pixels.astype(np.float32) for v in corners.views]
    rms, K, _, _, _ = cv2.calibrateCamera(obj, img, (640, 480), None, None, flags=cv2.CALIB_FIX_K3)
    sigma_f, sigma_c = np.asarray(ref["fc_error"]) / 3, np.asarray(ref["cc_error"]) / 3
    assert np.all(np.abs(np.diag(K)[:2] - ref["fc"]) < 2 * sigma_f)
    assert np.all(np.abs(K[:2, 2] - ref["cc"]) < 2 * sigma_c)
    assert rms < 0.2  # Bouguet's own corners give 0.164 px with the same call
