"""Importers of other tools' corner files: layouts, pixel origins settled on the real images."""

from __future__ import annotations

import re

import numpy as np
import pytest

from raycam.capture.boards import parse_board
from raycam.cli import main
from raycam.io.corner_formats import (import_corners, load_matlab_corners, load_mrcal_vnl, load_opencv_corners,
                                      load_orpc)
from raycam.io.corners import load_corners


def _origin_offset(image_path, pixels, win=4):
    """Median (imported - saddle) over the corners, the saddle refined by cv2.cornerSubPix from
    the imported position: 0 when the origins agree, +-1 or +-0.5 when they do not."""
    cv2 = pytest.importorskip("cv2")
    img = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    c = cv2.cornerSubPix(img, pixels.astype(np.float32).reshape(-1, 1, 2).copy(), (win, win), (-1, -1),
                         (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-4)).reshape(-1, 2)
    d = pixels - c
    return np.median(d[np.linalg.norm(d, axis=1) < 2.5], axis=0)


class TestRealFiles:
    def test_orpc(self, real_data):
        from raycam.capture.datasets import load_babelcalib

        for sub in ("ov_plane", "ov_cube"):
            folder = real_data / "babelcalib_ov_fisheye" / sub
            files = sorted((folder / "corners" / "test").glob("*.orpc"))
            cs = load_orpc(files, folder / f"{sub}.dsc", tp=folder / f"{sub}.tp")
            # the same target as BabelCalib's own parsed .mat
            ref = load_babelcalib(sub, "test", root=real_data)
            assert len(cs) == len(ref.views) and cs.image_size == (1280, 800)
            for v, r in zip(cs.views, ref.views):
                np.testing.assert_allclose(v.points, r.points, atol=1e-9)
                np.testing.assert_array_equal(v.pixels, r.pixels)
            if not cs.planar:
                assert sub == "ov_cube"
        png = folder.parent / "ov_plane" / "corners" / "test"
        cs = import_corners(sorted(png.glob("*.orpc"))[:1], dsc=folder.parent / "ov_plane" / "ov_plane.dsc")
        name = cs.views[0].name
        assert np.abs(_origin_offset(png / name, cs.views[0].pixels)).max() < 0.1

    def test_mei_gridinfo(self, real_data):
        folder = real_data / "ocamcalib_catadioptric" / "Mei_paracatadioptric"
        cs = import_corners(folder / "imgParaPts.mat", image_size=(1280, 1024))
        assert len(cs) == 10 and all(len(v) == 48 for v in cs.views) and cs.planar
        # the toolbox's 1-based pixels became 0-based
        for i in (0, 4):
            assert np.abs(_origin_offset(folder / f"imgMei_{i + 1:03d}.jpg", cs.views[i].pixels)).max() < 0.1
        vmr = real_data / "ocamcalib_catadioptric" / "VMRImage"
        cs = load_matlab_corners(vmr / "VMRImagePts.mat", (1024, 768))
        assert np.abs(_origin_offset(vmr / "VMRImage0.jpg", cs.views[0].pixels)).max() < 0.1

    def test_ocamcalib_xp_yp(self, real_data):
        folder = real_data / "ocamcalib_catadioptric" / "Mei_paracatadioptric"
        cs = load_matlab_corners(folder / "MEIImages2DPts.mat", (1280, 1024), board="chessboard:8x6:41mm")
        grid = load_matlab_corners(folder / "imgParaPts.mat", (1280, 1024))
        assert np.abs(_origin_offset(folder / "imgMei_001.jpg", cs.views[0].pixels)).max() < 0.1
        # the same corners as the gridInfo file, with the same board points
        v, g = cs.views[0], grid.views[0]
        d = np.linalg.norm(v.pixels[:, None] - g.pixels[None], axis=2)
        j = d.argmin(axis=1)
        assert len(np.unique(j)) == 48 and d.min(axis=1).max() < 0.1
        np.testing.assert_allclose(v.points, g.points[j])

    def test_bouguet_mat(self, real_data):
        import json

        folder = real_data / "bouguet_calib_example_mono"
        cs = import_corners(folder / "calib_data.mat", image_size=(640, 480))
        ref = json.loads((folder / "corners.json").read_text())["views"]
        assert len(cs) == 25
        np.testing.assert_array_equal(cs.views[3].pixels, np.asarray(ref[3]["corners_px"]))
        # Bouguet puts (0,0) at the centre of the top-left pixel: no shift
        assert np.abs(_origin_offset(folder / "Image1.tif", cs.views[0].pixels, win=7)).max() < 0.1


class TestSyntheticFiles:
    def test_mrcal_vnl(self, tmp_path):
        b = parse_board("chessboard:3x2:10mm")
        lines = ["# filename x y level"]
        px = np.arange(12.0).reshape(6, 2)
        for k, (u, v) in enumerate(px):
            lines.append(f"a.png {u} {v} {'-1' if k == 4 else '0'}")
        lines.append("b.png - - -")
        for k, (u, v) in enumerate(px + 100):
            lines.append(f"c.png {'-' if k == 0 else u} {'-' if k == 0 else v} 1")
        (tmp_path / "corners.vnl").write_text("\n".join(lines) + "\n")
        cs = import_corners(tmp_path / "corners.vnl", board=b, image_size=(640, 480))
        assert [v.name for v in cs.views] == ["a.png", "b.png", "c.png"]
        a, empty, c = cs.views
        assert list(a.ids) == [0, 1, 2, 3, 5] and len(empty) == 0 and list(c.ids) == [1, 2, 3, 4, 5]
        np.testing.assert_array_equal(a.pixels, px[[0, 1, 2, 3, 5]])
        np.testing.assert_array_equal(c.points, b.points()[1:])
        (tmp_path / "bad.vnl").write_text("a.png 1 2 0\n")
        with pytest.raises(ValueError, match="a.png has 1 points, the board chessboard:3x2:10mm has 6"):
            load_mrcal_vnl(tmp_path / "bad.vnl", b, (640, 480))
        with pytest.raises(ValueError, match="image_size \\(width, height\\) is needed"):
            load_mrcal_vnl(tmp_path / "corners.vnl", b, None)

    def test_opencv_xml(self, tmp_path, rng):
        cv2 = pytest.importorskip("cv2")
        obj = [rng.uniform(0, 100, (n, 3)) for n in (5, 7)]
        img = [rng.uniform(0, 600, (n, 2)) for n in (5, 7)]
        path = tmp_path / "omni_calib_data.xml"
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        fs.startWriteStruct("objectPoints", cv2.FileNode_SEQ)
        for o in obj:
            fs.write("", o.reshape(-1, 1, 3))
        fs.endWriteStruct()
        fs.startWriteStruct("imagePoints", cv2.FileNode_SEQ)
        for q in img:
            fs.write("", q.reshape(-1, 1, 2))
        fs.endWriteStruct()
        fs.startWriteStruct("imageSize", cv2.FileNode_SEQ)
        fs.write("", 1280)
        fs.write("", 800)
        fs.endWriteStruct()
        fs.release()
        cs = load_opencv_corners(path)
        assert cs.image_size == (1280, 800) and len(cs) == 2
        for v, o, q in zip(cs.views, obj, img):
            np.testing.assert_array_equal(v.points, o)
            np.testing.assert_array_equal(v.pixels, q)

    def test_exceptions(self, tmp_path):
        with pytest.raises(FileNotFoundError, match="No such file"):
            import_corners(tmp_path / "x.mat")
        (tmp_path / "x.txt").write_text("")
        with pytest.raises(ValueError, match="format must be one of"):
            import_corners(tmp_path / "x.txt", format="kalibr")


def test_convert_corners_cli(tmp_path, real_data):
    folder = real_data / "ocamcalib_catadioptric" / "VMRImage"
    out = tmp_path / "c.json"
    assert main(["convert-corners", str(folder / "VMRImagePts.mat"), "--image-size", "1024x768",
                 "--out", str(out)]) == 0
    cs = load_corners(out)
    assert len(cs) == 10 and cs.image_size == (1024, 768)


@pytest.mark.parametrize("size, message", [(None, r"does not record the image size: give --image-size WxH"),
                                           ("640", r"--image-size must be WxH .*got '640'"),
                                           ("640x0", r"--image-size must be WxH .*got '640x0'"),
                                           ("axb", r"--image-size must be WxH .*got 'axb'")])
def test_convert_corners_cli_image_size_errors(tmp_path, real_data, capsys, size, message):
    # a MATLAB .mat without (or with a malformed) --image-size: one line naming the option, no file
    mat = real_data / "bouguet_calib_example_mono" / "calib_data.mat"
    out = tmp_path / "c.json"
    argv = ["convert-corners", str(mat), "--out", str(out)] + (["--image-size", size] if size else [])
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("raycam convert-corners: error: ")
    assert re.search(message, err) and not out.exists()


@pytest.mark.parametrize("content", [b"garbage{\n", b"\x89PNG\r\n\x1a\n\0\0binary"])
def test_convert_corners_cli_not_an_opencv_file(tmp_path, capsys, content):
    # a file OpenCV's parser cannot read was a SystemError traceback (exit 1)
    bad = tmp_path / "bad.json"
    bad.write_bytes(content)
    with pytest.raises(ValueError, match=r"load_opencv_corners: .*bad.json is not an OpenCV XML/YAML/JSON file"):
        load_opencv_corners(bad)
    assert main(["convert-corners", str(bad), "--out", str(tmp_path / "c.json")]) == 2
    assert "is not an OpenCV XML/YAML/JSON file" in capsys.readouterr().err
    assert not (tmp_path / "c.json").exists()
